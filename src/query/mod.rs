//! The SQL layer (design §2, §5): a DataFusion session over a data folder or an object
//! store's prefix (`store::Location`), with every table registered under its name, and the
//! `sql/` catalog of named queries.
//!
//! A data location holds tables as folders of Parquet files (Hive-partitioned by `shard`, as
//! `binast measure` writes them) or as single `NAME.parquet` / `NAME.csv` files. Statements
//! are read-only unless writing is allowed explicitly.

pub mod catalog;
mod locate;
pub mod session;
pub mod udf;

pub use catalog::{CatalogError, NamedQuery, QueryCatalog};
pub use session::{ColumnInfo, QueryError, Session};
