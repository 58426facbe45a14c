//! The README's promises checked against the code they describe.

use std::collections::BTreeSet;
use std::path::Path;

use binast::table::Status;

/// The backticked words between `<!-- NAME -->` and `<!-- /NAME -->` in the README.
fn readme_block_codes(name: &str) -> Vec<String> {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"))
        .expect("README.md");
    let open = format!("<!-- {name} -->");
    let close = format!("<!-- /{name} -->");
    let start = readme
        .find(&open)
        .unwrap_or_else(|| panic!("README has no {open}"))
        + open.len();
    let end = readme[start..]
        .find(&close)
        .unwrap_or_else(|| panic!("README has no {close}"))
        + start;
    readme[start..end]
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// The README lists every status code once, and nothing else: plain codes, and companion
/// prefixes (`mask_`) times companion problems (`file_missing`, …).
#[test]
fn readme_status_list_is_the_status_enum() {
    let words = readme_block_codes("status-codes");
    let prefixes: Vec<&str> = words
        .iter()
        .filter(|w| w.ends_with('_'))
        .map(|w| w.as_str())
        .collect();
    assert_eq!(
        prefixes,
        ["mask_", "variance_", "weight_"],
        "companion prefixes"
    );
    let after_prefixes = words.iter().rposition(|w| w.ends_with('_')).unwrap() + 1;
    let plain: Vec<&str> = words[..after_prefixes]
        .iter()
        .filter(|w| !w.ends_with('_'))
        .map(|w| w.as_str())
        .collect();
    let problems = &words[after_prefixes..];
    let mut listed = BTreeSet::new();
    for w in &plain {
        assert!(listed.insert(w.to_string()), "README lists `{w}` twice");
    }
    for p in &prefixes {
        for q in problems {
            assert!(
                listed.insert(format!("{p}{q}")),
                "README lists `{p}{q}` twice"
            );
        }
    }
    let codes: BTreeSet<String> = Status::all().iter().map(|s| s.code().to_string()).collect();
    let missing: Vec<_> = codes.difference(&listed).collect();
    let unknown: Vec<_> = listed.difference(&codes).collect();
    assert!(
        missing.is_empty(),
        "statuses the README does not list: {missing:?}"
    );
    assert!(
        unknown.is_empty(),
        "README lists codes no status has: {unknown:?}"
    );
}
