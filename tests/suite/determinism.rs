//! Determinism from the command line: `baseline`, `simulate survey` and `measure` write
//! byte-identical files for one and three worker threads and across two runs with the same
//! seed, and a different seed does change them (so the comparison can fail).

use binast::table::measurements::TABLES;
use std::path::Path;
use std::process::Command;

use crate::pipeline::{scratch, walk};

fn binast(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_binast"))
        .args(args)
        .output()
        .expect("run binast");
    assert!(
        out.status.success(),
        "binast {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every file under `d` (relative name, bytes), sorted.
fn tree(d: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = walk(d)
        .into_iter()
        .map(|p| {
            (
                p.strip_prefix(d).unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn assert_same(a: &[(String, Vec<u8>)], b: &[(String, Vec<u8>)], what: &str) {
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(a), names(b), "{what}: different files");
    for ((n, x), (_, y)) in a.iter().zip(b) {
        assert!(x == y, "{what}: {n} differs");
    }
}

#[test]
fn baseline_survey_and_measure_are_byte_identical_across_threads_and_runs() {
    let dir = scratch("determinism");
    let d = |s: &str| dir.join(s).to_string_lossy().into_owned();

    // baseline
    let base = |name: &str, threads: &str, seed: &str| {
        binast(&[
            "baseline",
            "--out",
            &d(name),
            "--iterations",
            "3000",
            "--amplitudes-dn",
            "5000,2000",
            "--fwhm-px",
            "4,7",
            "--poisson",
            "exact",
            "--threads",
            threads,
            "--seed",
            seed,
        ]);
        std::fs::read(dir.join(name)).unwrap()
    };
    let b1 = base("b1.parquet", "1", "7");
    let b3 = base("b3.parquet", "3", "7");
    let b3again = base("b3again.parquet", "3", "7");
    assert!(b1 == b3, "baseline: 1 and 3 threads differ");
    assert!(b3 == b3again, "baseline: two runs differ");
    assert!(
        base("bseed.parquet", "3", "8") != b1,
        "baseline: the seed changes nothing"
    );

    // simulate survey
    let survey = |name: &str, threads: &str, seed: &str| {
        binast(&[
            "simulate",
            "survey",
            "--out",
            &d(name),
            "--targets",
            "3",
            "--images-per-target",
            "2",
            "--size",
            "320",
            "--stars",
            "1200",
            "--threads",
            threads,
            "--seed",
            seed,
        ]);
        tree(&dir.join(name))
    };
    let s1 = survey("s1", "1", "5");
    let s3 = survey("s3", "3", "5");
    assert_same(&s1, &s3, "simulate survey, 1 vs 3 threads");
    assert_same(
        &s3,
        &survey("s3again", "3", "5"),
        "simulate survey, two runs",
    );
    assert!(
        survey("sseed", "3", "6") != s1,
        "survey: the seed changes nothing"
    );
    assert!(
        s1.len() >= 6 * 3 + 4,
        "warps, masks, variances and side files"
    );

    // measure (the survey's manifest, catalogue and the baselines above)
    let measure = |name: &str, threads: &str| {
        binast(&[
            "measure",
            "--manifest",
            &d("s1/manifest.csv"),
            "--catalog",
            &d("s1/catalog.csv"),
            "--baselines",
            &d("b1.parquet"),
            "--chunk-rows",
            "4",
            "--out",
            &d(name),
            "--threads",
            threads,
        ]);
        tree(&dir.join(name))
    };
    let m1 = measure("m1", "1");
    assert_same(&m1, &measure("m3", "3"), "measure, 1 vs 3 threads");
    assert_same(&m1, &measure("m1again", "1"), "measure, two runs");
    // The run record (`runs/`) is one file beside the measurement parts.
    let (records, parts): (Vec<_>, Vec<_>) = m1
        .iter()
        .filter(|(n, _)| n.ends_with(".parquet"))
        .partition(|(n, _)| n.starts_with("runs"));
    assert_eq!(parts.len(), TABLES.len() * 2, "every table × two chunks");
    assert_eq!(records.len(), 1, "one run record for the one shard");
}
