//! Finding the tables of a data location — a folder or an object store's prefix — by one
//! set of rules, and registering them with a DataFusion context.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use datafusion::arrow::datatypes::DataType;
use datafusion::datasource::file_format::parquet::ParquetFormat;
use datafusion::datasource::listing::ListingOptions;
use datafusion::prelude::{CsvReadOptions, ParquetReadOptions, SessionContext};

use super::session::{PARTITION_COLUMN, QueryError};
use crate::store::Remote;

fn has_parquet(dir: &Path) -> bool {
    first_parquet(dir).is_some()
}

/// The first visible Parquet file under `dir` (sub-folders searched in name order).
pub(crate) fn first_parquet(dir: &Path) -> Option<PathBuf> {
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
            .is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if p.is_dir() {
            first_parquet(&p)
        } else {
            (!hidden && p.extension().is_some_and(|x| x == "parquet")).then_some(p)
        }
    })
}

/// DataFusion names the folder of a table whose schema it cannot read; name the damaged
/// files in it too (checked only on this error path).
fn explain_listing_error(dir: &Path, message: String) -> String {
    let mut bad = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            let hidden = e.file_name().to_string_lossy().starts_with('.');
            if p.is_dir() {
                stack.push(p);
            } else if !hidden && p.extension().is_some_and(|x| x == "parquet") {
                if let Err(err) = crate::table::check_parquet(&p) {
                    bad.push(err.to_string());
                }
            }
        }
    }
    bad.sort();
    match bad.len() {
        0 => message,
        n => format!(
            "{message}; {n} damaged file(s): {}{}",
            bad.iter().take(5).cloned().collect::<Vec<_>>().join("; "),
            if n > 5 { "; …" } else { "" }
        ),
    }
}

/// A table found at a data location: its name, its URL, and how it is stored.
pub(crate) struct Found {
    pub(crate) name: String,
    url: String,
    kind: Kind,
}

enum Kind {
    /// A folder of Parquet files (a listing table), with `shard=I` sub-folders or not.
    Folder {
        partitioned: bool,
    },
    Parquet,
    Csv,
}

/// The table a visible entry `name` of a data location holds, if any (lower-case name).
fn found(name: &str, url: String, kind: Kind) -> Option<Found> {
    let table = Path::new(name)
        .file_stem()
        .map(|s| s.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let hidden = crate::store::is_hidden(&table) || table.is_empty();
    (!hidden).then_some(Found {
        name: table,
        url,
        kind,
    })
}

/// The tables of a local folder, in name order.
pub(crate) fn find_local(data: &Path) -> Result<Vec<Found>, QueryError> {
    let fail = |path: &Path, reason: String| QueryError::Data {
        path: path.to_path_buf(),
        reason,
    };
    let mut entries: Vec<PathBuf> = std::fs::read_dir(data)
        .map_err(|e| fail(data, e.to_string()))?
        .flatten()
        .map(|e| e.path())
        .collect();
    entries.sort();
    let mut out = Vec::new();
    for p in entries {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let url = p.to_string_lossy().into_owned();
        let kind = if p.is_dir() {
            if !has_parquet(&p) {
                continue;
            }
            let partitioned = std::fs::read_dir(&p)
                .map_err(|e| fail(&p, e.to_string()))?
                .flatten()
                .any(|e| {
                    e.file_name()
                        .to_string_lossy()
                        .starts_with(&format!("{PARTITION_COLUMN}="))
                });
            Kind::Folder { partitioned }
        } else if p.extension().is_some_and(|x| x == "parquet") {
            Kind::Parquet
        } else if p.extension().is_some_and(|x| x == "csv") {
            Kind::Csv
        } else {
            continue;
        };
        out.extend(found(&name, url, kind));
    }
    Ok(out)
}

/// The tables below an object store's prefix, in name order (the same rules as a folder's).
pub(crate) async fn find_remote(r: &Remote) -> Result<Vec<Found>, QueryError> {
    let (dirs, files) = r.list_dir("").await?;
    let mut out = Vec::new();
    for d in dirs {
        if !r.has_suffix(&d, ".parquet").await? {
            continue;
        }
        let (subdirs, _) = r.list_dir(&d).await?;
        let partitioned = subdirs
            .iter()
            .any(|s| s.starts_with(&format!("{PARTITION_COLUMN}=")));
        out.extend(found(&d, r.url(&d), Kind::Folder { partitioned }));
    }
    for f in files {
        let kind = if f.ends_with(".parquet") {
            Kind::Parquet
        } else if f.ends_with(".csv") {
            Kind::Csv
        } else {
            continue;
        };
        out.extend(found(&f, r.url(&f), kind));
    }
    out.sort_by(|a, b| a.url.cmp(&b.url));
    Ok(out)
}

/// Registers one found table; a folder's unreadable files are named when it is local.
pub(crate) async fn register(
    ctx: &SessionContext,
    t: &Found,
    local: bool,
) -> Result<(), QueryError> {
    let fail = |reason: String| QueryError::Data {
        path: PathBuf::from(&t.url),
        reason,
    };
    match t.kind {
        Kind::Folder { partitioned } => {
            // The session's Parquet options, not the format's defaults: Ballista's turn
            // string views off (its shuffle writes a sorted batch of views with every
            // buffer it points into: `target_epochs` could not come back from a cluster),
            // an in-process session keeps DataFusion's views.
            let parquet = ctx.state().default_table_options().parquet;
            let format = ParquetFormat::default().with_options(parquet);
            let mut opts = ListingOptions::new(Arc::new(format)).with_file_extension(".parquet");
            if partitioned {
                opts = opts.with_table_partition_cols(vec![(
                    PARTITION_COLUMN.to_string(),
                    DataType::Int32,
                )]);
            }
            ctx.register_listing_table(t.name.as_str(), format!("{}/", t.url), opts, None, None)
                .await
                .map_err(|e| {
                    let message = e.to_string();
                    fail(if local {
                        explain_listing_error(Path::new(&t.url), message)
                    } else {
                        message
                    })
                })
        }
        Kind::Parquet => ctx
            .register_parquet(t.name.as_str(), &t.url, ParquetReadOptions::default())
            .await
            .map_err(|e| fail(e.to_string())),
        Kind::Csv => ctx
            .register_csv(t.name.as_str(), &t.url, CsvReadOptions::new())
            .await
            .map_err(|e| fail(e.to_string())),
    }
}
