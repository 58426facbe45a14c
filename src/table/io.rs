//! Parquet files written atomically: data goes to a temporary file in the same folder, is
//! flushed to disk, and only then renamed to its final name, so no partially written file is
//! ever visible under that name.

use crate::core::paths::temp_sibling;
use std::fs::File;
use std::path::{Path, PathBuf};

use datafusion::arrow::array::RecordBatch;
use datafusion::arrow::datatypes::SchemaRef;
use datafusion::arrow::error::ArrowError;
use datafusion::parquet::arrow::ArrowWriter;
use datafusion::parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use datafusion::parquet::basic::{Compression, ZstdLevel};
use datafusion::parquet::errors::ParquetError;
use datafusion::parquet::file::properties::WriterProperties;
use datafusion::parquet::file::reader::ChunkReader;

/// What can go wrong reading or writing a table; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// The file system refused (create, write, rename, open).
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Parquet encoding or decoding failed.
    #[error("{path}: {source}")]
    Parquet {
        /// The file concerned.
        path: PathBuf,
        /// The Parquet error.
        source: ParquetError,
    },
    /// Building or reading Arrow arrays failed.
    #[error("{path}: {source}")]
    Arrow {
        /// The file concerned.
        path: PathBuf,
        /// The Arrow error.
        source: ArrowError,
    },
    /// The file is a valid Parquet file but not the table expected.
    #[error("{path}: {reason}")]
    Schema {
        /// The file concerned.
        path: PathBuf,
        /// What is missing or of the wrong type.
        reason: String,
    },
}

/// Writes `batches` (all of `schema`) to `path` atomically, ZSTD-compressed.
pub fn write_parquet_atomic(
    path: &Path,
    schema: SchemaRef,
    batches: &[RecordBatch],
) -> Result<(), TableError> {
    let io = |source| TableError::Io {
        path: path.to_path_buf(),
        source,
    };
    let pq = |source| TableError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let tmp = temp_sibling(path);
    let result = (|| {
        let file = File::create(&tmp).map_err(io)?;
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::default()))
            .build();
        let mut w = ArrowWriter::try_new(file, schema, Some(props)).map_err(pq)?;
        for b in batches {
            w.write(b).map_err(pq)?;
        }
        let file = w.into_inner().map_err(pq)?;
        file.sync_all().map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `path` atomically (temporary sibling, flushed, renamed): the text files
/// beside the tables (manifests, catalogues, run records, report pages) use this too.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> Result<(), TableError> {
    let io = |source| TableError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = temp_sibling(path);
    let result = (|| {
        let mut f = File::create(&tmp).map_err(io)?;
        std::io::Write::write_all(&mut f, bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Reads a whole Parquet file into record batches.
pub fn read_parquet(path: &Path) -> Result<(SchemaRef, Vec<RecordBatch>), TableError> {
    let file = File::open(path).map_err(|source| TableError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_parquet_from(path, file)
}

/// [`read_parquet`] of a file held in memory (an object fetched from a store); `name` names
/// it in errors.
pub fn read_parquet_bytes(
    name: &Path,
    bytes: bytes::Bytes,
) -> Result<(SchemaRef, Vec<RecordBatch>), TableError> {
    read_parquet_from(name, bytes)
}

fn read_parquet_from<R: ChunkReader + 'static>(
    path: &Path,
    data: R,
) -> Result<(SchemaRef, Vec<RecordBatch>), TableError> {
    let pq = |source| TableError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let builder = ParquetRecordBatchReaderBuilder::try_new(data).map_err(pq)?;
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(pq)?;
    let batches = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| TableError::Arrow {
            path: path.to_path_buf(),
            source,
        })?;
    Ok((schema, batches))
}

/// Checks that `path` is a complete Parquet file (magic bytes and a readable footer) without
/// reading its data: what a resumed run asks of a part it keeps, and how a corrupt part in a
/// table folder is named.
pub fn check_parquet(path: &Path) -> Result<(), TableError> {
    read_parquet_schema(path).map(|_| ())
}

/// The Arrow schema in the footer of the Parquet file `path`, field metadata (units,
/// descriptions) included; the data is not read.
pub fn read_parquet_schema(path: &Path) -> Result<SchemaRef, TableError> {
    let file = File::open(path).map_err(|source| TableError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    ParquetRecordBatchReaderBuilder::try_new(file)
        .map(|b| b.schema().clone())
        .map_err(|source| TableError::Parquet {
            path: path.to_path_buf(),
            source,
        })
}
