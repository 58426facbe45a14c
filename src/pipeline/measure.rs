//! One image, start to finish (paper §3.2, §4, §5, §6): read the image and its companions,
//! place the target through the WCS, estimate the background, select field stars, measure the
//! seeing and the stars' ellipticities, apply the viability rules and the contamination check,
//! then measure the target with both techniques. Every failure is a [`Rejection`] with a
//! stable code and a reason naming the file; nothing here panics on input.

use ndarray::{Array2, s};

use super::catalog::Catalog;
use super::manifest::{Manifest, ManifestRow, RowError};
use crate::core::Config;
use crate::core::angle::{residual_angle, wrap_half_pi};
use crate::fits::mask::{apply_mask, apply_variance, apply_weight, mask_kind};
use crate::fits::{FitsImage, HduSelector, ImageMeta, Wcs, read_image};
use crate::kernels::background::estimate_background;
use crate::kernels::baseline::{BaselineMap, choose_baseline};
use crate::kernels::crosstrack::{
    Profile, aperture_side, build_star_model, crosstrack_profile, fit_target,
};
use crate::kernels::detect::{Peak, isolated, local_maxima};
use crate::kernels::fwhm::star_fwhm;
use crate::kernels::moments::{MomentFlags, Moments, weighted_moments};
use crate::kernels::stats::median_finite;
use crate::table::measurements::{CrossTrackRow, ImageRow, MajorAxisRow, StarRow};

/// A named rejection: a stable code for SQL and a reason for people.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// Stable code (`file_missing`, `no_wcs`, `too_few_stars`, …).
    pub code: String,
    /// What happened, with the file or value.
    pub reason: String,
}

impl Rejection {
    fn new(code: impl Into<String>, reason: impl Into<String>) -> Rejection {
        Rejection {
            code: code.into(),
            reason: reason.into(),
        }
    }
}

/// What the measurement needs besides the row.
pub struct Context<'a> {
    /// Thresholds.
    pub config: &'a Config,
    /// The manifest (paths are resolved against its folder).
    pub manifest: &'a Manifest,
    /// Static-source catalogue, if given.
    pub catalog: Option<&'a Catalog>,
    /// Baseline maps for technique (i) hits, if given.
    pub baselines: Option<&'a [BaselineMap]>,
    /// Permit absolute paths and `..` in the manifest.
    pub allow_outside_paths: bool,
}

/// The rows one image contributes to the four tables.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageResult {
    /// Its `images` row (always).
    pub image: ImageRow,
    /// Its field stars.
    pub stars: Vec<StarRow>,
    /// Technique (i), for accepted images.
    pub major_axis: Option<MajorAxisRow>,
    /// Technique (ii), for accepted images.
    pub crosstrack: Option<CrossTrackRow>,
}

/// Days from the MJD epoch to the Unix epoch.
const MJD_UNIX_EPOCH: f64 = 40587.0;

/// The `images` row of a manifest row that failed validation.
pub fn rejected_row(e: &RowError) -> ImageResult {
    ImageResult {
        image: ImageRow {
            row: e.row as i64,
            image_id: e.image_id.clone(),
            target_id: e.target_id.clone(),
            path: e.image_path.clone(),
            status: "bad_manifest_row".into(),
            reason: Some(format!("manifest {e}")),
            ..ImageRow::default()
        },
        ..ImageResult::default()
    }
}

/// Measures one valid manifest row; always returns its `images` row.
pub fn measure_image(m: &ManifestRow, ctx: &Context) -> ImageResult {
    let mut out = ImageResult {
        image: ImageRow {
            row: m.row as i64,
            image_id: m.image_id.clone(),
            target_id: Some(m.target_id.clone()),
            path: Some(m.image_path.clone()),
            vmag: m.vmag,
            ra_deg: Some(m.ra_deg),
            dec_deg: Some(m.dec_deg),
            rate_arcsec_per_hr: Some(m.dra_cosdec_arcsec_per_hr.hypot(m.ddec_arcsec_per_hr)),
            status: "ok".into(),
            ..ImageRow::default()
        },
        ..ImageResult::default()
    };
    if let Err(r) = measure_into(m, ctx, &mut out) {
        out.image.status = r.code;
        // Every reason names the image, so a log line or a CSV export stands on its own.
        out.image.reason = Some(if r.reason.contains(&m.image_path) {
            r.reason
        } else {
            format!("{}: {}", m.image_path, r.reason)
        });
        out.major_axis = None;
        out.crosstrack = None;
    }
    out
}

/// Reads a companion image (mask, variance, weight) of the same shape.
fn companion(
    kind: &str,
    p: &str,
    ctx: &Context,
    shape: (usize, usize),
) -> Result<FitsImage, Rejection> {
    let path = ctx
        .manifest
        .resolve(p, ctx.allow_outside_paths)
        .map_err(|e| Rejection::new("path_outside_manifest", format!("{kind}_path {e}")))?;
    let img = read_image(&path, &HduSelector::Auto, ctx.config.detection.max_pixels)
        .map_err(|e| Rejection::new(format!("{kind}_{}", e.code()), format!("{kind}: {e}")))?;
    if img.data.dim() != shape {
        return Err(Rejection::new(
            format!("{kind}_shape_mismatch"),
            format!(
                "{kind} {}: {}×{} pixels, image has {}×{}",
                path.display(),
                img.data.dim().1,
                img.data.dim().0,
                shape.1,
                shape.0
            ),
        ));
    }
    Ok(img)
}

/// Whether the `(2h+1)²` box around (cx, cy) lies inside the image with no bad pixel.
fn clean_box(bad: &Array2<bool>, cx: isize, cy: isize, h: isize) -> bool {
    let (ny, nx) = bad.dim();
    if cx - h < 0 || cy - h < 0 || cx + h >= nx as isize || cy + h >= ny as isize {
        return false;
    }
    !bad.slice(s![cy - h..=cy + h, cx - h..=cx + h])
        .iter()
        .any(|&b| b)
}

/// Half-side of the cutout a cross-track profile reads (see `kernels::crosstrack`).
fn cutout_half(fwhm: f64, factor: f64) -> isize {
    let side = aperture_side(fwhm, factor);
    (side as f64 * 0.5 * std::f64::consts::SQRT_2).ceil() as isize + 2
}

fn measure_into(m: &ManifestRow, ctx: &Context, out: &mut ImageResult) -> Result<(), Rejection> {
    let cfg = ctx.config;
    let det = &cfg.detection;
    let path = ctx
        .manifest
        .resolve(&m.image_path, ctx.allow_outside_paths)
        .map_err(|e| Rejection::new("path_outside_manifest", format!("image_path {e}")))?;
    let img = read_image(&path, &m.hdu, det.max_pixels)
        .map_err(|e| Rejection::new(e.code(), e.to_string()))?;
    let row = &mut out.image;
    row.hdu = Some(img.hdu_index as i32);
    let meta = ImageMeta::from_header(&img.header);
    row.filter = m.filter.clone().or(meta.filter.clone());
    row.gain = meta.gain;
    row.saturate_dn = meta.saturate_dn;
    row.zero_point = meta.zero_point;
    row.header_fwhm_px = meta.header_fwhm_px;
    let exptime = match (m.exptime_s, meta.exptime_s) {
        (Some(t), _) => {
            row.exptime_source = Some("manifest".into());
            t
        }
        (None, Some((t, key))) => {
            row.exptime_source = Some(key.into());
            t
        }
        (None, None) => {
            if let Some((key, raw)) = &meta.exptime_invalid {
                return Err(Rejection::new(
                    "bad_exptime",
                    format!(
                        "{}: {key} = `{raw}` in HDU {} is not a positive exposure time (give exptime_s in the manifest to override)",
                        path.display(),
                        img.hdu_index
                    ),
                ));
            }
            return Err(Rejection::new(
                "no_exptime",
                format!(
                    "{}: no positive EXPTIME/EXPOSURE in HDU {} and no exptime_s in the manifest",
                    path.display(),
                    img.hdu_index
                ),
            ));
        }
    };
    row.exptime_s = Some(exptime);
    row.mjd = m.mjd.or(meta.mjd_start);
    row.obs_mid_us = row
        .mjd
        .map(|mjd| ((mjd + exptime / 2.0 / 86400.0 - MJD_UNIX_EPOCH) * 86400e6).round() as i64);
    let wcs = Wcs::from_header(&img.header)
        .map_err(|e| Rejection::new(e.code(), format!("{}: {e}", path.display())))?;
    row.pixel_scale_arcsec = Some(wcs.pixel_scale_arcsec());
    row.wcs_form = Some(wcs.form.into());
    row.wcs_note = wcs.ignored.clone();

    // Bad pixels: non-finite, mask, zero weight, non-positive variance.
    let shape = img.data.dim();
    let mut bad = img.data.mapv(|v| !v.is_finite());
    row.mask_kind = Some("none".into());
    if let Some(p) = &m.mask_path {
        let mk = companion("mask", p, ctx, shape)?;
        let kind = mask_kind(&mk.header, &img.header, &cfg.mask);
        apply_mask(&mut bad, &mk.data, &kind, &cfg.mask);
        row.mask_kind = Some(kind.label());
    }
    if let Some(p) = &m.variance_path {
        apply_variance(&mut bad, &companion("variance", p, ctx, shape)?.data);
    }
    if let Some(p) = &m.weight_path {
        apply_weight(&mut bad, &companion("weight", p, ctx, shape)?.data);
    }
    let n_bad = bad.iter().filter(|&&b| b).count();
    row.n_bad_px = Some(n_bad as i64);
    if n_bad == bad.len() {
        return Err(Rejection::new(
            "no_valid_pixels",
            format!("{}: every pixel is masked or not finite", path.display()),
        ));
    }

    // Target position, motion and trail through the WCS.
    let (ny, nx) = shape;
    let (tx, ty) = wcs
        .world_to_pixel(m.ra_deg, m.dec_deg)
        .filter(|&(x, y)| x >= -0.5 && y >= -0.5 && x < nx as f64 - 0.5 && y < ny as f64 - 0.5)
        .ok_or_else(|| {
            Rejection::new(
                "target_off_image",
                format!(
                    "RA {:.6} Dec {:.6} falls outside the {nx}×{ny} image {}",
                    m.ra_deg,
                    m.dec_deg,
                    path.display()
                ),
            )
        })?;
    row.target_x = Some(tx);
    row.target_y = Some(ty);
    let (vx, vy) = wcs
        .motion_px_per_hr(
            m.ra_deg,
            m.dec_deg,
            m.dra_cosdec_arcsec_per_hr,
            m.ddec_arcsec_per_hr,
        )
        .ok_or_else(|| Rejection::new("bad_wcs", "no WCS Jacobian at the target (pole?)"))?;
    let trail = vx.hypot(vy) * exptime / 3600.0;
    let motion = wrap_half_pi(vy.atan2(vx));
    row.trail_len_px = Some(trail);
    row.trail_angle_rad = Some(motion);

    // Background.
    let bg = estimate_background(
        img.data.view(),
        bad.view(),
        det.back_size_px,
        det.back_filter,
        det.clip_sigma,
    )
    .map_err(|e| Rejection::new("background_failed", format!("{}: {e}", path.display())))?;
    row.sky_dn = Some(bg.global_level);
    row.sky_rms_dn = Some(bg.global_rms);
    let rms = bg.global_rms;
    if !(rms > 0.0) {
        return Err(Rejection::new(
            "flat_image",
            format!(
                "{}: background noise is {rms}; no detection possible",
                path.display()
            ),
        ));
    }
    let mut sub = img.data.clone();
    bg.subtract_from(&mut sub);

    // Field stars.
    let peaks = local_maxima(sub.view(), bad.view(), det.detect_snr * rms, 2);
    row.n_detections = Some(peaks.len() as i32);
    let linear_limit = cfg
        .viability
        .linearity_dn
        .min(meta.saturate_dn.unwrap_or(f64::INFINITY));
    // Bright, linear peaks with a measurable half-maximum width, each measured once:
    // (index into `peaks`, FWHM).
    let bright: Vec<(usize, f64)> = peaks
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            p.value >= det.star_min_snr * rms
                && p.value + bg.level_at(p.x as f64, p.y as f64) < linear_limit
        })
        .filter_map(|(i, p)| star_fwhm(sub.view(), p.y, p.x).map(|f| (i, f)))
        .collect();
    let mut first: Vec<(f64, f64)> = bright.iter().map(|&(i, f)| (peaks[i].value, f)).collect();
    first.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut f0: Vec<f64> = first.iter().take(50).map(|x| x.1).collect();
    let nominal = cfg.survey.seeing_fwhm_arcsec / wcs.pixel_scale_arcsec();
    let fwhm0 = if f0.is_empty() {
        nominal
    } else {
        median_finite(&mut f0)
    };
    let iso = isolated(
        &peaks,
        det.isolation_fwhm * fwhm0,
        det.isolation_peak_fraction,
    );
    let excl = det.target_exclusion_fwhm * fwhm0;
    let mut cands: Vec<(Peak, f64, f64)> = bright
        .iter()
        .filter(|&&(i, _)| iso[i])
        .filter_map(|&(i, f)| {
            let p = peaks[i];
            let d = (p.x as f64 - tx).hypot(p.y as f64 - ty);
            (d >= excl).then_some((p, f, d))
        })
        .collect();
    let mut fw: Vec<f64> = cands.iter().map(|c| c.1).collect();
    let fwhm = if fw.is_empty() {
        fwhm0
    } else {
        median_finite(&mut fw)
    };
    let k = det.fwhm_outlier_factor;
    let h = cutout_half(fwhm, cfg.crosstrack.aperture_fwhm_factor);
    cands.retain(|(p, f, _)| {
        *f <= fwhm * k && *f >= fwhm / k && clean_box(&bad, p.x as isize, p.y as isize, h)
    });
    cands.sort_by(|a, b| {
        a.2.total_cmp(&b.2)
            .then(a.0.y.cmp(&b.0.y))
            .then(a.0.x.cmp(&b.0.x))
    });
    cands.truncate(det.max_stars);
    let mut fw: Vec<f64> = cands.iter().map(|c| c.1).collect();
    let fwhm = if fw.is_empty() {
        fwhm
    } else {
        median_finite(&mut fw)
    };
    row.fwhm_px = Some(fwhm);

    let mut star_moments: Vec<Moments> = Vec::with_capacity(cands.len());
    for (i, (p, f, d)) in cands.iter().enumerate() {
        let mo = weighted_moments(
            sub.view(),
            Some(bad.view()),
            p.x as f64,
            p.y as f64,
            fwhm,
            &cfg.moments,
        )
        .map_err(|e| Rejection::new("measurement_failed", e.to_string()))?;
        let ok = mo.flags.usable();
        out.stars.push(StarRow {
            row: m.row as i64,
            image_id: m.image_id.clone(),
            star_id: i as i32,
            x: mo.x,
            y: mo.y,
            dist_target_px: *d,
            peak_dn: p.value,
            flux_w_dn: mo.flux_w,
            fwhm_px: Some(*f),
            e1: ok.then_some(mo.shape.e1),
            e2: ok.then_some(mo.shape.e2),
            e: ok.then_some(mo.shape.e),
            theta_rad: ok.then_some(mo.shape.theta),
            moment_flags: mo.flags.bits(),
            chi2: None,
            clipped: None,
        });
        star_moments.push(mo);
    }
    let row = &mut out.image;
    row.n_stars = Some(cands.len() as i32);
    let mut es: Vec<f64> = out.stars.iter().filter_map(|s| s.e).collect();
    let sf = &cfg.star_filter;
    let strict = es.iter().filter(|&&e| e < sf.ellipticity_strict).count();
    let loose = es.iter().filter(|&&e| e < sf.ellipticity_loose).count();
    row.n_stars_e_strict = Some(strict as i32);
    row.n_stars_e_loose = Some(loose as i32);
    row.pass_e_strict = Some(strict >= sf.min_stars);
    row.pass_e_loose = Some(loose >= sf.min_stars);
    row.star_e_max = es.iter().copied().reduce(f64::max);
    row.star_e_median = (!es.is_empty()).then(|| median_finite(&mut es));

    // Viability (paper §3.2): a clean, linear target aperture and enough field stars.
    let side = aperture_side(fwhm, cfg.crosstrack.aperture_fwhm_factor) as isize;
    let (cx, cy) = (tx.round() as isize, ty.round() as isize);
    let ha = side / 2;
    if cx - ha < 0 || cy - ha < 0 || cx + ha >= nx as isize || cy + ha >= ny as isize {
        return Err(Rejection::new(
            "target_at_edge",
            format!("the {side}-px target aperture at ({tx:.1}, {ty:.1}) leaves the image"),
        ));
    }
    let win = s![cy - ha..=cy + ha, cx - ha..=cx + ha];
    let n_masked = bad.slice(win).iter().filter(|&&b| b).count();
    let raw_max = img
        .data
        .slice(win)
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    row.aperture_max_dn = raw_max.is_finite().then_some(raw_max);
    let hp = ((fwhm / 2.0).round() as isize).max(1);
    let peak = sub
        .slice(s![cy - hp..=cy + hp, cx - hp..=cx + hp])
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    row.peak_dn = peak.is_finite().then_some(peak);
    if n_masked > 0 {
        return Err(Rejection::new(
            "target_masked",
            format!("{n_masked} masked or undefined pixel(s) in the {side}×{side} target aperture"),
        ));
    }
    if raw_max >= cfg.viability.linearity_dn {
        return Err(Rejection::new(
            "target_nonlinear",
            format!(
                "target aperture reaches {raw_max:.0} DN, linearity limit {:.0} DN",
                cfg.viability.linearity_dn
            ),
        ));
    }
    if !(peak >= det.target_min_snr * rms) {
        return Err(Rejection::new(
            "target_not_detected",
            format!(
                "target peak {peak:.1} DN is below {} × the background noise {rms:.2} DN",
                det.target_min_snr
            ),
        ));
    }
    if cands.len() < cfg.viability.min_field_stars {
        return Err(Rejection::new(
            "too_few_stars",
            format!(
                "{} qualifying field star(s) (isolated, unsaturated, unmasked), {} needed",
                cands.len(),
                cfg.viability.min_field_stars
            ),
        ));
    }
    // Contamination (paper §6).
    if let Some(cat) = ctx.catalog {
        let hits = cat.contaminants(m.ra_deg, m.dec_deg, m.vmag, &cfg.contamination);
        row.n_contaminants = Some(hits.len() as i32);
        row.contaminated = Some(!hits.is_empty());
        if let Some((s, sep)) = hits.first() {
            return Err(Rejection::new(
                "contaminated",
                format!(
                    "catalogue source at {sep:.2}″ (mag {:.2}{}) within {}″",
                    s.mag,
                    m.vmag.map_or(", target V unknown".to_string(), |v| format!(
                        " vs target V {v:.2}"
                    )),
                    cfg.contamination.radius_arcsec
                ),
            ));
        }
    }

    // Technique (i): the target's windowed moments against its motion.
    let mo = weighted_moments(sub.view(), Some(bad.view()), tx, ty, fwhm, &cfg.moments)
        .map_err(|e| Rejection::new("measurement_failed", e.to_string()))?;
    let residual = residual_angle(mo.shape.theta, motion);
    let mut ma = MajorAxisRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        target_id: m.target_id.clone(),
        x: mo.x,
        y: mo.y,
        e1: mo.shape.e1,
        e2: mo.shape.e2,
        e: mo.shape.e,
        theta_rad: mo.shape.theta,
        motion_angle_rad: motion,
        residual_rad: residual,
        trail_len_px: trail,
        fwhm_px: fwhm,
        peak_dn: peak,
        moment_flags: mo.flags.bits(),
        flag: "ok".into(),
        ..MajorAxisRow::default()
    };
    if !mo.flags.usable() {
        ma.flag = flag_names(mo.flags);
    } else if let Some(maps) = ctx.baselines {
        match choose_baseline(maps, peak, fwhm) {
            None => ma.flag = "no_baselines".into(),
            Some(b) => {
                ma.baseline_amplitude_dn = Some(b.amplitude_dn);
                ma.baseline_fwhm_px = Some(b.fwhm_px);
                ma.mean_bin_count = Some(b.mean_count());
                match b.lookup(trail, residual, &[]) {
                    Some(l) => {
                        ma.bin_index = Some(l.cell as i64);
                        ma.bin_count = Some(l.count as f64);
                    }
                    None => ma.flag = "outside_baseline".into(),
                }
            }
        }
    } else {
        ma.flag = "no_baselines".into();
    }
    out.major_axis = Some(ma);

    // Technique (ii): cross-track profile against the field-star model.
    let (px, py) = if mo.flags.usable() {
        (mo.x, mo.y)
    } else {
        (tx, ty)
    };
    out.crosstrack = Some(crosstrack(
        m,
        &sub,
        px,
        py,
        motion,
        fwhm,
        &star_moments,
        cfg,
        &mut out.stars,
    ));
    Ok(())
}

/// Technique (ii) for the target at (x, y), with star profiles at the same angle.
#[allow(clippy::too_many_arguments)]
fn crosstrack(
    m: &ManifestRow,
    sub: &Array2<f64>,
    x: f64,
    y: f64,
    motion: f64,
    fwhm: f64,
    stars: &[Moments],
    cfg: &Config,
    star_rows: &mut [StarRow],
) -> CrossTrackRow {
    let p = &cfg.crosstrack;
    let mut row = CrossTrackRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        target_id: m.target_id.clone(),
        bin_px: 1.0 / p.upscale as f64,
        angle_rad: motion,
        flag: "ok".into(),
        ..CrossTrackRow::default()
    };
    let target = match crosstrack_profile(sub.view(), x, y, motion, fwhm, p) {
        Ok(t) => t,
        Err(e) => {
            row.flag = e.code().into();
            return row;
        }
    };
    row.profile = Some(target.values.clone());
    let mut idx = Vec::new();
    let profiles: Vec<Profile> = stars
        .iter()
        .enumerate()
        .filter(|(_, s)| s.flags.usable())
        .filter_map(|(i, s)| {
            let pr = crosstrack_profile(sub.view(), s.x, s.y, motion, fwhm, p).ok()?;
            idx.push(i);
            Some(pr)
        })
        .collect();
    row.n_star_profiles = Some(profiles.len() as i32);
    let model = match build_star_model(&profiles, fwhm, p) {
        Ok(m) => m,
        Err(e) => {
            row.flag = e.code().into();
            return row;
        }
    };
    for (k, &i) in idx.iter().enumerate() {
        if let Some(sr) = star_rows.get_mut(i) {
            sr.chi2 = model.star_chi2.get(k).copied().filter(|c| c.is_finite());
            sr.clipped = model.kept.get(k).map(|&kept| !kept);
        }
    }
    row.n_model_stars = Some(model.n_kept() as i32);
    row.clip_threshold = Some(model.clip_threshold);
    match fit_target(&target, &model) {
        Ok(fit) => {
            row.chi2 = Some(fit.chi2);
            row.n_bins = Some(fit.n_bins as i32);
            row.model = Some(fit.model);
            row.model_sigma = Some(fit.model_sigma);
        }
        Err(e) => row.flag = e.code().into(),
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
