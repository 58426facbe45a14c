//! The `star_nulls` table: technique (iii)'s calibration checked on real stars. Each row is one
//! isolated field star of an image measured as if it were the target (no motion, its PSF built
//! from the image's other stars); a single star's `p_single` should be uniform on [0, 1]. An
//! image that gives no star (rejected, or no star qualifies) has one row with `star` NULL and
//! the reason. NULL elsewhere means "not measured".

use crate::table::binary_fit::BinaryFitRow;
use crate::table::columns::{TableDef, col};

/// One row of `star_nulls`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StarNullRow {
    /// Manifest row of the image.
    pub row: i64,
    /// Image identifier.
    pub image_id: String,
    /// The star's index among the image's stars that qualify as targets (row, then column
    /// order); `None` for an image that gave no star.
    pub star: Option<i32>,
    /// The star's peak pixel, column (0-based).
    pub x: Option<f64>,
    /// The star's peak pixel, row (0-based).
    pub y: Option<f64>,
    /// Peak over the background noise.
    pub peak_snr: Option<f64>,
    /// The star's own half-maximum width, px.
    pub fwhm_px: Option<f64>,
    /// `ok`, or the status code of the rule that stopped the image or the star.
    pub status: String,
    /// Why, when not `ok`.
    pub reason: Option<String>,
    /// Technique (iii) of the star, as a `binary_fit` row would hold it (target = the star).
    pub fit: BinaryFitRow,
}

/// The `star_nulls` table.
pub fn star_nulls() -> TableDef<StarNullRow> {
    TableDef {
        name: "star_nulls",
        description: "technique (iii)'s calibration on real stars: isolated field stars measured as targets (their p_single should be uniform)",
        columns: vec![
            col!(
                "row",
                i64,
                false,
                "",
                "manifest row of the image",
                |r| Some(r.row)
            ),
            col!("image_id", str, false, "", "image identifier", |r| Some(
                r.image_id.as_str()
            )),
            col!(
                "star",
                i32,
                true,
                "",
                "index of the star among the image's target-quality stars (row, then column order); NULL: the image gave none",
                |r| r.star
            ),
            col!("x", f64, true, "px", "star's peak column (0-based)", |r| r
                .x),
            col!("y", f64, true, "px", "star's peak row (0-based)", |r| r.y),
            col!(
                "peak_snr",
                f64,
                true,
                "",
                "star's peak over the background noise",
                |r| r.peak_snr
            ),
            col!(
                "fwhm_px",
                f64,
                true,
                "px",
                "star's own half-maximum width",
                |r| r.fwhm_px
            ),
            col!(
                "status",
                str,
                false,
                "",
                "ok, or the status code of the rule that stopped the image or the star",
                |r| Some(r.status.as_str())
            ),
            col!("reason", str, true, "", "why, when not ok", |r| r
                .reason
                .as_deref()),
            col!(
                "n_psf_stars",
                i32,
                true,
                "",
                "stars in the empirical PSF (the star itself never among them)",
                |r| r.fit.n_psf_stars
            ),
            col!(
                "psf_star_chi2",
                f64,
                true,
                "",
                "median reduced χ² of the PSF stars against the PSF",
                |r| r.fit.psf_star_chi2
            ),
            col!("flux_dn", f64, true, "DN", "single fit: flux", |r| r
                .fit
                .flux_dn),
            col!(
                "delta_chi2",
                f64,
                true,
                "",
                "χ²_single − χ²_binary",
                |r| r.fit.delta_chi2
            ),
            col!(
                "separation_px",
                f64,
                true,
                "px",
                "fitted companion separation",
                |r| r.fit.separation_px
            ),
            col!("delta_mag", f64, true, "mag", "fitted companion Δm", |r| r
                .fit
                .delta_mag),
            col!(
                "null_method",
                str,
                true,
                "",
                "how the null singles were made: injection or parametric",
                |r| r.fit.null_method.as_deref()
            ),
            col!(
                "null_draws",
                i32,
                true,
                "",
                "null draws used for the calibration",
                |r| r.fit.null_draws
            ),
            col!(
                "p_single",
                f64,
                true,
                "",
                "false-alarm probability P(Δχ² ≥ observed | single); uniform for single stars when the calibration is honest",
                |r| r.fit.p_single
            ),
            col!(
                "p_single_err",
                f64,
                true,
                "",
                "its jackknife standard error",
                |r| r.fit.p_single_err
            ),
            col!(
                "p_empirical",
                f64,
                true,
                "",
                "rank-based p from the draws alone, (1 + #≥) / (n + 1)",
                |r| r.fit.p_empirical
            ),
            col!(
                "flag",
                str,
                true,
                "",
                "technique (iii)'s flag: ok, poor_psf, poor_fit or why it could not run",
                |r| (r.star.is_some() && r.status == "ok").then_some(r.fit.flag.as_str())
            ),
        ],
    }
}
