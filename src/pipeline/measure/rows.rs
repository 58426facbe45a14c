//! The one place where stage results become table rows: the `images` row is started from the
//! manifest row and each stage records its columns on it; `stars`, `major_axis` and
//! `crosstrack` rows are built whole from the stages' results.

use super::binary::BinaryStage;
use super::techniques::{CrossTrack, MajorAxis, StarFit};
use super::{Aperture, BadPixels, Exposure, FieldStars, Loaded, Motion, Placement};
use crate::core::angle::wrap_pi;
use crate::core::config::{CrossTrackParams, StarFilterConfig};
use crate::fits::Wcs;
use crate::kernels::background::Background;
use crate::kernels::moments::MomentFlags;
use crate::kernels::stats::median_finite;
use crate::pipeline::manifest::{ManifestRow, RowError};
use crate::pipeline::static_sources::position_angle_deg;
use crate::table::Status;
use crate::table::binary_fit::BinaryFitRow;
use crate::table::measurements::{CrossTrackRow, ImageRow, MajorAxisRow, StarRow};

/// The `images` row of a valid manifest row, before anything is measured (status `ok`).
pub fn image_row(m: &ManifestRow) -> ImageRow {
    ImageRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        target_id: Some(m.target_id.clone()),
        path: Some(m.image_path.clone()),
        vmag: m.vmag,
        ra_deg: Some(m.ra_deg),
        dec_deg: Some(m.dec_deg),
        rate_arcsec_per_hr: Some(m.dra_cosdec_arcsec_per_hr.hypot(m.ddec_arcsec_per_hr)),
        status: Status::Ok,
        ..ImageRow::default()
    }
}

/// The `images` row of a manifest row that failed validation.
pub fn row_error_image(e: &RowError) -> ImageRow {
    ImageRow {
        row: e.row as i64,
        image_id: e.image_id.clone(),
        target_id: e.target_id.clone(),
        path: e.image_path.clone(),
        status: Status::BadManifestRow,
        reason: Some(format!("manifest {e}")),
        ..ImageRow::default()
    }
}

/// Stage *load*: the HDU and the header values (the manifest's filter wins).
pub fn record_loaded(row: &mut ImageRow, m: &ManifestRow, l: &Loaded) {
    row.hdu = Some(l.img.hdu_index as i32);
    row.filter = m.filter.clone().or(l.meta.filter.clone());
    row.gain = l.meta.gain;
    row.saturate_dn = l.meta.saturate_dn;
    row.zero_point = l.meta.zero_point;
    row.header_fwhm_px = l.meta.header_fwhm_px;
}

/// Stage *exposure*.
pub fn record_exposure(row: &mut ImageRow, e: &Exposure) {
    row.exptime_s = Some(e.exptime_s);
    row.exptime_source = Some(e.source.clone());
    row.mjd = e.mjd;
    row.obs_mid_us = e.obs_mid_us();
}

/// Stage *wcs*.
pub fn record_wcs(row: &mut ImageRow, wcs: &Wcs) {
    row.pixel_scale_arcsec = Some(wcs.pixel_scale_arcsec());
    row.wcs_form = Some(wcs.form.into());
    row.wcs_note = wcs.ignored.clone();
}

/// Stage *bad pixels*.
pub fn record_bad_pixels(row: &mut ImageRow, b: &BadPixels) {
    row.mask_kind = Some(b.mask_kind.clone());
    row.n_bad_px = Some(b.n_bad as i64);
    row.n_nonfinite_px = Some(b.n_nonfinite as i64);
    row.n_masked_px = Some(b.n_masked as i64);
    row.n_fill_px = Some(b.n_fill as i64);
    row.n_saturated_px = Some(b.n_saturated as i64);
    row.n_cosmic_px = Some(b.n_cosmic as i64);
}

/// Stage *target placement*.
pub fn record_placement(row: &mut ImageRow, p: &Placement) {
    row.target_x = Some(p.x);
    row.target_y = Some(p.y);
}

/// Stage *motion*.
pub fn record_motion(row: &mut ImageRow, m: &Motion) {
    row.trail_len_px = Some(m.trail_px);
    row.trail_angle_rad = Some(m.angle_rad);
}

/// Stage *background*.
pub fn record_background(row: &mut ImageRow, bg: &Background) {
    row.sky_dn = Some(bg.global_level);
    row.sky_rms_dn = Some(bg.global_rms);
}

/// Stage *field stars*: detections, seeing, and the ellipticity filter (paper §6).
pub fn record_field_stars(row: &mut ImageRow, s: &FieldStars, sf: &StarFilterConfig) {
    row.n_detections = Some(s.n_detections as i32);
    row.fwhm_px = Some(s.fwhm);
    row.fwhm_source = Some(s.fwhm_source.to_string());
    row.fwhm_locus_px = s.locus.map(|l| l.0);
    row.n_stars = Some(s.len() as i32);
    let mut es = s.ellipticities();
    let strict = es.iter().filter(|&&e| e < sf.ellipticity_strict).count();
    let loose = es.iter().filter(|&&e| e < sf.ellipticity_loose).count();
    row.n_stars_e_strict = Some(strict as i32);
    row.n_stars_e_loose = Some(loose as i32);
    row.pass_e_strict = Some(strict >= sf.min_stars);
    row.pass_e_loose = Some(loose >= sf.min_stars);
    row.star_e_max = es.iter().copied().reduce(f64::max);
    row.star_e_median = (!es.is_empty()).then(|| median_finite(&mut es));
}

/// Stage *target aperture*.
pub fn record_aperture(row: &mut ImageRow, a: &Aperture) {
    row.aperture_max_dn = a.raw_max.is_finite().then_some(a.raw_max);
    row.peak_dn = a.peak.is_finite().then_some(a.peak);
    row.local_sky_dn = a.local_sky.map(|(level, _)| level);
    row.target_snr = a.matched.map(|m| m.snr);
    row.target_offset_px = a.matched.map(|m| {
        let (x, y) = (
            row.target_x.unwrap_or(f64::NAN),
            row.target_y.unwrap_or(f64::NAN),
        );
        (m.x as f64 - x).hypot(m.y as f64 - y)
    });
}

/// Stage *contamination*.
pub fn record_contaminants(row: &mut ImageRow, n: usize) {
    row.n_contaminants = Some(n as i32);
    row.contaminated = Some(n > 0);
}

/// The `stars` rows; `fits` (empty before technique (ii)) adds each star's model χ².
pub fn star_rows(m: &ManifestRow, s: &FieldStars, fits: &[Option<StarFit>]) -> Vec<StarRow> {
    s.stars
        .iter()
        .enumerate()
        .map(|(i, st)| {
            let mo = &st.moments;
            let ok = mo.flags.usable();
            let fit = fits.get(i).copied().flatten();
            StarRow {
                row: m.row as i64,
                image_id: m.image_id.clone(),
                star_id: i as i32,
                x: mo.x,
                y: mo.y,
                dist_target_px: st.dist_target_px,
                peak_dn: st.peak.value,
                flux_w_dn: mo.flux_w,
                fwhm_px: Some(st.fwhm_px),
                e1: ok.then_some(mo.shape.e1),
                e2: ok.then_some(mo.shape.e2),
                e: ok.then_some(mo.shape.e),
                theta_rad: ok.then_some(mo.shape.theta),
                moment_flags: mo.flags.bits(),
                chi2: fit.and_then(|f| f.chi2),
                clipped: fit.map(|f| f.clipped),
            }
        })
        .collect()
}

/// The `major_axis` row.
pub fn major_axis_row(m: &ManifestRow, a: &MajorAxis) -> MajorAxisRow {
    let mo = &a.moments;
    let b = a.baseline.as_ref();
    let cell = b.and_then(|b| b.cell);
    MajorAxisRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        target_id: m.target_id.clone(),
        x: mo.x,
        y: mo.y,
        e1: mo.shape.e1,
        e2: mo.shape.e2,
        e: mo.shape.e,
        theta_rad: mo.shape.theta,
        motion_angle_rad: a.motion.angle_rad,
        residual_rad: a.residual_rad,
        trail_len_px: a.motion.trail_px,
        fwhm_px: a.fwhm_px,
        peak_dn: a.peak_dn,
        moment_flags: mo.flags.bits(),
        baseline_amplitude_dn: b.map(|b| b.amplitude_dn),
        baseline_fwhm_px: b.map(|b| b.fwhm_px),
        mean_bin_count: b.map(|b| b.mean_count),
        bin_index: cell.map(|c| c.0 as i64),
        bin_count: cell.map(|c| c.1),
        flag: a.flag.clone(),
    }
}

/// The `crosstrack` row.
pub fn crosstrack_row(
    m: &ManifestRow,
    c: &CrossTrack,
    angle_rad: f64,
    p: &CrossTrackParams,
) -> CrossTrackRow {
    let fit = c.fit.as_ref();
    CrossTrackRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        target_id: m.target_id.clone(),
        chi2: fit.map(|f| f.chi2),
        chi2_noise: c.chi2_noise,
        n_bins: fit.map(|f| f.n_bins as i32),
        n_model_stars: c.model_stars.map(|s| s.0 as i32),
        n_star_profiles: c.n_star_profiles.map(|n| n as i32),
        clip_threshold: c.model_stars.map(|s| s.1),
        bin_px: 1.0 / p.upscale as f64,
        angle_rad,
        profile: c.profile.clone(),
        model: fit.map(|f| f.model.clone()),
        model_sigma: fit.map(|f| f.model_sigma.clone()),
        profile_noise: c.profile_noise.clone(),
        flag: c.flag.into(),
    }
}

/// The `binary_fit` row (technique (iii)); `wcs`, when the image has one, gives arcseconds
/// and the sky angle.
pub fn binary_fit_row(
    m: &ManifestRow,
    b: &BinaryStage,
    wcs: Option<&Wcs>,
    motion: &Motion,
) -> BinaryFitRow {
    let mut row = BinaryFitRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        target_id: m.target_id.clone(),
        n_psf_stars: b.psf.map(|p| p.n_stars as i32),
        psf_star_chi2: b.psf.map(|p| p.star_chi2_median).filter(|c| c.is_finite()),
        flag: b.flag.into(),
        ..BinaryFitRow::default()
    };
    if let Some(f) = &b.fit {
        let finite = |v: f64| v.is_finite().then_some(v);
        row.n_pixels = Some(f.n_pixels as i32);
        row.x = Some(f.single.x);
        row.y = Some(f.single.y);
        row.flux_dn = Some(f.single.flux);
        row.chi2_single = finite(f.chi2_single);
        row.chi2_binary = finite(f.chi2_binary);
        row.delta_chi2 = finite(f.delta_chi2);
        row.flux_ratio = finite(f.companion.flux / f.primary.flux);
        if f.companion.flux > 0.0 {
            let (p1, p2) = (&f.primary, &f.companion);
            row.separation_px = finite(f.separation_px.0);
            row.separation_err_px = finite(f.separation_px.1);
            row.pa_image_rad = finite(f.position_angle_rad.0);
            row.pa_err_rad = finite(f.position_angle_rad.1);
            row.pa_motion_rad = finite(wrap_pi(f.position_angle_rad.0 - motion.angle_rad));
            if let Some(wcs) = wcs {
                row.separation_arcsec = finite(f.separation_px.0 * wcs.pixel_scale_arcsec());
                let (r1, d1) = wcs.pixel_to_world(p1.x, p1.y);
                let (r2, d2) = wcs.pixel_to_world(p2.x, p2.y);
                row.pa_sky_deg = finite(position_angle_deg(r1, d1, r2, d2));
            }
            row.delta_mag = finite(f.delta_mag.0);
            row.delta_mag_err = finite(f.delta_mag.1);
        }
    }
    if let Some(e) = &b.excess {
        row.moment_excess_px2 = e.excess_px2.is_finite().then_some(e.excess_px2);
        row.moment_axis_rad = e.axis_rad.is_finite().then_some(e.axis_rad);
    }
    if let Some(n) = &b.null {
        row.null_draws = Some(n.n_draws as i32);
        row.null_mean = Some(n.mean);
        row.null_scale = Some(n.scale);
        row.null_dof = Some(n.dof);
        row.p_single = n.p_single.is_finite().then_some(n.p_single);
        row.p_single_err = n.p_single_err.is_finite().then_some(n.p_single_err);
        row.p_empirical = Some(n.p_empirical);
    }
    row.null_method = b.null_method.map(|m| m.name().to_string());
    if let Some(s) = &b.stamps {
        row.stamp_x0 = Some(s.x0 as i32);
        row.stamp_y0 = Some(s.y0 as i32);
        row.stamp_width = Some(s.width as i32);
        row.stamp_data = Some(s.data.clone());
        row.stamp_single = Some(s.single.clone());
        row.stamp_binary = Some(s.binary.clone());
        row.stamp_sigma = Some(s.sigma.clone());
    }
    row
}

/// Lower-case names of the set moment flags, `|`-separated.
pub fn flag_names(f: MomentFlags) -> String {
    let names: Vec<String> = f
        .iter_names()
        .map(|(n, _)| n.to_ascii_lowercase())
        .collect();
    if names.is_empty() {
        "ok".into()
    } else {
        names.join("|")
    }
}
