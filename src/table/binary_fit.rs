//! The `binary_fit` table: technique (iii), one row per image measured to the end (no
//! field-star ellipticity filter applies), keyed like the other measurement tables. NULL
//! means "not measured" (the stage that gives the column failed or did not run; `flag` says
//! which).

use crate::table::columns::{TableDef, col};

/// One row of `binary_fit`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BinaryFitRow {
    /// Manifest row.
    pub row: i64,
    /// Image identifier.
    pub image_id: String,
    /// Target identifier.
    pub target_id: String,
    /// Stars in the empirical PSF.
    pub n_psf_stars: Option<i32>,
    /// Median reduced χ² of those stars against the PSF.
    pub psf_star_chi2: Option<f64>,
    /// Pixels fitted.
    pub n_pixels: Option<i32>,
    /// Single fit: trail midpoint x, px.
    pub x: Option<f64>,
    /// Single fit: trail midpoint y, px.
    pub y: Option<f64>,
    /// Single fit: flux, DN.
    pub flux_dn: Option<f64>,
    /// χ² of the single fit.
    pub chi2_single: Option<f64>,
    /// χ² of the binary fit.
    pub chi2_binary: Option<f64>,
    /// χ²_single − χ²_binary.
    pub delta_chi2: Option<f64>,
    /// Companion flux over primary flux, F₂/F₁ ∈ [0, 1].
    pub flux_ratio: Option<f64>,
    /// Separation, px.
    pub separation_px: Option<f64>,
    /// Its 1σ error, px.
    pub separation_err_px: Option<f64>,
    /// Separation, arcsec.
    pub separation_arcsec: Option<f64>,
    /// Companion position angle in the image (from +x towards +y), rad.
    pub pa_image_rad: Option<f64>,
    /// Its 1σ error, rad.
    pub pa_err_rad: Option<f64>,
    /// Position angle from the trail axis (`images.trail_angle_rad`), rad in (−π, π].
    pub pa_motion_rad: Option<f64>,
    /// Position angle on the sky, east of north, deg in [0, 360).
    pub pa_sky_deg: Option<f64>,
    /// Δm = −2.5 log₁₀(F₂/F₁), mag.
    pub delta_mag: Option<f64>,
    /// Its 1σ error, mag.
    pub delta_mag_err: Option<f64>,
    /// PSF-corrected second moments: λ₊ − λ₋ of the target's windowed moments minus its
    /// single model's, px² (estimates q·d²/(1+q)², attenuated by the window).
    pub moment_excess_px2: Option<f64>,
    /// Axis of that excess from the trail, rad in (−π/2, π/2].
    pub moment_axis_rad: Option<f64>,
    /// How the null singles were made: `injection` or `parametric` (configured, or the
    /// fallback where too few empty places exist near the target).
    pub null_method: Option<String>,
    /// Null draws used for the calibration.
    pub null_draws: Option<i32>,
    /// Mean Δχ² of the null draws.
    pub null_mean: Option<f64>,
    /// Scale a of the null's a·χ²_k.
    pub null_scale: Option<f64>,
    /// Degrees of freedom k of the null's a·χ²_k.
    pub null_dof: Option<f64>,
    /// False-alarm probability: P(Δχ² ≥ observed | single).
    pub p_single: Option<f64>,
    /// Its jackknife standard error.
    pub p_single_err: Option<f64>,
    /// Rank-based p from the draws alone, (1 + #≥) / (n + 1).
    pub p_empirical: Option<f64>,
    /// `ok`, `poor_psf`, or why the technique could not run.
    pub flag: String,
    /// Hits only (p_single < `hit_p_single`): column of the stamps' first pixel, px.
    pub stamp_x0: Option<i32>,
    /// Row of the stamps' first pixel, px.
    pub stamp_y0: Option<i32>,
    /// Width (= height) of the square stamps, px.
    pub stamp_width: Option<i32>,
    /// Image − background, DN, row-major; NaN (stored as null) where no fit may use the pixel.
    pub stamp_data: Option<Vec<f64>>,
    /// The fitted single model, DN.
    pub stamp_single: Option<Vec<f64>>,
    /// The fitted binary model, DN.
    pub stamp_binary: Option<Vec<f64>>,
    /// Each pixel's noise σ as the fit weighed it, DN; NaN (stored as null) where unknown.
    pub stamp_sigma: Option<Vec<f64>>,
}

/// The `binary_fit` table.
pub fn binary_fit() -> TableDef<BinaryFitRow> {
    TableDef {
        name: "binary_fit",
        description: "technique (iii): the target fitted as one and as two trailed sources with the image's empirical PSF",
        columns: vec![
            col!("row", i64, false, "", "manifest row", |r| Some(r.row)),
            col!("image_id", str, false, "", "image identifier", |r| Some(
                r.image_id.as_str()
            )),
            col!("target_id", str, false, "", "target identifier", |r| Some(
                r.target_id.as_str()
            )),
            col!(
                "n_psf_stars",
                i32,
                true,
                "",
                "stars in the empirical PSF",
                |r| r.n_psf_stars
            ),
            col!(
                "psf_star_chi2",
                f64,
                true,
                "",
                "median reduced χ² of the PSF stars against the PSF",
                |r| r.psf_star_chi2
            ),
            col!("n_pixels", i32, true, "", "pixels fitted", |r| r.n_pixels),
            col!(
                "x",
                f64,
                true,
                "px",
                "single fit: trail midpoint column (0-based)",
                |r| r.x
            ),
            col!(
                "y",
                f64,
                true,
                "px",
                "single fit: trail midpoint row (0-based)",
                |r| r.y
            ),
            col!("flux_dn", f64, true, "DN", "single fit: flux", |r| r
                .flux_dn),
            col!(
                "chi2_single",
                f64,
                true,
                "",
                "χ² of the single fit",
                |r| r.chi2_single
            ),
            col!(
                "chi2_binary",
                f64,
                true,
                "",
                "χ² of the binary fit",
                |r| r.chi2_binary
            ),
            col!(
                "delta_chi2",
                f64,
                true,
                "",
                "χ²_single − χ²_binary",
                |r| r.delta_chi2
            ),
            col!(
                "flux_ratio",
                f64,
                true,
                "",
                "companion over primary flux F2/F1 in [0, 1]",
                |r| r.flux_ratio
            ),
            col!(
                "separation_px",
                f64,
                true,
                "px",
                "companion separation",
                |r| r.separation_px
            ),
            col!(
                "separation_err_px",
                f64,
                true,
                "px",
                "1σ error of the separation",
                |r| r.separation_err_px
            ),
            col!(
                "separation_arcsec",
                f64,
                true,
                "arcsec",
                "companion separation on the sky",
                |r| r.separation_arcsec
            ),
            col!(
                "pa_image_rad",
                f64,
                true,
                "rad",
                "companion position angle in the image, from +x towards +y",
                |r| r.pa_image_rad
            ),
            col!(
                "pa_err_rad",
                f64,
                true,
                "rad",
                "1σ error of the position angle",
                |r| r.pa_err_rad
            ),
            col!(
                "pa_motion_rad",
                f64,
                true,
                "rad",
                "position angle from the trail axis, in (−π, π]",
                |r| r.pa_motion_rad
            ),
            col!(
                "pa_sky_deg",
                f64,
                true,
                "deg",
                "position angle on the sky, east of north",
                |r| r.pa_sky_deg
            ),
            col!(
                "delta_mag",
                f64,
                true,
                "mag",
                "companion contrast −2.5 log10(F2/F1)",
                |r| r.delta_mag
            ),
            col!(
                "delta_mag_err",
                f64,
                true,
                "mag",
                "1σ error of the contrast",
                |r| r.delta_mag_err
            ),
            col!(
                "null_method",
                str,
                true,
                "",
                "how the simulated singles were made: injection into the image's sky, or parametric (the noise model; also the fallback where fewer than 5 empty places lie near the target)",
                |r| r.null_method.as_deref()
            ),
            col!(
                "null_draws",
                i32,
                true,
                "",
                "simulated singles of the calibration",
                |r| r.null_draws
            ),
            col!(
                "null_mean",
                f64,
                true,
                "",
                "mean Δχ² of the simulated singles",
                |r| r.null_mean
            ),
            col!(
                "null_scale",
                f64,
                true,
                "",
                "scale a of the null a·χ²_k",
                |r| r.null_scale
            ),
            col!(
                "null_dof",
                f64,
                true,
                "",
                "degrees of freedom k of the null a·χ²_k",
                |r| r.null_dof
            ),
            col!(
                "p_single",
                f64,
                true,
                "",
                "false-alarm probability P(Δχ² ≥ observed | single)",
                |r| r.p_single
            ),
            col!(
                "p_single_err",
                f64,
                true,
                "",
                "jackknife standard error of p_single",
                |r| r.p_single_err
            ),
            col!(
                "p_empirical",
                f64,
                true,
                "",
                "rank-based p from the draws, (1 + #draws ≥ Δχ²)/(n + 1)",
                |r| r.p_empirical
            ),
            col!(
                "moment_excess_px2",
                f64,
                true,
                "px2",
                "PSF-corrected moments (Henry 1998): λ₊ − λ₋ of the target's windowed second moments minus its single model's; estimates q·d²/(1+q)², attenuated by the seeing window",
                |r| r.moment_excess_px2
            ),
            col!(
                "moment_axis_rad",
                f64,
                true,
                "rad",
                "axis of the moment excess from the trail direction, in (−π/2, π/2]",
                |r| r.moment_axis_rad
            ),
            col!(
                "flag",
                str,
                false,
                "",
                "ok, poor_psf, or why technique (iii) could not run",
                |r| Some(r.flag.as_str())
            ),
            col!(
                "stamp_x0",
                i32,
                true,
                "px",
                "hits only (p_single below hit_p_single): column of the stamps' first pixel",
                |r| r.stamp_x0
            ),
            col!(
                "stamp_y0",
                i32,
                true,
                "px",
                "row of the stamps' first pixel",
                |r| r.stamp_y0
            ),
            col!(
                "stamp_width",
                i32,
                true,
                "px",
                "width (= height) of the square stamps",
                |r| r.stamp_width
            ),
            col!(
                "stamp_data",
                list,
                true,
                "DN",
                "image minus background on the stamp, row-major; null where no fit may use the pixel",
                |r| r.stamp_data.as_deref()
            ),
            col!(
                "stamp_single",
                list,
                true,
                "DN",
                "the fitted single model on the stamp",
                |r| r.stamp_single.as_deref()
            ),
            col!(
                "stamp_binary",
                list,
                true,
                "DN",
                "the fitted binary model on the stamp",
                |r| r.stamp_binary.as_deref()
            ),
            col!(
                "stamp_sigma",
                list,
                true,
                "DN",
                "each stamp pixel's noise sigma as the fit weighed it (pixel variance plus the PSF model's); null where unknown",
                |r| r.stamp_sigma.as_deref()
            ),
        ],
    }
}
