//! The per-image pipeline (design §2): manifest, static-source catalogue, one image's
//! measurement with its viability rules, and the run over a manifest (shards, chunks,
//! resumption, atomic Parquet parts), and the check of a finished folder.

pub mod catalog;
pub mod ephemeris;
pub mod manifest;
pub mod measure;
pub mod run;
pub mod verify;

pub use catalog::Catalog;
pub use manifest::{Manifest, ManifestRow, RowError};
pub use measure::{Context, ImageResult, Rejection, measure_image};
pub use run::{RunOptions, RunSummary, run};
pub use verify::{Verification, verify};
