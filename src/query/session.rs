//! A DataFusion session over a data folder.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use datafusion::arrow::array::{Array, RecordBatch, StringArray};
use datafusion::arrow::compute::cast;
use datafusion::arrow::datatypes::DataType;
use datafusion::datasource::MemTable;
use datafusion::execution::context::SQLOptions;
use datafusion::prelude::{SessionConfig, SessionContext};
use datafusion::sql::parser::DFParser;

use super::locate::{find_local, find_remote, first_parquet, register};
use crate::core::Config;
use crate::core::config::Chi2Statistic;
use crate::store::{Location, Remote, StoreError};
use crate::table::runs::{RUNS_DIR, RunRecord, Settings, runs};

/// Why a query could not run.
#[derive(Debug, thiserror::Error)]
pub enum QueryError {
    /// The data folder or a table in it cannot be read.
    #[error("{path}: {reason}")]
    Data {
        /// The folder or file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// The SQL does not parse, plan or run; `context` shows the statement with a caret under
    /// the position DataFusion reported, when it reported one.
    #[error("{message}{context}")]
    Sql {
        /// DataFusion's message.
        message: String,
        /// The offending line and a caret, or empty.
        context: String,
        /// DataFusion's error.
        #[source]
        source: Box<datafusion::error::DataFusionError>,
    },
    /// The object store holding the tables cannot be read.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A statement that would change something, without permission to write.
    #[error("{0} (read-only session: pass --allow-write to run DDL or DML)")]
    ReadOnly(String),
}

/// A session with every table of a data folder registered, and the catalog's shared
/// definitions (`sql/_definitions.sql`) as views over them.
pub struct Session {
    /// The DataFusion context.
    pub ctx: SessionContext,
    /// Registered table names, sorted.
    pub tables: Vec<String>,
    /// The views of the shared definitions that were created (those whose tables exist).
    pub views: Vec<String>,
    /// The views left out, with DataFusion's reason (`binast sql` names them when a question
    /// fails for want of one).
    pub skipped_views: Vec<(String, String)>,
    /// Set when the folder has no run record (`runs`): the catalog then applies the default
    /// configuration's thresholds, and this says so.
    pub settings_note: Option<String>,
    allow_write: bool,
    data: Location,
}

/// One column of a table, as [`Session::columns`] describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct ColumnInfo {
    /// Column name.
    pub name: String,
    /// Arrow data type, as DataFusion prints it.
    pub data_type: String,
    /// Unit from the field metadata (`""` when none).
    pub unit: String,
    /// Description from the field metadata (`""` when none).
    pub description: String,
}

/// The rules every catalog question shares, compiled in (see `sql/_definitions.sql`).
pub const DEFINITIONS: &str = include_str!("../../sql/_definitions.sql");

/// Partition column written by `binast measure`.
pub const PARTITION_COLUMN: &str = "shard";

impl Session {
    /// Opens the local folder `data`; see [`Session::open_at`].
    pub async fn open(data: &Path, allow_write: bool) -> Result<Session, QueryError> {
        Session::open_at(&Location::Local(data.to_path_buf()), allow_write).await
    }

    /// Opens a data location (a folder, or a prefix of an object store): every sub-folder
    /// holding Parquet files becomes a table (with an integer `shard` partition column when
    /// its files sit in `shard=I` folders), every `NAME.parquet` and `NAME.csv` file a table
    /// `NAME`. Names are lower case; folders starting with `_` or `.` are skipped. A session
    /// over an object store is read-only (`allow_write` is refused: DDL and `COPY` write
    /// only into a local data folder).
    pub async fn open_at(data: &Location, allow_write: bool) -> Result<Session, QueryError> {
        let ctx = SessionContext::new_with_config(Session::config(SessionConfig::new()));
        Session::open_on(ctx, data, allow_write).await
    }

    /// The settings a session runs with, on top of `base` (a distributed engine's own
    /// configuration, or DataFusion's defaults): two partitions, the information schema.
    pub fn config(base: SessionConfig) -> SessionConfig {
        base.with_target_partitions(2).with_information_schema(true)
    }

    /// [`Session::open_at`] on a context made elsewhere — one whose plans run on a Ballista
    /// cluster (`binast-ballista`) — after binast's functions ([`super::udf::functions`])
    /// are registered in it.
    pub async fn open_on(
        ctx: SessionContext,
        data: &Location,
        allow_write: bool,
    ) -> Result<Session, QueryError> {
        let shown = data.display();
        for f in super::udf::functions() {
            ctx.register_udaf(f);
        }
        let found = match data {
            Location::Local(p) => find_local(p)?,
            Location::Remote(r) => {
                if allow_write {
                    return Err(QueryError::Data {
                        path: PathBuf::from(&shown),
                        reason: "an object store is opened read-only: --allow-write needs a local data folder".into(),
                    });
                }
                ctx.register_object_store(&r.root, r.store.clone());
                find_remote(r).await?
            }
        };
        let local = matches!(data, Location::Local(_));
        let mut tables = Vec::new();
        for t in &found {
            register(&ctx, t, local).await?;
            tables.push(t.name.clone());
        }
        let settings_note = if tables.iter().any(|t| t == RUNS_DIR) {
            None
        } else {
            register_default_runs(&ctx).map_err(|e| QueryError::Data {
                path: PathBuf::from(&shown),
                reason: e.to_string(),
            })?;
            Some(format!(
                "{shown}: no run record ({RUNS_DIR}/); the catalog applies the default configuration's thresholds"
            ))
        };
        let defs = create_definitions(&ctx).await?;
        check_settings(&ctx, &shown).await?;
        let data = match data {
            Location::Local(p) => {
                Location::Local(std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf()))
            }
            remote => remote.clone(),
        };
        Ok(Session {
            ctx,
            tables,
            views: defs.views,
            skipped_views: defs.skipped,
            settings_note,
            allow_write,
            data,
        })
    }

    /// The columns of table or view `name`: name, SQL type, and the unit and description
    /// binast wrote into the field metadata (read from the table's first Parquet file, since
    /// DataFusion's reader drops field metadata; empty for views and foreign files).
    pub async fn columns(&self, name: &str) -> Result<Vec<ColumnInfo>, QueryError> {
        let df = self.ctx.table(name).await.map_err(|e| sql_error(name, e))?;
        let on_disk = match &self.data {
            Location::Local(data) => [data.join(name), data.join(format!("{name}.parquet"))]
                .iter()
                .find_map(|p| {
                    if p.is_dir() {
                        first_parquet(p)
                    } else {
                        p.is_file().then(|| p.clone())
                    }
                })
                .and_then(|p| crate::table::read_parquet_schema(&p).ok()),
            Location::Remote(r) => remote_schema(r, name).await,
        };
        let meta = |col: &str, key: &str| -> String {
            on_disk
                .as_ref()
                .and_then(|s| s.field_with_name(col).ok())
                .and_then(|f| f.metadata().get(key).cloned())
                .unwrap_or_default()
        };
        Ok(df
            .schema()
            .fields()
            .iter()
            .map(|f| ColumnInfo {
                name: f.name().clone(),
                data_type: f.data_type().to_string(),
                unit: meta(f.name(), "unit"),
                description: meta(f.name(), "description"),
            })
            .collect())
    }

    /// Runs every statement of `sql` in order and returns the last one's result batches.
    pub async fn run(&self, sql: &str) -> Result<Vec<RecordBatch>, QueryError> {
        let statements = DFParser::parse_sql(sql).map_err(|e| sql_error(sql, e))?;
        if statements.is_empty() {
            return Err(sql_error(
                sql,
                datafusion::error::DataFusionError::Plan("no SQL statement".into()),
            ));
        }
        let options = SQLOptions::new()
            .with_allow_ddl(self.allow_write)
            .with_allow_dml(self.allow_write)
            .with_allow_statements(true);
        let state = self.ctx.state();
        let mut last = Vec::new();
        for st in statements {
            let plan = state
                .statement_to_plan(st)
                .await
                .map_err(|e| sql_error(sql, e))?;
            options
                .verify_plan(&plan)
                .map_err(|e| QueryError::ReadOnly(e.to_string()))?;
            let plan = self.check_write_target(plan)?;
            let df = self
                .ctx
                .execute_logical_plan(plan)
                .await
                .map_err(|e| sql_error(sql, e))?;
            last = df.collect().await.map_err(|e| sql_error(sql, e))?;
        }
        Ok(last)
    }
}

/// The schema, with binast's field metadata, of the first Parquet file of table `name` below
/// an object store's prefix (its folder's first part, or `NAME.parquet`). Two range reads:
/// the 8-byte tail (metadata length and magic), then the metadata itself.
async fn remote_schema(r: &Remote, name: &str) -> Option<datafusion::arrow::datatypes::SchemaRef> {
    use datafusion::parquet::arrow::parquet_to_arrow_schema;
    use datafusion::parquet::file::metadata::ParquetMetaDataReader;
    use object_store::ObjectStoreExt;
    let rel = match r.first_with_suffix(name, ".parquet").await.ok()? {
        Some(rel) if rel.starts_with(&format!("{name}/")) => rel,
        _ => format!("{name}.parquet"),
    };
    let key = r.key(&rel);
    let size = r.store.head(&key).await.ok()?.size;
    let tail = r
        .store
        .get_range(&key, size.checked_sub(8)?..size)
        .await
        .ok()?;
    if &tail[4..] != b"PAR1" {
        return None;
    }
    let len = u64::from(u32::from_le_bytes(tail[..4].try_into().ok()?));
    let start = size.checked_sub(8 + len)?;
    let meta = r.store.get_range(&key, start..size - 8).await.ok()?;
    let meta = ParquetMetaDataReader::decode_metadata(&meta).ok()?;
    let file = meta.file_metadata();
    parquet_to_arrow_schema(file.schema_descr(), file.key_value_metadata())
        .ok()
        .map(Arc::new)
}

/// A `runs` table of one record with the default configuration, for folders without one.
fn register_default_runs(ctx: &SessionContext) -> datafusion::error::Result<()> {
    let record = RunRecord {
        binast_version: env!("CARGO_PKG_VERSION").to_string(),
        manifest_fnv1a: String::new(),
        manifest_rows: 0,
        shard: 0,
        shards: 1,
        chunk_rows: 0,
        catalog: None,
        baselines: None,
        config: Config::default(),
    };
    let def = runs();
    let batch = def.batch(std::slice::from_ref(&record))?;
    let table = MemTable::try_new(def.schema(), vec![vec![batch]])?;
    ctx.register_table(RUNS_DIR, Arc::new(table))?;
    Ok(())
}

/// Creates the views of [`DEFINITIONS`] in order; a view that does not plan over this
/// folder (a table it lacks, an older folder without `binary_fit`) is left out with the
/// reason, so only the questions that need it fail. Returns the views created and left out.
async fn create_definitions(ctx: &SessionContext) -> Result<Definitions, QueryError> {
    let statements = DFParser::parse_sql(DEFINITIONS).map_err(|e| sql_error(DEFINITIONS, e))?;
    let state = ctx.state();
    let (mut views, mut skipped) = (Vec::new(), Vec::new());
    for st in statements {
        // The view's name, for the list of views created.
        let text = st.to_string();
        let name = text
            .split_whitespace()
            .skip_while(|w| !w.eq_ignore_ascii_case("VIEW"))
            .nth(1)
            .unwrap_or_default()
            .to_string();
        // A view over a table the folder lacks, or one whose columns an older binast did
        // not write, is left out with its reason: the questions that need it fail, the
        // others still run.
        let plan = match state.statement_to_plan(st).await {
            Ok(p) => p,
            Err(e) => {
                skipped.push((name, e.to_string()));
                continue;
            }
        };
        ctx.execute_logical_plan(plan)
            .await
            .map_err(|e| sql_error(DEFINITIONS, e))?;
        views.push(name);
    }
    Ok(Definitions { views, skipped })
}

/// What [`create_definitions`] made.
struct Definitions {
    views: Vec<String>,
    skipped: Vec<(String, String)>,
}

/// The thresholds must be one set: shards measured with different configurations leave the
/// catalog no rule to apply.
async fn check_settings(ctx: &SessionContext, data: &str) -> Result<(), QueryError> {
    let n = ctx
        .sql("SELECT count(*) AS n FROM settings")
        .await
        .map_err(|e| sql_error("", e))?
        .collect()
        .await
        .map_err(|e| sql_error("", e))?;
    let n = n
        .first()
        .and_then(|b| {
            b.column(0)
                .as_any()
                .downcast_ref::<datafusion::arrow::array::Int64Array>()
                .map(|a| a.value(0))
        })
        .unwrap_or(0);
    if n > 1 {
        return Err(QueryError::Data {
            path: Path::new(data).join(RUNS_DIR),
            reason: format!(
                "the run records hold {n} different sets of thresholds (shards measured with different configurations); measure again with one configuration"
            ),
        });
    }
    Ok(())
}

impl Session {
    /// Creates the shared definitions again, over the tables registered now (after a user
    /// registered or replaced tables: the sqllogictest fixtures do this).
    pub async fn define(&mut self) -> Result<(), QueryError> {
        let defs = create_definitions(&self.ctx).await?;
        self.views = defs.views;
        self.skipped_views = defs.skipped;
        check_settings(&self.ctx, &self.data.display()).await
    }

    /// The thresholds the catalog applies (the `settings` view: the run record's, or the
    /// defaults when the folder has none).
    pub async fn settings(&self) -> Result<Settings, QueryError> {
        let b = self
            .run(
                "SELECT star_e_strict, star_e_loose, bin_fraction_loose, bin_fraction_strict, \
                 chi2_quantile_lo, chi2_quantile_mid, chi2_quantile_hi, binary_fit_p_max FROM settings",
            )
            .await?;
        let v: Vec<f64> = match b.first() {
            Some(b) if b.num_rows() == 1 => b
                .columns()
                .iter()
                .filter_map(|c| {
                    c.as_any()
                        .downcast_ref::<datafusion::arrow::array::Float64Array>()
                        .filter(|a| !datafusion::arrow::array::Array::is_null(*a, 0))
                        .map(|a| a.value(0))
                })
                .collect(),
            _ => Vec::new(),
        };
        let chi2_statistic = self.chi2_statistic().await?;
        match v.as_slice() {
            &[
                star_e_strict,
                star_e_loose,
                bin_fraction_loose,
                bin_fraction_strict,
                lo,
                mid,
                hi,
                binary_fit_p_max,
            ] => Ok(Settings {
                star_e_strict,
                star_e_loose,
                bin_fraction_loose,
                bin_fraction_strict,
                chi2_quantiles: (lo, mid, hi),
                chi2_statistic,
                binary_fit_p_max,
            }),
            _ => Err(QueryError::Data {
                path: Path::new(&self.data.display()).join(RUNS_DIR),
                reason: "the settings view does not hold one row of eight numbers".into(),
            }),
        }
    }

    /// The settings view's `chi2_statistic`, as one of the configuration's names.
    async fn chi2_statistic(&self) -> Result<&'static str, QueryError> {
        let b = self.run("SELECT chi2_statistic FROM settings").await?;
        // Parquet strings may arrive as Utf8View: cast to one type before reading.
        let name = b.first().filter(|b| b.num_rows() == 1).and_then(|b| {
            let a = cast(b.column(0), &DataType::Utf8).ok()?;
            let a = a.as_any().downcast_ref::<StringArray>()?;
            (!a.is_null(0)).then(|| a.value(0).to_string())
        });
        [Chi2Statistic::Paper, Chi2Statistic::NoiseAware]
            .into_iter()
            .map(Chi2Statistic::name)
            .find(|n| Some(*n) == name.as_deref())
            .ok_or_else(|| QueryError::Data {
                path: Path::new(&self.data.display()).join(RUNS_DIR),
                reason: format!(
                    "settings.chi2_statistic is {name:?}; expected 'paper' or 'noise_aware'"
                ),
            })
    }
}

impl Session {
    /// Writes may only land inside the data folder. A `COPY … TO` target that is relative is
    /// resolved against it; one that climbs out with `..`, is absolute elsewhere, or passes
    /// through a symbolic link leading elsewhere is refused. An `INSERT` is refused when its
    /// table's files live outside (a `CREATE EXTERNAL TABLE … LOCATION` may *read* anywhere).
    fn check_write_target(
        &self,
        plan: datafusion::logical_expr::LogicalPlan,
    ) -> Result<datafusion::logical_expr::LogicalPlan, QueryError> {
        use datafusion::catalog::default_table_source::source_as_provider;
        use datafusion::datasource::listing::ListingTable;
        use datafusion::logical_expr::{LogicalPlan, WriteOp};
        let refuse = |target: &str| {
            QueryError::ReadOnly(format!(
                "{target} would write outside the data folder {}",
                self.data.display()
            ))
        };
        match plan {
            LogicalPlan::Copy(mut c) => {
                // A session over a store is read-only: nothing writes through it.
                let Location::Local(data) = &self.data else {
                    return Err(refuse(&format!("COPY to `{}`", c.output_url)));
                };
                let target = Path::new(&c.output_url).to_path_buf();
                let resolved = if target.is_absolute() {
                    target.clone()
                } else {
                    data.join(&target)
                };
                let climbs = target
                    .components()
                    .any(|k| matches!(k, std::path::Component::ParentDir));
                if climbs || !self.inside_data(&resolved) {
                    return Err(refuse(&format!("COPY to `{}`", c.output_url)));
                }
                c.output_url = resolved.to_string_lossy().into_owned();
                Ok(LogicalPlan::Copy(c))
            }
            LogicalPlan::Dml(d) if matches!(d.op, WriteOp::Insert(_)) => {
                let provider = source_as_provider(&d.target).ok();
                if let Some(t) = provider
                    .as_ref()
                    .and_then(|p| p.downcast_ref::<ListingTable>())
                {
                    for url in t.table_paths() {
                        let local: Option<PathBuf> = url.get_url().to_file_path().ok();
                        if !local.is_some_and(|p| self.inside_data(&p)) {
                            return Err(refuse(&format!(
                                "INSERT INTO {} (files at {})",
                                d.table_name,
                                url.as_str()
                            )));
                        }
                    }
                }
                Ok(LogicalPlan::Dml(d))
            }
            other => Ok(other),
        }
    }

    /// Whether `path` (which need not exist yet) lies inside the data folder once symbolic
    /// links are followed: its deepest existing ancestor is canonicalised and compared.
    fn inside_data(&self, path: &Path) -> bool {
        let Location::Local(data) = &self.data else {
            return false;
        };
        let mut existing = path;
        let mut rest = Vec::new();
        while !existing.exists() {
            match (existing.parent(), existing.file_name()) {
                (Some(p), Some(n)) => {
                    rest.push(n.to_os_string());
                    existing = p;
                }
                _ => return false,
            }
        }
        let Ok(mut real) = std::fs::canonicalize(existing) else {
            return false;
        };
        for n in rest.iter().rev() {
            real.push(n);
        }
        real.starts_with(data)
    }
}

/// Wraps a DataFusion message, adding the SQL line and a caret when it names a position
/// (`Line: L, Column: C`, sqlparser's form).
fn sql_error(sql: &str, e: impl Into<datafusion::error::DataFusionError>) -> QueryError {
    let source: datafusion::error::DataFusionError = e.into();
    let message = source.to_string();
    let context = caret_context(sql, &message);
    QueryError::Sql {
        message,
        context,
        source: Box::new(source),
    }
}

/// The SQL line a message points at (`Line: L, Column: C`) with a caret, or empty.
fn caret_context(sql: &str, message: &str) -> String {
    let pos = message.find("Line: ").and_then(|i| {
        let rest = &message[i + 6..];
        let (l, rest) = rest.split_once(", Column: ")?;
        let c: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        Some((l.trim().parse::<usize>().ok()?, c.parse::<usize>().ok()?))
    });
    match pos {
        Some((l, c)) if l >= 1 => sql
            .lines()
            .nth(l - 1)
            .map(|line| {
                format!(
                    "\n  {l:>4} | {line}\n       | {}^",
                    " ".repeat(c.saturating_sub(1))
                )
            })
            .unwrap_or_default(),
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_get_a_caret() {
        let e = sql_error(
            "select 1\nfrom x wher y",
            datafusion::error::DataFusionError::Plan(
                "sql parser error: Expected end, found: y at Line: 2, Column: 13".into(),
            ),
        );
        assert!(std::error::Error::source(&e).is_some());
        let s = e.to_string();
        assert!(s.contains("   2 | from x wher y"), "{s}");
        assert!(s.contains("|             ^"), "{s}");
    }
}
