//! Measuring into an object store (issue 15 item 1): the run writes into a local staging
//! folder with all of [`run`](super::run)'s guarantees, and a [`Mirror`] keeps the store in
//! step with it, chunk by chunk.
//!
//! - **Nothing half-written is visible.** Each file goes up in one `PUT`, which the store
//!   makes visible whole or not at all; a killed upload leaves no object.
//! - **Completeness is readable in the store.** A shard's run record goes up first, and in
//!   each chunk the `images` part last, so the store has the folder rule: a chunk whose
//!   `images` part exists is complete. Each chunk's parts are put as it is written (no
//!   listing), and one listing at the end sends what a killed run left unsent.
//! - **Resuming works from any machine.** Before measuring, the shard's run record and
//!   parts are pulled from the store into the staging folder (the files it lacks or holds
//!   at another size), so `--resume` skips the chunks the store holds, measures the rest,
//!   and uploads every file the store lacks — including chunks a killed run wrote locally
//!   but had not yet uploaded.
//!
//! Verifying a store ([`verify_store`]) pulls the whole prefix into a local folder and runs
//! [`verify`](super::verify()) on it, so a store is held to exactly the folder's rules.

use std::path::Path;

use super::manifest::Manifest;
use super::run::{RunError, RunInputs, RunOptions, RunSummary, TABLES, part_name, run_chunks};
use super::verify::{Verification, verify};
use crate::core::Config;
use crate::store::{Mirror, StoreError};
use crate::table::TableError;
use crate::table::measurements::ImageRow;
use crate::table::runs::RUNS_DIR;

/// The prefixes (relative to the output) a shard writes: its run record and its part folders.
pub fn shard_prefixes(shard: usize, shards: usize) -> Vec<String> {
    let mut p = vec![format!("{RUNS_DIR}/shard-{shard}-of-{shards}.parquet")];
    p.extend(TABLES.iter().map(|t| format!("{t}/shard={shard}/")));
    p
}

/// Upload order: the run record first, then the tables' parts, the `images` parts last.
fn upload_rank(rel: &str) -> usize {
    if rel.starts_with(&format!("{RUNS_DIR}/")) {
        0
    } else if rel.starts_with("images/") {
        2
    } else {
        1
    }
}

/// Measures the shard's rows of `manifest` into the store of `mirror`, staging in
/// `mirror.local` (`opts.out` is not used); see the module docs. `on_image` is called
/// after each image.
pub fn run_into_store(
    manifest: &Manifest,
    cfg: &Config,
    inputs: &RunInputs,
    opts: &RunOptions,
    mirror: &Mirror,
    on_image: &(dyn Fn(&ImageRow) + Sync),
) -> Result<RunSummary, RunError> {
    // The run stages in the mirror's folder, whatever `opts.out` says.
    let mut opts = opts.clone();
    opts.out = mirror.local.clone();
    let (shard, shards) = opts.shard;
    let prefixes = shard_prefixes(shard, shards);
    mirror.pull(&prefixes)?;
    // The run record (written or checked by the run before its first chunk) goes up before
    // any part; then each chunk's parts as they are written, `images` last: a few requests
    // per chunk, however many chunks the store already holds.
    let record_up = std::sync::atomic::AtomicBool::new(false);
    let after_chunk = |chunk: usize| -> Result<(), RunError> {
        if !record_up.swap(true, std::sync::atomic::Ordering::SeqCst) {
            mirror.push(&prefixes[..1], upload_rank)?;
        }
        let mut parts: Vec<String> = TABLES.iter().map(|t| part_name(t, shard, chunk)).collect();
        parts.sort_by_key(|p| upload_rank(p));
        mirror.put(&parts)?;
        Ok(())
    };
    let summary = run_chunks(manifest, cfg, inputs, &opts, on_image, &after_chunk)?;
    // The record of a run that measured nothing, and chunks kept from an interrupted run
    // that never reached the store.
    mirror.push(&prefixes, upload_rank)?;
    Ok(summary)
}

/// Verifies the store's prefix as a folder ([`verify`](super::verify())) in
/// `mirror.local`, a private folder, downloading only what that reads: the run records and
/// the `images` parts whole (their rows are counted), and of every other object its
/// Parquet footer alone ([`Mirror::pull_footers`]: a part's completeness is its footer, and
/// the other tables hold nearly all the bytes — stars, profiles, stamps).
pub fn verify_store(
    mirror: &Mirror,
    manifest_rows: Option<usize>,
) -> Result<Verification, VerifyStoreError> {
    mirror.pull(&[format!("{RUNS_DIR}/"), "images/".to_string()])?;
    // Only the tables `verify` checks: nothing pulled above is listed again, and files it
    // never reads (truth, a report) are not fetched.
    let others: Vec<String> = TABLES
        .iter()
        .filter(|t| **t != "images")
        .map(|t| format!("{t}/"))
        .collect();
    mirror.pull_footers(&others, crate::store::FOOTER_GUESS)?;
    let mut v = verify(Path::new(&mirror.local), manifest_rows)?;
    // Findings name the store's objects, not the local copy.
    let local = mirror.local.to_string_lossy().into_owned();
    let url = mirror.remote.url("");
    let name = |p: &Path| -> std::path::PathBuf {
        match p.strip_prefix(&mirror.local) {
            Ok(rel) => mirror.remote.url(&rel.to_string_lossy()).into(),
            Err(_) => p.to_path_buf(),
        }
    };
    for (p, why) in v.damaged.iter_mut() {
        *p = name(p);
        *why = why.replace(&local, url.trim_end_matches('/'));
    }
    for p in v.unfinished.iter_mut().chain(v.absent_parts.iter_mut()) {
        *p = name(p);
    }
    Ok(v)
}

/// Why a store could not be verified at all (findings are in the [`Verification`]).
#[derive(Debug, thiserror::Error)]
pub enum VerifyStoreError {
    /// The store could not be read.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The local copy could not be read.
    #[error(transparent)]
    Table(#[from] TableError),
}
