//! The `runs` table: one row per shard of a measurement run, saying what produced it (binast
//! version, manifest content, sharding, chunking, inputs, the whole configuration) and the
//! thresholds the SQL catalog applies (`settings` view in `sql/_definitions.sql`), so a
//! changed setting changes every answer and an old folder keeps the rules it was made with.
//!
//! The record is written once per shard, before any part, at `OUT/runs/shard-I-of-N.parquet`;
//! `--resume` reads it back and compares it field by field with the run being started.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use datafusion::arrow::array::{Array, Int64Array, StringArray};
use datafusion::arrow::datatypes::DataType;

use super::columns::{Column, TableDef, col, def};
use super::{TableError, read_parquet};
use crate::core::Config;

/// The folder of the `runs` table in a data folder.
pub const RUNS_DIR: &str = "runs";

/// What produced one shard of a measurement folder.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// `binast` version that measured it.
    pub binast_version: String,
    /// FNV-1a hash of the manifest file's bytes (hex), to notice a changed manifest.
    pub manifest_fnv1a: String,
    /// Manifest rows (all shards).
    pub manifest_rows: usize,
    /// This shard's index.
    pub shard: usize,
    /// Number of shards.
    pub shards: usize,
    /// Manifest rows per part.
    pub chunk_rows: usize,
    /// The static-source catalogue (path and size in bytes), if any.
    pub catalog: Option<String>,
    /// The baseline maps file (path and size in bytes), if any.
    pub baselines: Option<String>,
    /// The configuration.
    pub config: Config,
}

impl RunRecord {
    /// Where shard `shard` of `shards` keeps its record under `out`.
    pub fn path(out: &Path, shard: usize, shards: usize) -> PathBuf {
        out.join(RUNS_DIR)
            .join(format!("shard-{shard}-of-{shards}.parquet"))
    }

    /// The shard index and count a record file name declares (`shard-I-of-N.parquet`).
    pub fn parse_name(name: &str) -> Option<(usize, usize)> {
        let spec = name.strip_prefix("shard-")?.strip_suffix(".parquet")?;
        let (i, n) = spec.split_once("-of-")?;
        Some((i.parse().ok()?, n.parse().ok()?))
    }

    /// Writes the record atomically (creating `out/runs/`).
    pub fn write_atomic(&self, out: &Path) -> Result<(), TableError> {
        let path = Self::path(out, self.shard, self.shards);
        let dir = out.join(RUNS_DIR);
        std::fs::create_dir_all(&dir).map_err(|source| TableError::Io { path: dir, source })?;
        runs().write_atomic(&path, std::slice::from_ref(self))
    }

    /// Reads a record written by [`RunRecord::write_atomic`].
    pub fn read(path: &Path) -> Result<RunRecord, TableError> {
        let bad = |reason: String| TableError::Schema {
            path: path.to_path_buf(),
            reason,
        };
        let (_, batches) = read_parquet(path)?;
        let b = match batches.as_slice() {
            [b] if b.num_rows() == 1 => b,
            _ => return Err(bad("a run record holds exactly one row".into())),
        };
        let text = |name: &str| -> Result<Option<String>, TableError> {
            let c = b
                .column_by_name(name)
                .and_then(|c| c.as_any().downcast_ref::<StringArray>())
                .ok_or_else(|| bad(format!("no text column {name}")))?;
            Ok((!c.is_null(0)).then(|| c.value(0).to_string()))
        };
        let count = |name: &str| -> Result<usize, TableError> {
            b.column_by_name(name)
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>())
                .filter(|c| !c.is_null(0))
                .and_then(|c| usize::try_from(c.value(0)).ok())
                .ok_or_else(|| bad(format!("no count column {name}")))
        };
        let required = |name: &str| text(name)?.ok_or_else(|| bad(format!("{name} is NULL")));
        let config = Config::from_toml_str(&required("config_toml")?)
            .map_err(|e| bad(format!("config_toml: {e}")))?;
        Ok(RunRecord {
            binast_version: required("binast_version")?,
            manifest_fnv1a: required("manifest_fnv1a")?,
            manifest_rows: count("manifest_rows")?,
            shard: count("shard_index")?,
            shards: count("shard_count")?,
            chunk_rows: count("chunk_rows")?,
            catalog: text("catalog")?,
            baselines: text("baselines")?,
            config,
        })
    }
}

/// The thresholds the SQL catalog applies (the `settings` view), as the configuration gives
/// them. Captions and summaries read these rather than assuming the paper's values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Strict field-star ellipticity limit.
    pub star_e_strict: f64,
    /// Loose field-star ellipticity limit.
    pub star_e_loose: f64,
    /// Technique (i) loose bin fraction (the anomaly rule).
    pub bin_fraction_loose: f64,
    /// Technique (i) strict bin fraction.
    pub bin_fraction_strict: f64,
    /// Technique (ii) quantile levels: wide band's lower edge, narrow band's lower edge,
    /// the shared upper edge.
    pub chi2_quantiles: (f64, f64, f64),
    /// Technique (ii)'s χ²: `paper` or `noise_aware` ([`crate::core::config::Chi2Statistic::name`]).
    pub chi2_statistic: &'static str,
    /// Technique (iii) p_single below which an image is a hit.
    pub binary_fit_p_max: f64,
}

impl Settings {
    /// The settings a configuration gives.
    pub fn from_config(c: &Config) -> Settings {
        Settings {
            star_e_strict: c.star_filter.ellipticity_strict,
            star_e_loose: c.star_filter.ellipticity_loose,
            bin_fraction_loose: c.major_axis_hits.loose(),
            bin_fraction_strict: c.major_axis_hits.strict(),
            chi2_quantiles: c.crosstrack_hits.levels(),
            chi2_statistic: c.crosstrack_hits.statistic.name(),
            binary_fit_p_max: c.binary_fit.hit_p_single,
        }
    }
}

/// The `runs` table. Its threshold columns are [`Settings::from_config`] of the record's
/// configuration, under the names the SQL catalog uses; they are never read back.
pub fn runs() -> TableDef<RunRecord> {
    TableDef {
        name: "runs",
        description: "what produced each shard of the measurement tables, and the thresholds the SQL catalog applies",
        columns: vec![
            col!("shard_index", i64, false, "", "shard index I of I/N", |r| {
                Some(r.shard as i64)
            }),
            col!("shard_count", i64, false, "", "number of shards N", |r| {
                Some(r.shards as i64)
            }),
            col!(
                "binast_version",
                str,
                false,
                "",
                "binast version that measured the shard",
                |r| Some(r.binast_version.as_str())
            ),
            col!(
                "manifest_fnv1a",
                str,
                false,
                "",
                "FNV-1a hash of the manifest file (hex)",
                |r| Some(r.manifest_fnv1a.as_str())
            ),
            col!(
                "manifest_rows",
                i64,
                false,
                "",
                "manifest rows, all shards",
                |r| Some(r.manifest_rows as i64)
            ),
            col!(
                "chunk_rows",
                i64,
                false,
                "",
                "manifest rows per part file",
                |r| Some(r.chunk_rows as i64)
            ),
            col!(
                "catalog",
                str,
                true,
                "",
                "static-source catalogue: path and size in bytes",
                |r| r.catalog.as_deref()
            ),
            col!(
                "baselines",
                str,
                true,
                "",
                "baseline maps file: path and size in bytes",
                |r| r.baselines.as_deref()
            ),
            // Built by hand: the macro borrows text from the rows, this text is made here.
            Column {
                field: def(
                    "config_toml",
                    DataType::Utf8,
                    false,
                    "",
                    "the whole configuration (binast config --defaults format)",
                ),
                build: |rows| {
                    Arc::new(StringArray::from_iter_values(
                        rows.iter().map(|r| r.config.to_toml_string()),
                    ))
                },
            },
            col!(
                "star_e_strict",
                f64,
                false,
                "",
                "strict field-star ellipticity filter (images.pass_e_strict)",
                |r| Some(Settings::from_config(&r.config).star_e_strict)
            ),
            col!(
                "star_e_loose",
                f64,
                false,
                "",
                "loose field-star ellipticity filter (images.pass_e_loose)",
                |r| Some(Settings::from_config(&r.config).star_e_loose)
            ),
            col!(
                "bin_fraction_loose",
                f64,
                false,
                "",
                "technique (i) hit: bin count below this fraction of the mean (the anomaly rule)",
                |r| Some(Settings::from_config(&r.config).bin_fraction_loose)
            ),
            col!(
                "bin_fraction_strict",
                f64,
                false,
                "",
                "technique (i) strict hit fraction",
                |r| Some(Settings::from_config(&r.config).bin_fraction_strict)
            ),
            col!(
                "chi2_quantile_lo",
                f64,
                false,
                "",
                "technique (ii): lower edge of the wide χ² band (quantile level)",
                |r| Some(Settings::from_config(&r.config).chi2_quantiles.0)
            ),
            col!(
                "chi2_quantile_mid",
                f64,
                false,
                "",
                "technique (ii): lower edge of the narrow χ² band",
                |r| Some(Settings::from_config(&r.config).chi2_quantiles.1)
            ),
            col!(
                "chi2_quantile_hi",
                f64,
                false,
                "",
                "technique (ii): upper edge of both bands (above: likely artefacts)",
                |r| Some(Settings::from_config(&r.config).chi2_quantiles.2)
            ),
            col!(
                "chi2_statistic",
                str,
                false,
                "",
                "technique (ii): the χ² the bands use, 'paper' (crosstrack.chi2) or 'noise_aware' (crosstrack.chi2_noise)",
                |r| Some(Settings::from_config(&r.config).chi2_statistic)
            ),
            col!(
                "binary_fit_p_max",
                f64,
                false,
                "",
                "technique (iii) hit: calibrated p_single below this",
                |r| Some(Settings::from_config(&r.config).binary_fit_p_max)
            ),
        ],
    }
}
