//! Polars [`LazyFrame`]s over a binast data folder, for Rust analysts who think in dataframe
//! expressions rather than SQL (the user's design card names polars).
//!
//! A crate beside binast, not a feature of it: it reads the folders binast writes and needs
//! nothing else of binast, and built together with binast polars' features would unify with
//! those of the crates DataFusion shares and rebuild the whole DataFusion stack.
//!
//! [`Frames::open`] finds the same tables as `binast sql --data`: every sub-folder
//! holding Parquet files (scanned lazily with its Hive `shard=I` partitions as an integer
//! `shard` column) and every `NAME.parquet` file; names starting with `_` or `.` are skipped.
//! Each column's unit and description, which binast writes into the Parquet field metadata,
//! come from [`Frames::units`] (polars' reader does not carry field metadata into its schema).
//! [`Frames::per_image`] is the joined view analysts start from: `images` ⋈ `major_axis` ⋈
//! `crosstrack` ⋈ `binary_fit` on `row`, and ⋈ `truth` on `image_id` when the folder holds
//! a synthetic survey's truth, all left joins from `images` (rejected images keep their row).
//!
//! The catalog's rules stay in binast's `sql/`; what polars computes here is the analyst's
//! own. The test `tests/catalog.rs` holds polars expressions for two catalog questions
//! against binast's SQL on the same folder.
//!
//! ```no_run
//! use binast_frames::Frames;
//! use polars::prelude::*;
//!
//! let frames = Frames::open("binast-demo/data".as_ref())?;
//! let best = frames
//!     .table("binary_fit")?
//!     .filter(col("flag").eq(lit("ok")))
//!     .sort(["p_single"], SortMultipleOptions::default())
//!     .limit(10)
//!     .collect()?;
//! # Ok::<(), binast_frames::FramesError>(())
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use polars::prelude::*;

/// Why a folder or table cannot be opened.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// The folder or a file in it cannot be read.
    #[error("{path}: {reason}")]
    Data {
        /// The folder or file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// The folder holds no such table.
    #[error("no table `{name}` in {folder} (it holds: {held})")]
    NoTable {
        /// The name asked for.
        name: String,
        /// The folder.
        folder: PathBuf,
        /// The tables it holds, comma-separated.
        held: String,
    },
    /// Polars failed to plan or run a scan.
    #[error("polars: {0}")]
    Polars(#[from] PolarsError),
}

/// Where a table's files are.
#[derive(Debug, Clone, PartialEq)]
enum Source {
    /// A folder of Parquet files, perhaps in `shard=I` sub-folders.
    Folder(PathBuf),
    /// One Parquet file.
    File(PathBuf),
}

/// The tables of one data folder.
#[derive(Debug, Clone)]
pub struct Frames {
    folder: PathBuf,
    tables: BTreeMap<String, Source>,
}

/// The Hive partition column of a sharded table (binast's `--shard I/N` parts).
pub const PARTITION_COLUMN: &str = "shard";

/// Columns a measurement table repeats from `images`; [`Frames::per_image`] keeps `images`'.
const SHARED: [&str; 3] = ["target_id", "image_id", PARTITION_COLUMN];

impl Frames {
    /// The tables of `folder` (see the module docs).
    pub fn open(folder: &Path) -> Result<Frames, FramesError> {
        let fail = |reason: String| FramesError::Data {
            path: folder.to_path_buf(),
            reason,
        };
        let mut tables = BTreeMap::new();
        for entry in std::fs::read_dir(folder).map_err(|e| fail(e.to_string()))? {
            let p = entry.map_err(|e| fail(e.to_string()))?.path();
            let Some(stem) = p
                .file_stem()
                .map(|s| s.to_string_lossy().to_ascii_lowercase())
            else {
                continue;
            };
            if stem.starts_with(['_', '.']) {
                continue;
            }
            if p.is_dir() && first_parquet(&p).is_some() {
                tables.insert(stem, Source::Folder(p));
            } else if p.is_file() && p.extension().is_some_and(|x| x == "parquet") {
                tables.insert(stem, Source::File(p));
            }
        }
        Ok(Frames {
            folder: folder.to_path_buf(),
            tables,
        })
    }

    /// The tables' names, sorted.
    pub fn names(&self) -> Vec<&str> {
        self.tables.keys().map(String::as_str).collect()
    }

    fn source(&self, name: &str) -> Result<&Source, FramesError> {
        self.tables.get(name).ok_or_else(|| FramesError::NoTable {
            name: name.to_string(),
            folder: self.folder.clone(),
            held: self.names().join(", "),
        })
    }

    /// Table `name` as a lazy scan (nothing is read until it is collected).
    pub fn table(&self, name: &str) -> Result<LazyFrame, FramesError> {
        let (pattern, hive) = match self.source(name)? {
            Source::Folder(p) => (format!("{}/**/*.parquet", p.display()), true),
            Source::File(p) => (p.display().to_string(), false),
        };
        let args = ScanArgsParquet {
            hive_options: if hive {
                HiveOptions::new_enabled()
            } else {
                HiveOptions::new_disabled()
            },
            ..ScanArgsParquet::default()
        };
        Ok(LazyFrame::scan_parquet(PlRefPath::new(pattern), args)?)
    }

    /// Unit of each column of table `name` that has one (from the field metadata of its
    /// first Parquet file; columns without a unit are left out).
    pub fn units(&self, name: &str) -> Result<BTreeMap<String, String>, FramesError> {
        let file = match self.source(name)? {
            Source::Folder(p) => first_parquet(p).ok_or_else(|| FramesError::Data {
                path: p.clone(),
                reason: "no Parquet file".into(),
            })?,
            Source::File(p) => p.clone(),
        };
        let fail = |reason: String| FramesError::Data {
            path: file.clone(),
            reason,
        };
        let f = std::fs::File::open(&file).map_err(|e| fail(e.to_string()))?;
        // The Arrow schema binast stores in the footer (`ARROW:schema`) keeps the field
        // metadata that the LazyFrame's schema drops.
        let schema = ParquetReader::new(f)
            .schema()
            .map_err(|e| fail(e.to_string()))?;
        Ok(schema
            .iter_values()
            .filter_map(|f| {
                let unit = f.metadata.as_ref()?.get("unit")?;
                (!unit.is_empty()).then(|| (f.name.to_string(), unit.to_string()))
            })
            .collect())
    }

    /// One row per image: `images` with the measurement tables the folder holds joined on
    /// `row` (a column both sides have, other than `target_id`, `image_id` and `shard`, is
    /// renamed `TABLE_COLUMN` on the joined side) and `truth` on `image_id`.
    pub fn per_image(&self) -> Result<LazyFrame, FramesError> {
        let mut out = self.table("images")?;
        let mut have: Vec<String> = column_names(&mut out)?;
        for name in ["major_axis", "crosstrack", "binary_fit", "truth"] {
            if !self.tables.contains_key(name) {
                continue;
            }
            let key = if name == "truth" { "image_id" } else { "row" };
            let mut right = self.table(name)?;
            let cols = column_names(&mut right)?;
            let mut keep: Vec<Expr> = Vec::new();
            for c in &cols {
                if c == key || !have.contains(c) {
                    keep.push(col(c.as_str()));
                    if c != key {
                        have.push(c.clone());
                    }
                } else if !SHARED.contains(&c.as_str()) {
                    let renamed = format!("{name}_{c}");
                    keep.push(col(c.as_str()).alias(renamed.as_str()));
                    have.push(renamed);
                }
            }
            out = out
                .join_builder()
                .with(right.select(keep))
                .left_on([col(key)])
                .right_on([col(key)])
                .how(JoinType::Left)
                .finish();
        }
        Ok(out)
    }
}

/// Column names of a lazy frame (resolving its schema, which reads file footers only).
fn column_names(lf: &mut LazyFrame) -> Result<Vec<String>, FramesError> {
    Ok(lf
        .collect_schema()?
        .iter_names()
        .map(|n| n.to_string())
        .collect())
}

/// The first visible Parquet file under `dir`, sub-folders searched in name order (binast's
/// `query::session` rule, restated: this crate does not depend on binast).
fn first_parquet(dir: &Path) -> Option<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .collect();
    entries.sort();
    entries.into_iter().find_map(|p| {
        let hidden = p
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(['.', '_']));
        if hidden {
            None
        } else if p.is_dir() {
            first_parquet(&p)
        } else {
            p.extension().is_some_and(|x| x == "parquet").then_some(p)
        }
    })
}
