//! Star nulls: technique (iii)'s calibration checked on an image's own stars.
//!
//! A false-alarm probability means what it says only if single sources get a uniform
//! `p_single`. On simulated images that is tested against truth; on real images truth is the
//! stars: an isolated star is a single point source with no motion. Each of up to
//! `per_image` stars that qualify as targets (the field stars' rules — bright, linear,
//! isolated, of the seeing's width, a clean cutout — spread over the image by taking every
//! k-th in row order) is measured exactly as a target would be — the target's viability rules,
//! its field stars chosen around it (so it is never in its own PSF, which the target
//! exclusion keeps ≥ `target_exclusion_fwhm` away), technique (iii) with its injected null —
//! with a motion of zero length.
//!
//! What this cannot tell apart: an unresolved double star (or a star on a faint galaxy) is not
//! a single source, and a low p for it is right; so a field's excess of small p bounds the
//! calibration's error from above, and a crowded field bounds it loosely.

use rayon::prelude::*;

use super::field_stars::Detections;
use super::target::{self, Motion, Placement};
use super::{BadPixels, Context, Loaded, Rejection, Sky, binary, exposure, rows, sky};
use crate::kernels::detect::Peak;
use crate::kernels::injection::SiteScreen;
use crate::kernels::moments::weighted_moments;
use crate::pipeline::manifest::ManifestRow;
use crate::table::Status;
use crate::table::star_nulls::StarNullRow;

/// Bits of an image's calibration stream index given to its stars: star `k` of manifest row
/// `r` draws from stream `r · 2²⁰ + k`, so nothing depends on threads or on other images.
const STAR_STREAM_BITS: u32 = 20;

/// A star chosen to stand in for a target.
#[derive(Debug, Clone, Copy)]
struct StarTarget {
    /// Index among the image's target-quality stars.
    index: usize,
    /// Its detection peak.
    peak: Peak,
    /// Its own half-maximum width, px.
    fwhm_px: f64,
}

/// The image, read and cleaned, that every star of it is measured on.
struct Field {
    loaded: Loaded,
    wcs: Option<crate::fits::Wcs>,
    bad: BadPixels,
    sky: Sky,
    detections: Detections,
    screen: SiteScreen,
}

/// The star-null rows of one valid manifest row: one per chosen star, or one row saying why
/// the image gave none. Never panics on input.
pub fn star_nulls(m: &ManifestRow, ctx: &Context, per_image: usize) -> Vec<StarNullRow> {
    let image_row = |status: Status, reason: String| StarNullRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        status: status.code().to_string(),
        reason: Some(reason),
        ..StarNullRow::default()
    };
    let field = match read_field(m, ctx) {
        Ok(f) => f,
        Err(r) => return vec![image_row(r.status, r.reason)],
    };
    let chosen = choose(&field, per_image, ctx);
    if chosen.is_empty() {
        return vec![image_row(
            Status::TooFewStars,
            format!(
                "{}: no star qualifies as a target (bright, linear, isolated, clean cutout)",
                m.image_path
            ),
        )];
    }
    chosen
        .par_iter()
        .map(|t| measure_star(m, ctx, &field, t))
        .collect()
}

/// The stages a target's image goes through up to the detections; the WCS is optional
/// (nothing here needs the sky, and a projection binast does not read must not hide an
/// image's stars): without one the seeing has no nominal fallback and no catalogue screen.
fn read_field(m: &ManifestRow, ctx: &Context) -> Result<Field, Rejection> {
    let cfg = ctx.config;
    let loaded = exposure::load(m, ctx)?;
    let wcs = exposure::wcs(&loaded).ok();
    let mut bad = exposure::bad_pixels(m, ctx, &loaded)?;
    bad.require_valid(&loaded.path)?;
    let bg = sky::estimate(&loaded, &bad, &cfg.detection)?;
    let sky = Sky::subtract(&loaded, bg)?;
    bad.add_cosmic_rays(&sky, cfg);
    let nominal = wcs.as_ref().map_or(f64::NAN, |w| {
        cfg.survey.seeing_fwhm_arcsec / w.pixel_scale_arcsec()
    });
    let detections = Detections::find(&sky, &bad, &loaded, nominal, cfg);
    let screen = match &wcs {
        Some(w) => target::site_screen(ctx.catalog, None, w, loaded.img.data.dim(), cfg),
        None => SiteScreen::default(),
    };
    Ok(Field {
        loaded,
        wcs,
        bad,
        sky,
        detections,
        screen,
    })
}

/// Up to `per_image` (≥ 1) of the image's target-quality stars, every k-th in row order.
fn choose(field: &Field, per_image: usize, ctx: &Context) -> Vec<StarTarget> {
    let stars = field.detections.star_targets(&field.bad, ctx.config);
    let step = stars.len().div_ceil(per_image.max(1)).max(1);
    stars
        .into_iter()
        .enumerate()
        .step_by(step)
        .take(per_image)
        .map(|(index, (peak, fwhm_px))| StarTarget {
            index,
            peak,
            fwhm_px,
        })
        .collect()
}

/// One star measured as a target with no motion.
fn measure_star(m: &ManifestRow, ctx: &Context, f: &Field, t: &StarTarget) -> StarNullRow {
    let mut row = StarNullRow {
        row: m.row as i64,
        image_id: m.image_id.clone(),
        star: Some(t.index as i32),
        x: Some(t.peak.x as f64),
        y: Some(t.peak.y as f64),
        peak_snr: Some(t.peak.value / f.sky.rms),
        fwhm_px: Some(t.fwhm_px),
        status: "ok".into(),
        ..StarNullRow::default()
    };
    let motion = Motion {
        angle_rad: 0.0,
        trail_px: 0.0,
    };
    let stream = ((m.row as u64) << STAR_STREAM_BITS) | t.index as u64;
    match star_stage(ctx, f, t, &motion, stream) {
        Ok(b) => row.fit = rows::binary_fit_row(m, &b, f.wcs.as_ref(), &motion),
        Err(r) => {
            row.status = r.status.code().to_string();
            row.reason = Some(format!("{}: star {}: {}", m.image_path, t.index, r.reason));
        }
    }
    row
}

/// The target's rules and technique (iii) for the star `t`.
fn star_stage(
    ctx: &Context,
    f: &Field,
    t: &StarTarget,
    motion: &Motion,
    stream: u64,
) -> Result<binary::BinaryStage, Rejection> {
    let cfg = ctx.config;
    let place = Placement {
        x: t.peak.x as f64,
        y: t.peak.y as f64,
    };
    let stars = f.detections.around(&f.sky, &f.bad, &place, cfg)?;
    let aperture = target::aperture(&f.loaded, &f.sky, &f.bad, &place, stars.fwhm, cfg)?;
    target::check_viability(&aperture, &f.sky, &stars, cfg)?;
    // Start where a target's fit starts: the windowed centroid, when it converges.
    let mo = weighted_moments(
        f.sky.sub.view(),
        Some(f.bad.map.view()),
        place.x,
        place.y,
        stars.fwhm,
        &cfg.moments,
    )
    .map_err(|e| Rejection::new(Status::MeasurementFailed, e.to_string()))?;
    let start = if mo.flags.usable() {
        (mo.x, mo.y)
    } else {
        (place.x, place.y)
    };
    Ok(binary::binary_fit(
        &f.sky, &f.bad, &f.loaded, &stars, &f.screen, start, motion, stream, cfg,
    ))
}
