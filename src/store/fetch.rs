//! Objects read whole into memory by URL: a manifest kept in a store, and the images, masks,
//! variances and weights its rows name (`measure --manifest s3://…`).

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

use object_store::ObjectStoreExt;
use object_store::path::Path as StorePath;
use url::Url;

use super::{Remote, StoreError, is_url};

/// Reads objects by URL, one client per store (scheme and bucket) shared by every thread of a
/// run. Requests are retried by `object_store`'s own policy (exponential back-off, up to 10
/// tries within 3 min) before an error reaches the caller.
#[derive(Default)]
pub struct Fetcher {
    rt: OnceLock<Result<tokio::runtime::Runtime, String>>,
    stores: Mutex<HashMap<String, Remote>>,
}

impl std::fmt::Debug for Fetcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Fetcher")
    }
}

impl Fetcher {
    /// A fetcher that has opened nothing yet (the runtime and the clients are made at the
    /// first request).
    pub fn new() -> Fetcher {
        Fetcher::default()
    }

    /// The whole object at `url` (`s3://bucket/key`). A missing object is a
    /// [`StoreError::Request`] whose [`StoreError::is_not_found`] holds.
    pub fn get(&self, url: &str) -> Result<Vec<u8>, StoreError> {
        let bad = |reason: String| StoreError::Url {
            url: url.to_string(),
            reason,
        };
        if !is_url(url) {
            return Err(bad("not a store URL".into()));
        }
        let parsed = Url::parse(url).map_err(|e| bad(e.to_string()))?;
        let key = StorePath::from_url_path(parsed.path()).map_err(|e| bad(e.to_string()))?;
        let root = parsed[..url::Position::BeforePath].to_string();
        let remote = self.store(&root)?;
        let rt = self
            .rt
            .get_or_init(|| {
                // Two workers drive the connections; the run's threads wait on their own
                // requests with `block_on`, so fetches overlap as measurements do.
                tokio::runtime::Builder::new_multi_thread()
                    .worker_threads(2)
                    .enable_all()
                    .build()
                    .map_err(|e| e.to_string())
            })
            .as_ref()
            .map_err(|e| bad(format!("cannot start the I/O runtime: {e}")))?;
        let fail = |source| StoreError::Request {
            url: url.to_string(),
            source,
        };
        rt.block_on(async {
            let got = remote.store.get(&key).await.map_err(fail)?;
            // `Vec::from` takes the buffer without copying when it is the only owner.
            got.bytes().await.map(Vec::from).map_err(fail)
        })
    }

    /// The store at `root` (`s3://bucket`), opened once.
    fn store(&self, root: &str) -> Result<Remote, StoreError> {
        let mut stores = self.stores.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(r) = stores.get(root) {
            return Ok(r.clone());
        }
        let r = Remote::open(root)?;
        stores.insert(root.to_string(), r.clone());
        Ok(r)
    }
}
