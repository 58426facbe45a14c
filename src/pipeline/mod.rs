//! The per-image pipeline (design §2): manifest, static-source catalogue, one image's
//! measurement with its viability rules, and the run over a manifest (shards, chunks,
//! resumption, atomic Parquet parts), and the check of a finished folder.

pub mod ephemeris;
pub mod manifest;
pub mod measure;
pub mod publish;
pub mod run;
pub mod star_nulls;
pub mod static_sources;
pub mod verify;

pub use manifest::{Base, FileRef, Manifest, ManifestRow, RowError};
pub use measure::{Context, ImageResult, Rejection, measure_image};
pub use publish::{run_into_store, verify_store};
pub use run::{RunInputs, RunOptions, RunSummary, run};
pub use static_sources::StaticSources;
pub use verify::{Verification, verify};
