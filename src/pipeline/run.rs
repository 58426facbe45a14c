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
//! OUT/runs/shard-I-of-N.parquet               what produced the shard and the thresholds the
//!                                             SQL applies (the `runs` table; checked on --resume)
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

use super::manifest::Manifest;
use super::measure::clock::StageTimes;
use super::measure::{Context, ImageResult, internal_error, measure_image, rejected_row};
use super::static_sources::StaticSources;
use crate::core::Config;
use crate::kernels::baseline::BaselineMap;
pub use crate::table::measurements::TABLES;
use crate::table::measurements::{ImageRow, MeasurementParts};
use crate::table::runs::{RUNS_DIR, RunRecord};
use crate::table::{TableError, check_parquet, read_parquet};

/// Options of one run. [`RunOptions::new`] gives the defaults for an output folder:
///
/// ```
/// use binast::pipeline::RunOptions;
/// let opts = RunOptions::new("out").shard(1, 4).resume(true);
/// assert_eq!((opts.shard, opts.chunk_rows, opts.resume), ((1, 4), 256, true));
/// ```
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// This shard's index and the number of shards (default `(0, 1)`: the whole manifest).
    pub shard: (usize, usize),
    /// Continue an interrupted run (skip complete chunks).
    pub resume: bool,
    /// Manifest rows per chunk (per part file; default 256).
    pub chunk_rows: usize,
    /// Permit absolute manifest paths and `..`.
    pub allow_outside_paths: bool,
}

impl RunOptions {
    /// Rows per part unless told otherwise: small enough to bound memory, large enough that
    /// a 510 000-image survey writes ≈ 2 000 parts per table.
    pub const DEFAULT_CHUNK_ROWS: usize = 256;

    /// The defaults, writing into `out`.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        RunOptions {
            out: out.into(),
            shard: (0, 1),
            resume: false,
            chunk_rows: Self::DEFAULT_CHUNK_ROWS,
            allow_outside_paths: false,
        }
    }

    /// Shard `index` of `count`.
    pub fn shard(mut self, index: usize, count: usize) -> Self {
        self.shard = (index, count);
        self
    }

    /// Resume an interrupted run.
    pub fn resume(mut self, resume: bool) -> Self {
        self.resume = resume;
        self
    }

    /// Manifest rows per part.
    pub fn chunk_rows(mut self, rows: usize) -> Self {
        self.chunk_rows = rows;
        self
    }

    /// Permit absolute manifest paths and `..`.
    pub fn allow_outside_paths(mut self, allow: bool) -> Self {
        self.allow_outside_paths = allow;
        self
    }
}

/// What a run measures with besides the manifest and the configuration.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunInputs<'a> {
    /// Static sources for the contamination check (paper §6).
    pub catalog: Option<&'a StaticSources>,
    /// Baseline maps of technique (i).
    pub baselines: Option<&'a [BaselineMap]>,
    /// How the catalogue is named in the run record (e.g. its path and size in bytes).
    pub catalog_source: Option<&'a str>,
    /// How the baselines are named in the run record.
    pub baselines_source: Option<&'a str>,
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
    /// Where the images measured in this run spent their time, per stage.
    pub times: StageTimes,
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
    /// The object store the run writes to failed.
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
}

/// The record of everything that determines a shard's output (the `runs` table).
fn record(manifest: &Manifest, cfg: &Config, inputs: &RunInputs, opts: &RunOptions) -> RunRecord {
    RunRecord {
        binast_version: env!("CARGO_PKG_VERSION").to_string(),
        manifest_fnv1a: format!("{:016x}", manifest.fnv1a),
        manifest_rows: manifest.rows.len(),
        shard: opts.shard.0,
        shards: opts.shard.1,
        chunk_rows: opts.chunk_rows,
        catalog: inputs.catalog_source.map(str::to_string),
        baselines: inputs.baselines_source.map(str::to_string),
        config: cfg.clone(),
    }
}

fn part_path(out: &Path, table: &str, shard: usize, chunk: usize) -> PathBuf {
    out.join(part_name(table, shard, chunk))
}

/// A part's path below the output, `/`-separated: `TABLE/shard=I/part-CCCCCC.parquet`.
pub(crate) fn part_name(table: &str, shard: usize, chunk: usize) -> String {
    format!("{table}/shard={shard}/part-{chunk:06}.parquet")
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

/// Measures the shard's rows of `manifest` into `opts.out`; `on_image` is called after each
/// image (from worker threads).
pub fn run(
    manifest: &Manifest,
    cfg: &Config,
    inputs: &RunInputs,
    opts: &RunOptions,
    on_image: &(dyn Fn(&ImageRow) + Sync),
) -> Result<RunSummary, RunError> {
    run_chunks(manifest, cfg, inputs, opts, on_image, &|_| Ok(()))
}

/// [`run`], calling `after_chunk` with the chunk's index once its parts are written (a
/// store's mirror uploads them then, `pipeline::publish`).
pub(crate) fn run_chunks(
    manifest: &Manifest,
    cfg: &Config,
    inputs: &RunInputs,
    opts: &RunOptions,
    on_image: &(dyn Fn(&ImageRow) + Sync),
    after_chunk: &dyn Fn(usize) -> Result<(), RunError>,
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
    prepare_output(&opts.out, shard, n)?;
    claim_shard(&record(manifest, cfg, inputs, opts), opts)?;

    let mine: Vec<usize> = (0..manifest.rows.len())
        .filter(|r| r % n == shard)
        .collect();
    let ctx = Context {
        config: cfg,
        manifest,
        catalog: inputs.catalog,
        baselines: inputs.baselines,
        allow_outside_paths: opts.allow_outside_paths,
    };
    let mut summary = RunSummary {
        rows: mine.len(),
        ..RunSummary::default()
    };
    for (chunk, rows) in mine.chunks(opts.chunk_rows).enumerate() {
        let images_part = part_path(&opts.out, "images", shard, chunk);
        if images_part.exists() {
            match complete_chunk(&opts.out, shard, chunk, rows.len()) {
                Ok(st) => {
                    for s in st {
                        *summary.status.entry(s).or_default() += 1;
                    }
                    summary.resumed += rows.len();
                    continue;
                }
                Err(why) => summary.remeasured.push((images_part.clone(), why)),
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
            summary.times.add(&r.times);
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
        after_chunk(chunk)?;
    }
    Ok(summary)
}

/// Creates the shard's folders and removes the temporary files a killed run left (they are
/// never complete parts or records).
fn prepare_output(out: &Path, shard: usize, n: usize) -> Result<(), RunError> {
    let io = |path: &Path, e: std::io::Error| RunError::Output {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let runs = out.join(RUNS_DIR);
    std::fs::create_dir_all(&runs).map_err(|e| io(&runs, e))?;
    let stale_record = format!(".shard-{shard}-of-{n}.parquet.");
    for e in std::fs::read_dir(&runs).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(&stale_record) {
            let _ = std::fs::remove_file(e.path());
        }
    }
    for t in TABLES {
        let d = out.join(t).join(format!("shard={shard}"));
        std::fs::create_dir_all(&d).map_err(|e| io(&d, e))?;
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().starts_with('.') {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    Ok(())
}

/// Writes the shard's run record, or checks it against the one an interrupted run wrote.
fn claim_shard(mine: &RunRecord, opts: &RunOptions) -> Result<(), RunError> {
    let path = RunRecord::path(&opts.out, mine.shard, mine.shards);
    let refuse = |path: &Path, reason: String| RunError::Output {
        path: path.to_path_buf(),
        reason,
    };
    if path.exists() {
        if !opts.resume {
            return Err(refuse(&path, "a run already wrote this shard; pass --resume to continue it or choose another --out".into()));
        }
        let old = RunRecord::read(&path).map_err(|e| {
            refuse(
                &path,
                format!("the run record cannot be read ({e}); use a new --out"),
            )
        })?;
        if let Some(what) = record_difference(&old, mine) {
            return Err(refuse(
                &path,
                format!("the {what} differ from the run being resumed; use a new --out"),
            ));
        }
        return Ok(());
    }
    let parts = opts
        .out
        .join("images")
        .join(format!("shard={}", mine.shard));
    if std::fs::read_dir(&parts).is_ok_and(|mut rd| rd.next().is_some()) {
        return Err(refuse(
            &opts.out,
            "holds measurement parts of an unknown run; choose another --out".into(),
        ));
    }
    Ok(mine.write_atomic(&opts.out)?)
}

/// What differs between two run records, in words, or `None`.
fn record_difference(old: &RunRecord, new: &RunRecord) -> Option<&'static str> {
    if old.manifest_fnv1a != new.manifest_fnv1a || old.manifest_rows != new.manifest_rows {
        Some("manifest contents")
    } else if old.config != new.config {
        Some("configuration settings")
    } else if (old.catalog.as_ref(), old.baselines.as_ref())
        != (new.catalog.as_ref(), new.baselines.as_ref())
    {
        Some("catalogue or baseline inputs")
    } else if (old.shards, old.chunk_rows) != (new.shards, new.chunk_rows) {
        Some("sharding or chunking options")
    } else if old.binast_version != new.binast_version {
        Some("binast versions")
    } else {
        None
    }
}

/// The statuses of a chunk an earlier run completed, or why it must be measured again: it is
/// kept only when all its parts are complete Parquet files and its statuses read back (a part
/// damaged after it was written, by a failing disk or a truncated copy, makes the chunk be
/// measured again, not the run fail).
fn complete_chunk(
    out: &Path,
    shard: usize,
    chunk: usize,
    rows: usize,
) -> Result<Vec<String>, String> {
    let st = TABLES
        .iter()
        .try_for_each(|t| check_parquet(&part_path(out, t, shard, chunk)))
        .and_then(|()| statuses(&part_path(out, "images", shard, chunk)))
        .map_err(|e| e.to_string())?;
    if st.len() == rows {
        Ok(st)
    } else {
        Err(format!("holds {} rows, the chunk has {rows}", st.len()))
    }
}

/// The message of a panic payload.
pub(crate) fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}
