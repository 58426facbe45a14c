//! Checking a measurement folder: is every manifest row in the `images` table exactly once,
//! is every part a complete Parquet file, did every shard of the run finish? What to run
//! after a sharded run whose shards were measured on different machines and copied together,
//! or after a crash, before trusting the tables.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use datafusion::arrow::array::{Array, Int64Array, StringArray};

use super::run::TABLES;
use crate::table::runs::{RUNS_DIR, RunRecord};
use crate::table::{TableError, check_parquet, read_parquet};

/// What [`verify`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Verification {
    /// Shards with a run record, as (i, n).
    pub shards: BTreeSet<(usize, usize)>,
    /// Manifest rows the run records declare (all records must agree).
    pub manifest_rows: Option<usize>,
    /// `images` rows found.
    pub image_rows: usize,
    /// `images.status` counts.
    pub status: BTreeMap<String, usize>,
    /// Manifest rows absent from `images` (at most 20 listed; `n_missing` counts all).
    pub missing: Vec<i64>,
    /// How many manifest rows are absent.
    pub n_missing: usize,
    /// Rows present more than once.
    pub duplicates: Vec<i64>,
    /// Parts that are not complete Parquet files, with the reason.
    pub damaged: Vec<(PathBuf, String)>,
    /// Parts of chunks whose `images` part is absent (an unfinished chunk).
    pub unfinished: Vec<PathBuf>,
    /// Parts absent from chunks whose `images` part exists (deleted after the run).
    pub absent_parts: Vec<PathBuf>,
    /// Problems with the run records (missing shards, disagreeing records).
    pub records: Vec<String>,
}

impl Verification {
    /// True when nothing is missing, duplicated, damaged or unfinished.
    pub fn complete(&self) -> bool {
        self.n_missing == 0
            && self.duplicates.is_empty()
            && self.damaged.is_empty()
            && self.unfinished.is_empty()
            && self.absent_parts.is_empty()
            && self.records.is_empty()
    }
}

fn parts(dir: &Path) -> Vec<(PathBuf, String)> {
    // (path, "shard=I/part-C.parquet") for every visible part under a table folder.
    let mut out = Vec::new();
    for s in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let shard = s.file_name().to_string_lossy().into_owned();
        if !s.path().is_dir() || shard.starts_with('.') {
            continue;
        }
        for f in std::fs::read_dir(s.path()).into_iter().flatten().flatten() {
            let name = f.file_name().to_string_lossy().into_owned();
            if !name.starts_with('.') && name.ends_with(".parquet") {
                out.push((f.path(), format!("{shard}/{name}")));
            }
        }
    }
    out.sort();
    out
}

/// Checks the measurement folder `out` (see the module docs). `manifest_rows` overrides the
/// row count the run records declare (give it when checking against a manifest).
///
/// Errors only when the folder cannot be read at all; everything else is a finding.
pub fn verify(out: &Path, manifest_rows: Option<usize>) -> Result<Verification, TableError> {
    let io = |source| TableError::Io {
        path: out.to_path_buf(),
        source,
    };
    std::fs::read_dir(out).map_err(io)?;
    let mut v = Verification::default();
    let declared = check_records(out, &mut v);
    v.manifest_rows = manifest_rows.or(declared);
    let image_parts = check_parts(out, &mut v);
    count_rows(image_parts, &mut v);
    Ok(v)
}

/// Run records (`runs/shard-I-of-N.parquet`): every shard of one run, with one manifest
/// length and one configuration. Returns the manifest length they declare.
fn check_records(out: &Path, v: &mut Verification) -> Option<usize> {
    let mut declared = BTreeSet::new();
    let mut configs = Vec::new();
    for e in std::fs::read_dir(out.join(RUNS_DIR))
        .into_iter()
        .flatten()
        .flatten()
    {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue;
        }
        let Some(s) = RunRecord::parse_name(&name) else {
            v.records.push(format!("unexpected run record {name}"));
            continue;
        };
        v.shards.insert(s);
        match RunRecord::read(&e.path()) {
            Ok(r) => {
                declared.insert(r.manifest_rows);
                if !configs.contains(&r.config) {
                    configs.push(r.config);
                }
            }
            Err(err) => v
                .records
                .push(format!("run record {name} is unreadable: {err}")),
        }
    }
    let ns: BTreeSet<usize> = v.shards.iter().map(|s| s.1).collect();
    if v.shards.is_empty() {
        v.records.push(format!(
            "no run record in {RUNS_DIR}/: not a binast measurement folder"
        ));
    } else if ns.len() > 1 {
        v.records
            .push(format!("records of runs sharded differently: N = {ns:?}"));
    } else if let Some(&n) = ns.first() {
        let absent: Vec<usize> = (0..n).filter(|i| !v.shards.contains(&(*i, n))).collect();
        if !absent.is_empty() {
            v.records
                .push(format!("shard(s) {absent:?} of {n} have not been run here"));
        }
    }
    if declared.len() > 1 {
        v.records.push(format!(
            "run records declare different manifest lengths {declared:?}"
        ));
    }
    if configs.len() > 1 {
        v.records.push(format!(
            "shards were measured with {} different configurations: the SQL thresholds are ambiguous",
            configs.len()
        ));
    }
    declared.first().copied()
}

/// Parts: complete files, and chunks with their images part. Returns the `images` parts.
fn check_parts(out: &Path, v: &mut Verification) -> Vec<(PathBuf, String)> {
    let image_parts = parts(&out.join("images"));
    let images: BTreeSet<String> = image_parts.iter().map(|p| p.1.clone()).collect();
    for t in TABLES {
        let found = parts(&out.join(t));
        let here: BTreeSet<&String> = found.iter().map(|p| &p.1).collect();
        v.absent_parts.extend(
            images
                .iter()
                .filter(|k| !here.contains(k))
                .map(|k| out.join(t).join(k)),
        );
        for (path, key) in found {
            if let Err(e) = check_parquet(&path) {
                v.damaged.push((path, e.to_string()));
            } else if t != "images" && !images.contains(&key) {
                v.unfinished.push(path);
            }
        }
    }
    image_parts
}

/// Rows of the `images` table: each manifest row exactly once.
fn count_rows(image_parts: Vec<(PathBuf, String)>, v: &mut Verification) {
    let mut seen: BTreeMap<i64, usize> = BTreeMap::new();
    for (path, _) in image_parts {
        if v.damaged.iter().any(|(p, _)| *p == path) {
            continue;
        }
        let (_, batches) = match read_parquet(&path) {
            Ok(b) => b,
            Err(e) => {
                v.damaged.push((path, e.to_string()));
                continue;
            }
        };
        for b in batches {
            let rows = b
                .column_by_name("row")
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>().cloned());
            let status = b
                .column_by_name("status")
                .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned());
            let (Some(rows), Some(status)) = (rows, status) else {
                v.damaged
                    .push((path.clone(), "no row/status columns".into()));
                break;
            };
            for i in 0..rows.len() {
                *seen.entry(rows.value(i)).or_default() += 1;
                *v.status.entry(status.value(i).to_string()).or_default() += 1;
                v.image_rows += 1;
            }
        }
    }
    v.duplicates = seen
        .iter()
        .filter(|(_, k)| **k > 1)
        .map(|(r, _)| *r)
        .collect();
    if let Some(m) = v.manifest_rows {
        let missing = (0..m as i64).filter(|r| !seen.contains_key(r));
        v.n_missing = missing.clone().count();
        v.missing = missing.take(20).collect();
        let beyond: Vec<i64> = seen.keys().copied().filter(|&r| r >= m as i64).collect();
        if !beyond.is_empty() {
            v.records.push(format!(
                "{} row(s) beyond the manifest's {m} (first {})",
                beyond.len(),
                beyond[0]
            ));
        }
    }
}
