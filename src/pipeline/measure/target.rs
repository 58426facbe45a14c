//! Stages about the target: where the WCS puts it, how it moves, what its aperture holds,
//! and the viability (paper §3.2) and contamination (paper §6) rules.

use std::path::Path;

use ndarray::s;

use super::field_stars::{FieldStars, LOCUS_TOLERANCE};
use super::{BadPixels, Loaded, Rejection, Sky};
use crate::core::Config;
use crate::core::angle::wrap_half_pi;
use crate::core::config::TargetDetection;
use crate::fits::Wcs;
use crate::kernels::crosstrack::aperture_side;
use crate::kernels::detect::{MatchedDetection, matched_snr};
use crate::kernels::injection::SiteScreen;
use crate::pipeline::manifest::ManifestRow;
use crate::pipeline::static_sources::{Source, StaticSources};
use crate::table::Status;

/// The target's predicted position, px (0-based, x = column).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Column, px.
    pub x: f64,
    /// Row, px.
    pub y: f64,
}

/// The target's motion during the exposure, in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Direction of motion, rad in (−π/2, π/2] (an axis: the trail as a line).
    pub angle_rad: f64,
    /// Trail length (rate × exposure time), px.
    pub trail_px: f64,
}

/// What the target's aperture (side `aperture_fwhm_factor` × seeing) holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aperture {
    /// Side of the square aperture, px.
    pub side: usize,
    /// Masked or undefined pixels inside it.
    pub n_masked: usize,
    /// Highest raw pixel inside it, DN (`-inf` when none is finite).
    pub raw_max: f64,
    /// Highest background-subtracted pixel within ½ FWHM of the centre, DN.
    pub peak: f64,
    /// The sky around the target after the mesh background: clipped level (DN), and the
    /// good pixels of the annulus it rests on; `None` with too few of them.
    pub local_sky: Option<(f64, usize)>,
    /// That annulus's inner and outer radius, px.
    pub annulus_px: (f64, f64),
    /// The PSF-matched detection within one FWHM of the prediction.
    pub matched: Option<MatchedDetection>,
}

/// Inner and outer radius of the annulus whose sky checks the mesh background, px: from one
/// FWHM outside the aperture's corner, three FWHM wide.
fn sky_annulus(side: usize, fwhm: f64) -> (f64, f64) {
    let r1 = 0.5 * side as f64 * std::f64::consts::SQRT_2 + fwhm;
    (r1, r1 + 3.0 * fwhm)
}

/// The clipped level of the good pixels of `sky.sub` between `r.0` and `r.1` from (x, y).
fn local_sky(
    sky: &Sky,
    bad: &BadPixels,
    (x, y): (f64, f64),
    r: (f64, f64),
    clip: f64,
) -> Option<(f64, usize)> {
    let (ny, nx) = sky.sub.dim();
    let (i0, i1) = (
        (y - r.1).floor().max(0.0) as usize,
        ((y + r.1).ceil() as usize).min(ny - 1),
    );
    let (j0, j1) = (
        (x - r.1).floor().max(0.0) as usize,
        ((x + r.1).ceil() as usize).min(nx - 1),
    );
    let mut v = Vec::new();
    for i in i0..=i1 {
        for j in j0..=j1 {
            let d = (j as f64 - x).hypot(i as f64 - y);
            let p = sky.sub[[i, j]];
            if d >= r.0 && d <= r.1 && !bad.map[[i, j]] && p.is_finite() {
                v.push(p);
            }
        }
    }
    let n = v.len();
    crate::kernels::background::clipped_stats(&v, clip)
        .filter(|_| n >= 20)
        .map(|(level, _)| (level, n))
}

/// Stage *target placement*: the target's RA/Dec through the WCS; off the image is a rejection.
pub fn place(
    m: &ManifestRow,
    wcs: &Wcs,
    (ny, nx): (usize, usize),
    path: &Path,
) -> Result<Placement, Rejection> {
    let on_image =
        |&(x, y): &(f64, f64)| x >= -0.5 && y >= -0.5 && x < nx as f64 - 0.5 && y < ny as f64 - 0.5;
    let (x, y) = wcs
        .world_to_pixel(m.ra_deg, m.dec_deg)
        .filter(on_image)
        .ok_or_else(|| {
            Rejection::new(
                Status::TargetOffImage,
                format!(
                    "RA {:.6} Dec {:.6} falls outside the {nx}×{ny} image {}",
                    m.ra_deg,
                    m.dec_deg,
                    path.display()
                ),
            )
        })?;
    Ok(Placement { x, y })
}

/// Stage *motion*: the ephemeris rates pushed through the WCS Jacobian at the target
/// (design §3); trail length = rate × exposure time.
pub fn motion(m: &ManifestRow, wcs: &Wcs, exptime_s: f64) -> Result<Motion, Rejection> {
    let (vx, vy) = wcs
        .motion_px_per_hr(
            m.ra_deg,
            m.dec_deg,
            m.dra_cosdec_arcsec_per_hr,
            m.ddec_arcsec_per_hr,
        )
        .ok_or_else(|| Rejection::new(Status::BadWcs, "no WCS Jacobian at the target (pole?)"))?;
    Ok(Motion {
        angle_rad: wrap_half_pi(vy.atan2(vx)),
        trail_px: vx.hypot(vy) * exptime_s / 3600.0,
    })
}

/// Stage *target aperture*: the aperture must lie on the image; returns what it holds.
pub fn aperture(
    l: &Loaded,
    sky: &Sky,
    bad: &BadPixels,
    place: &Placement,
    fwhm: f64,
    cfg: &Config,
) -> Result<Aperture, Rejection> {
    let (ny, nx) = l.img.data.dim();
    let side = aperture_side(fwhm, cfg.crosstrack.aperture_fwhm_factor);
    let (cx, cy) = (place.x.round() as isize, place.y.round() as isize);
    let ha = side as isize / 2;
    if cx - ha < 0 || cy - ha < 0 || cx + ha >= nx as isize || cy + ha >= ny as isize {
        return Err(Rejection::new(
            Status::TargetAtEdge,
            format!(
                "the {side}-px target aperture at ({:.1}, {:.1}) leaves the image",
                place.x, place.y
            ),
        ));
    }
    let win = s![cy - ha..=cy + ha, cx - ha..=cx + ha];
    let n_masked = bad.map.slice(win).iter().filter(|&&b| b).count();
    let raw_max = l
        .img
        .data
        .slice(win)
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let hp = ((fwhm / 2.0).round() as isize).max(1);
    let peak = sky
        .sub
        .slice(s![cy - hp..=cy + hp, cx - hp..=cx + hp])
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let annulus = sky_annulus(side, fwhm);
    Ok(Aperture {
        side,
        n_masked,
        raw_max,
        peak,
        local_sky: local_sky(
            sky,
            bad,
            (place.x, place.y),
            annulus,
            cfg.detection.clip_sigma,
        ),
        annulus_px: annulus,
        matched: matched_snr(
            sky.sub.view(),
            bad.map.view(),
            (place.x, place.y),
            fwhm,
            sky.rms,
            fwhm,
        ),
    })
}

/// Stage *viability* (paper §3.2): a clean, linear, detected target and enough field stars.
pub fn check_viability(
    a: &Aperture,
    sky: &Sky,
    stars: &FieldStars,
    cfg: &Config,
) -> Result<(), Rejection> {
    let n_stars = stars.len();
    let side = a.side;
    if a.n_masked > 0 {
        return Err(Rejection::new(
            Status::TargetMasked,
            format!(
                "{} masked or undefined pixel(s) in the {side}×{side} target aperture",
                a.n_masked
            ),
        ));
    }
    let limit = cfg.linearity_dn();
    if a.raw_max >= limit {
        return Err(Rejection::new(
            Status::TargetNonlinear,
            format!(
                "target aperture reaches {:.0} DN, linearity limit {limit:.0} DN",
                a.raw_max
            ),
        ));
    }
    let (snr, rms) = (cfg.detection.target_min_snr, sky.rms);
    let tol = cfg.detection.max_local_sky_sigma;
    if let Some((level, n)) = a.local_sky.filter(|(level, _)| !(level.abs() <= tol * rms)) {
        let (r1, r2) = a.annulus_px;
        return Err(Rejection::new(
            Status::BackgroundFailed,
            format!(
                "the sky around the target ({n} good pixels {r1:.0}–{r2:.0} px away) is {level:+.1} DN ({:+.1}σ) from the mesh background, beyond {tol}σ of the noise {rms:.2} DN (no-data taken as sky, extended light around the target, or a gradient the {} px mesh cannot follow); target peak {:.1} DN",
                level / rms,
                cfg.detection.back_size_px,
                a.peak
            ),
        ));
    }
    let matched = a.matched.map_or(f64::NAN, |m| m.snr);
    let detected = match cfg.detection.target_detection {
        TargetDetection::Matched => matched >= snr,
        TargetDetection::Peak => a.peak >= snr * rms,
    };
    if !detected {
        return Err(Rejection::new(
            Status::TargetNotDetected,
            format!(
                "target S/N {matched:.1} (PSF-matched, within one FWHM of the ephemeris) and peak {:.1} DN ({:.1} × the background noise {rms:.2} DN); {snr} needed by the {} rule",
                a.peak,
                a.peak / rms,
                cfg.detection.target_detection.name()
            ),
        ));
    }
    let need = cfg.viability.min_field_stars;
    if n_stars < need {
        return Err(Rejection::new(
            Status::TooFewStars,
            format!(
                "{n_stars} qualifying field star(s) (isolated, unsaturated, unmasked), {need} needed"
            ),
        ));
    }
    check_seeing_on_locus(
        stars.fwhm,
        n_stars,
        stars.locus,
        cfg.detection.max_seeing_locus_offset,
    )
}

/// The seeing (the qualifying stars' median width, paper §3.2) must lie within `max_offset`
/// (relative) of the stellar locus of the image's brightest detections, `locus` = (width px,
/// how many within ±[`LOCUS_TOLERANCE`]): when it does not, the few isolated stars chosen are
/// not at the PSF's width the image's point sources show (blends, galaxies, defects) and no
/// seeing can be trusted. No locus (no detection had a width): nothing to compare.
pub fn check_seeing_on_locus(
    fwhm: f64,
    n_stars: usize,
    locus: Option<(f64, usize)>,
    max_offset: f64,
) -> Result<(), Rejection> {
    let Some((locus, on)) = locus else {
        return Ok(());
    };
    let off = fwhm / locus - 1.0;
    if off.abs() <= max_offset {
        return Ok(());
    }
    Err(Rejection::new(
        Status::SeeingOffLocus,
        format!(
            "seeing {fwhm:.2} px (median of {n_stars} field stars) is {:+.0} % from the stellar locus {locus:.2} px of the brightest detections ({on} within ±{:.0} %), {:.0} % allowed",
            100.0 * off,
            100.0 * LOCUS_TOLERANCE,
            100.0 * max_offset
        ),
    ))
}

/// Stage *contamination* (paper §6): the nearest contaminating catalogue source rejects.
pub fn check_contamination(
    hits: &[(&Source, f64)],
    m: &ManifestRow,
    cfg: &Config,
) -> Result<(), Rejection> {
    let Some((s, sep)) = hits.first() else {
        return Ok(());
    };
    let target_v = m.vmag.map_or(", target V unknown".to_string(), |v| {
        format!(" vs target V {v:.2}")
    });
    Err(Rejection::new(
        Status::Contaminated,
        format!(
            "catalogue source at {sep:.2}″ (mag {:.2}{target_v}) within {}″",
            s.mag, cfg.contamination.radius_arcsec
        ),
    ))
}

/// The catalogued sources on the image that would have contaminated this target had they
/// lain within the contamination radius of it, at their pixel positions: technique (iii)
/// keeps its injection sites away from them, so its null comes from places that would pass
/// the target's own check (`kernels::injection`, module docs). `vmag` is the target's V.
/// Empty without a catalogue, or when the calibration injects nothing
/// (`CalibrationConfig::injects`): the screen is not needed then.
pub fn site_screen(
    cat: Option<&StaticSources>,
    vmag: Option<f64>,
    wcs: &Wcs,
    (ny, nx): (usize, usize),
    cfg: &Config,
) -> SiteScreen {
    let Some(cat) = cat.filter(|_| cfg.binary_fit.calibration.injects()) else {
        return SiteScreen::default();
    };
    let rule = &cfg.contamination;
    let scale = wcs.pixel_scale_arcsec();
    let (cx, cy) = ((nx as f64 - 1.0) / 2.0, (ny as f64 - 1.0) / 2.0);
    let (ra, dec) = wcs.pixel_to_world(cx, cy);
    // Every source whose circle can reach the image.
    let reach_arcsec = (cx + 1.0).hypot(cy + 1.0) * scale + rule.radius_arcsec;
    let points = cat
        .near(ra, dec, reach_arcsec)
        .into_iter()
        .filter(|(s, _)| {
            let flags = s.flags.iter().map(|f| f.as_str());
            rule.could_contaminate(s.mag, flags, vmag)
        })
        .filter_map(|(s, _)| wcs.world_to_pixel(s.ra_deg, s.dec_deg))
        .collect();
    SiteScreen {
        points,
        radius_px: rule.radius_arcsec / scale,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::config::NullMethod;
    use crate::fits::Header;

    /// A catalogue source screens injection sites when it would have contaminated the
    /// target (bright enough, unflagged) and lies where its circle can reach the image, at its
    /// pixel position; the radius is the rule's in px.
    #[test]
    fn the_site_screen_holds_the_sources_that_would_contaminate_the_target() {
        let mut h = Header::from_pairs([
            ("CTYPE1", "'RA---TAN'"),
            ("CTYPE2", "'DEC--TAN'"),
            ("CRPIX1", "100.5"),
            ("CRPIX2", "100.5"),
            ("CRVAL1", "150.0"),
            ("CRVAL2", "20.0"),
        ]);
        let scale = 0.25 / 3600.0;
        for (k, v) in ["CD1_1", "CD1_2", "CD2_1", "CD2_2"]
            .iter()
            .zip([-scale, 0.0, 0.0, scale])
        {
            h.set(k, &v.to_string());
        }
        let wcs = Wcs::from_header(&h).unwrap();
        let at = |x: f64, y: f64, mag: f64, flags: &[&str]| {
            let (ra_deg, dec_deg) = wcs.pixel_to_world(x, y);
            Source {
                ra_deg,
                dec_deg,
                mag,
                flags: flags.iter().map(|f| f.to_string()).collect(),
            }
        };
        let cat = StaticSources::new(vec![
            at(30.0, 40.0, 19.0, &[]),
            at(150.0, 60.0, 22.0, &[]),
            at(80.0, 170.0, 17.0, &["sso"]),
            at(-8.0, 100.0, 18.0, &[]),
            at(-60.0, 100.0, 18.0, &[]),
        ]);
        let cfg = Config::default();
        let screen = site_screen(Some(&cat), Some(16.5), &wcs, (200, 200), &cfg);
        assert!(
            (screen.radius_px - 12.0).abs() < 1e-9,
            "{}",
            screen.radius_px
        );
        // The 19th-mag source and the one just off the edge; not the 22nd-mag one (more
        // than 5 mag fainter), the flagged one, or the one 60 px off the image.
        assert_eq!(screen.points.len(), 2, "{:?}", screen.points);
        let mut got = screen.points.clone();
        got.sort_by(|a, b| a.0.total_cmp(&b.0));
        for ((x, y), (ex, ey)) in got.into_iter().zip([(-8.0, 100.0), (30.0, 40.0)]) {
            assert!((x - ex).abs() < 1e-6 && (y - ey).abs() < 1e-6, "{x}, {y}");
        }
        // V unknown: every unflagged source counts, whatever its magnitude.
        assert_eq!(
            site_screen(Some(&cat), None, &wcs, (200, 200), &cfg)
                .points
                .len(),
            3
        );
        // No catalogue, or a calibration that injects nothing: no screen to build.
        assert!(
            site_screen(None, None, &wcs, (200, 200), &cfg)
                .points
                .is_empty()
        );
        let mut parametric = cfg.clone();
        parametric.binary_fit.calibration.method = NullMethod::Parametric;
        let none = site_screen(Some(&cat), None, &wcs, (200, 200), &parametric);
        assert!(none.points.is_empty());
        let mut no_draws = cfg.clone();
        no_draws.binary_fit.calibration.null_draws = 0;
        let none = site_screen(Some(&cat), None, &wcs, (200, 200), &no_draws);
        assert!(none.points.is_empty());
    }

    #[test]
    fn a_seeing_off_the_locus_is_rejected_with_its_numbers() {
        assert!(check_seeing_on_locus(4.4, 12, Some((4.0, 30)), 0.2).is_ok());
        assert!(check_seeing_on_locus(3.3, 12, Some((4.0, 30)), 0.2).is_ok());
        assert!(check_seeing_on_locus(9.0, 12, None, 0.2).is_ok());
        let r = check_seeing_on_locus(5.0, 12, Some((4.0, 30)), 0.2).unwrap_err();
        assert_eq!(r.status, Status::SeeingOffLocus);
        for part in [
            "5.00 px",
            "12 field stars",
            "+25 %",
            "4.00 px",
            "30 within",
            "20 %",
        ] {
            assert!(r.reason.contains(part), "{part}: {}", r.reason);
        }
        let r = check_seeing_on_locus(3.0, 12, Some((4.0, 30)), 0.2).unwrap_err();
        assert!(r.reason.contains("-25 %"), "{}", r.reason);
    }
}
