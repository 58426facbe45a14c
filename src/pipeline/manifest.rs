//! The manifest: one row per image (CSV with a header line, or Parquet), naming the file, the
//! target and its ephemeris at mid-exposure. Rows that fail validation are kept as
//! [`RowError`]s (line, column, reason) so that every row still becomes one `images` row.

// A row error is data (it becomes an `images` row), built once per bad row: its size does not
// matter, and boxing it would only add noise.
#![allow(clippy::result_large_err)]

use crate::core::angle::wrap_degrees;
use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};

use datafusion::arrow::array::{Array, StringArray};
use datafusion::arrow::compute::cast;
use datafusion::arrow::datatypes::DataType;

use std::sync::Arc;

use crate::fits::{FitsError, FitsImage, HduSelector, read_image, read_image_bytes};
use crate::store::{Fetcher, is_url};
use crate::table::read_parquet_bytes;

/// Columns every manifest must have.
pub const REQUIRED: &[&str] = &[
    "image_path",
    "target_id",
    "ra_deg",
    "dec_deg",
    "dra_cosdec_arcsec_per_hr",
    "ddec_arcsec_per_hr",
];

/// Optional columns.
pub const OPTIONAL: &[&str] = &[
    "image_id",
    "vmag",
    "mjd",
    "exptime_s",
    "filter",
    "hdu",
    "mask_path",
    "variance_path",
    "weight_path",
];

/// One valid manifest row.
#[derive(Debug, Clone, PartialEq)]
pub struct ManifestRow {
    /// 0-based data row.
    pub row: usize,
    /// Where it is in the file (`line 7` for CSV, `row 5` for Parquet).
    pub location: String,
    /// Image identifier: `image_id`, else `image_path` (with `#hdu` when one is given).
    pub image_id: String,
    /// Image path as written.
    pub image_path: String,
    /// Target identifier.
    pub target_id: String,
    /// Target RA at mid-exposure, deg.
    pub ra_deg: f64,
    /// Target Dec at mid-exposure, deg.
    pub dec_deg: f64,
    /// dRA·cos δ, arcsec/h.
    pub dra_cosdec_arcsec_per_hr: f64,
    /// dDec/dt, arcsec/h.
    pub ddec_arcsec_per_hr: f64,
    /// Target V magnitude.
    pub vmag: Option<f64>,
    /// MJD at exposure start (overrides MJD-OBS).
    pub mjd: Option<f64>,
    /// Exposure time, s (overrides EXPTIME).
    pub exptime_s: Option<f64>,
    /// Filter (overrides the header).
    pub filter: Option<String>,
    /// HDU of the image.
    pub hdu: HduSelector,
    /// Mask image path.
    pub mask_path: Option<String>,
    /// Variance image path.
    pub variance_path: Option<String>,
    /// Weight (inverse-variance) image path.
    pub weight_path: Option<String>,
}

/// A manifest row that failed validation.
#[derive(Debug, Clone, PartialEq)]
pub struct RowError {
    /// 0-based data row.
    pub row: usize,
    /// Where it is in the file.
    pub location: String,
    /// The column at fault (empty for a structural error).
    pub column: String,
    /// What is wrong.
    pub reason: String,
    /// The row's image path and target, where readable (for the `images` row).
    pub image_path: Option<String>,
    /// Target identifier, where readable.
    pub target_id: Option<String>,
    /// Image identifier, where readable.
    pub image_id: String,
}

impl std::fmt::Display for RowError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.column.is_empty() {
            write!(f, "{}: {}", self.location, self.reason)
        } else {
            write!(
                f,
                "{}, column {}: {}",
                self.location, self.column, self.reason
            )
        }
    }
}

/// Why a manifest cannot be read at all.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file cannot be opened or is not CSV/Parquet.
    #[error("{path}: {reason}")]
    Unreadable {
        /// The manifest.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// Required columns are absent.
    #[error("{path}: missing column(s) {missing} (required: {required})")]
    MissingColumns {
        /// The manifest.
        path: PathBuf,
        /// The absent columns.
        missing: String,
        /// All required columns.
        required: String,
    },
}

/// A parsed manifest.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// The manifest file (for one kept in a store, its URL).
    pub path: PathBuf,
    /// Where relative paths are resolved.
    pub base: Base,
    /// One entry per data row, in order.
    pub rows: Vec<Result<ManifestRow, RowError>>,
    /// Columns present that binast does not use (reported, not an error).
    pub unknown_columns: Vec<String>,
    /// FNV-1a hash of the file's bytes (the run record notices a changed manifest by it;
    /// not a security measure).
    pub fnv1a: u64,
    /// Reads the files the rows name that live in a store.
    fetcher: Arc<Fetcher>,
}

/// Where a manifest's relative paths are resolved: the folder holding it, or the prefix of
/// the store object it was read from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Base {
    /// A local folder.
    Folder(PathBuf),
    /// A store prefix, as a URL ending in `/` (`s3://bucket/survey/`).
    Store(String),
}

/// A file a manifest row names, resolved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FileRef {
    /// A local file.
    Local(PathBuf),
    /// An object in a store, by URL, read whole into memory.
    Remote(String),
}

impl FileRef {
    /// The file as errors and tables name it (a path, or the object's URL).
    pub fn name(&self) -> PathBuf {
        match self {
            FileRef::Local(p) => p.clone(),
            FileRef::Remote(u) => PathBuf::from(u),
        }
    }
}

impl Manifest {
    /// Reads a manifest from a local path or a store URL (`s3://bucket/survey/manifest.csv`),
    /// CSV or Parquet by [`Manifest::read`]'s rule. The rows of one kept in a store resolve
    /// against its prefix and are read from the store.
    pub fn open(arg: &str) -> Result<Manifest, ManifestError> {
        if !is_url(arg) {
            return Manifest::read(Path::new(arg));
        }
        let fetcher = Arc::new(Fetcher::new());
        let bytes = fetcher.get(arg).map_err(|e| ManifestError::Unreadable {
            path: PathBuf::from(arg),
            reason: if e.is_not_found() {
                "no such object in the store".into()
            } else {
                e.to_string()
            },
        })?;
        let dir = arg.rsplit_once('/').map_or(arg, |(d, _)| d);
        let base = Base::Store(format!("{dir}/"));
        Manifest::from_bytes(Path::new(arg), bytes, base, fetcher)
    }

    /// Reads a CSV (any extension but `.parquet`/`.pq`) or Parquet manifest.
    pub fn read(path: &Path) -> Result<Manifest, ManifestError> {
        let bytes = std::fs::read(path).map_err(|e| ManifestError::Unreadable {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Manifest::from_bytes(path, bytes, Base::Folder(folder_of(path)), Arc::default())
    }

    /// Parses CSV manifest text from `data`; `path` names it in errors and its folder
    /// resolves relative image paths (the file itself is not read).
    pub fn from_csv(path: &Path, mut data: impl std::io::Read) -> Result<Manifest, ManifestError> {
        let mut bytes = Vec::new();
        data.read_to_end(&mut bytes)
            .map_err(|e| ManifestError::Unreadable {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
        let (header, records) = read_csv_cells(path, bytes.as_slice())?;
        let base = Base::Folder(folder_of(path));
        Manifest::from_cells(path, header, records, base, fnv1a(&bytes), Arc::default())
    }

    /// A manifest from its file's bytes: Parquet when `path` ends in `.parquet`/`.pq`,
    /// else CSV.
    fn from_bytes(
        path: &Path,
        bytes: Vec<u8>,
        base: Base,
        fetcher: Arc<Fetcher>,
    ) -> Result<Manifest, ManifestError> {
        let hash = fnv1a(&bytes);
        let lower = path.to_string_lossy().to_ascii_lowercase();
        let (header, records) = if lower.ends_with(".parquet") || lower.ends_with(".pq") {
            read_parquet_cells(path, bytes)?
        } else {
            read_csv_cells(path, bytes.as_slice())?
        };
        Manifest::from_cells(path, header, records, base, hash, fetcher)
    }

    fn from_cells(
        path: &Path,
        header: Vec<String>,
        records: Vec<Record>,
        base: Base,
        fnv1a: u64,
        fetcher: Arc<Fetcher>,
    ) -> Result<Manifest, ManifestError> {
        let index: HashMap<&str, usize> = header
            .iter()
            .enumerate()
            .map(|(i, h)| (h.as_str(), i))
            .collect();
        let missing: Vec<&str> = REQUIRED
            .iter()
            .copied()
            .filter(|c| !index.contains_key(c))
            .collect();
        if !missing.is_empty() {
            return Err(ManifestError::MissingColumns {
                path: path.to_path_buf(),
                missing: missing.join(", "),
                required: REQUIRED.join(", "),
            });
        }
        let unknown_columns = header
            .iter()
            .filter(|h| !REQUIRED.contains(&h.as_str()) && !OPTIONAL.contains(&h.as_str()))
            .cloned()
            .collect();
        // Image ids are claimed in file order by every row, valid or not, so the `images`
        // table has one row per id: a later row with a claimed id is a duplicate, and a row
        // error whose id is taken gets a suffix.
        let mut seen: HashMap<String, usize> = HashMap::new();
        let rows = records
            .into_iter()
            .enumerate()
            .map(|(row, rec)| {
                let mut r = parse_row(row, rec, &index);
                let id = match &r {
                    Ok(m) => m.image_id.clone(),
                    Err(e) => e.image_id.clone(),
                };
                if let Some(&first) = seen.get(&id) {
                    let mut e = match r {
                        Ok(m) => RowError {
                            row,
                            location: m.location.clone(),
                            column: "image_id".into(),
                            reason: format!("duplicate image `{id}` (first at data row {first})"),
                            image_path: Some(m.image_path.clone()),
                            target_id: Some(m.target_id.clone()),
                            image_id: id.clone(),
                        },
                        Err(e) => e,
                    };
                    let mut k = 0;
                    while seen.contains_key(&e.image_id) {
                        e.image_id = match k {
                            0 => format!("{id}#row{row}"),
                            _ => format!("{id}#row{row}.{k}"),
                        };
                        k += 1;
                    }
                    r = Err(e);
                }
                let claimed = match &r {
                    Ok(m) => m.image_id.clone(),
                    Err(e) => e.image_id.clone(),
                };
                seen.insert(claimed, row);
                r
            })
            .collect();
        Ok(Manifest {
            path: path.to_path_buf(),
            base,
            rows,
            unknown_columns,
            fnv1a,
            fetcher,
        })
    }

    /// Resolves a path of the manifest against its folder (or store prefix). Absolute paths,
    /// store URLs and paths that climb out of the folder (`..`) are refused unless
    /// `allow_outside`; a manifest in a store may name objects below its own prefix by URL.
    pub fn resolve(&self, p: &str, allow_outside: bool) -> Result<FileRef, PathRefused> {
        match &self.base {
            Base::Store(prefix) if p.starts_with(prefix.as_str()) => {
                Ok(FileRef::Remote(p.to_string()))
            }
            _ if is_url(p) => {
                if allow_outside {
                    Ok(FileRef::Remote(p.to_string()))
                } else {
                    Err(PathRefused::Absolute(p.to_string()))
                }
            }
            Base::Folder(dir) => resolve_under(dir, p, allow_outside).map(FileRef::Local),
            Base::Store(_) if Path::new(p).is_absolute() => {
                resolve_under(Path::new("/"), p, allow_outside).map(FileRef::Local)
            }
            Base::Store(prefix) => join_key(prefix, p, allow_outside).map(FileRef::Remote),
        }
    }

    /// Reads the image HDU `hdu` of a resolved file: from disk, or fetched from its store
    /// into memory (a missing object is [`FitsError::Missing`], a failed request
    /// [`FitsError::Unreadable`] with the store's reason).
    pub fn read_fits(
        &self,
        file: &FileRef,
        hdu: &HduSelector,
        max_pixels: usize,
    ) -> Result<FitsImage, FitsError> {
        match file {
            FileRef::Local(p) => read_image(p, hdu, max_pixels),
            FileRef::Remote(url) => {
                let path = PathBuf::from(url);
                match self.fetcher.get(url) {
                    Ok(bytes) => read_image_bytes(&path, bytes, hdu, max_pixels),
                    Err(e) if e.is_not_found() => Err(FitsError::Missing { path }),
                    Err(e) => Err(FitsError::Unreadable {
                        path,
                        reason: format!("store request failed: {e}"),
                    }),
                }
            }
        }
    }
}

/// The folder a manifest file's relative paths resolve against.
fn folder_of(path: &Path) -> PathBuf {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf()
}

/// FNV-1a of a file's bytes.
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// The URL of the relative path `p` below the store prefix `prefix` (a URL ending in `/`),
/// `.` and `..` segments applied; climbing above the prefix is refused unless
/// `allow_outside` (and never goes above the bucket).
fn join_key(prefix: &str, p: &str, allow_outside: bool) -> Result<String, PathRefused> {
    let (scheme, rest) = prefix.split_once("://").unwrap_or(("", prefix));
    let mut parts: Vec<&str> = rest.split('/').filter(|s| !s.is_empty()).collect();
    let floor = parts.len();
    for seg in p.split('/') {
        match seg {
            "" | "." => {}
            ".." => {
                if parts.len() <= floor && !allow_outside {
                    return Err(PathRefused::LeavesFolder(p.to_string()));
                }
                if parts.len() > 1 {
                    parts.pop();
                }
            }
            s => parts.push(s),
        }
    }
    Ok(format!("{scheme}://{}", parts.join("/")))
}

/// A manifest path outside the manifest's folder, refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PathRefused {
    /// An absolute path.
    #[error(
        "`{0}` is absolute; paths must lie under the manifest's folder (--allow-outside-paths to permit)"
    )]
    Absolute(String),
    /// A relative path that climbs out with `..`.
    #[error("`{0}` leaves the manifest's folder (--allow-outside-paths to permit)")]
    LeavesFolder(String),
}

/// See [`Manifest::resolve`].
pub fn resolve_under(dir: &Path, p: &str, allow_outside: bool) -> Result<PathBuf, PathRefused> {
    let path = Path::new(p);
    if path.is_absolute() {
        return if allow_outside {
            Ok(path.to_path_buf())
        } else {
            Err(PathRefused::Absolute(p.to_string()))
        };
    }
    let mut depth: i64 = 0;
    for c in path.components() {
        match c {
            Component::ParentDir => depth -= 1,
            Component::Normal(_) => depth += 1,
            _ => {}
        }
        if depth < 0 && !allow_outside {
            return Err(PathRefused::LeavesFolder(p.to_string()));
        }
    }
    Ok(dir.join(path))
}

/// A data row as (location, cells) — cells `None` where empty or null.
type Record = (String, Result<Vec<Option<String>>, String>);

fn read_csv_cells(
    path: &Path,
    data: impl std::io::Read,
) -> Result<(Vec<String>, Vec<Record>), ManifestError> {
    let unreadable = |reason: String| ManifestError::Unreadable {
        path: path.to_path_buf(),
        reason,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(data);
    let header: Vec<String> = rdr
        .headers()
        .map_err(|e| unreadable(e.to_string()))?
        .iter()
        .map(|h| h.trim().to_ascii_lowercase())
        .collect();
    if header.iter().all(|h| h.is_empty()) {
        return Err(unreadable("empty file: no header line".into()));
    }
    let mut out = Vec::new();
    for rec in rdr.records() {
        match rec {
            Ok(r) => {
                let line = r.position().map_or(0, |p| p.line());
                let loc = format!("line {line}");
                if r.len() != header.len() {
                    out.push((
                        loc,
                        Err(format!(
                            "{} field(s), the header has {}",
                            r.len(),
                            header.len()
                        )),
                    ));
                } else {
                    out.push((
                        loc,
                        Ok(r.iter()
                            .map(|c| (!c.is_empty()).then(|| c.to_string()))
                            .collect()),
                    ));
                }
            }
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                out.push((format!("line {line}"), Err(e.to_string())));
                if !matches!(
                    e.kind(),
                    csv::ErrorKind::Utf8 { .. } | csv::ErrorKind::UnequalLengths { .. }
                ) {
                    break;
                }
            }
        }
    }
    Ok((header, out))
}

fn read_parquet_cells(
    path: &Path,
    bytes: Vec<u8>,
) -> Result<(Vec<String>, Vec<Record>), ManifestError> {
    let unreadable = |reason: String| ManifestError::Unreadable {
        path: path.to_path_buf(),
        reason,
    };
    let (schema, batches) =
        read_parquet_bytes(path, bytes.into()).map_err(|e| unreadable(e.to_string()))?;
    let header: Vec<String> = schema
        .fields()
        .iter()
        .map(|f| f.name().to_ascii_lowercase())
        .collect();
    let mut out = Vec::new();
    for b in &batches {
        let cols: Vec<StringArray> = b
            .columns()
            .iter()
            .map(|c| {
                cast(c, &DataType::Utf8)
                    .map_err(|e| unreadable(e.to_string()))
                    .map(|a| {
                        a.as_any()
                            .downcast_ref::<StringArray>()
                            .cloned()
                            .unwrap_or_else(|| StringArray::from(vec![None::<&str>; a.len()]))
                    })
            })
            .collect::<Result<_, _>>()?;
        for i in 0..b.num_rows() {
            let loc = format!("row {}", out.len());
            let cells = cols
                .iter()
                .map(|c| {
                    (c.is_valid(i) && !c.value(i).trim().is_empty())
                        .then(|| c.value(i).trim().to_string())
                })
                .collect();
            out.push((loc, Ok(cells)));
        }
    }
    Ok((header, out))
}

fn parse_row(
    row: usize,
    rec: Record,
    index: &HashMap<&str, usize>,
) -> Result<ManifestRow, RowError> {
    let (location, cells) = rec;
    let cells = match cells {
        Ok(c) => c,
        Err(reason) => {
            return Err(RowError {
                row,
                location,
                column: String::new(),
                reason,
                image_path: None,
                target_id: None,
                image_id: format!("row{row}"),
            });
        }
    };
    let get = |c: &str| index.get(c).and_then(|&i| cells.get(i).cloned().flatten());
    let image_path = get("image_path");
    let target_id = get("target_id");
    let hdu = get("hdu");
    let image_id = get("image_id").unwrap_or_else(|| match (&image_path, &hdu) {
        (Some(p), Some(h)) => format!("{p}#{h}"),
        (Some(p), None) => p.clone(),
        _ => format!("row{row}"),
    });
    let err = |column: &str, reason: String| RowError {
        row,
        location: location.clone(),
        column: column.to_string(),
        reason,
        image_path: image_path.clone(),
        target_id: target_id.clone(),
        image_id: image_id.clone(),
    };
    let text = |c: &str| get(c).ok_or_else(|| err(c, "empty".into()));
    let real = |c: &str,
                required: bool,
                check: fn(f64) -> bool,
                domain: &str|
     -> Result<Option<f64>, RowError> {
        match get(c) {
            None if required => Err(err(c, "empty".into())),
            None => Ok(None),
            Some(t) => match t.parse::<f64>() {
                Ok(v) if v.is_finite() && check(v) => Ok(Some(v)),
                Ok(v) => Err(err(c, format!("{v} is outside {domain}"))),
                Err(_) => Err(err(c, format!("`{t}` is not a number"))),
            },
        }
    };
    let any = |_: f64| true;
    let image_path = text("image_path")?;
    let target_id = text("target_id")?;
    let ra = real(
        "ra_deg",
        true,
        |v| (-360.0..=360.0).contains(&v),
        "[−360, 360]",
    )?
    .unwrap_or_default();
    let dec = real(
        "dec_deg",
        true,
        |v| (-90.0..=90.0).contains(&v),
        "[−90, 90]",
    )?
    .unwrap_or_default();
    let dra = real("dra_cosdec_arcsec_per_hr", true, any, "finite numbers")?.unwrap_or_default();
    let ddec = real("ddec_arcsec_per_hr", true, any, "finite numbers")?.unwrap_or_default();
    Ok(ManifestRow {
        row,
        location: location.clone(),
        image_id: image_id.clone(),
        image_path,
        target_id,
        ra_deg: wrap_degrees(ra),
        dec_deg: dec,
        dra_cosdec_arcsec_per_hr: dra,
        ddec_arcsec_per_hr: ddec,
        vmag: real("vmag", false, |v| (-30.0..=40.0).contains(&v), "[−30, 40]")?,
        mjd: real("mjd", false, any, "finite numbers")?,
        exptime_s: real("exptime_s", false, |v| v > 0.0, "(0, ∞)")?,
        filter: get("filter"),
        hdu: hdu.as_deref().map_or(HduSelector::Auto, HduSelector::parse),
        mask_path: get("mask_path"),
        variance_path: get("variance_path"),
        weight_path: get("weight_path"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("binast-manifest-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("manifest.csv");
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn rows_and_errors_keep_their_lines() {
        let p = write(
            "a",
            "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,vmag,hdu\n\
             a.fits,1,10,20,30,-5,15.2,\n\
             b.fits,1,10,abc,30,-5,,\n\
             c.fits,1,10,20,30\n\
             a.fits,2,10,20,30,-5,,\n\
             d.fits,1,10,20,30,-5,,N2\n",
        );
        let m = Manifest::read(&p).unwrap();
        assert_eq!(m.rows.len(), 5);
        let r0 = m.rows[0].as_ref().unwrap();
        assert_eq!((r0.vmag, r0.hdu.clone()), (Some(15.2), HduSelector::Auto));
        let e1 = m.rows[1].as_ref().unwrap_err();
        assert_eq!(
            (e1.location.as_str(), e1.column.as_str()),
            ("line 3", "dec_deg")
        );
        assert!(e1.reason.contains("abc"));
        let e2 = m.rows[2].as_ref().unwrap_err();
        assert!(e2.reason.contains("field"), "{e2}");
        assert!(m.rows[3].as_ref().unwrap_err().reason.contains("duplicate"));
        let r4 = m.rows[4].as_ref().unwrap();
        assert_eq!(
            (r4.image_id.as_str(), r4.hdu.clone()),
            ("d.fits#N2", HduSelector::Name("N2".into()))
        );
    }

    #[test]
    fn missing_columns_are_named() {
        let p = write("b", "image_path,ra_deg\nx.fits,1\n");
        let e = Manifest::read(&p).unwrap_err().to_string();
        assert!(e.contains("target_id") && e.contains("dec_deg"), "{e}");
    }

    #[test]
    fn paths_stay_under_the_folder() {
        let d = Path::new("/data/run");
        assert_eq!(
            resolve_under(d, "a/b.fits", false).unwrap(),
            d.join("a/b.fits")
        );
        assert!(resolve_under(d, "a/../../x.fits", false).is_err());
        assert!(resolve_under(d, "/etc/passwd", false).is_err());
        assert!(resolve_under(d, "../x.fits", true).is_ok());
        assert!(resolve_under(d, "a/../b.fits", false).is_ok());
    }

    /// A manifest in a store resolves its rows below its own prefix (`.` and `..` applied,
    /// never above the prefix without `allow_outside`, never above the bucket), takes URLs
    /// below that prefix as they are, and refuses other URLs and local absolute paths unless
    /// `allow_outside`; a local manifest refuses every URL unless `allow_outside`.
    #[test]
    fn store_manifests_resolve_below_their_prefix() {
        let text =
            "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr\n";
        let base = Base::Store("s3://b/survey/2026/".into());
        let m = Manifest::from_bytes(
            Path::new("s3://b/survey/2026/m.csv"),
            text.as_bytes().to_vec(),
            base,
            Arc::default(),
        )
        .unwrap();
        let remote = |u: &str| Ok(FileRef::Remote(u.to_string()));
        assert_eq!(
            m.resolve("w/a.fits", false),
            remote("s3://b/survey/2026/w/a.fits")
        );
        assert_eq!(
            m.resolve("./w//a.fits", false),
            remote("s3://b/survey/2026/w/a.fits")
        );
        assert_eq!(
            m.resolve("w/../a.fits", false),
            remote("s3://b/survey/2026/a.fits")
        );
        assert!(matches!(
            m.resolve("../a.fits", false),
            Err(PathRefused::LeavesFolder(_))
        ));
        assert_eq!(m.resolve("../a.fits", true), remote("s3://b/survey/a.fits"));
        assert_eq!(
            m.resolve("../../../../a.fits", true),
            remote("s3://b/a.fits")
        );
        let inside = "s3://b/survey/2026/x.fits";
        assert_eq!(m.resolve(inside, false), remote(inside));
        assert!(matches!(
            m.resolve("s3://c/x.fits", false),
            Err(PathRefused::Absolute(_))
        ));
        assert_eq!(m.resolve("s3://c/x.fits", true), remote("s3://c/x.fits"));
        assert!(m.resolve("/data/x.fits", false).is_err());
        assert_eq!(
            m.resolve("/data/x.fits", true),
            Ok(FileRef::Local(PathBuf::from("/data/x.fits")))
        );
        let local = Manifest::from_csv(Path::new("d/m.csv"), text.as_bytes()).unwrap();
        assert_eq!(local.base, Base::Folder(PathBuf::from("d")));
        assert!(matches!(
            local.resolve("s3://b/x.fits", false),
            Err(PathRefused::Absolute(_))
        ));
        assert_eq!(
            local.resolve("s3://b/x.fits", true),
            remote("s3://b/x.fits")
        );
        assert_eq!(
            local.resolve("a.fits", false),
            Ok(FileRef::Local(PathBuf::from("d/a.fits")))
        );
        // The run record's content hash is FNV-1a of the bytes, read or parsed.
        assert_eq!(local.fnv1a, fnv1a(text.as_bytes()));
        assert_eq!(fnv1a(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a(b"a"), 0xaf63dc4c8601ec8c);
    }
}
