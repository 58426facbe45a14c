//! sqllogictest-style tests of the `sql/` catalog, as DataFusion tests its SQL: each
//! `tests/sql/NAME.slt` builds small fixture tables and checks the rows `sql/NAME.sql`
//! returns. Records (blank-line separated):
//!
//! ```text
//! statement ok            SQL that must succeed (fixtures: CREATE TABLE … AS VALUES …)
//! statement error TEXT    SQL that must fail with TEXT in the message
//! include FILE            the records of another file of tests/sql (shared fixtures)
//! define                  create the catalog's shared views (sql/_definitions.sql) over
//!                         the tables made so far
//! query [rowsort]         SQL (or `@include NAME` for sql/NAME.sql), then `----`, then the
//!                         expected rows: values separated by single spaces, floats to 6
//!                         decimals, NULL, true/false, (empty) for ""
//! ```

use std::path::{Path, PathBuf};

use binast::query::Session;
use datafusion::arrow::array::{Array, RecordBatch};
use datafusion::arrow::datatypes::DataType;
use datafusion::arrow::util::display::array_value_to_string;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn cell(a: &dyn Array, i: usize) -> String {
    if a.is_null(i) {
        return "NULL".into();
    }
    match a.data_type() {
        DataType::Float64 | DataType::Float32 => {
            let s = array_value_to_string(a, i).unwrap_or_default();
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => {
                    let r = format!("{v:.6}");
                    let r = r.trim_end_matches('0').trim_end_matches('.').to_string();
                    if r == "-0" { "0".into() } else { r }
                }
                _ => s,
            }
        }
        _ => {
            let s = array_value_to_string(a, i).unwrap_or_default();
            if s.is_empty() { "(empty)".into() } else { s }
        }
    }
}

fn rows(batches: &[RecordBatch]) -> Vec<String> {
    let mut out = Vec::new();
    for b in batches {
        for i in 0..b.num_rows() {
            let cells: Vec<String> = b.columns().iter().map(|c| cell(c.as_ref(), i)).collect();
            out.push(cells.join(" "));
        }
    }
    out
}

/// A writable session on an empty folder of its own, and its runtime.
fn fresh_session(tag: &str) -> (tokio::runtime::Runtime, Session) {
    let dir = std::env::temp_dir().join(format!("binast-slt-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let session = rt.block_on(Session::open(&dir, true)).unwrap();
    (rt, session)
}

/// Runs one .slt file in a fresh session; returns the failures (file:line and what differed).
pub fn run_file(path: &Path) -> Vec<String> {
    let (rt, mut session) = fresh_session("file");
    let mut failures = Vec::new();
    run_records(&rt, &mut session, path, &mut failures);
    failures
}

fn run_records(
    rt: &tokio::runtime::Runtime,
    session: &mut Session,
    path: &Path,
    failures: &mut Vec<String>,
) {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut k = 0;
    while k < lines.len() {
        let line = lines[k].trim_end();
        if line.is_empty() || line.starts_with('#') {
            k += 1;
            continue;
        }
        if line == "define" {
            if let Err(e) = rt.block_on(session.define()) {
                failures.push(format!("{}:{}: define failed: {e}", path.display(), k + 1));
            }
            k += 1;
            continue;
        }
        if let Some(other) = line.strip_prefix("include ") {
            run_records(rt, session, &path.with_file_name(other.trim()), failures);
            k += 1;
            continue;
        }
        let start = k + 1;
        let header: Vec<&str> = line.split_whitespace().collect();
        k += 1;
        let mut sql = Vec::new();
        while k < lines.len() && !lines[k].trim().is_empty() && lines[k].trim() != "----" {
            sql.push(lines[k]);
            k += 1;
        }
        let mut sql = sql.join("\n");
        if let Some(name) = sql.trim().strip_prefix("@include ") {
            sql = std::fs::read_to_string(root().join("sql").join(format!("{}.sql", name.trim())))
                .unwrap();
        }
        let at = format!("{}:{start}", path.display());
        match header.as_slice() {
            ["statement", "ok"] => {
                if let Err(e) = rt.block_on(session.run(&sql)) {
                    failures.push(format!("{at}: statement failed: {e}"));
                }
            }
            ["statement", "error", rest @ ..] => {
                let want = rest.join(" ");
                match rt.block_on(session.run(&sql)) {
                    Ok(_) => failures.push(format!("{at}: statement succeeded, expected an error")),
                    Err(e) if !e.to_string().contains(&want) => {
                        failures.push(format!("{at}: error `{e}` does not contain `{want}`"))
                    }
                    Err(_) => {}
                }
            }
            ["query", opts @ ..] => {
                let mut expected = Vec::new();
                if k < lines.len() && lines[k].trim() == "----" {
                    k += 1;
                    while k < lines.len() && !lines[k].trim().is_empty() {
                        expected.push(lines[k].trim().to_string());
                        k += 1;
                    }
                }
                match rt.block_on(session.run(&sql)) {
                    Err(e) => failures.push(format!("{at}: query failed: {e}")),
                    Ok(b) => {
                        let mut got = rows(&b);
                        if opts.contains(&"rowsort") {
                            got.sort();
                            expected.sort();
                        }
                        if got != expected {
                            failures.push(format!(
                                "{at}: expected\n{}\ngot\n{}",
                                expected.join("\n"),
                                got.join("\n")
                            ));
                        }
                    }
                }
            }
            _ => failures.push(format!("{at}: unknown record `{line}`")),
        }
    }
}

#[test]
fn every_catalog_query_has_an_slt_file_and_they_pass() {
    let mut failures = Vec::new();
    let mut sql_files: Vec<PathBuf> = std::fs::read_dir(root().join("sql"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "sql"))
        .collect();
    sql_files.sort();
    // The fixture is not a query's test.
    assert!(root().join("tests/sql/fixtures.slt").is_file());
    assert!(!sql_files.is_empty());
    for f in &sql_files {
        let stem = f.file_stem().unwrap().to_string_lossy().into_owned();
        let slt = root().join("tests/sql").join(format!("{stem}.slt"));
        if !slt.is_file() {
            failures.push(format!("sql/{stem}.sql has no tests/sql/{stem}.slt"));
            continue;
        }
        failures.extend(run_file(&slt));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn the_runner_catches_a_wrong_expectation() {
    let dir = std::env::temp_dir().join(format!("binast-slt-self-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("x.slt");
    std::fs::write(
        &p,
        "query\nSELECT 1 + 1\n----\n3\n\nstatement error DDL\nSELECT 1\n",
    )
    .unwrap();
    assert_eq!(run_file(&p).len(), 2);
}

/// Every catalog answer on the fixture, by query name.
fn answers(
    rt: &tokio::runtime::Runtime,
    session: &Session,
) -> std::collections::BTreeMap<String, Vec<String>> {
    binast::query::QueryCatalog::builtin()
        .queries
        .iter()
        .map(|q| {
            let b = rt
                .block_on(session.run(&q.sql))
                .unwrap_or_else(|e| panic!("{}: {e}", q.name));
            (q.name.clone(), rows(&b))
        })
        .collect()
}

#[test]
fn every_threshold_moves_exactly_the_questions_that_use_it() {
    let (rt, mut session) = fresh_session("moves");
    let mut failures = Vec::new();
    run_records(
        &rt,
        &mut session,
        &root().join("tests/sql/fixtures.slt"),
        &mut failures,
    );
    assert!(failures.is_empty(), "{failures:?}");
    // χ² levels whose quantiles fall where the fixture's eleven values make every edge count.
    const COLUMNS: [&str; 8] = [
        "star_e_strict",
        "star_e_loose",
        "bin_fraction_loose",
        "bin_fraction_strict",
        "chi2_quantile_lo",
        "chi2_quantile_mid",
        "chi2_quantile_hi",
        "binary_fit_p_max",
    ];
    let base = [0.01, 0.02, 0.10, 0.01, 0.5, 0.6, 0.8, 0.01];
    let mut set_runs = |values: &[f64; 8], statistic: &str| {
        let mut cols: Vec<String> = COLUMNS
            .iter()
            .zip(values)
            .map(|(c, v)| format!("CAST({v} AS DOUBLE) AS {c}"))
            .collect();
        cols.push(format!("'{statistic}' AS chi2_statistic"));
        rt.block_on(session.run(&format!(
            "CREATE OR REPLACE TABLE runs AS SELECT {}",
            cols.join(", ")
        )))
        .unwrap();
        rt.block_on(session.define()).unwrap();
        answers(&rt, &session)
    };
    let before = set_runs(&base, "paper");
    let band = [
        "crosstrack_thresholds",
        "crosstrack_candidates",
        "cross_technique",
        "technique_agreement",
        "selection_effects",
        "injection_recovery",
        "injection_recovery_binned",
        "target_epochs",
    ];
    let loose_bins = [
        "major_axis_candidates",
        "cross_technique",
        "technique_agreement",
        "selection_effects",
        "injection_recovery",
        "injection_recovery_binned",
        "target_epochs",
    ];
    let labels = ["major_axis_candidates", "star_ellipticity_fractions"];
    let cases: [(usize, f64, &[&str]); 8] = [
        (0, 0.015, &labels[..]),
        (1, 0.03, &labels[..]),
        (2, 0.04, &loose_bins[..]),
        (3, 0.04, &["major_axis_candidates"][..]),
        (4, 0.3, &band[..]),
        (
            5,
            0.7,
            &["crosstrack_thresholds", "crosstrack_candidates"][..],
        ),
        (6, 0.7, &band[..]),
        (
            7,
            0.1,
            &[
                "binary_fit_candidates",
                "cross_technique",
                "injection_recovery",
                "injection_recovery_binned",
                "target_epochs",
            ][..],
        ),
    ];
    let mut wrong = Vec::new();
    let mut check = |setting: String,
                     after: &std::collections::BTreeMap<String, Vec<String>>,
                     expected: &[&str]| {
        let moved: Vec<&str> = before
            .iter()
            .filter(|(name, rows)| after.get(*name) != Some(*rows))
            .map(|(name, _)| name.as_str())
            .collect();
        let mut want: Vec<&str> = expected.to_vec();
        want.sort();
        if moved != want {
            wrong.push(format!("{setting}: moved {moved:?}, expected {want:?}"));
        }
    };
    for (k, value, expected) in cases {
        let mut v = base;
        v[k] = value;
        let after = set_runs(&v, "paper");
        check(format!("{} = {value}", COLUMNS[k]), &after, expected);
    }
    // The other χ² moves every question that reads technique (ii)'s bands, and its ROC.
    let after = set_runs(&base, "noise_aware");
    let statistic: Vec<&str> = band.iter().copied().chain(["roc_curves"]).collect();
    check("chi2_statistic = noise_aware".into(), &after, &statistic);
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
