//! Polars over the folder binast's SQL catalog reads: two catalog questions written as polars
//! expressions and held against the rows `binast sql` gives on the same folder, and the
//! joined per-image view.
//!
//! The folder and the SQL's answers come from the `binast` binary named by `BINAST_BIN`
//! (`.ci/run` sets it to the binary `cargo test` built); without it the tests fail, they do
//! not skip.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use binast_frames::Frames;
use polars::prelude::*;

fn binast() -> PathBuf {
    let b = std::env::var_os("BINAST_BIN")
        .expect("BINAST_BIN must name the binast binary (e.g. target/debug/binast)");
    PathBuf::from(b)
}

fn run(args: &[&str]) -> String {
    let out = Command::new(binast()).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "binast {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A folder of synthetic measurement tables (`binast simulate tables`: the catalog's shapes
/// and rates) in four parts of one shard, made once per test.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("binast-frames-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    run(&[
        "simulate",
        "tables",
        "--out",
        d,
        "--images",
        "4000",
        "--stars-per-image",
        "2",
        "--targets",
        "40",
        "--rows-per-part",
        "1000",
        "--seed",
        "11",
    ]);
    dir
}

/// Rows of `binast sql --format csv` as header → values (the catalog's outputs here hold
/// numbers and identifiers only: no quoting).
fn sql(dir: &Path, args: &[&str]) -> Vec<BTreeMap<String, String>> {
    let mut a = vec!["sql", "--data", dir.to_str().unwrap(), "--format", "csv"];
    a.extend_from_slice(args);
    let text = run(&a);
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            head.iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

fn num(r: &BTreeMap<String, String>, k: &str) -> f64 {
    r[k].parse().unwrap_or_else(|_| panic!("{k} = {:?}", r[k]))
}

fn f64_col(df: &DataFrame, name: &str) -> Vec<Option<f64>> {
    let c = df.column(name).unwrap().cast(&DataType::Float64).unwrap();
    c.f64().unwrap().to_vec()
}

#[test]
fn polars_reproduces_two_catalog_questions() {
    let dir = folder("catalog");
    let frames = Frames::open(&dir).unwrap();
    let settings = &sql(&dir, &["SELECT * FROM settings"])[0];
    assert_eq!(settings["chi2_statistic"], "paper");

    // crosstrack_thresholds: the χ² of accepted images measured to the end (flag 'ok'; the
    // paper's statistic under the default configuration) at the three levels, linear.
    let want = &sql(&dir, &["--name", "crosstrack_thresholds"])[0];
    let levels = ["chi2_quantile_lo", "chi2_quantile_mid", "chi2_quantile_hi"];
    let q: Vec<Expr> = levels
        .iter()
        .enumerate()
        .map(|(k, l)| {
            col("chi2")
                .quantile(lit(num(settings, l)), QuantileMethod::Linear)
                .alias(format!("q{k}"))
        })
        .chain([col("chi2").count().alias("n")])
        .collect();
    let got = frames
        .table("crosstrack")
        .unwrap()
        .filter(col("flag").eq(lit("ok")).and(col("chi2").is_not_null()))
        .select(q)
        .collect()
        .unwrap();
    assert_eq!(f64_col(&got, "n")[0], Some(num(want, "n_images")));
    for (k, name) in ["q_lo", "q_mid", "q_hi"].iter().enumerate() {
        let (a, b) = (f64_col(&got, &format!("q{k}"))[0].unwrap(), num(want, name));
        assert!(
            (a - b).abs() <= 1e-12 * b.abs(),
            "{name}: polars {a}, SQL {b}"
        );
    }

    // major_axis_candidates (paper table 3): per filter, bin fraction and target, images and
    // hits (bin count below the fraction of the baseline's mean count), accepted images only.
    let m = frames
        .table("major_axis")
        .unwrap()
        .select([col("row"), col("bin_count"), col("mean_bin_count")])
        .join_builder()
        .with(frames.table("images").unwrap())
        .left_on([col("row")])
        .right_on([col("row")])
        .how(JoinType::Inner)
        .finish()
        .filter(col("status").eq(lit("ok")));
    let mut got: BTreeMap<(String, String, String), (i64, i64)> = BTreeMap::new();
    for (e, pass) in [
        ("star_e_strict", "pass_e_strict"),
        ("star_e_loose", "pass_e_loose"),
    ] {
        for f in ["bin_fraction_strict", "bin_fraction_loose"] {
            let hit = col("bin_count").lt(lit(num(settings, f)) * col("mean_bin_count"));
            let df = m
                .clone()
                .filter(col(pass))
                .group_by([col("target_id")])
                .agg([
                    len().alias("n"),
                    hit.cast(DataType::Int64).sum().alias("hits"),
                ])
                .collect()
                .unwrap();
            let t = df.column("target_id").unwrap().str().unwrap().clone();
            let (n, h) = (f64_col(&df, "n"), f64_col(&df, "hits"));
            for k in 0..df.height() {
                let key = (
                    num(settings, e).to_string(),
                    num(settings, f).to_string(),
                    t.get(k).unwrap().to_string(),
                );
                got.insert(key, (n[k].unwrap() as i64, h[k].unwrap() as i64));
            }
        }
    }
    let sql_rows: BTreeMap<(String, String, String), (i64, i64)> =
        sql(&dir, &["--name", "major_axis_candidates"])
            .iter()
            .map(|r| {
                let key = (
                    num(r, "star_filter").to_string(),
                    num(r, "bin_fraction").to_string(),
                    r["target_id"].clone(),
                );
                (key, (num(r, "n_images") as i64, num(r, "hits") as i64))
            })
            .collect();
    assert!(sql_rows.len() > 40, "{} rows", sql_rows.len());
    assert!(
        sql_rows.values().any(|&(_, h)| h > 0),
        "some target has hits"
    );
    assert_eq!(
        got, sql_rows,
        "polars and the catalog disagree on paper table 3"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_per_image_view_keeps_every_image_and_the_units() {
    let dir = folder("view");
    let frames = Frames::open(&dir).unwrap();
    assert!(frames.names().contains(&"images") && frames.names().contains(&"binary_fit"));
    let view = frames.per_image().unwrap().collect().unwrap();
    let images = frames.table("images").unwrap().collect().unwrap();
    assert_eq!(view.height(), images.height(), "one row per image");
    for c in ["row", "status", "bin_count", "chi2", "p_single", "shard"] {
        assert!(
            view.column(c).is_ok(),
            "{c} missing from {:?}",
            view.get_column_names()
        );
    }
    // The same count of accepted images as the SQL's.
    let ok = sql(
        &dir,
        &["SELECT count(*) AS n FROM images WHERE status = 'ok'"],
    );
    let status = view.column("status").unwrap().str().unwrap().clone();
    let n_ok = (0..view.height())
        .filter(|&k| status.get(k) == Some("ok"))
        .count();
    assert_eq!(n_ok as f64, num(&ok[0], "n"));
    // Rejected images keep their row with no measurement.
    let p = f64_col(&view, "p_single");
    let rejected: Vec<usize> = (0..view.height())
        .filter(|&k| status.get(k) != Some("ok"))
        .collect();
    assert!(!rejected.is_empty() && rejected.iter().all(|&k| p[k].is_none()));
    let units = frames.units("images").unwrap();
    assert_eq!(units.get("fwhm_px").map(String::as_str), Some("px"));
    assert!(matches!(
        frames.table("nope"),
        Err(binast_frames::FramesError::NoTable { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}
