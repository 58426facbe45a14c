//! Star nulls over a manifest: every image once (the first row with its `image_id`), its stars measured
//! as targets (`measure::star_nulls`), rows in manifest order whatever the thread count.

use std::collections::HashSet;
use std::panic::{AssertUnwindSafe, catch_unwind};

use rayon::prelude::*;

use super::manifest::{Manifest, ManifestRow, RowError};
use super::measure::{Context, star_nulls::star_nulls};
use super::run::panic_message;
use super::static_sources::StaticSources;
use crate::core::Config;
use crate::table::Status;
use crate::table::star_nulls::StarNullRow;

/// The star-null rows of every image of `manifest`: up to `per_image` stars each, or one row
/// saying why an image (or a manifest row that fails validation) gave none. `on_image` is
/// called once per entry of [`images`], from any thread.
pub fn star_null_rows(
    manifest: &Manifest,
    cfg: &Config,
    catalog: Option<&StaticSources>,
    per_image: usize,
    allow_outside_paths: bool,
    on_image: &(dyn Fn() + Sync),
) -> Vec<StarNullRow> {
    let ctx = Context {
        config: cfg,
        manifest,
        catalog,
        baselines: None,
        allow_outside_paths,
    };
    let per_row: Vec<Vec<StarNullRow>> = images(manifest)
        .par_iter()
        .map(|r| {
            let out = match r {
                Ok(m) => catch_unwind(AssertUnwindSafe(|| star_nulls(m, &ctx, per_image)))
                    .unwrap_or_else(|p| vec![failed(m, &panic_message(p))]),
                Err(e) => vec![StarNullRow {
                    row: e.row as i64,
                    image_id: e.image_id.clone(),
                    status: Status::BadManifestRow.code().to_string(),
                    reason: Some(format!("manifest {e}")),
                    ..StarNullRow::default()
                }],
            };
            on_image();
            out
        })
        .collect();
    per_row.into_iter().flatten().collect()
}

/// The manifest rows star nulls measures: the first valid row of each `image_id`, and every
/// row that fails validation (each becomes a row saying so).
pub fn images(manifest: &Manifest) -> Vec<&Result<ManifestRow, RowError>> {
    let mut seen = HashSet::new();
    manifest
        .rows
        .iter()
        .filter(|r| match r {
            Ok(m) => seen.insert(m.image_id.as_str()),
            Err(_) => true,
        })
        .collect()
}

/// The row of an image whose measurement panicked (a bug, reported, not fatal).
fn failed(m: &ManifestRow, message: &str) -> StarNullRow {
    StarNullRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        status: Status::InternalError.code().to_string(),
        reason: Some(format!("binast bug while measuring this image: {message}")),
        ..StarNullRow::default()
    }
}
