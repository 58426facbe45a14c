//! Reading one image HDU into an `ndarray` of f64 with BSCALE/BZERO applied and undefined
//! pixels (integer `BLANK`, float NaN) as NaN, plus its [`Header`].

use std::path::{Path, PathBuf};

use fitsio::FitsFile;
use fitsio::hdu::{FitsHdu, HduInfo};
use ndarray::Array2;

use super::FitsError;
use super::header::{Header, read_header};

/// Keywords an extension takes from the primary header when it lacks them.
const INHERITED: &[&str] = &[
    "EXPTIME",
    "EXPOSURE",
    "MJD-OBS",
    "MJD-END",
    "FILTER",
    "FPA.FILTERID",
    "FPA.FILTER",
    "GAIN",
    "SATURATE",
    "FPA.ZP",
    "MAGZERO",
    "MAGZPT",
    "ZPT",
    "FWHM",
    "OBJECT",
    "RADESYS",
    "EQUINOX",
];

/// Which HDU of a file holds the image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HduSelector {
    /// The primary HDU if it holds a 2-D image, else the first image extension that does
    /// (DECam and other multi-extension files keep an empty primary).
    Auto,
    /// By 0-based index (0 = primary).
    Index(usize),
    /// By `EXTNAME`.
    Name(String),
}

impl HduSelector {
    /// Parses a manifest's `hdu` cell: empty → auto, digits → index, anything else → EXTNAME.
    pub fn parse(text: &str) -> HduSelector {
        let t = text.trim();
        if t.is_empty() {
            HduSelector::Auto
        } else if let Ok(i) = t.parse::<usize>() {
            HduSelector::Index(i)
        } else {
            HduSelector::Name(t.to_string())
        }
    }
}

impl std::fmt::Display for HduSelector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HduSelector::Auto => write!(f, "auto"),
            HduSelector::Index(i) => write!(f, "{i}"),
            HduSelector::Name(n) => write!(f, "{n}"),
        }
    }
}

/// A 2-D image read from a FITS file.
#[derive(Debug, Clone)]
pub struct FitsImage {
    /// Pixel values, rows = y (FITS axis 2), columns = x (axis 1); undefined pixels are NaN.
    pub data: Array2<f64>,
    /// The HDU's header values.
    pub header: Header,
    /// 0-based index of the HDU read.
    pub hdu_index: usize,
    /// The file read.
    pub path: PathBuf,
}

/// Reads one image HDU. `max_pixels` bounds the declared size so that a corrupt or hostile
/// header cannot make the reader allocate without limit; for uncompressed files the declared
/// data must also fit in the file.
///
/// Errors: [`FitsError::Missing`], [`FitsError::Unreadable`] (not FITS, truncated, cfitsio
/// failure), [`FitsError::BadHdu`] (no such HDU, a table, no 2-D image anywhere),
/// [`FitsError::BadShape`] (NAXIS ≠ 2, an empty axis, too large).
pub fn read_image(
    path: &Path,
    hdu: &HduSelector,
    max_pixels: usize,
) -> Result<FitsImage, FitsError> {
    let meta = std::fs::metadata(path).map_err(|_| FitsError::Missing {
        path: path.to_path_buf(),
    })?;
    if !meta.is_file() {
        return Err(FitsError::Unreadable {
            path: path.to_path_buf(),
            reason: "not a regular file".into(),
        });
    }
    let compressed = {
        let p = path.to_string_lossy().to_ascii_lowercase();
        p.ends_with(".gz") || p.ends_with(".fz") || p.ends_with(".z")
    };
    check_length(path, meta.len(), compressed)?;
    let f = FitsFile::open(path).map_err(|e| FitsError::Unreadable {
        path: path.to_path_buf(),
        reason: cfitsio_reason(&e),
    })?;
    read_opened(
        f,
        path,
        hdu,
        max_pixels,
        (!compressed).then_some(meta.len()),
    )
}

/// [`read_image`] of a file held in memory (an object fetched from a store): `name` names it
/// in errors and in the image. A gzip stream (magic bytes 1f 8b) is inflated first, to at
/// most [`inflated_limit`] bytes; tile-compressed (`.fz`) files are read by cfitsio as from
/// disk.
pub fn read_image_bytes(
    name: &Path,
    bytes: Vec<u8>,
    hdu: &HduSelector,
    max_pixels: usize,
) -> Result<FitsImage, FitsError> {
    let unreadable = |reason: String| FitsError::Unreadable {
        path: name.to_path_buf(),
        reason,
    };
    let gzip = bytes.starts_with(&[0x1f, 0x8b]);
    let mut data = if gzip {
        gunzip(&bytes, inflated_limit(max_pixels)).map_err(unreadable)?
    } else {
        bytes
    };
    check_length(name, data.len() as u64, false)?;
    // Inflated here, so the declared data must fit in the inflated bytes too.
    let len = Some(data.len() as u64);
    with_memory_file(&mut data, |f| read_opened(f, name, hdu, max_pixels, len))
        .map_err(|e| unreadable(cfitsio_reason(&e)))?
}

/// Most bytes a gzipped image may inflate to: 16 per allowed pixel (two f64 HDUs' worth)
/// plus 64 MiB of headers and other HDUs, so that a hostile stream cannot exhaust memory.
pub fn inflated_limit(max_pixels: usize) -> u64 {
    (max_pixels as u64)
        .saturating_mul(16)
        .saturating_add(64 << 20)
}

/// Inflates a gzip stream to at most `limit` bytes.
fn gunzip(bytes: &[u8], limit: u64) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes)
        .take(limit + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("gzip stream: {e}"))?;
    if out.len() as u64 > limit {
        return Err(format!("gzip stream inflates beyond {limit} bytes"));
    }
    Ok(out)
}

/// An uncompressed FITS file is whole blocks; a compressed one may be far smaller than a
/// block (a gzipped all-zero mask), so only cfitsio can judge it.
fn check_length(path: &Path, len: u64, compressed: bool) -> Result<(), FitsError> {
    if compressed || len >= FITS_BLOCK {
        return Ok(());
    }
    Err(FitsError::Unreadable {
        path: path.to_path_buf(),
        reason: match len {
            0 => "empty file".into(),
            n => format!("truncated: {n} bytes, less than one {FITS_BLOCK}-byte FITS block"),
        },
    })
}

/// Opens `buf` read-only as a FITS file (cfitsio's `memkeep://` driver, which neither grows
/// nor frees the buffer) and hands it to `read`, which must consume it: the file is closed
/// before this returns, while the buffer and the pointer and size cfitsio keeps the
/// addresses of are still in place. `fitsio` opens files by name only, hence the raw call.
#[allow(unsafe_code)]
fn with_memory_file<R>(
    buf: &mut [u8],
    read: impl FnOnce(FitsFile) -> R,
) -> Result<R, fitsio::errors::Error> {
    let mut ptr = buf.as_mut_ptr().cast::<std::ffi::c_void>();
    let mut size = buf.len();
    let mut fptr = std::ptr::null_mut();
    let mut status = 0;
    // SAFETY: `ptr` and `size` describe `buf`, borrowed mutably for the whole call, and
    // both live in this frame until `read` has consumed (closed) the file; READONLY (0)
    // and no realloc function, so cfitsio never writes, moves or frees the buffer.
    unsafe {
        fitsio::sys::ffomem(
            &mut fptr,
            c"memkeep".as_ptr(),
            0,
            &mut ptr,
            &mut size,
            0,
            None,
            &mut status,
        );
    }
    fitsio::errors::check_status(status)?;
    // SAFETY: a file cfitsio has just opened; the FitsFile owns (and closes) it from here.
    let file = unsafe { FitsFile::from_raw(fptr, fitsio::FileOpenMode::READONLY) }?;
    Ok(read(file))
}

/// The pixels and header of the selected HDU of an opened file; `len` is the file's size
/// when it is uncompressed, and the HDU's declared data must then fit in it (from memory
/// cfitsio fills a short data unit with zeros where from disk it reports an error).
fn read_opened(
    f: FitsFile,
    path: &Path,
    hdu: &HduSelector,
    max_pixels: usize,
    len: Option<u64>,
) -> Result<FitsImage, FitsError> {
    let unreadable = |e: fitsio::errors::Error| FitsError::Unreadable {
        path: path.to_path_buf(),
        reason: cfitsio_reason(&e),
    };
    let (mut f, index, h, shape, header) = open_hdu(f, path, hdu)?;
    let bad_shape = |reason: String| FitsError::BadShape {
        path: path.to_path_buf(),
        reason,
    };
    let dims: Vec<usize> = shape.iter().copied().filter(|&n| n != 1).collect();
    if shape.len() < 2 || dims.len() > 2 {
        return Err(bad_shape(format!(
            "image has NAXIS = {} with axes {:?}; a 2-D image is needed",
            shape.len(),
            shape
        )));
    }
    let (ny, nx) = (shape[shape.len() - 2], shape[shape.len() - 1]);
    if ny == 0 || nx == 0 || shape.contains(&0) {
        return Err(bad_shape(format!("empty axis in {shape:?}")));
    }
    let n = ny.saturating_mul(nx);
    if n > max_pixels {
        return Err(bad_shape(format!(
            "{nx}×{ny} = {n} pixels exceeds the limit of {max_pixels}"
        )));
    }
    let bitpix = header.real("BITPIX").unwrap_or(-64.0).abs() as u64;
    let declared = (n as u64) * (bitpix / 8);
    let end = data_unit(&mut f).map(|(start, next)| next.min(start + declared));
    if let Some(len) = len.filter(|&l| end.is_some_and(|e| e > l)) {
        return Err(FitsError::Unreadable {
            path: path.to_path_buf(),
            reason: format!(
                "truncated: header declares {nx}×{ny} pixels of {bitpix} bits but the file holds {len} bytes"
            ),
        });
    }
    let values: Vec<f64> = h.read_image(&mut f).map_err(unreadable)?;
    drop(f);
    if values.len() != n {
        return Err(bad_shape(format!("read {} of {n} pixels", values.len())));
    }
    let mut data =
        Array2::from_shape_vec((ny, nx), values).map_err(|e| bad_shape(e.to_string()))?;
    blank_to_nan(&mut data, &header);
    Ok(FitsImage {
        data,
        header,
        hdu_index: index,
        path: path.to_path_buf(),
    })
}

/// Integer images mark undefined pixels with BLANK (before scaling); cfitsio has applied
/// BSCALE/BZERO, so compare against the scaled value (exact for 8–32-bit integers).
fn blank_to_nan(data: &mut Array2<f64>, header: &Header) {
    let integer = header
        .text("BITPIX")
        .and_then(|b| b.parse::<i64>().ok())
        .is_some_and(|b| b > 0);
    if let Some(blank) = header.real("BLANK").filter(|_| integer) {
        let scaled =
            header.real("BZERO").unwrap_or(0.0) + header.real("BSCALE").unwrap_or(1.0) * blank;
        data.mapv_inplace(|v| if v == scaled { f64::NAN } else { v });
    }
}

/// The header and shape of an image HDU, without reading its pixels.
pub fn read_header_only(
    path: &Path,
    hdu: &HduSelector,
) -> Result<(Header, Vec<usize>, usize), FitsError> {
    if !path.is_file() {
        return Err(FitsError::Missing {
            path: path.to_path_buf(),
        });
    }
    let f = FitsFile::open(path).map_err(|e| FitsError::Unreadable {
        path: path.to_path_buf(),
        reason: cfitsio_reason(&e),
    })?;
    let (_, index, _, shape, header) = open_hdu(f, path, hdu)?;
    Ok((header, shape, index))
}

/// Where the current HDU's data unit starts and where the next HDU starts (byte offsets,
/// cfitsio's `ffghadll`): an image's data must end by `start + NAXIS1·NAXIS2·|BITPIX|/8`, a
/// tile-compressed image's (a binary table) by `next`. `fitsio` has no call for it.
#[allow(unsafe_code)]
fn data_unit(f: &mut FitsFile) -> Option<(u64, u64)> {
    let (mut start, mut next, mut status) = (0, 0, 0);
    // SAFETY: an open file; cfitsio writes the two offsets and the status, nothing else.
    unsafe {
        fitsio::sys::ffghadll(
            f.as_raw(),
            std::ptr::null_mut(),
            &mut start,
            &mut next,
            &mut status,
        );
    }
    (status == 0 && start >= 0 && next >= start).then_some((start as u64, next as u64))
}

/// The FITS logical record: headers and data come in blocks of 2880 bytes.
const FITS_BLOCK: u64 = 2880;

/// cfitsio's message and status code (`fitsio`'s Display is its Debug form).
pub(crate) fn cfitsio_reason(e: &fitsio::errors::Error) -> String {
    match e {
        fitsio::errors::Error::Fits(f) => format!("{} (cfitsio status {})", f.message, f.status),
        other => other.to_string(),
    }
}

/// The file, positioned at the selected HDU, with its index, handle, shape and header.
type Opened = (FitsFile, usize, FitsHdu, Vec<usize>, Header);

fn open_hdu(mut f: FitsFile, path: &Path, hdu: &HduSelector) -> Result<Opened, FitsError> {
    let (index, h) = select_hdu(&mut f, path, hdu)?;
    let shape = match &h.info {
        HduInfo::ImageInfo { shape, .. } => shape.clone(),
        _ => Vec::new(),
    };
    let mut header = read_header(&mut f, &h);
    if index > 0 {
        // Multi-extension files (DECam, GPC1 chips) keep exposure-level keywords in the
        // primary header (the FITS INHERIT convention); take those the extension lacks.
        if let Ok(p) = f.primary_hdu() {
            let primary = read_header(&mut f, &p);
            header.inherit(&primary, INHERITED);
        }
        // Back to the image's HDU: callers ask cfitsio about the current one.
        f.hdu(index).map_err(|e| FitsError::BadHdu {
            path: path.to_path_buf(),
            hdu: hdu.to_string(),
            reason: cfitsio_reason(&e),
        })?;
    }
    Ok((f, index, h, shape, header))
}

fn select_hdu(
    f: &mut FitsFile,
    path: &Path,
    sel: &HduSelector,
) -> Result<(usize, FitsHdu), FitsError> {
    let bad = |reason: String| FitsError::BadHdu {
        path: path.to_path_buf(),
        hdu: sel.to_string(),
        reason,
    };
    let is_image = |h: &FitsHdu| match &h.info {
        HduInfo::ImageInfo { shape, .. } => Some(shape.iter().filter(|&&n| n > 1).count()),
        _ => None,
    };
    match sel {
        HduSelector::Index(i) => {
            let h = f.hdu(*i).map_err(|e| bad(cfitsio_reason(&e)))?;
            is_image(&h).ok_or_else(|| bad("not an image HDU".into()))?;
            Ok((*i, h))
        }
        HduSelector::Name(name) => {
            let n = f.num_hdus().map_err(|e| bad(cfitsio_reason(&e)))?;
            for i in 0..n {
                let h = f.hdu(i).map_err(|e| bad(cfitsio_reason(&e)))?;
                let extname = h.read_key::<String>(f, "EXTNAME").unwrap_or_default();
                if extname.trim().eq_ignore_ascii_case(name) {
                    is_image(&h).ok_or_else(|| bad("not an image HDU".into()))?;
                    return Ok((i, h));
                }
            }
            Err(bad(format!("no HDU has EXTNAME = {name} ({n} HDUs)")))
        }
        HduSelector::Auto => {
            let n = f.num_hdus().map_err(|e| bad(cfitsio_reason(&e)))?;
            let mut first_image = None;
            for i in 0..n {
                let h = f.hdu(i).map_err(|e| bad(cfitsio_reason(&e)))?;
                match is_image(&h) {
                    Some(d) if d >= 2 => return Ok((i, h)),
                    Some(_) if first_image.is_none() => first_image = Some((i, h)),
                    _ => {}
                }
            }
            // No 2-D image: hand back the first image HDU so the shape check explains why.
            first_image.ok_or_else(|| bad(format!("no image HDU among {n}")))
        }
    }
}
