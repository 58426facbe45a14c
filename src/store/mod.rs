//! Where tables live: a local folder or a prefix of an object store (issue 15).
//!
//! Object stores are reached through the `object_store` crate, the one DataFusion reads
//! with, so a query over `s3://bucket/prefix` is planned and executed exactly as over a
//! folder. The store is configured the standard way for its kind: for S3 and S3-compatible
//! servers the AWS environment variables (`AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`,
//! `AWS_REGION`, `AWS_ENDPOINT` for a server other than Amazon's, `AWS_ALLOW_HTTP=true` for
//! one without TLS); every variable `object_store`'s builder knows is passed on. A default
//! build reads `s3://` only; `gs://` and `az://` need the `gcs` and `azure` features
//! (README, building).
//!
//! A store has no folders, only keys: a "folder" here is a key prefix ending in `/`, and
//! names starting with `.` or `_` are hidden, as for local folders.

mod fetch;

pub use fetch::Fetcher;

use std::path::PathBuf;
use std::sync::Arc;

use futures::TryStreamExt;
use object_store::path::Path as StorePath;
use object_store::{ObjectStore, ObjectStoreExt};
use url::Url;

/// Why a location cannot be opened or read.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The URL does not name a store binast can open.
    #[error("{url}: {reason}")]
    Url {
        /// The URL as given.
        url: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A local file of a transfer cannot be read or written.
    #[error("{path}: {source}")]
    Local {
        /// The local file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// A downloaded file could not be written.
    #[error(transparent)]
    Write(#[from] crate::table::TableError),
    /// The store refused or failed a request.
    #[error("{url}: {source}")]
    Request {
        /// The object or prefix concerned.
        url: String,
        /// The store's error.
        #[source]
        source: object_store::Error,
    },
}

impl StoreError {
    /// Whether the store answered that the object does not exist.
    pub fn is_not_found(&self) -> bool {
        matches!(
            self,
            StoreError::Request {
                source: object_store::Error::NotFound { .. },
                ..
            }
        )
    }
}

/// Whether `arg` is a store URL (`s3://…`, `gs://…`, `az://…`; not `file://`) rather than a
/// local path.
pub fn is_url(arg: &str) -> bool {
    arg.split_once("://")
        .is_some_and(|(scheme, _)| is_scheme(scheme))
}

/// Whether a file, folder or key segment is hidden from the tables: names starting with `.`
/// (temporaries of atomic writes) or `_` (a store's markers, e.g. `_SUCCESS`).
pub fn is_hidden(name: &str) -> bool {
    name.starts_with('.') || name.starts_with('_')
}

/// A data location: a local folder, or a prefix in an object store.
#[derive(Debug, Clone)]
pub enum Location {
    /// A folder on a file system.
    Local(PathBuf),
    /// A prefix of an object store.
    Remote(Remote),
}

impl Location {
    /// A local path, or an object store when `arg` has a URL scheme (`s3://bucket/prefix`).
    pub fn parse(arg: &str) -> Result<Location, StoreError> {
        if is_url(arg) {
            Ok(Location::Remote(Remote::open(arg)?))
        } else {
            Ok(Location::Local(PathBuf::from(arg)))
        }
    }

    /// The location as the user wrote it (a path, or the store's URL).
    pub fn display(&self) -> String {
        match self {
            Location::Local(p) => p.display().to_string(),
            Location::Remote(r) => r.url(""),
        }
    }
}

/// `file` is left to the local path: only schemes of stores reached over a network.
fn is_scheme(s: &str) -> bool {
    s.len() > 1 && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '+') && s != "file"
}

/// A prefix of an object store and the store itself.
#[derive(Clone)]
pub struct Remote {
    /// The store's root, as DataFusion registers it (scheme and bucket: `s3://bucket`).
    pub root: Url,
    /// The prefix inside the store (empty for the bucket's top), without a trailing `/`.
    pub prefix: StorePath,
    /// The store.
    pub store: Arc<dyn ObjectStore>,
}

impl std::fmt::Debug for Remote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Remote({})", self.url(""))
    }
}

/// The environment variables handed to the store's builder: those of the standard
/// configuration of S3, Google Cloud Storage and Azure (the builder ignores keys it does
/// not know).
const ENV_PREFIXES: [&str; 3] = ["AWS_", "GOOGLE_", "AZURE_"];

impl Remote {
    /// Opens the store of `url` (`s3://bucket[/prefix]`), configured from the environment.
    /// Nothing is requested yet: a wrong bucket or credential fails at the first read.
    pub fn open(url: &str) -> Result<Remote, StoreError> {
        let bad = |reason: String| StoreError::Url {
            url: url.to_string(),
            reason,
        };
        let parsed = Url::parse(url).map_err(|e| bad(e.to_string()))?;
        if parsed.host_str().is_none_or(str::is_empty) {
            return Err(bad("names no bucket".into()));
        }
        let options = std::env::vars()
            .filter(|(k, _)| ENV_PREFIXES.iter().any(|p| k.starts_with(p)))
            .map(|(k, v)| (k.to_ascii_lowercase(), v));
        let (store, prefix) = object_store::parse_url_opts(&parsed, options).map_err(|e| {
            bad(match e {
                object_store::Error::Generic { source, .. }
                    if source.to_string().contains("not enabled") =>
                {
                    format!(
                        "binast was built without this kind of store ({source}); a default build reads s3:// (README, building)"
                    )
                }
                e => e.to_string(),
            })
        })?;
        let root =
            Url::parse(&parsed[..url::Position::BeforePath]).map_err(|e| bad(e.to_string()))?;
        Ok(Remote {
            root,
            prefix,
            store: Arc::from(store),
        })
    }

    /// The key of `rel` (a `/`-separated path below the prefix; empty: the prefix itself).
    pub fn key(&self, rel: &str) -> StorePath {
        let mut parts: Vec<object_store::path::PathPart> = self.prefix.parts().collect();
        parts.extend(
            rel.split('/')
                .filter(|s| !s.is_empty())
                .map(object_store::path::PathPart::from),
        );
        StorePath::from_iter(parts)
    }

    /// The URL of `rel` below the prefix, as DataFusion's listing tables take it.
    pub fn url(&self, rel: &str) -> String {
        let key = self.key(rel);
        let root = self.root.as_str().trim_end_matches('/');
        if key.as_ref().is_empty() {
            format!("{root}/")
        } else {
            format!("{root}/{key}")
        }
    }

    fn fail(&self, rel: &str) -> impl Fn(object_store::Error) -> StoreError + 'static {
        let url = self.url(rel);
        move |source| StoreError::Request {
            url: url.clone(),
            source,
        }
    }

    /// The visible sub-folders and objects directly below `rel`: their names, sorted.
    pub async fn list_dir(&self, rel: &str) -> Result<(Vec<String>, Vec<String>), StoreError> {
        let key = self.key(rel);
        let at = (!key.as_ref().is_empty()).then_some(&key);
        let listed = self
            .store
            .list_with_delimiter(at)
            .await
            .map_err(self.fail(rel))?;
        let visible = |p: &StorePath| p.filename().filter(|n| !is_hidden(n)).map(str::to_string);
        let mut dirs: Vec<String> = listed.common_prefixes.iter().filter_map(visible).collect();
        let mut files: Vec<String> = listed
            .objects
            .iter()
            .filter_map(|o| visible(&o.location))
            .collect();
        dirs.sort();
        files.sort();
        Ok((dirs, files))
    }

    /// The visible objects below `rel` (at any depth) whose names end with `suffix`, as
    /// the store lists them (in no promised order).
    fn with_suffix<'a>(
        &self,
        rel: &str,
        suffix: &'a str,
    ) -> impl futures::Stream<Item = Result<StorePath, StoreError>> + 'a {
        let key = self.key(rel);
        let depth = key.parts().count();
        let fail = self.fail(rel);
        self.store
            .list(Some(&key))
            .map_ok(|o| o.location)
            .try_filter(move |p| {
                let hidden = p.parts().skip(depth).any(|s| is_hidden(s.as_ref()));
                std::future::ready(!hidden && p.as_ref().ends_with(suffix))
            })
            .map_err(fail)
    }

    /// Whether some visible object below `rel` (at any depth) has a name ending with
    /// `suffix`; the listing stops at the first.
    pub async fn has_suffix(&self, rel: &str, suffix: &str) -> Result<bool, StoreError> {
        let mut found = std::pin::pin!(self.with_suffix(rel, suffix));
        Ok(found.try_next().await?.is_some())
    }

    /// The first visible object below `rel` (at any depth, in key order) whose name ends
    /// with `suffix`: its path relative to the prefix.
    pub async fn first_with_suffix(
        &self,
        rel: &str,
        suffix: &str,
    ) -> Result<Option<String>, StoreError> {
        let found: Vec<StorePath> = self.with_suffix(rel, suffix).try_collect().await?;
        let skip = self.prefix.parts().count();
        Ok(found.into_iter().min().map(|p| {
            p.parts()
                .skip(skip)
                .map(|s| s.as_ref().to_string())
                .collect::<Vec<_>>()
                .join("/")
        }))
    }
}

/// The visible objects below `rel` of `r` (a folder when `rel` is empty or ends with `/`,
/// else the one object `rel`): (path relative to the prefix, size in bytes), in name order.
pub async fn list_files(r: &Remote, rel: &str) -> Result<Vec<(String, u64)>, StoreError> {
    let key = r.key(rel);
    if !rel.is_empty() && !rel.ends_with('/') {
        return match r.store.head(&key).await {
            Ok(meta) => Ok(vec![(rel.to_string(), meta.size)]),
            Err(object_store::Error::NotFound { .. }) => Ok(vec![]),
            Err(e) => Err(r.fail(rel)(e)),
        };
    }
    let skip = r.prefix.parts().count();
    let mut out: Vec<(String, u64)> = r
        .store
        .list(Some(&key))
        .map_ok(|o| {
            let parts: Vec<String> = o
                .location
                .parts()
                .skip(skip)
                .map(|s| s.as_ref().to_string())
                .collect();
            (parts, o.size)
        })
        .try_filter_map(|(parts, size)| {
            let hidden = parts.iter().any(|s| is_hidden(s));
            std::future::ready(Ok((!hidden).then(|| (parts.join("/"), size))))
        })
        .try_collect()
        .await
        .map_err(r.fail(rel))?;
    out.sort();
    Ok(out)
}

/// A local folder kept in step with a store's prefix, file by file: the staging folder of
/// a run that writes to a store. Objects appear whole or not at all (one `PUT` each), so a
/// file the store lists is a complete copy; local files are written to a temporary name and
/// renamed (`table::write_file_atomic`), as every output of binast is.
pub struct Mirror {
    /// The store's prefix.
    pub remote: Remote,
    /// The local folder.
    pub local: PathBuf,
    rt: tokio::runtime::Runtime,
}

impl Mirror {
    /// A mirror of `remote` in `local` (created when missing).
    pub fn new(remote: Remote, local: PathBuf) -> Result<Mirror, StoreError> {
        std::fs::create_dir_all(&local).map_err(|source| StoreError::Local {
            path: local.clone(),
            source,
        })?;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|source| StoreError::Local {
                path: local.clone(),
                source,
            })?;
        Ok(Mirror { remote, local, rt })
    }

    /// Downloads the objects below each of `prefixes` that are missing locally or of
    /// another size; returns how many.
    pub fn pull(&self, prefixes: &[String]) -> Result<usize, StoreError> {
        self.rt.block_on(async {
            let mut n = 0;
            for p in prefixes {
                for (rel, size) in list_files(&self.remote, p).await? {
                    let path = self.local.join(&rel);
                    if std::fs::metadata(&path).is_ok_and(|m| m.len() == size) {
                        continue;
                    }
                    let bytes = self
                        .remote
                        .store
                        .get(&self.remote.key(&rel))
                        .await
                        .map_err(self.remote.fail(&rel))?
                        .bytes()
                        .await
                        .map_err(self.remote.fail(&rel))?;
                    write_local(&path, &bytes)?;
                    n += 1;
                }
            }
            Ok(n)
        })
    }

    /// For each object below `prefixes` missing locally or of another size, only its
    /// Parquet footer: a sparse local file of the object's size holding the object's last
    /// bytes — the footer and the 8-byte tail that gives its length and the `PAR1` magic —
    /// and nothing of its data pages, which stay on the store. What reads a file's schema
    /// alone (`table::check_parquet`) reads such a copy as it reads the object; what reads
    /// its rows must not be given one, so this is for a private folder only (`binast
    /// verify`'s). An object that is not Parquet keeps whatever tail it has, and fails the
    /// same check. `guess`: bytes asked for first from each object's end (a second request
    /// fetches exactly the footer when they do not hold it; [`FOOTER_GUESS`] serves
    /// binast's parts in one). Returns (files written, bytes fetched).
    pub fn pull_footers(
        &self,
        prefixes: &[String],
        guess: u64,
    ) -> Result<(usize, u64), StoreError> {
        self.rt.block_on(async {
            let (mut files, mut fetched) = (0, 0u64);
            for p in prefixes {
                for (rel, size) in list_files(&self.remote, p).await? {
                    let path = self.local.join(&rel);
                    if std::fs::metadata(&path).is_ok_and(|m| m.len() == size) {
                        continue;
                    }
                    let (tail, bytes) = self.object_tail(&rel, size, guess).await?;
                    fetched += bytes;
                    write_sparse_tail(&path, size, &tail)?;
                    files += 1;
                }
            }
            Ok((files, fetched))
        })
    }

    /// The last bytes of object `rel` (`size` bytes long) that hold its Parquet footer:
    /// `guess` bytes first (at least the 8-byte tail), then exactly the footer where they
    /// were short. The whole object when it is shorter than that. Also the bytes fetched
    /// by both requests.
    async fn object_tail(
        &self,
        rel: &str,
        size: u64,
        guess: u64,
    ) -> Result<(Vec<u8>, u64), StoreError> {
        if size == 0 {
            // Nothing to ask for (an empty range is no request S3 answers); an empty file
            // fails the part check as the object would.
            return Ok((Vec::new(), 0));
        }
        let key = self.remote.key(rel);
        let get = |from: u64| {
            let (store, key) = (&self.remote.store, &key);
            async move { store.get_range(key, from..size).await }
        };
        let from = size.saturating_sub(guess.max(8));
        let guess = get(from).await.map_err(self.remote.fail(rel))?;
        let n = guess.len();
        if n < 8 || &guess[n - 4..] != b"PAR1" {
            return Ok((guess.to_vec(), n as u64));
        }
        let footer = u32::from_le_bytes([guess[n - 8], guess[n - 7], guess[n - 6], guess[n - 5]]);
        let need = u64::from(footer) + 8;
        if need <= n as u64 || need > size {
            return Ok((guess.to_vec(), n as u64));
        }
        let whole = get(size - need).await.map_err(self.remote.fail(rel))?;
        Ok((whole.to_vec(), n as u64 + need))
    }

    /// Uploads the visible local files below each of `prefixes` that the store lacks or
    /// holds at another size, in the order `order` gives (stable on names); returns how
    /// many.
    pub fn push(
        &self,
        prefixes: &[String],
        order: impl Fn(&str) -> usize,
    ) -> Result<usize, StoreError> {
        self.rt.block_on(async {
            let mut stored = std::collections::BTreeMap::new();
            for p in prefixes {
                stored.extend(list_files(&self.remote, p).await?);
            }
            let mut todo: Vec<String> = Vec::new();
            for p in prefixes {
                for rel in local_files(&self.local, p) {
                    let size = std::fs::metadata(self.local.join(&rel))
                        .map(|m| m.len())
                        .ok();
                    if stored.get(&rel).copied() != size {
                        todo.push(rel);
                    }
                }
            }
            todo.sort_by(|a, b| order(a).cmp(&order(b)).then(a.cmp(b)));
            self.put_all(&todo).await?;
            Ok(todo.len())
        })
    }

    /// Uploads the local files `rels`, in that order, whatever the store holds.
    pub fn put(&self, rels: &[String]) -> Result<(), StoreError> {
        self.rt.block_on(self.put_all(rels))
    }

    async fn put_all(&self, rels: &[String]) -> Result<(), StoreError> {
        for rel in rels {
            let path = self.local.join(rel);
            let bytes = std::fs::read(&path).map_err(|source| StoreError::Local {
                path: path.clone(),
                source,
            })?;
            self.remote
                .store
                .put(&self.remote.key(rel), bytes.into())
                .await
                .map_err(self.remote.fail(rel))?;
        }
        Ok(())
    }
}

/// The visible files below `rel` of a local folder, relative to it with `/`, sorted.
fn local_files(root: &std::path::Path, rel: &str) -> Vec<String> {
    let start = root.join(rel);
    let mut out = Vec::new();
    if start.is_file() {
        out.push(rel.to_string());
        return out;
    }
    let mut stack = vec![start];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if is_hidden(&name) {
                continue;
            }
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if let Ok(r) = p.strip_prefix(root) {
                out.push(r.to_string_lossy().replace('\\', "/"));
            }
        }
    }
    out.sort();
    out
}

/// Writes `bytes` to `path` atomically (`table::write_file_atomic`), creating its folder.
/// Bytes from an object's end fetched first for its Parquet footer (binast's footers are a
/// few KiB: schema, units and row-group statistics).
pub const FOOTER_GUESS: u64 = 64 * 1024;

/// A file of `size` bytes whose last `tail.len()` bytes are `tail` and the rest a hole (no
/// disk blocks), for [`Mirror::pull_footers`]. Written in place: the folder is private.
fn write_sparse_tail(path: &std::path::Path, size: u64, tail: &[u8]) -> Result<(), StoreError> {
    use std::io::{Seek, SeekFrom, Write};
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let local = |source| StoreError::Local {
        path: path.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(local)?;
    let mut f = std::fs::File::create(path).map_err(local)?;
    f.set_len(size).map_err(local)?;
    f.seek(SeekFrom::Start(size - tail.len() as u64))
        .map_err(local)?;
    f.write_all(tail).map_err(local)
}

fn write_local(path: &std::path::Path, bytes: &[u8]) -> Result<(), StoreError> {
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    std::fs::create_dir_all(dir).map_err(|source| StoreError::Local {
        path: dir.to_path_buf(),
        source,
    })?;
    Ok(crate::table::write_file_atomic(path, bytes)?)
}

#[cfg(test)]
mod tests {
    use crate::store::Location;

    #[test]
    fn paths_and_urls_are_told_apart() {
        assert!(matches!(
            Location::parse("data/run1"),
            Ok(Location::Local(_))
        ));
        assert!(matches!(Location::parse("/abs/x"), Ok(Location::Local(_))));
        assert!(matches!(
            Location::parse("file:///x"),
            Ok(Location::Local(_))
        ));
        let Ok(Location::Remote(r)) = Location::parse("s3://bucket/survey/run1/") else {
            panic!("an s3 URL is a store");
        };
        assert_eq!(r.root.as_str(), "s3://bucket");
        assert_eq!(r.prefix.as_ref(), "survey/run1");
        assert_eq!(r.url(""), "s3://bucket/survey/run1");
        assert_eq!(r.url("images/"), "s3://bucket/survey/run1/images");
        assert_eq!(
            r.key("images/shard=0/p.parquet").as_ref(),
            "survey/run1/images/shard=0/p.parquet"
        );
        let Ok(Location::Remote(top)) = Location::parse("s3://bucket") else {
            panic!("a bucket alone is a store");
        };
        assert_eq!(top.url(""), "s3://bucket/");
        assert_eq!(top.url("runs"), "s3://bucket/runs");
    }

    #[test]
    fn stores_that_cannot_be_opened_say_why() {
        let e = Location::parse("s3:///nobucket").unwrap_err().to_string();
        assert!(e.contains("names no bucket"), "{e}");
        let e = Location::parse("gs://bucket/x").unwrap_err().to_string();
        assert!(
            e.contains("gs://bucket/x") && e.contains("built without"),
            "{e}"
        );
    }
}
