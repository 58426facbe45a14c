//! Pure numerics on ndarray views (design §2): PSF models, noise, windowed moments,
//! cross-track profiles, spline interpolation and hex-bins.
//!
//! Nothing here reads or writes files, touches Arrow or DataFusion, or prints; the only crate
//! layer used is `core`. Accumulation is in f64. Measurement failures are flags or typed
//! [`KernelError`]s, never panics (a test in `tests/suite/layering.rs` enforces the layering).

pub mod background;
pub mod baseline;
pub mod binary_fit;
pub mod crosstrack;
pub mod defects;
pub mod detect;
pub mod epsf;
pub mod fwhm;
pub mod hexbin;
pub mod injection;
pub mod moments;
pub mod noise;
pub mod pixel_maps;
pub mod psf;
pub mod psf_moments;
pub mod quadrature;
pub mod spline;
pub mod stats;
pub mod tail;
pub mod wings;

use std::borrow::Cow;

use ndarray::ArrayView1;

/// A row (or any 1-D view) as a slice: borrowed where the view is contiguous, as every
/// image read from FITS is, else copied; for scans that want no stride or bounds check per
/// pixel.
pub(crate) fn row_slice<T: Clone>(r: ArrayView1<'_, T>) -> Cow<'_, [T]> {
    match r.to_slice() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(r.to_vec()),
    }
}

/// Why a kernel could not measure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KernelError {
    /// A parameter outside its domain.
    #[error("`{name}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Offending value (NaN when not a single number).
        value: f64,
        /// Domain it must lie in.
        reason: &'static str,
    },
    /// A companion array (mask, variance) whose shape differs from the image's.
    #[error("{what} has shape {got:?}, image has {expected:?}")]
    ShapeMismatch {
        /// Which array.
        what: &'static str,
        /// Image shape (rows, columns).
        expected: (usize, usize),
        /// Array shape (rows, columns).
        got: (usize, usize),
    },
    /// The aperture around (x, y) does not fit inside the image.
    #[error("aperture of {side} px around ({x:.2}, {y:.2}) extends off the image")]
    ApertureOffImage {
        /// Source x, px.
        x: f64,
        /// Source y, px.
        y: f64,
        /// Aperture side, px.
        side: usize,
    },
    /// Non-finite pixels inside an aperture that must be complete.
    #[error("{count} non-finite pixel(s) in the aperture")]
    NonFinitePixels {
        /// How many.
        count: usize,
    },
    /// No positive signal to normalise or centre.
    #[error("no positive signal in the profile")]
    NonPositiveFlux,
    /// Too few usable star profiles for a model.
    #[error("{got} usable star profile(s), at least {need} needed")]
    TooFewStars {
        /// Required.
        need: usize,
        /// Available.
        got: usize,
    },
    /// Profiles of different lengths (different aperture or upscale).
    #[error("profiles differ in length (different aperture or upscale)")]
    ProfileMismatch,
    /// Target and model share no defined bin.
    #[error("target and model share no defined bin")]
    NoCommonBins,
}

impl KernelError {
    /// Short stable code for a table's `reason`/`flag` column.
    pub fn code(&self) -> &'static str {
        match self {
            KernelError::InvalidParameter { .. } => "invalid_parameter",
            KernelError::ShapeMismatch { .. } => "shape_mismatch",
            KernelError::ApertureOffImage { .. } => "aperture_off_image",
            KernelError::NonFinitePixels { .. } => "non_finite_pixels",
            KernelError::NonPositiveFlux => "non_positive_flux",
            KernelError::TooFewStars { .. } => "too_few_stars",
            KernelError::ProfileMismatch => "profile_mismatch",
            KernelError::NoCommonBins => "no_common_bins",
        }
    }
}
