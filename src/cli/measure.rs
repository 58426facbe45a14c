//! `binast measure`: manifest + FITS images → images, stars, major_axis, crosstrack tables.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use binast::core::Config;
use binast::pipeline::measure::clock::{Stage, StageTimes};
use binast::pipeline::{
    Manifest, RunInputs, RunOptions, RunSummary, StaticSources, run, run_into_store,
};
use binast::store::{Location, Mirror};
use binast::table::baselines;
use binast::table::measurements::ImageRow;
use clap::Args;

use super::progress::{bar, with_threads};

#[derive(Debug, Args)]
pub struct MeasureArgs {
    /// Manifest (CSV or Parquet), one row per image: a path, or an object in a store
    /// (`s3://bucket/survey/manifest.csv`: its rows' relative paths are objects below
    /// `s3://bucket/survey/`, read into memory).
    #[arg(long, value_name = "FILE|URL")]
    manifest: String,
    /// Output folder for the tables (Hive-partitioned by shard), or an object store's prefix
    /// (`s3://bucket/prefix`: staged in --staging and uploaded chunk by chunk).
    #[arg(long, value_name = "DIR|URL")]
    out: String,
    /// With --out in an object store, the local staging folder (default: one per store
    /// prefix and shard in the system's temporary folder, so that a resumed run on the same
    /// machine finds the parts it had not uploaded; removed once the run completes).
    #[arg(long)]
    staging: Option<PathBuf>,
    /// Static-source catalogue (CSV: ra, dec, mag, flags) for the contamination check.
    #[arg(long)]
    catalog: Option<PathBuf>,
    /// Baselines table (`binast baseline`) for technique (i) bin counts.
    #[arg(long)]
    baselines: Option<PathBuf>,
    /// Configuration (TOML; defaults for anything not given).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Measure only shard I of N (rows with row % N == I), e.g. 3/16.
    #[arg(long, default_value = "0/1", value_parser = parse_shard)]
    shard: (usize, usize),
    /// Continue an interrupted run in the same --out (complete chunks are kept).
    #[arg(long)]
    resume: bool,
    /// Manifest rows per written part (and per resumable chunk).
    #[arg(long, default_value_t = 256)]
    chunk_rows: usize,
    /// Permit absolute paths and `..` in the manifest.
    #[arg(long)]
    allow_outside_paths: bool,
    /// Print where the images spent their time, per stage (wall clock summed over images:
    /// with --threads 1, the cost per core).
    #[arg(long)]
    stage_times: bool,
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s.split_once('/').ok_or("expected I/N, e.g. 0/4")?;
    let p = |v: &str| v.trim().parse::<usize>().map_err(|e| format!("`{v}`: {e}"));
    let (i, n) = (p(a)?, p(b)?);
    if n == 0 || i >= n {
        return Err(format!("shard {i}/{n}: need 0 ≤ I < N"));
    }
    Ok((i, n))
}

/// Loads a configuration file, or the defaults.
pub fn load_config(path: Option<&PathBuf>) -> anyhow::Result<Config> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            Ok(Config::from_toml_str(&text).with_context(|| format!("in {}", p.display()))?)
        }
        None => Ok(Config::default()),
    }
}

pub fn run_cmd(a: MeasureArgs) -> anyhow::Result<()> {
    let cfg = load_config(a.config.as_ref())?;
    let manifest = Manifest::open(&a.manifest)?;
    if !manifest.unknown_columns.is_empty() {
        eprintln!(
            "binast: note: manifest columns not used: {}",
            manifest.unknown_columns.join(", ")
        );
    }
    let bad_rows = manifest.rows.iter().filter(|r| r.is_err()).count();
    if bad_rows > 0 {
        eprintln!(
            "binast: {bad_rows} manifest row(s) fail validation; each becomes a `bad_manifest_row` images row:"
        );
        for e in manifest
            .rows
            .iter()
            .filter_map(|r| r.as_ref().err())
            .take(10)
        {
            eprintln!("  {}: {e}", a.manifest);
        }
    }
    let catalog = a
        .catalog
        .as_ref()
        .map(|p| StaticSources::read_csv(p))
        .transpose()?;
    let maps = a
        .baselines
        .as_ref()
        .map(|p| baselines::read(p).map(|(m, _)| m))
        .transpose()?;
    let (catalog_source, baselines_source) = (source_of(&a.catalog), source_of(&a.baselines));
    let inputs = RunInputs {
        catalog: catalog.as_ref(),
        baselines: maps.as_deref(),
        catalog_source: catalog_source.as_deref(),
        baselines_source: baselines_source.as_deref(),
    };
    let (location, mirror, out_dir) = output(&a)?;
    let opts = RunOptions::new(out_dir)
        .shard(a.shard.0, a.shard.1)
        .resume(a.resume)
        .chunk_rows(a.chunk_rows)
        .allow_outside_paths(a.allow_outside_paths);
    let n_shard = (0..manifest.rows.len())
        .filter(|r| r % a.shard.1 == a.shard.0)
        .count();
    let pb = bar(n_shard as u64, "measuring");
    let rejected: Mutex<BTreeMap<&str, usize>> = Mutex::new(BTreeMap::new());
    let t0 = Instant::now();
    let on_image = |row: &ImageRow| {
        pb.inc(1);
        if !row.status.is_ok() {
            if let Ok(mut m) = rejected.lock() {
                *m.entry(row.status.code()).or_default() += 1;
                let total: usize = m.values().sum();
                pb.set_message(format!("measuring ({total} rejected)"));
            }
        }
    };
    let summary = with_threads(a.threads, || match &mirror {
        Some(m) => run_into_store(&manifest, &cfg, &inputs, &opts, m, &on_image),
        None => run(&manifest, &cfg, &inputs, &opts, &on_image),
    })??;
    pb.finish_and_clear();
    print_summary(&summary, t0.elapsed().as_secs_f64(), a.shard);
    if a.stage_times {
        print_stage_times(&summary.times);
    }
    if let (Some(m), None) = (&mirror, &a.staging) {
        // Everything is in the store: the default staging folder has nothing left to resume.
        let _ = std::fs::remove_dir_all(&m.local);
    }
    println!("tables in {}", location.display());
    Ok(())
}

/// Where the tables go: (the location, its mirror when it is a store, the folder the run
/// writes into — the location itself, or the store's staging folder).
fn output(a: &MeasureArgs) -> anyhow::Result<(Location, Option<Mirror>, PathBuf)> {
    let location = Location::parse(&a.out)?;
    match &location {
        Location::Local(p) => {
            let dir = p.clone();
            Ok((location, None, dir))
        }
        Location::Remote(r) => {
            let staging = a
                .staging
                .clone()
                .unwrap_or_else(|| default_staging(&a.out, a.shard));
            let m = Mirror::new(r.clone(), staging)?;
            let dir = m.local.clone();
            Ok((location, Some(m), dir))
        }
    }
}

/// What the run did, on standard output (notes on standard error).
fn print_summary(summary: &RunSummary, dt: f64, shard: (usize, usize)) {
    println!(
        "measured {} image(s) in {dt:.1} s ({:.1} images/s){}; shard {}/{} holds {} manifest row(s)",
        summary.measured,
        summary.measured as f64 / dt.max(1e-9),
        if summary.resumed > 0 {
            format!(", {} kept from the interrupted run", summary.resumed)
        } else {
            String::new()
        },
        shard.0,
        shard.1,
        summary.rows
    );
    for (part, why) in &summary.remeasured {
        eprintln!(
            "binast: note: measured again the chunk of {} ({why})",
            part.display()
        );
    }
    println!("status:");
    for (s, k) in &summary.status {
        println!("  {s:24} {k}");
    }
    println!("rows written this run:");
    for (t, k) in &summary.written {
        println!("  {t:24} {k}");
    }
}

/// Seconds and milliseconds per image in each stage, and each stage's share.
fn print_stage_times(t: &StageTimes) {
    let per = |s: f64| 1e3 * s / t.images.max(1) as f64;
    println!(
        "time per stage over {} image(s) (wall clock; ms per image):",
        t.images
    );
    for stage in Stage::ALL {
        let s = t.seconds(stage);
        println!(
            "  {:28} {:9.3} s {:9.2} ms {:5.1} %",
            stage.name(),
            s,
            per(s),
            100.0 * s / t.total().max(1e-12)
        );
    }
    println!(
        "  {:28} {:9.3} s {:9.2} ms",
        "all stages",
        t.total(),
        per(t.total())
    );
}

/// The staging folder of a run into a store when none is given: one per prefix and shard.
fn default_staging(url: &str, (i, n): (usize, usize)) -> PathBuf {
    let name: String = url
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    std::env::temp_dir()
        .join("binast-staging")
        .join(format!("{name}-shard-{i}-of-{n}"))
}

/// How an input file is named in the run record: its path and size in bytes.
fn source_of(p: &Option<PathBuf>) -> Option<String> {
    p.as_ref().map(|p| {
        let len = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        format!("{}:{len}", p.display())
    })
}
