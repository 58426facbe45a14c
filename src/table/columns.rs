//! A table described once as a list of columns, each a field (name, type, unit, meaning) and
//! the function that builds its Arrow array from the rows, so schema and data cannot drift.

use std::path::Path;
use std::sync::Arc;

use datafusion::arrow::array::{
    ArrayRef, BooleanArray, Float64Array, Float64Builder, Int32Array, Int64Array, ListBuilder,
    RecordBatch, StringArray, TimestampMicrosecondArray, UInt32Array,
};
use datafusion::arrow::datatypes::{DataType, Field, Schema, SchemaRef, TimeUnit};
use datafusion::arrow::error::ArrowError;

use super::{TableError, field, schema_metadata};

/// One column of a table of rows `R`.
pub struct Column<R> {
    /// The Arrow field with `unit` and `description` metadata.
    pub field: Field,
    /// Builds the column from the rows.
    pub build: fn(&[R]) -> ArrayRef,
}

/// A table: name, description and columns.
pub struct TableDef<R: 'static> {
    /// Table name (also the folder name in a data directory).
    pub name: &'static str,
    /// One-line description stored in the schema metadata.
    pub description: &'static str,
    /// Columns in order.
    pub columns: Vec<Column<R>>,
}

impl<R> TableDef<R> {
    /// The Arrow schema.
    pub fn schema(&self) -> SchemaRef {
        Arc::new(Schema::new_with_metadata(
            self.columns
                .iter()
                .map(|c| c.field.clone())
                .collect::<Vec<_>>(),
            schema_metadata(self.name, self.description),
        ))
    }

    /// A record batch of `rows`.
    pub fn batch(&self, rows: &[R]) -> Result<RecordBatch, ArrowError> {
        RecordBatch::try_new(
            self.schema(),
            self.columns.iter().map(|c| (c.build)(rows)).collect(),
        )
    }

    /// Writes `rows` as one Parquet file at `path`, atomically (see
    /// [`write_parquet_atomic`](super::write_parquet_atomic)).
    pub fn write_atomic(&self, path: &Path, rows: &[R]) -> Result<(), TableError> {
        let batch = self.batch(rows).map_err(|source| TableError::Arrow {
            path: path.to_path_buf(),
            source,
        })?;
        super::write_parquet_atomic(path, self.schema(), &[batch])
    }
}

/// The timestamp type of every table: microseconds, UTC.
pub fn timestamp_type() -> DataType {
    DataType::Timestamp(TimeUnit::Microsecond, Some("UTC".into()))
}

/// Field helper for the column macros.
pub fn def(name: &str, dt: DataType, nullable: bool, unit: &str, description: &str) -> Field {
    field(name, dt, nullable, unit, description)
}

/// Builders used by the column macros.
pub mod build {
    use super::*;

    /// Float64 from optional values.
    pub fn f64s(v: impl Iterator<Item = Option<f64>>) -> ArrayRef {
        Arc::new(v.collect::<Float64Array>())
    }
    /// Int64 from optional values.
    pub fn i64s(v: impl Iterator<Item = Option<i64>>) -> ArrayRef {
        Arc::new(v.collect::<Int64Array>())
    }
    /// Int32 from optional values.
    pub fn i32s(v: impl Iterator<Item = Option<i32>>) -> ArrayRef {
        Arc::new(v.collect::<Int32Array>())
    }
    /// UInt32 from optional values.
    pub fn u32s(v: impl Iterator<Item = Option<u32>>) -> ArrayRef {
        Arc::new(v.collect::<UInt32Array>())
    }
    /// Boolean from optional values.
    pub fn bools(v: impl Iterator<Item = Option<bool>>) -> ArrayRef {
        Arc::new(v.collect::<BooleanArray>())
    }
    /// Utf8 from optional strings.
    pub fn strs<'a>(v: impl Iterator<Item = Option<&'a str>>) -> ArrayRef {
        Arc::new(v.collect::<StringArray>())
    }
    /// Timestamp (µs, UTC) from optional microseconds since 1970.
    pub fn micros(v: impl Iterator<Item = Option<i64>>) -> ArrayRef {
        Arc::new(
            v.collect::<TimestampMicrosecondArray>()
                .with_timezone("UTC"),
        )
    }
    /// List<Float64> from optional vectors.
    pub fn f64_lists<'a>(v: impl Iterator<Item = Option<&'a [f64]>>) -> ArrayRef {
        let mut b = ListBuilder::new(Float64Builder::new()).with_field(Arc::new(Field::new(
            "item",
            DataType::Float64,
            true,
        )));
        for x in v {
            match x {
                Some(xs) => {
                    // NaN (no data: a pixel no fit may use) is a null item: no table stores
                    // NaN.
                    for &x in xs {
                        b.values().append_option((!x.is_nan()).then_some(x));
                    }
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        Arc::new(b.finish())
    }
}

/// The List<Float64> type used by profile columns.
pub fn f64_list_type() -> DataType {
    DataType::List(Arc::new(Field::new("item", DataType::Float64, true)))
}

/// `col!(name, kind, nullable, unit, description, |row| expr)` → a [`Column`]; `kind` is one
/// of `f64 i64 i32 u32 bool str ts list` and `expr` gives an `Option` of the matching value.
macro_rules! col {
    (@dt f64) => { datafusion::arrow::datatypes::DataType::Float64 };
    (@dt i64) => { datafusion::arrow::datatypes::DataType::Int64 };
    (@dt i32) => { datafusion::arrow::datatypes::DataType::Int32 };
    (@dt u32) => { datafusion::arrow::datatypes::DataType::UInt32 };
    (@dt bool) => { datafusion::arrow::datatypes::DataType::Boolean };
    (@dt str) => { datafusion::arrow::datatypes::DataType::Utf8 };
    (@dt ts) => { $crate::table::columns::timestamp_type() };
    (@dt list) => { $crate::table::columns::f64_list_type() };
    (@b f64) => { $crate::table::columns::build::f64s };
    (@b i64) => { $crate::table::columns::build::i64s };
    (@b i32) => { $crate::table::columns::build::i32s };
    (@b u32) => { $crate::table::columns::build::u32s };
    (@b bool) => { $crate::table::columns::build::bools };
    (@b str) => { $crate::table::columns::build::strs };
    (@b ts) => { $crate::table::columns::build::micros };
    (@b list) => { $crate::table::columns::build::f64_lists };
    ($name:literal, $kind:ident, $nullable:literal, $unit:literal, $desc:literal, |$r:ident| $e:expr) => {
        $crate::table::columns::Column {
            field: $crate::table::columns::def($name, $crate::table::columns::col!(@dt $kind), $nullable, $unit, $desc),
            build: |rows| ($crate::table::columns::col!(@b $kind))(rows.iter().map(|$r| $e)),
        }
    };
}
pub(crate) use col;
