//! FITS images, masks, variance/weight images, header values and the celestial WCS
//! (design §2: file → in-memory arrays; the only layer that links cfitsio).
//!
//! Everything here turns a file into plain data: an `ndarray` image with masked pixels known,
//! a [`Header`] of raw keyword values, and a [`Wcs`]. Pixel coordinates leave this layer
//! 0-based (the centre of the first pixel is (0, 0)); FITS' 1-based convention stays inside
//! [`wcs`].

pub mod header;
pub mod image;
pub mod mask;
pub mod meta;
pub mod wcs;
pub mod write;

pub use header::Header;
pub use image::{FitsImage, HduSelector, read_image, read_image_bytes};
pub use mask::{MaskConfig, MaskKind};
pub use meta::ImageMeta;
pub use wcs::Wcs;

use std::path::PathBuf;

/// Why a FITS file could not be turned into an image; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum FitsError {
    /// The file does not exist.
    #[error("{path}: file not found")]
    Missing {
        /// The file.
        path: PathBuf,
    },
    /// cfitsio could not open or read the file (not FITS, truncated, corrupt header).
    #[error("{path}: {reason}")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// cfitsio's message.
        reason: String,
    },
    /// The requested HDU does not exist or is not an image.
    #[error("{path}: HDU {hdu}: {reason}")]
    BadHdu {
        /// The file.
        path: PathBuf,
        /// The HDU as asked for.
        hdu: String,
        /// What is wrong.
        reason: String,
    },
    /// The image is not a usable 2-D array (NAXIS ≠ 2, an empty axis, too many pixels for the
    /// file or for the configured limit).
    #[error("{path}: {reason}")]
    BadShape {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A header value needed for the measurement is missing or invalid.
    #[error("{key}: {reason}")]
    Header {
        /// The keyword (or keyword family, e.g. `CD/PC/CDELT`).
        key: String,
        /// What is wrong.
        reason: String,
    },
}

impl FitsError {
    /// Short stable code for an `images.status` column.
    pub fn code(&self) -> &'static str {
        match self {
            FitsError::Missing { .. } => "file_missing",
            FitsError::Unreadable { .. } => "fits_unreadable",
            FitsError::BadHdu { .. } => "bad_hdu",
            FitsError::BadShape { .. } => "bad_shape",
            FitsError::Header { .. } => "bad_header",
        }
    }
}
