//! Arrow schemas (units and meaning in each field's metadata) and atomic Parquet writing and
//! reading. Arrow and Parquet are DataFusion's re-exports, so the tree holds one version.
//!
//! Every table is self-describing: each field carries `unit` and `description` metadata, and
//! the schema carries `binast.table` (the table's name) and `binast.version`.

pub mod baselines;
pub mod binary_fit;
pub mod columns;
pub mod io;
pub mod measurements;
pub mod runs;
pub mod star_nulls;
pub mod status;

pub use io::{
    TableError, check_parquet, read_parquet, read_parquet_bytes, read_parquet_schema,
    write_file_atomic, write_parquet_atomic,
};
pub use status::Status;

use std::collections::HashMap;

use datafusion::arrow::datatypes::{DataType, Field};

/// A field with `unit` and `description` metadata ("" unit for dimensionless values).
pub fn field(name: &str, dt: DataType, nullable: bool, unit: &str, description: &str) -> Field {
    Field::new(name, dt, nullable).with_metadata(HashMap::from([
        ("unit".to_string(), unit.to_string()),
        ("description".to_string(), description.to_string()),
    ]))
}

/// Schema-level metadata naming the table.
pub fn schema_metadata(table: &str, description: &str) -> HashMap<String, String> {
    HashMap::from([
        ("binast.table".to_string(), table.to_string()),
        (
            "binast.version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        ("binast.description".to_string(), description.to_string()),
    ])
}
