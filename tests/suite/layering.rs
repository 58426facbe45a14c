//! Layering rules of design §2, checked on the source text: `kernels` is pure numerics (only
//! `core` from this crate, no file system, no Arrow/DataFusion/FITS), and only the CLI prints.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
    out
}

/// Code lines (comments removed) of a file.
fn code_lines(p: &Path) -> Vec<(usize, String)> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split("//").next().unwrap_or("").to_string()))
        .collect()
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// The `X` of every `crate::X` in a line.
fn crate_idents(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(k) = rest.find("crate::") {
        rest = &rest[k + 7..];
        out.push(
            rest.chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect(),
        );
    }
    out
}

/// Whether `line` holds `f` as a name of its own: not inside a longer identifier, so that
/// `narrow` or `sparquet_like` is not the `arrow` or `parquet` crate.
fn uses(line: &str, f: &str) -> bool {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    line.match_indices(f).any(|(k, _)| {
        let before = line[..k].chars().next_back();
        let after = line[k + f.len()..].chars().next();
        let joined_before = f.starts_with(ident) && before.is_some_and(ident);
        let joined_after = f.ends_with(ident) && after.is_some_and(ident);
        !(joined_before || joined_after)
    })
}

#[test]
fn forbidden_names_are_matched_as_names() {
    assert!(uses("use arrow::array;", "arrow"));
    assert!(uses("datafusion::arrow::x", "arrow"));
    assert!(!uses("fn a_narrow_null() {}", "arrow"));
    assert!(!uses("let narrowest = 1;", "arrow"));
    assert!(uses("std::fs::read(p)", "std::fs"));
    assert!(uses("println!(\"x\")", "println!"));
}

/// Violations of the kernel rules in one file's text.
fn kernel_violations(name: &str, lines: &[(usize, String)]) -> Vec<String> {
    const FORBIDDEN: [&str; 12] = [
        "std::fs",
        "std::net",
        "std::process",
        "File::",
        "arrow",
        "parquet",
        "datafusion",
        "fitsio",
        "plotters",
        "println!",
        "eprintln!",
        "print!(",
    ];
    let mut bad = Vec::new();
    for (n, line) in lines {
        for f in FORBIDDEN {
            if uses(line, f) {
                bad.push(format!("{name}:{n}: uses `{f}`"));
            }
        }
        for ident in crate_idents(line) {
            if ident != "core" && ident != "kernels" {
                bad.push(format!("{name}:{n}: uses `crate::{ident}`"));
            }
        }
    }
    bad
}

#[test]
fn kernels_use_only_core_and_no_io() {
    let mut bad = Vec::new();
    for f in rust_files(&src().join("kernels")) {
        bad.extend(kernel_violations(&f.display().to_string(), &code_lines(&f)));
    }
    assert!(
        bad.is_empty(),
        "kernel layering violated:\n{}",
        bad.join("\n")
    );
}

#[test]
fn the_layer_check_can_fail() {
    // The checker itself must catch each kind of violation.
    let lines = vec![
        (1, "use crate::fits::Image;".to_string()),
        (2, "let f = std::fs::read(p);".to_string()),
        (3, "use datafusion::prelude::*;".to_string()),
        (
            4,
            "use crate::core::Config; use crate::kernels::psf;".to_string(),
        ),
    ];
    let v = kernel_violations("x.rs", &lines);
    assert_eq!(v.len(), 3, "{v:?}");
}

#[test]
fn only_the_cli_prints() {
    let mut bad = Vec::new();
    for f in rust_files(&src()) {
        let rel = f.strip_prefix(src()).unwrap().to_string_lossy().to_string();
        if rel.starts_with("cli") || rel == "main.rs" {
            continue;
        }
        for (n, line) in code_lines(&f) {
            // `print!` also matches println!, eprint! and eprintln!.
            let prints = [
                "print!",
                "dbg!(",
                "stdout()",
                "stderr()",
                "io::stdout",
                "io::stderr",
            ];
            if prints.iter().any(|p| line.contains(p)) {
                bad.push(format!("{rel}:{n}"));
            }
        }
    }
    assert!(bad.is_empty(), "printing outside the CLI: {bad:?}");
}

/// The module path of a source file (`pipeline/measure/rows.rs` → pipeline, measure, rows;
/// a `mod.rs` is its folder's module).
fn module_path(f: &Path) -> Vec<String> {
    let rel = f.strip_prefix(src()).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().to_string())
        .collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts
}

/// The `use` statements of a file's code (comments removed), each as one string without
/// whitespace, so a tree spanning lines is read whole.
fn use_statements(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(k) = rest.find("use ") {
        let before = rest[..k].chars().last();
        rest = &rest[k + 4..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let end = rest.find(';').unwrap_or(rest.len());
        out.push(rest[..end].chars().filter(|c| !c.is_whitespace()).collect());
        rest = &rest[end..];
    }
    out
}

/// The top-level modules of this crate a `use` tree names, for a file at module path `here`:
/// `crate::a::…`, `crate::{a::…, b}`, and `super::…` resolved against `here`.
fn modules_in_use_tree(tree: &str, here: &[String]) -> Vec<String> {
    let tree = tree
        .trim_start_matches("pub(crate)")
        .trim_start_matches("pub");
    let (base, rest): (Vec<String>, &str) = if let Some(r) = tree.strip_prefix("crate::") {
        (Vec::new(), r)
    } else if tree.starts_with("super::") {
        let mut base = here.to_vec();
        let mut r = tree;
        while let Some(x) = r.strip_prefix("super::") {
            base.pop();
            r = x;
        }
        (base, r)
    } else {
        return Vec::new();
    };
    if let Some(layer) = base.first() {
        return vec![layer.clone()];
    }
    // At the crate root: the first segment, or each first segment of a brace group.
    let first_segments = |s: &str| -> Vec<String> {
        let mut depth = 0;
        let mut items = vec![String::new()];
        for c in s.chars() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => items.push(String::new()),
                _ => {}
            }
            if depth == 0 && c != ',' && c != '}' {
                items.last_mut().unwrap().push(c);
            }
        }
        items
            .into_iter()
            .map(|i| i.split("::").next().unwrap_or("").to_string())
            .filter(|i| !i.is_empty())
            .collect()
    };
    match rest.strip_prefix('{').and_then(|r| r.strip_suffix('}')) {
        Some(inner) => first_segments(inner),
        None => first_segments(rest),
    }
}

/// Layers of this crate named by every file under `src/<layer>`: `crate::X` paths anywhere in
/// the code and `use` trees (`crate::{…}` groups and `super::` paths included).
fn layers_used(layer: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for f in rust_files(&src().join(layer)) {
        let lines = code_lines(&f);
        for (n, line) in &lines {
            for ident in crate_idents(line) {
                out.push((format!("{}:{n}", f.display()), ident));
            }
        }
        let code: String = lines.iter().map(|(_, l)| format!("{l}\n")).collect();
        for tree in use_statements(&code) {
            for ident in modules_in_use_tree(&tree, &module_path(&f)) {
                out.push((format!("{}: use {tree}", f.display()), ident));
            }
        }
    }
    out
}

#[test]
fn use_trees_are_read_whole() {
    let here = [
        "pipeline".to_string(),
        "measure".to_string(),
        "rows".to_string(),
    ];
    let code = "use crate::{\n    fits::Wcs,\n    table::{Status, io},\n};\nuse super::super::super::sim::x;\nuse super::Loaded;\n";
    let mut got: Vec<String> = use_statements(code)
        .iter()
        .flat_map(|t| modules_in_use_tree(t, &here))
        .collect();
    got.sort();
    assert_eq!(got, ["fits", "pipeline", "sim", "table"]);
}

fn assert_only(layer: &str, allowed: &[&str]) {
    let bad: Vec<_> = layers_used(layer)
        .into_iter()
        .filter(|(_, ident)| !allowed.contains(&ident.as_str()))
        .collect();
    assert!(bad.is_empty(), "{layer} uses layers it may not: {bad:?}");
}

#[test]
fn core_uses_no_higher_layer() {
    assert_only("core", &["core"]);
}

#[test]
fn table_uses_only_core_and_kernels() {
    assert_only("table", &["core", "kernels", "table"]);
}

#[test]
fn sim_uses_no_pipeline_query_report_or_cli() {
    assert_only("sim", &["core", "fits", "kernels", "orbit", "table", "sim"]);
}

#[test]
fn fits_uses_only_core() {
    assert_only("fits", &["core", "fits"]);
}

#[test]
fn pipeline_uses_no_sim_query_report_or_cli() {
    assert_only(
        "pipeline",
        &[
            "core", "fits", "kernels", "orbit", "store", "table", "pipeline",
        ],
    );
}

#[test]
fn query_uses_only_store_table_kernels_and_core() {
    assert_only("query", &["core", "kernels", "store", "table", "query"]);
}

#[test]
fn store_uses_only_table_and_core() {
    assert_only("store", &["core", "table", "store"]);
}

#[test]
fn report_uses_query_and_lower_layers_only() {
    assert_only("report", &["core", "kernels", "table", "query", "report"]);
}

#[test]
fn demo_uses_the_library_but_not_the_cli() {
    assert_only(
        "demo",
        &[
            "core", "fits", "kernels", "orbit", "store", "table", "sim", "pipeline", "query",
            "report", "demo",
        ],
    );
}
