//! The vocabulary of `images.status`: `ok` or the rejection that stopped an image's
//! measurement. Each status has a stable [`Status::code`] (what the table and the SQL see);
//! the README's list of codes is checked against [`Status::all`] by a test.

use std::fmt;

/// A file read beside the image (manifest columns `mask_path`, `variance_path`, `weight_path`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Companion {
    /// Bit or code mask.
    Mask,
    /// Variance image.
    Variance,
    /// Inverse-variance weight image.
    Weight,
}

impl Companion {
    /// Every companion kind, in manifest column order.
    pub const ALL: [Companion; 3] = [Companion::Mask, Companion::Variance, Companion::Weight];

    /// The manifest column's stem (`mask`, `variance`, `weight`).
    pub fn name(self) -> &'static str {
        match self {
            Companion::Mask => "mask",
            Companion::Variance => "variance",
            Companion::Weight => "weight",
        }
    }
}

/// What went wrong with a companion file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CompanionProblem {
    /// The file does not exist.
    FileMissing,
    /// Not FITS, truncated or corrupt.
    FitsUnreadable,
    /// The HDU asked for is absent or holds no image.
    BadHdu,
    /// NAXIS ≠ 2 or too large.
    BadShape,
    /// A header value is invalid.
    BadHeader,
    /// Its pixel grid differs from the image's.
    ShapeMismatch,
}

impl CompanionProblem {
    /// Every problem, in code order.
    pub const ALL: [CompanionProblem; 6] = [
        CompanionProblem::FileMissing,
        CompanionProblem::FitsUnreadable,
        CompanionProblem::BadHdu,
        CompanionProblem::BadShape,
        CompanionProblem::BadHeader,
        CompanionProblem::ShapeMismatch,
    ];

    fn index(self) -> usize {
        self as usize
    }
}

/// `images.status`: `ok` or why the image was not measured to the end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
#[non_exhaustive]
pub enum Status {
    /// Measured by every technique that applies.
    #[default]
    Ok,
    /// The manifest row failed validation (the line and column are in `reason`).
    BadManifestRow,
    /// A path leaves the manifest's folder without `--allow-outside-paths`.
    PathOutsideManifest,
    /// The image file does not exist.
    FileMissing,
    /// Not FITS, truncated or corrupt.
    FitsUnreadable,
    /// The HDU asked for is absent or holds no image.
    BadHdu,
    /// NAXIS ≠ 2 or too large.
    BadShape,
    /// A header value needed for the measurement is invalid.
    BadHeader,
    /// No exposure time in the header or the manifest.
    NoExptime,
    /// EXPTIME ≤ 0 or not a number.
    BadExptime,
    /// No celestial WCS.
    NoWcs,
    /// A WCS value is invalid (or its pixels are far from square).
    BadWcs,
    /// A projection binast does not read.
    UnsupportedWcs,
    /// The WCS matrix cannot be inverted.
    SingularWcs,
    /// A companion file could not be used.
    Companion(Companion, CompanionProblem),
    /// Every pixel is masked or not finite.
    NoValidPixels,
    /// The target's position falls outside the image.
    TargetOffImage,
    /// The target aperture leaves the image.
    TargetAtEdge,
    /// The background could not be estimated.
    BackgroundFailed,
    /// The background has no noise: nothing can be detected.
    FlatImage,
    /// Masked or undefined pixels in the target aperture.
    TargetMasked,
    /// The target aperture reaches the linearity limit.
    TargetNonlinear,
    /// The target's peak is below the detection threshold.
    TargetNotDetected,
    /// Fewer qualifying field stars than the viability rule asks.
    TooFewStars,
    /// The stars' median width (the seeing) is far from their stellar locus.
    SeeingOffLocus,
    /// A catalogue source contaminates the target.
    Contaminated,
    /// A kernel refused its parameters (a configuration out of a kernel's range).
    MeasurementFailed,
    /// A binast bug while measuring this image (reported; the run goes on).
    InternalError,
}

/// Companion codes, `[companion][problem]`: a table so that [`Status::code`] stays `'static`.
const COMPANION_CODES: [[&str; 6]; 3] = [
    [
        "mask_file_missing",
        "mask_fits_unreadable",
        "mask_bad_hdu",
        "mask_bad_shape",
        "mask_bad_header",
        "mask_shape_mismatch",
    ],
    [
        "variance_file_missing",
        "variance_fits_unreadable",
        "variance_bad_hdu",
        "variance_bad_shape",
        "variance_bad_header",
        "variance_shape_mismatch",
    ],
    [
        "weight_file_missing",
        "weight_fits_unreadable",
        "weight_bad_hdu",
        "weight_bad_shape",
        "weight_bad_header",
        "weight_shape_mismatch",
    ],
];

impl Status {
    /// The statuses without a companion, in the README's order.
    const SIMPLE: [Status; 27] = [
        Status::Ok,
        Status::BadManifestRow,
        Status::PathOutsideManifest,
        Status::FileMissing,
        Status::FitsUnreadable,
        Status::BadHdu,
        Status::BadShape,
        Status::BadHeader,
        Status::NoExptime,
        Status::BadExptime,
        Status::NoWcs,
        Status::BadWcs,
        Status::UnsupportedWcs,
        Status::SingularWcs,
        Status::NoValidPixels,
        Status::TargetOffImage,
        Status::TargetAtEdge,
        Status::BackgroundFailed,
        Status::FlatImage,
        Status::TargetMasked,
        Status::TargetNonlinear,
        Status::TargetNotDetected,
        Status::TooFewStars,
        Status::SeeingOffLocus,
        Status::Contaminated,
        Status::MeasurementFailed,
        Status::InternalError,
    ];

    /// Every status, companion combinations included.
    pub fn all() -> Vec<Status> {
        let mut v = Status::SIMPLE.to_vec();
        for c in Companion::ALL {
            v.extend(CompanionProblem::ALL.map(|p| Status::Companion(c, p)));
        }
        v
    }

    /// The stable code written to `images.status`.
    pub fn code(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::BadManifestRow => "bad_manifest_row",
            Status::PathOutsideManifest => "path_outside_manifest",
            Status::FileMissing => "file_missing",
            Status::FitsUnreadable => "fits_unreadable",
            Status::BadHdu => "bad_hdu",
            Status::BadShape => "bad_shape",
            Status::BadHeader => "bad_header",
            Status::NoExptime => "no_exptime",
            Status::BadExptime => "bad_exptime",
            Status::NoWcs => "no_wcs",
            Status::BadWcs => "bad_wcs",
            Status::UnsupportedWcs => "unsupported_wcs",
            Status::SingularWcs => "singular_wcs",
            Status::Companion(c, p) => COMPANION_CODES[c as usize][p.index()],
            Status::NoValidPixels => "no_valid_pixels",
            Status::TargetOffImage => "target_off_image",
            Status::TargetAtEdge => "target_at_edge",
            Status::BackgroundFailed => "background_failed",
            Status::FlatImage => "flat_image",
            Status::TargetMasked => "target_masked",
            Status::TargetNonlinear => "target_nonlinear",
            Status::TargetNotDetected => "target_not_detected",
            Status::TooFewStars => "too_few_stars",
            Status::SeeingOffLocus => "seeing_off_locus",
            Status::Contaminated => "contaminated",
            Status::MeasurementFailed => "measurement_failed",
            Status::InternalError => "internal_error",
        }
    }

    /// The status with this code, if any (reading a table back).
    pub fn from_code(code: &str) -> Option<Status> {
        Status::all().into_iter().find(|s| s.code() == code)
    }

    /// Whether the image was measured to the end.
    pub fn is_ok(self) -> bool {
        self == Status::Ok
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.code())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_unique_and_round_trip() {
        let all = Status::all();
        assert_eq!(all.len(), 27 + 18);
        let mut codes: Vec<&str> = all.iter().map(|s| s.code()).collect();
        codes.sort_unstable();
        codes.dedup();
        assert_eq!(codes.len(), all.len(), "two statuses share a code");
        for s in all {
            assert_eq!(Status::from_code(s.code()), Some(s));
        }
        assert_eq!(Status::from_code("no_such_status"), None);
    }

    #[test]
    fn companion_codes_follow_their_names() {
        for c in Companion::ALL {
            for p in CompanionProblem::ALL {
                let code = Status::Companion(c, p).code();
                assert!(code.starts_with(&format!("{}_", c.name())), "{code}");
            }
        }
    }
}
