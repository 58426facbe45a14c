//! The measurement tables written by `binast measure` (design §4): `images` (one row per
//! manifest row, always), `stars` (field stars used), `major_axis` (technique i) and
//! `crosstrack` (technique ii). Rows are plain structs filled by the pipeline; the column
//! lists below are the single source of each table's schema.

use std::path::PathBuf;

use crate::table::TableError;
use crate::table::binary_fit::{BinaryFitRow, binary_fit};
use crate::table::columns::{TableDef, col};
use crate::table::status::Status;

/// The measurement tables in the order a chunk writes them: `images` last, so that a chunk
/// whose `images` part exists is complete (ARCHITECTURE decision 9).
pub const TABLES: [&str; 5] = ["stars", "major_axis", "crosstrack", "binary_fit", "images"];

/// The rows of one part (a chunk of manifest rows) of the measurement tables.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeasurementParts {
    /// `images` rows, one per manifest row.
    pub images: Vec<ImageRow>,
    /// `stars` rows.
    pub stars: Vec<StarRow>,
    /// `major_axis` rows.
    pub major_axis: Vec<MajorAxisRow>,
    /// `crosstrack` rows.
    pub crosstrack: Vec<CrossTrackRow>,
    /// `binary_fit` rows.
    pub binary_fit: Vec<BinaryFitRow>,
}

impl MeasurementParts {
    /// Rows per table, in [`TABLES`] order.
    pub fn counts(&self) -> [(&'static str, usize); 5] {
        [
            ("stars", self.stars.len()),
            ("major_axis", self.major_axis.len()),
            ("crosstrack", self.crosstrack.len()),
            ("binary_fit", self.binary_fit.len()),
            ("images", self.images.len()),
        ]
    }

    /// Writes each table's rows atomically to `path_of(table)`, in [`TABLES`] order.
    pub fn write_atomic(&self, path_of: impl Fn(&str) -> PathBuf) -> Result<(), TableError> {
        stars().write_atomic(&path_of("stars"), &self.stars)?;
        major_axis().write_atomic(&path_of("major_axis"), &self.major_axis)?;
        crosstrack().write_atomic(&path_of("crosstrack"), &self.crosstrack)?;
        binary_fit().write_atomic(&path_of("binary_fit"), &self.binary_fit)?;
        images().write_atomic(&path_of("images"), &self.images)
    }
}

/// One row of `images`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageRow {
    /// 0-based data row of the manifest (stable across shards).
    pub row: i64,
    /// Image identifier (the manifest's `image_id`, else its `image_path` and `hdu`).
    pub image_id: String,
    /// Target identifier from the manifest.
    pub target_id: Option<String>,
    /// Image path as written in the manifest.
    pub path: Option<String>,
    /// 0-based HDU read.
    pub hdu: Option<i32>,
    /// Band name.
    pub filter: Option<String>,
    /// MJD at exposure start.
    pub mjd: Option<f64>,
    /// Mid-exposure time, µs since 1970-01-01 UTC.
    pub obs_mid_us: Option<i64>,
    /// Exposure time, s.
    pub exptime_s: Option<f64>,
    /// Where the exposure time came from (`manifest` or the header keyword).
    pub exptime_source: Option<String>,
    /// Pixel scale from the WCS, arcsec/px.
    pub pixel_scale_arcsec: Option<f64>,
    /// WCS form read.
    pub wcs_form: Option<String>,
    /// WCS terms not applied.
    pub wcs_note: Option<String>,
    /// Target V magnitude (manifest).
    pub vmag: Option<f64>,
    /// Target RA, deg.
    pub ra_deg: Option<f64>,
    /// Target Dec, deg.
    pub dec_deg: Option<f64>,
    /// Total sky rate, arcsec/h.
    pub rate_arcsec_per_hr: Option<f64>,
    /// Predicted target x, px (0-based).
    pub target_x: Option<f64>,
    /// Predicted target y, px.
    pub target_y: Option<f64>,
    /// Trail length, px.
    pub trail_len_px: Option<f64>,
    /// Motion direction in the image, rad in (−π/2, π/2].
    pub trail_angle_rad: Option<f64>,
    /// Seeing FWHM, px (median half-maximum width of the field stars).
    pub fwhm_px: Option<f64>,
    /// What the seeing rests on: `stars`, `peaks` or `nominal`.
    pub fwhm_source: Option<String>,
    /// Stellar locus of the brightest detections' widths, px.
    pub fwhm_locus_px: Option<f64>,
    /// FWHM keyword of the header, px.
    pub header_fwhm_px: Option<f64>,
    /// Target peak above the background, DN.
    pub peak_dn: Option<f64>,
    /// Highest raw pixel in the target aperture, DN.
    pub aperture_max_dn: Option<f64>,
    /// Background level, DN.
    pub sky_dn: Option<f64>,
    /// Background noise, DN/px.
    pub sky_rms_dn: Option<f64>,
    /// The sky around the target after the mesh background, DN/px.
    pub local_sky_dn: Option<f64>,
    /// PSF-matched S/N of the target near its ephemeris position.
    pub target_snr: Option<f64>,
    /// Distance of that detection's pixel from the ephemeris position, px.
    pub target_offset_px: Option<f64>,
    /// Gain, e⁻/DN.
    pub gain: Option<f64>,
    /// Saturation, DN.
    pub saturate_dn: Option<f64>,
    /// Zero point, mag.
    pub zero_point: Option<f64>,
    /// How the mask was read.
    pub mask_kind: Option<String>,
    /// Bad pixels (mask, weight, NaN).
    pub n_bad_px: Option<i64>,
    /// Of those, pixels not finite in the image.
    pub n_nonfinite_px: Option<i64>,
    /// Of those, finite pixels excluded by the mask, a zero weight or a bad variance.
    pub n_masked_px: Option<i64>,
    /// Of those, constant no-data fill found in the pixels.
    pub n_fill_px: Option<i64>,
    /// Of those, saturated pixels and their bleed found from the saturation level.
    pub n_saturated_px: Option<i64>,
    /// Of those, cosmic rays and hot pixels found after the background.
    pub n_cosmic_px: Option<i64>,
    /// Detections above the detection threshold.
    pub n_detections: Option<i32>,
    /// Qualifying field stars measured.
    pub n_stars: Option<i32>,
    /// Median field-star ellipticity.
    pub star_e_median: Option<f64>,
    /// Largest field-star ellipticity.
    pub star_e_max: Option<f64>,
    /// Stars under the strict ellipticity threshold.
    pub n_stars_e_strict: Option<i32>,
    /// Stars under the loose ellipticity threshold.
    pub n_stars_e_loose: Option<i32>,
    /// At least `min_stars` stars under the strict threshold.
    pub pass_e_strict: Option<bool>,
    /// At least `min_stars` stars under the loose threshold.
    pub pass_e_loose: Option<bool>,
    /// Catalogue sources that contaminate.
    pub n_contaminants: Option<i32>,
    /// Whether a contaminant rejects the image.
    pub contaminated: Option<bool>,
    /// `ok` or the rejection that stopped the measurement.
    pub status: Status,
    /// Human-readable reason (file, line, value) for a rejection.
    pub reason: Option<String>,
}

/// One row of `stars`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StarRow {
    /// Manifest row of the image.
    pub row: i64,
    /// Image identifier.
    pub image_id: String,
    /// Star number within the image (0 = nearest the target).
    pub star_id: i32,
    /// Windowed centroid x, px.
    pub x: f64,
    /// Windowed centroid y, px.
    pub y: f64,
    /// Distance to the target, px.
    pub dist_target_px: f64,
    /// Peak above the background, DN.
    pub peak_dn: f64,
    /// Window-weighted flux, DN.
    pub flux_w_dn: f64,
    /// Half-maximum FWHM, px.
    pub fwhm_px: Option<f64>,
    /// Windowed e1.
    pub e1: Option<f64>,
    /// Windowed e2.
    pub e2: Option<f64>,
    /// Windowed ellipticity.
    pub e: Option<f64>,
    /// Major-axis angle, rad.
    pub theta_rad: Option<f64>,
    /// Moment flags (bits of `kernels::moments::MomentFlags`).
    pub moment_flags: u32,
    /// Reduced χ² of the star's cross-track profile against the star model.
    pub chi2: Option<f64>,
    /// Whether the star was clipped from the model (above the clip quantile).
    pub clipped: Option<bool>,
}

/// A measured value, or NULL when the measurement gave none (NaN or infinite): every table
/// says "not measured" with NULL, never with NaN.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// One row of `major_axis`. Measured values that came out non-finite are written as NULL.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MajorAxisRow {
    /// Manifest row.
    pub row: i64,
    /// Image identifier.
    pub image_id: String,
    /// Target identifier.
    pub target_id: String,
    /// Windowed centroid x, px.
    pub x: f64,
    /// Windowed centroid y, px.
    pub y: f64,
    /// e1.
    pub e1: f64,
    /// e2.
    pub e2: f64,
    /// Ellipticity.
    pub e: f64,
    /// Major-axis angle θ, rad.
    pub theta_rad: f64,
    /// Motion direction, rad.
    pub motion_angle_rad: f64,
    /// θ − motion, wrapped, rad.
    pub residual_rad: f64,
    /// Trail length, px.
    pub trail_len_px: f64,
    /// Seeing FWHM (moment window), px.
    pub fwhm_px: f64,
    /// Target peak above background, DN.
    pub peak_dn: f64,
    /// Moment flags.
    pub moment_flags: u32,
    /// Baseline amplitude chosen, DN.
    pub baseline_amplitude_dn: Option<f64>,
    /// Baseline FWHM chosen, px.
    pub baseline_fwhm_px: Option<f64>,
    /// Hex cell of the measurement.
    pub bin_index: Option<i64>,
    /// Count in that cell.
    pub bin_count: Option<f64>,
    /// Mean count over non-empty cells.
    pub mean_bin_count: Option<f64>,
    /// `ok`, `no_baselines`, `outside_baseline`, or moment flag names.
    pub flag: String,
}

/// One row of `crosstrack`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CrossTrackRow {
    /// Manifest row.
    pub row: i64,
    /// Image identifier.
    pub image_id: String,
    /// Target identifier.
    pub target_id: String,
    /// Reduced χ² of the target profile against the star model (the paper's).
    pub chi2: Option<f64>,
    /// Reduced χ² with the target's own noise in σ (noise-aware).
    pub chi2_noise: Option<f64>,
    /// Bins in the χ².
    pub n_bins: Option<i32>,
    /// Stars kept in the model.
    pub n_model_stars: Option<i32>,
    /// Star profiles offered to the model.
    pub n_star_profiles: Option<i32>,
    /// χ² clip threshold of the star model.
    pub clip_threshold: Option<f64>,
    /// Profile bin width, px (1/upscale).
    pub bin_px: f64,
    /// Motion angle the aperture was rotated by, rad.
    pub angle_rad: f64,
    /// Target profile (smoothed row medians).
    pub profile: Option<Vec<f64>>,
    /// Model profile scaled to the target.
    pub model: Option<Vec<f64>>,
    /// Model σ per bin, scaled.
    pub model_sigma: Option<Vec<f64>>,
    /// The target profile's own noise σ per bin.
    pub profile_noise: Option<Vec<f64>>,
    /// `ok` or why the χ² is missing.
    pub flag: String,
}

/// The `images` table.
pub fn images() -> TableDef<ImageRow> {
    TableDef {
        name: "images",
        description: "one row per manifest row: metadata, seeing, field-star statistics, viability",
        columns: vec![
            col!(
                "row",
                i64,
                false,
                "",
                "0-based data row of the manifest",
                |r| Some(r.row)
            ),
            col!(
                "image_id",
                str,
                false,
                "",
                "image identifier (manifest image_id, else path[#hdu])",
                |r| Some(r.image_id.as_str())
            ),
            col!("target_id", str, true, "", "target identifier", |r| r
                .target_id
                .as_deref()),
            col!(
                "path",
                str,
                true,
                "",
                "image path as written in the manifest",
                |r| r.path.as_deref()
            ),
            col!("hdu", i32, true, "", "0-based HDU read", |r| r.hdu),
            col!("filter", str, true, "", "band name", |r| r
                .filter
                .as_deref()),
            col!(
                "mjd",
                f64,
                true,
                "d",
                "MJD at exposure start (MJD-OBS or manifest)",
                |r| r.mjd
            ),
            col!("obs_mid", ts, true, "UTC", "mid-exposure time", |r| r
                .obs_mid_us),
            col!("exptime_s", f64, true, "s", "exposure time", |r| r
                .exptime_s),
            col!(
                "exptime_source",
                str,
                true,
                "",
                "manifest or the header keyword used",
                |r| r.exptime_source.as_deref()
            ),
            col!(
                "pixel_scale_arcsec",
                f64,
                true,
                "arcsec/px",
                "pixel scale from the WCS",
                |r| r.pixel_scale_arcsec
            ),
            col!(
                "wcs_form",
                str,
                true,
                "",
                "CD, PC+CDELT, PC00i00j+CDELT or CDELT+CROTA2",
                |r| r.wcs_form.as_deref()
            ),
            col!(
                "wcs_note",
                str,
                true,
                "",
                "distortion terms present and not applied",
                |r| r.wcs_note.as_deref()
            ),
            col!(
                "vmag",
                f64,
                true,
                "mag",
                "target V magnitude (manifest)",
                |r| r.vmag
            ),
            col!(
                "ra_deg",
                f64,
                true,
                "deg",
                "target RA at mid-exposure",
                |r| r.ra_deg
            ),
            col!(
                "dec_deg",
                f64,
                true,
                "deg",
                "target Dec at mid-exposure",
                |r| r.dec_deg
            ),
            col!(
                "rate_arcsec_per_hr",
                f64,
                true,
                "arcsec/h",
                "total non-sidereal rate",
                |r| r.rate_arcsec_per_hr
            ),
            col!(
                "target_x",
                f64,
                true,
                "px",
                "predicted target column (0-based)",
                |r| r.target_x
            ),
            col!(
                "target_y",
                f64,
                true,
                "px",
                "predicted target row (0-based)",
                |r| r.target_y
            ),
            col!(
                "trail_len_px",
                f64,
                true,
                "px",
                "trail length = rate × exposure through the WCS",
                |r| r.trail_len_px
            ),
            col!(
                "trail_angle_rad",
                f64,
                true,
                "rad",
                "motion direction in the image, (−π/2, π/2]",
                |r| r.trail_angle_rad
            ),
            col!(
                "fwhm_px",
                f64,
                true,
                "px",
                "seeing: median half-maximum width of field stars",
                |r| r.fwhm_px
            ),
            col!(
                "fwhm_source",
                str,
                true,
                "",
                "stars (qualifying field stars), peaks (none qualified: brightest detections) or nominal (survey seeing)",
                |r| r.fwhm_source.as_deref()
            ),
            col!(
                "fwhm_locus_px",
                f64,
                true,
                "px",
                "stellar locus (densest cluster, ±15 %) of the widths of the 50 brightest detections; the seeing must lie within detection.max_seeing_locus_offset of it",
                |r| r.fwhm_locus_px
            ),
            col!(
                "header_fwhm_px",
                f64,
                true,
                "px",
                "FWHM keyword of the header",
                |r| r.header_fwhm_px
            ),
            col!(
                "peak_dn",
                f64,
                true,
                "DN",
                "target peak above the background",
                |r| r.peak_dn
            ),
            col!(
                "aperture_max_dn",
                f64,
                true,
                "DN",
                "highest raw pixel in the target aperture",
                |r| r.aperture_max_dn
            ),
            col!("sky_dn", f64, true, "DN", "background level", |r| r.sky_dn),
            col!(
                "sky_rms_dn",
                f64,
                true,
                "DN",
                "background noise per pixel",
                |r| r.sky_rms_dn
            ),
            col!(
                "local_sky_dn",
                f64,
                true,
                "DN",
                "clipped sky in an annulus around the target after the mesh background (≈ 0)",
                |r| r.local_sky_dn
            ),
            col!(
                "target_snr",
                f64,
                true,
                "",
                "PSF-matched S/N of the target within one FWHM of its ephemeris position",
                |r| r.target_snr
            ),
            col!(
                "target_offset_px",
                f64,
                true,
                "px",
                "distance of that detection's pixel from the ephemeris position",
                |r| r.target_offset_px
            ),
            col!("gain", f64, true, "e-/DN", "gain (header)", |r| r.gain),
            col!("saturate_dn", f64, true, "DN", "saturation (header)", |r| r
                .saturate_dn),
            col!("zero_point", f64, true, "mag", "zero point (header)", |r| r
                .zero_point),
            col!(
                "mask_kind",
                str,
                true,
                "",
                "bits:<mask> or codes, or none",
                |r| r.mask_kind.as_deref()
            ),
            col!(
                "n_bad_px",
                i64,
                true,
                "",
                "pixels masked, zero-weight, not finite, saturated or no-data fill",
                |r| r.n_bad_px
            ),
            col!(
                "n_nonfinite_px",
                i64,
                true,
                "",
                "of n_bad_px: pixels not finite in the image (NaN, ±inf)",
                |r| r.n_nonfinite_px
            ),
            col!(
                "n_masked_px",
                i64,
                true,
                "",
                "of n_bad_px: finite pixels the mask, a zero weight or a non-positive variance excludes",
                |r| r.n_masked_px
            ),
            col!(
                "n_fill_px",
                i64,
                true,
                "",
                "of n_bad_px: constant no-data fill found in the pixels",
                |r| r.n_fill_px
            ),
            col!(
                "n_saturated_px",
                i64,
                true,
                "",
                "of n_bad_px: saturated pixels and their bleed (not already masked)",
                |r| r.n_saturated_px
            ),
            col!(
                "n_cosmic_px",
                i64,
                true,
                "",
                "of n_bad_px: cosmic rays and hot pixels, sharper than any PSF (not already masked)",
                |r| r.n_cosmic_px
            ),
            col!(
                "n_detections",
                i32,
                true,
                "",
                "local maxima above the detection threshold",
                |r| r.n_detections
            ),
            col!(
                "n_stars",
                i32,
                true,
                "",
                "qualifying field stars measured",
                |r| r.n_stars
            ),
            col!(
                "star_e_median",
                f64,
                true,
                "",
                "median field-star ellipticity",
                |r| r.star_e_median
            ),
            col!(
                "star_e_max",
                f64,
                true,
                "",
                "largest field-star ellipticity",
                |r| r.star_e_max
            ),
            col!(
                "n_stars_e_strict",
                i32,
                true,
                "",
                "stars with e below star_filter.ellipticity_strict",
                |r| r.n_stars_e_strict
            ),
            col!(
                "n_stars_e_loose",
                i32,
                true,
                "",
                "stars with e below star_filter.ellipticity_loose",
                |r| r.n_stars_e_loose
            ),
            col!(
                "pass_e_strict",
                bool,
                true,
                "",
                "at least star_filter.min_stars stars below the strict threshold",
                |r| r.pass_e_strict
            ),
            col!(
                "pass_e_loose",
                bool,
                true,
                "",
                "at least star_filter.min_stars stars below the loose threshold",
                |r| r.pass_e_loose
            ),
            col!(
                "n_contaminants",
                i32,
                true,
                "",
                "catalogue sources that contaminate the target",
                |r| r.n_contaminants
            ),
            col!(
                "contaminated",
                bool,
                true,
                "",
                "a static source rejects the image",
                |r| r.contaminated
            ),
            col!(
                "status",
                str,
                false,
                "",
                "ok or a rejection code",
                |r| Some(r.status.code())
            ),
            col!(
                "reason",
                str,
                true,
                "",
                "why the image was rejected (file, line, value)",
                |r| r.reason.as_deref()
            ),
        ],
    }
}

/// The `stars` table.
pub fn stars() -> TableDef<StarRow> {
    TableDef {
        name: "stars",
        description: "field stars measured for the seeing, the ellipticity filter and the cross-track model",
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
                "star_id",
                i32,
                false,
                "",
                "star number in the image, 0 = nearest the target",
                |r| Some(r.star_id)
            ),
            col!("x", f64, false, "px", "windowed centroid column", |r| Some(
                r.x
            )),
            col!("y", f64, false, "px", "windowed centroid row", |r| Some(
                r.y
            )),
            col!(
                "dist_target_px",
                f64,
                false,
                "px",
                "distance to the target",
                |r| Some(r.dist_target_px)
            ),
            col!(
                "peak_dn",
                f64,
                false,
                "DN",
                "peak above the background",
                |r| Some(r.peak_dn)
            ),
            col!("flux_w_dn", f64, false, "DN", "window-weighted flux", |r| {
                Some(r.flux_w_dn)
            }),
            col!("fwhm_px", f64, true, "px", "half-maximum FWHM", |r| r
                .fwhm_px),
            col!(
                "e1",
                f64,
                true,
                "",
                "windowed e1 = (I11−I22)/(I11+I22)",
                |r| r.e1
            ),
            col!("e2", f64, true, "", "windowed e2 = 2 I12/(I11+I22)", |r| r
                .e2),
            col!("e", f64, true, "", "windowed ellipticity", |r| r.e),
            col!("theta_rad", f64, true, "rad", "major-axis angle", |r| r
                .theta_rad),
            col!(
                "moment_flags",
                u32,
                false,
                "",
                "kernels::moments::MomentFlags bits",
                |r| Some(r.moment_flags)
            ),
            col!(
                "chi2",
                f64,
                true,
                "",
                "reduced χ² of the star's cross-track profile against the model",
                |r| r.chi2
            ),
            col!(
                "clipped",
                bool,
                true,
                "",
                "left out of the model (above the clip quantile)",
                |r| r.clipped
            ),
        ],
    }
}

/// The `major_axis` table.
pub fn major_axis() -> TableDef<MajorAxisRow> {
    TableDef {
        name: "major_axis",
        description: "technique (i): target windowed moments, residual angle, baseline cell",
        columns: vec![
            col!("row", i64, false, "", "manifest row", |r| Some(r.row)),
            col!("image_id", str, false, "", "image identifier", |r| Some(
                r.image_id.as_str()
            )),
            col!("target_id", str, false, "", "target identifier", |r| Some(
                r.target_id.as_str()
            )),
            col!(
                "x",
                f64,
                true,
                "px",
                "windowed centroid column",
                |r| finite(r.x)
            ),
            col!("y", f64, true, "px", "windowed centroid row", |r| finite(
                r.y
            )),
            col!("e1", f64, true, "", "windowed e1", |r| finite(r.e1)),
            col!("e2", f64, true, "", "windowed e2", |r| finite(r.e2)),
            col!("e", f64, true, "", "windowed ellipticity", |r| finite(r.e)),
            col!("theta_rad", f64, true, "rad", "major-axis angle", |r| {
                finite(r.theta_rad)
            }),
            col!(
                "motion_angle_rad",
                f64,
                false,
                "rad",
                "ephemeris motion direction in the image",
                |r| Some(r.motion_angle_rad)
            ),
            col!(
                "residual_rad",
                f64,
                true,
                "rad",
                "θ − motion wrapped to (−π/2, π/2]",
                |r| finite(r.residual_rad)
            ),
            col!("trail_len_px", f64, false, "px", "trail length", |r| Some(
                r.trail_len_px
            )),
            col!(
                "fwhm_px",
                f64,
                true,
                "px",
                "seeing FWHM (moment window)",
                |r| finite(r.fwhm_px)
            ),
            col!(
                "peak_dn",
                f64,
                true,
                "DN",
                "target peak above the background",
                |r| finite(r.peak_dn)
            ),
            col!(
                "moment_flags",
                u32,
                false,
                "",
                "kernels::moments::MomentFlags bits",
                |r| Some(r.moment_flags)
            ),
            col!(
                "baseline_amplitude_dn",
                f64,
                true,
                "DN",
                "amplitude of the baseline used",
                |r| r.baseline_amplitude_dn
            ),
            col!(
                "baseline_fwhm_px",
                f64,
                true,
                "px",
                "FWHM of the baseline used",
                |r| r.baseline_fwhm_px
            ),
            col!(
                "bin_index",
                i64,
                true,
                "",
                "hex cell of (trail, residual)",
                |r| r.bin_index
            ),
            col!(
                "bin_count",
                f64,
                true,
                "",
                "solitary-asteroid count in that cell",
                |r| r.bin_count
            ),
            col!(
                "mean_bin_count",
                f64,
                true,
                "",
                "mean count over the baseline's non-empty cells",
                |r| r.mean_bin_count
            ),
            col!(
                "flag",
                str,
                false,
                "",
                "ok, no_baselines, outside_baseline or moment flags",
                |r| Some(r.flag.as_str())
            ),
        ],
    }
}

/// The `crosstrack` table.
pub fn crosstrack() -> TableDef<CrossTrackRow> {
    TableDef {
        name: "crosstrack",
        description: "technique (ii): target cross-track profile against the field-star model",
        columns: vec![
            col!("row", i64, false, "", "manifest row", |r| Some(r.row)),
            col!("image_id", str, false, "", "image identifier", |r| Some(
                r.image_id.as_str()
            )),
            col!("target_id", str, false, "", "target identifier", |r| Some(
                r.target_id.as_str()
            )),
            col!(
                "chi2",
                f64,
                true,
                "",
                "reduced χ² of target against model (the paper's: σ = the stars' scatter)",
                |r| r.chi2
            ),
            col!(
                "chi2_noise",
                f64,
                true,
                "",
                "reduced χ² with σ² = stars' scatter² + the target profile's own noise²",
                |r| r.chi2_noise
            ),
            col!("n_bins", i32, true, "", "profile bins in the χ²", |r| r
                .n_bins),
            col!(
                "n_model_stars",
                i32,
                true,
                "",
                "stars kept in the model",
                |r| r.n_model_stars
            ),
            col!(
                "n_star_profiles",
                i32,
                true,
                "",
                "star profiles offered to the model",
                |r| r.n_star_profiles
            ),
            col!(
                "clip_threshold",
                f64,
                true,
                "",
                "star χ² above which stars were clipped",
                |r| r.clip_threshold
            ),
            col!(
                "bin_px",
                f64,
                false,
                "px",
                "profile bin width (1/upscale)",
                |r| Some(r.bin_px)
            ),
            col!(
                "angle_rad",
                f64,
                false,
                "rad",
                "motion angle the aperture was rotated by",
                |r| Some(r.angle_rad)
            ),
            col!(
                "profile",
                list,
                true,
                "DN",
                "target profile: smoothed row medians",
                |r| r.profile.as_deref()
            ),
            col!(
                "model",
                list,
                true,
                "DN",
                "star model scaled and shifted to the target",
                |r| r.model.as_deref()
            ),
            col!(
                "model_sigma",
                list,
                true,
                "DN",
                "model σ per bin, scaled",
                |r| r.model_sigma.as_deref()
            ),
            col!(
                "profile_noise",
                list,
                true,
                "DN",
                "target profile's own photon and sky noise σ per bin",
                |r| r.profile_noise.as_deref()
            ),
            col!("flag", str, false, "", "ok or why χ² is missing", |r| {
                Some(r.flag.as_str())
            }),
        ],
    }
}
