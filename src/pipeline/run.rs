//! Running the measurement over a manifest: shards, chunks, parallel images, streaming and
//! atomic writes, and resumption.
//!
//! Layout of an output folder (Hive-style partitions, so DataFusion, DuckDB, pandas and
//! polars read each table folder as one table):
//!
//! ```text
//! OUT/images/shard=I/part-CCCCCC.parquet      one part per chunk of manifest rows
//! OUT/stars/shard=I/part-CCCCCC.parquet
//! OUT/major_axis/shard=I/part-CCCCCC.parquet
//! OUT/crosstrack/shard=I/part-CCCCCC.parquet
//! OUT/_runs/shard=I-of-N.json                 what produced the shard (checked on --resume)
//! ```
//!
//! Shard `I` of `N` holds the manifest rows with `row % N == I`. They are processed in chunks
//! of `chunk_rows`; within a chunk images are measured in parallel and the results kept in
//! manifest order, so the tables do not depend on the thread count. Each part file is written
//! to a temporary name and renamed; the `images` part is written last, so a chunk whose
//! `images` part exists is complete, and `--resume` skips exactly those chunks. Memory is
//! bounded by one chunk's results whatever the manifest's length.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use datafusion::arrow::array::{Array, StringArray};
use rayon::prelude::*;

use super::catalog::Catalog;
use super::manifest::Manifest;
use super::measure::{Context, ImageResult, internal_error, measure_image, rejected_row};
use crate::core::Config;
use crate::kernels::baseline::BaselineMap;
pub use crate::table::measurements::TABLES;
use crate::table::measurements::{ImageRow, MeasurementParts};
use crate::table::{TableError, check_parquet, read_parquet};

/// Options of one run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// This shard's index and the number of shards.
    pub shard: (usize, usize),
    /// Continue an interrupted run (skip complete chunks).
    pub resume: bool,
    /// Manifest rows per chunk (per part file).
    pub chunk_rows: usize,
    /// Permit absolute manifest paths and `..`.
    pub allow_outside_paths: bool,
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSummary {
    /// Manifest rows in this shard.
    pub rows: usize,
    /// Rows measured in this run.
    pub measured: usize,
    /// Rows found complete from an earlier run.
    pub resumed: usize,
    /// `images.status` counts over the whole shard.
    pub status: BTreeMap<String, usize>,
    /// Rows written per table in this run.
    pub written: BTreeMap<String, usize>,
    /// Chunks of an interrupted run that were measured again because a part was damaged:
    /// the chunk's `images` part and why.
    pub remeasured: Vec<(PathBuf, String)>,
}

/// Why a run could not proceed (per-image problems are rejections, not errors).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The output folder holds a run this one must not overwrite or cannot resume.
    #[error("{path}: {reason}")]
    Output {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Writing a table failed (disk full, permissions).
    #[error(transparent)]
    Table(#[from] TableError),
    /// Bad options.
    #[error("{0}")]
    Options(String),
}

/// Fingerprint of everything that determines a shard's output, stored in `_runs/`.
fn fingerprint(manifest: &Manifest, cfg: &Config, extra: &str, opts: &RunOptions) -> String {
    let bytes = std::fs::read(&manifest.path).unwrap_or_default();
    // FNV-1a: a content hash to notice a changed manifest, not a security measure.
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    serde_json::json!({
        "binast": env!("CARGO_PKG_VERSION"),
        "manifest_fnv1a": format!("{h:016x}"),
        "manifest_rows": manifest.rows.len(),
        "shard": opts.shard.0,
        "shards": opts.shard.1,
        "chunk_rows": opts.chunk_rows,
        "inputs": extra,
        "config": cfg.to_toml_string(),
    })
    .to_string()
}

fn part_path(out: &Path, table: &str, shard: usize, chunk: usize) -> PathBuf {
    out.join(table)
        .join(format!("shard={shard}"))
        .join(format!("part-{chunk:06}.parquet"))
}

/// Reads the `status` column of a complete chunk's `images` part.
fn statuses(path: &Path) -> Result<Vec<String>, TableError> {
    let (_, batches) = read_parquet(path)?;
    let mut out = Vec::new();
    for b in batches {
        let col = b
            .column_by_name("status")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned())
            .ok_or_else(|| TableError::Schema {
                path: path.to_path_buf(),
                reason: "no status column".into(),
            })?;
        out.extend((0..col.len()).map(|i| col.value(i).to_string()));
    }
    Ok(out)
}

/// Measures the shard's rows of `manifest` into `opts.out`. `extra_inputs` describes the
/// catalogue and baselines (paths, sizes) for the run record; `on_image` is called after each
/// image (from worker threads).
pub fn run(
    manifest: &Manifest,
    cfg: &Config,
    catalog: Option<&Catalog>,
    baselines: Option<&[BaselineMap]>,
    extra_inputs: &str,
    opts: &RunOptions,
    on_image: &(dyn Fn(&ImageRow) + Sync),
) -> Result<RunSummary, RunError> {
    let (shard, n) = opts.shard;
    if n == 0 || shard >= n {
        return Err(RunError::Options(format!(
            "shard {shard}/{n}: need 0 ≤ i < n"
        )));
    }
    if opts.chunk_rows == 0 {
        return Err(RunError::Options("chunk rows must be ≥ 1".into()));
    }
    let io = |path: &Path, e: std::io::Error| RunError::Output {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let runs = opts.out.join("_runs");
    std::fs::create_dir_all(&runs).map_err(|e| io(&runs, e))?;
    for t in TABLES {
        let d = opts.out.join(t).join(format!("shard={shard}"));
        std::fs::create_dir_all(&d).map_err(|e| io(&d, e))?;
        // Temporary files of a killed run are never complete parts; remove them.
        if let Ok(rd) = std::fs::read_dir(&d) {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with('.') {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
    let record = runs.join(format!("shard={shard}-of-{n}.json"));
    // A run killed while writing its record leaves the record's temporary file.
    let stale = format!(".shard={shard}-of-{n}.json.tmp-");
    for e in std::fs::read_dir(&runs).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(&stale) {
            let _ = std::fs::remove_file(e.path());
        }
    }
    let fp = fingerprint(manifest, cfg, extra_inputs, opts);
    let existing_parts = std::fs::read_dir(opts.out.join("images").join(format!("shard={shard}")))
        .map(|rd| rd.flatten().count())
        .unwrap_or(0);
    match std::fs::read_to_string(&record) {
        Ok(old) if opts.resume => {
            if old != fp {
                return Err(RunError::Output {
                    path: record,
                    reason: "the manifest, configuration, inputs or chunking differ from the run being resumed; use a new --out".into(),
                });
            }
        }
        Ok(_) => {
            return Err(RunError::Output {
                path: record,
                reason: "a run already wrote this shard; pass --resume to continue it or choose another --out".into(),
            });
        }
        Err(_) if existing_parts > 0 => {
            return Err(RunError::Output {
                path: opts.out.clone(),
                reason: "holds measurement parts of an unknown run; choose another --out".into(),
            });
        }
        Err(_) => {
            crate::table::write_file_atomic(&record, fp.as_bytes())?;
        }
    }

    let mine: Vec<usize> = (0..manifest.rows.len())
        .filter(|r| r % n == shard)
        .collect();
    let ctx = Context {
        config: cfg,
        manifest,
        catalog,
        baselines,
        allow_outside_paths: opts.allow_outside_paths,
    };
    let mut summary = RunSummary {
        rows: mine.len(),
        ..RunSummary::default()
    };
    for (chunk, rows) in mine.chunks(opts.chunk_rows).enumerate() {
        let images_part = part_path(&opts.out, "images", shard, chunk);
        if images_part.exists() {
            // A chunk is kept only when all its parts are complete Parquet files and its
            // statuses read back; a part damaged after it was written (a failing disk, a
            // truncated copy) makes the chunk be measured again, not the run fail.
            let kept = TABLES
                .iter()
                .try_for_each(|t| check_parquet(&part_path(&opts.out, t, shard, chunk)))
                .and_then(|()| statuses(&images_part));
            match kept {
                Ok(st) if st.len() == rows.len() => {
                    for s in st {
                        *summary.status.entry(s).or_default() += 1;
                    }
                    summary.resumed += rows.len();
                    continue;
                }
                Ok(st) => summary.remeasured.push((
                    images_part.clone(),
                    format!("holds {} rows, the chunk has {}", st.len(), rows.len()),
                )),
                Err(e) => summary
                    .remeasured
                    .push((images_part.clone(), e.to_string())),
            }
        }
        let results: Vec<ImageResult> = rows
            .par_iter()
            .map(|&r| {
                let res = match &manifest.rows[r] {
                    Ok(m) => catch_unwind(AssertUnwindSafe(|| measure_image(m, &ctx)))
                        .unwrap_or_else(|p| internal_error(m, &panic_message(p))),
                    Err(e) => rejected_row(e),
                };
                on_image(&res.image);
                res
            })
            .collect();
        let mut parts = MeasurementParts::default();
        for r in results {
            parts.stars.extend(r.stars);
            parts.major_axis.extend(r.major_axis);
            parts.crosstrack.extend(r.crosstrack);
            parts.binary_fit.extend(r.binary_fit);
            parts.images.push(r.image);
        }
        parts.write_atomic(|t| part_path(&opts.out, t, shard, chunk))?;
        for (t, k) in parts.counts() {
            *summary.written.entry(t.to_string()).or_default() += k;
        }
        for im in &parts.images {
            *summary
                .status
                .entry(im.status.code().to_string())
                .or_default() += 1;
        }
        summary.measured += parts.images.len();
    }
    Ok(summary)
}

/// The message of a panic payload.
fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}
