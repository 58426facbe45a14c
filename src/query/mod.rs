//! The SQL layer (design §2, §5): a DataFusion session over a data folder, with every table
//! registered under its name, and the `sql/` catalog of named queries.
//!
//! A data folder holds tables as folders of Parquet files (Hive-partitioned by `shard`, as
//! `binast measure` writes them) or as single `NAME.parquet` / `NAME.csv` files. Statements
//! are read-only unless writing is allowed explicitly.

pub mod catalog;
pub mod session;
pub mod udf;

pub use catalog::{CatalogError, NamedQuery, QueryCatalog};
pub use session::{ColumnInfo, QueryError, Session};
