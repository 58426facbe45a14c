//! Technique (iii)'s null distribution by injection: the target's fitted single model added
//! to the image's own background at empty places near the target, each fitted as the target
//! was (the method of issue 12, item 4; the usual way to calibrate detection statistics on
//! real images, e.g. the artificial-source tests of DAOPHOT's ADDSTAR, Stetson 1987).
//!
//! **Why not only a parametric bootstrap.** White Gaussian noise of the pixel variance knows
//! only the noise model. A real background also holds noise correlated by warping, residual
//! background structure under the mesh and faint sources below the detection limit; each
//! lets the companion search find more Δχ² than white noise does, so a null drawn from the
//! noise model alone gives `p_single` too small (measured on the Moffat survey: 10 % of singles
//! below 0.01). Injected singles carry all of it.
//!
//! **Sites.** Candidate centres lie on a square grid of step 2R + 2 px (R the fit radius, so
//! no two fit boxes overlap and none overlaps the target's), at whole-pixel offsets from the
//! target so each injection has the target's sub-pixel phase, taken nearest first (the PSF
//! and background nearest the target). A site is used when its whole box lies on the image,
//! at most `MAX_BAD_FRACTION` of it is bad, and no detected source reaches into it (the
//! `sources` circles). Undetected sources are left in on purpose: the target's box may hold
//! them too — but only as many as a target that passed the contamination check can: a site
//! within the contamination radius of a catalogued source that would have rejected the
//! target there (the [`SiteScreen`]) is skipped, so the draws come from places that pass the
//! target's own check (on the synthetic survey one random place in eight holds a catalogue
//! star no more than 5 mag fainter within 3″; the detections' reach already keeps the sites
//! off nearly all of them, so there the screen moves few draws — the rule is for catalogues
//! deeper than the image, as PS1's is for a single warp).
//!
//! **A draw** at site (xₛ, yₛ): pixels = image(box) + m + ε with m = F·T(i − xₛ, j − yₛ) the
//! target's fitted single (flux F, no background: the site has its own), ε ~ N(0, m⁺/g) the
//! injected source's photon noise at gain g (e⁻/DN), and the variance of each pixel the
//! image's at that pixel plus m⁺/g.

use ndarray::Array2;

use super::binary_fit::{
    BinaryFit, FitParams, Frame, TrailedPsf, fit_delta_chi2, trail_nodes, trailed_on_grid,
};
use super::epsf::Epsf;
use super::noise::PixelVariance;
pub use crate::core::config::PsfReplicate;

/// Most bad pixels a site's box may hold, as a fraction.
pub const MAX_BAD_FRACTION: f64 = 0.1;

/// Half-size of the square of candidate sites searched, in grid steps.
const MAX_RINGS: isize = 12;

/// Catalogued sources that would have contaminated the target had they lain within the
/// contamination radius of it (the rule's magnitude and flag tests already applied), at
/// pixel positions (x, y), and that radius in px: no injection site's centre lies within
/// `radius_px` of one (module docs). Empty when no catalogue was given, as the targets were
/// then not screened either.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SiteScreen {
    /// Pixel positions (x, y) of the screened sources.
    pub points: Vec<(f64, f64)>,
    /// The contamination radius, px.
    pub radius_px: f64,
}

impl SiteScreen {
    /// Whether a site centred at `site` would fail the target's contamination check.
    pub fn rejects(&self, site: (f64, f64)) -> bool {
        self.points
            .iter()
            .any(|&(x, y)| (x - site.0).hypot(y - site.1) <= self.radius_px)
    }
}

/// Up to `n` injection sites for a target at `target` whose fit box has radius `radius` px,
/// nearest first (see the module docs); `sources` are circles (x, y, reach px) of detected
/// sources that no site box may touch, no site fails the target's contamination check
/// (`screen`), and a site's own pixels must look like sky (reduced χ² about their mean ≤
/// `max_reduced_chi2`). Fewer than `n` when the image has no more room.
pub fn injection_sites(
    frame: &Frame,
    sources: &[(f64, f64, f64)],
    screen: &SiteScreen,
    target: (f64, f64),
    radius: f64,
    max_reduced_chi2: f64,
    n: usize,
) -> Vec<(f64, f64)> {
    let bad = frame.bad;
    let (ny, nx) = bad.dim();
    let r = radius.ceil() as isize + 1;
    let step = 2 * r + 2;
    let mut cells: Vec<(isize, isize)> = (-MAX_RINGS..=MAX_RINGS)
        .flat_map(|a| (-MAX_RINGS..=MAX_RINGS).map(move |b| (a, b)))
        .filter(|&c| c != (0, 0))
        .collect();
    // Nearest first; ties in a fixed order (the sort is stable).
    cells.sort_by_key(|&(a, b)| a * a + b * b);
    let (cx, cy) = (target.0.round() as isize, target.1.round() as isize);
    let mut out = Vec::with_capacity(n);
    for (a, b) in cells {
        if out.len() == n {
            break;
        }
        let (ix, iy) = (cx + a * step, cy + b * step);
        if ix - r < 0 || iy - r < 0 || ix + r >= nx as isize || iy + r >= ny as isize {
            continue;
        }
        let site = (target.0 + (a * step) as f64, target.1 + (b * step) as f64);
        let touched = sources
            .iter()
            .any(|&(x, y, reach)| (x - site.0).hypot(y - site.1) < radius + reach);
        if touched || screen.rejects(site) {
            continue;
        }
        let (rows, cols) = (
            (iy - r) as usize..=(iy + r) as usize,
            (ix - r) as usize..=(ix + r) as usize,
        );
        if site_is_sky(frame, rows, cols, max_reduced_chi2) {
            out.push(site);
        }
    }
    out
}

/// Whether the box `rows` × `cols` is sky: at most [`MAX_BAD_FRACTION`] bad or non-finite
/// pixels, and the good ones scattered about their mean by no more than their variance
/// allows (reduced χ² ≤ `max_reduced_chi2`). The χ² test rejects the wings of bright and
/// saturated stars, whose cores are masked and so not among the detections.
fn site_is_sky(
    frame: &Frame,
    rows: std::ops::RangeInclusive<usize>,
    cols: std::ops::RangeInclusive<usize>,
    max_reduced_chi2: f64,
) -> bool {
    let mut good: Vec<(f64, f64)> = Vec::new();
    let mut total = 0usize;
    for j in rows {
        for i in cols.clone() {
            total += 1;
            let v = frame.image[[j, i]];
            let var = frame.variance.at(j, i, v);
            if !frame.bad[[j, i]] && v.is_finite() && var > 0.0 && var.is_finite() {
                good.push((v, 1.0 / var));
            }
        }
    }
    if ((total - good.len()) as f64) > MAX_BAD_FRACTION * total as f64 || good.len() < 10 {
        return false;
    }
    let w: f64 = good.iter().map(|g| g.1).sum();
    let mean = good.iter().map(|g| g.0 * g.1).sum::<f64>() / w;
    let chi2: f64 = good.iter().map(|g| (g.0 - mean).powi(2) * g.1).sum();
    chi2 / (good.len() - 1) as f64 <= max_reduced_chi2
}

/// Δχ² of the target's fitted single (`fit.single`, trailed as `model`) injected at each of
/// `sites` into `frame` with its photon noise at `gain_e_per_dn`, each fitted with `model`
/// exactly as the target was (see the module docs). Each injection is drawn from its own
/// replicate of `epsf` (`replicate`: [`Epsf::star_replicate`] or [`Epsf::bootstrap`]; the
/// model itself when it has none), so the null also holds the PSF model's error as the
/// target meets it: a smooth pattern the companion search can partly absorb. Sites whose
/// fit fails are left out. Draws come from `rng` in site order, so the
/// result depends only on the seed.
#[allow(clippy::too_many_arguments)]
pub fn injected_null<R: rand::Rng>(
    frame: &Frame,
    epsf: &Epsf,
    model: &TrailedPsf,
    fit: &BinaryFit,
    sites: &[(f64, f64)],
    gain_e_per_dn: f64,
    fwhm_px: f64,
    p: &FitParams,
    replicate: PsfReplicate,
    rng: &mut R,
) -> Vec<f64> {
    let (ny, nx) = frame.bad.dim();
    let radius = p.box_radius(fwhm_px, model.trail_px);
    let r = radius.ceil() as usize + 1;
    let flux = fit.single.flux;
    let normal = rand_distr::StandardNormal;
    let nodes = trail_nodes(model.trail_px, model.angle_rad);
    let mut out = Vec::with_capacity(sites.len());
    for &(xs, ys) in sites {
        let truth = match replicate {
            PsfReplicate::Star => epsf.star_replicate(rng),
            PsfReplicate::Bootstrap => epsf.bootstrap(rng),
        }
        .unwrap_or_else(|| epsf.clone());
        let (cx, cy) = (xs.round().max(0.0) as usize, ys.round().max(0.0) as usize);
        let (i0, j0) = (cx.saturating_sub(r), cy.saturating_sub(r));
        let (i1, j1) = ((cx + r + 1).min(nx), (cy + r + 1).min(ny));
        if i1 <= i0 || j1 <= j0 {
            continue;
        }
        let shape = (j1 - j0, i1 - i0);
        let mut img = Array2::zeros(shape);
        let mut var = Array2::zeros(shape);
        // The truth's trailed value at every pixel of the box.
        let mut shape_t = Array2::zeros(shape);
        let dx: Vec<f64> = (i0..i1).map(|ii| ii as f64 - xs).collect();
        let dy: Vec<f64> = (j0..j1).map(|jj| jj as f64 - ys).collect();
        trailed_on_grid(&truth, &nodes, &dx, &dy, &mut shape_t, None);
        for ((j, i), v) in img.indexed_iter_mut() {
            let (ii, jj) = (i0 + i, j0 + j);
            let real = frame.image[[jj, ii]];
            let m = flux * shape_t[[j, i]];
            let photon = m.max(0.0) / gain_e_per_dn;
            let e: f64 = rand_distr::Distribution::sample(&normal, rng);
            *v = real + m + photon.sqrt() * e;
            var[[j, i]] = frame.variance.at(jj, ii, real) + photon;
        }
        let f = Frame {
            image: img.view(),
            variance: PixelVariance::Map(var.view()),
            bad: frame.bad.slice(ndarray::s![j0..j1, i0..i1]),
        };
        let start = (xs - i0 as f64, ys - j0 as f64);
        if let Ok(d) = fit_delta_chi2(&f, model, start, &[], fwhm_px, p) {
            out.push(d);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(n: usize) -> (Array2<f64>, Array2<bool>) {
        // A deterministic ±1 pattern: reduced χ² 1 about its mean at variance 1.
        let img = Array2::from_shape_fn((n, n), |(j, i)| if (i + j) % 2 == 0 { 1.0 } else { -1.0 });
        (img, Array2::from_elem((n, n), false))
    }

    #[test]
    fn sites_keep_the_target_phase_and_avoid_sources_edges_and_bad_pixels() {
        let (mut img, mut bad) = flat(200);
        // A bright star's wing (not among the detections) east of the target.
        for j in 90..112 {
            for i in 120..140 {
                img[[j, i]] += 50.0;
            }
        }
        // A masked column through the sites above the target.
        for j in 0..200 {
            bad[[j, 100]] = true;
        }
        for j in 0..200 {
            for i in 99..102 {
                bad[[j, i]] = true;
            }
        }
        let frame = Frame {
            image: img.view(),
            variance: PixelVariance::Model {
                sky_var: 1.0,
                gain: f64::INFINITY,
            },
            bad: bad.view(),
        };
        let target = (100.3, 100.7);
        let source = (70.0, 100.0, 5.0);
        let none = SiteScreen::default();
        let sites = injection_sites(&frame, &[source], &none, target, 10.0, 1.5, 100);
        assert!(!sites.is_empty());
        // r = ⌈10⌉ + 1 px, step 2r + 2.
        let step = 2.0 * 11.0 + 2.0;
        for &(x, y) in &sites {
            let (dx, dy) = (x - target.0, y - target.1);
            let whole = |v: f64| (v / step - (v / step).round()).abs() < 1e-9;
            assert!(whole(dx) && whole(dy), "not on the grid: {dx}, {dy}");
            assert!(dx.hypot(dy) >= step - 1e-9, "overlaps the target: {x}, {y}");
            assert!(
                (x - source.0).hypot(y - source.1) >= 15.0,
                "touches the source"
            );
            assert!(
                x >= 11.0 && y >= 11.0 && x <= 188.0 && y <= 188.0,
                "off the image"
            );
            assert!((x - 100.3).abs() > 1.0, "on the masked column: {x}");
            assert!(
                !((x - 130.0).abs() < 15.0 && (y - 100.7).abs() < 15.0),
                "on the wing"
            );
        }
        let d: Vec<f64> = sites
            .iter()
            .map(|&(x, y)| (x - target.0).hypot(y - target.1))
            .collect();
        assert!(
            d.windows(2).all(|w| w[0] <= w[1] + 1e-9),
            "not nearest first: {d:?}"
        );
        assert_eq!(
            injection_sites(&frame, &[], &none, target, 10.0, 1.5, 3).len(),
            3
        );
        // A catalogued source screens the sites within its radius, and only those.
        let near = sites[0];
        let screen = SiteScreen {
            points: vec![(near.0 + 2.5, near.1 - 2.0)],
            radius_px: 3.3,
        };
        let screened = injection_sites(&frame, &[source], &screen, target, 10.0, 1.5, 100);
        assert_eq!(screened.len(), sites.len() - 1);
        assert!(!screened.contains(&near));
        assert!(sites.iter().filter(|s| **s != near).eq(screened.iter()));
        let edge = SiteScreen {
            radius_px: 3.1,
            ..screen
        };
        assert_eq!(
            injection_sites(&frame, &[source], &edge, target, 10.0, 1.5, 100),
            sites
        );
    }
}
