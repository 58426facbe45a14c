//! Trailed Gaussian PSF models: a point source moving uniformly during the exposure, and a
//! binary of two such sources (paper §4.2 simulations; Vereš et al. 2012, PASP 124, 1197).
//!
//! Conventions (design §3): pixel (row i, column j) has its centre at (x, y) = (j, i) and covers
//! [j − ½, j + ½] × [i − ½, i + ½]; angles are radians counter-clockwise from +x; fluxes DN.

use ndarray::ArrayViewMut2;
use serde::Serialize;

use super::quadrature::{MAX_ORDER, gauss_legendre};
use crate::core::units::mag_to_flux_ratio;

/// A circular Gaussian PSF whose centre moves uniformly along a straight segment during the
/// exposure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrailedSource {
    /// Trail midpoint x (column), px.
    pub x: f64,
    /// Trail midpoint y (row), px.
    pub y: f64,
    /// Total flux over the exposure, DN.
    pub flux: f64,
    /// Gaussian σ of the (seeing) PSF, px.
    pub sigma: f64,
    /// Trail length, px (0 = a static point source).
    pub length: f64,
    /// Direction of motion, rad.
    pub angle: f64,
}

/// Companion of a binary relative to its primary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Companion {
    /// Primary–companion separation, px.
    pub separation: f64,
    /// Position angle of the companion measured from the trail direction, rad
    /// (0 = ahead along the motion, +π/2 = 90° counter-clockwise from it).
    pub position_angle: f64,
    /// Contrast m_companion − m_primary, mag (≥ 0 for a fainter companion).
    pub contrast_mag: f64,
}

impl TrailedSource {
    /// The Gaussian amplitude A (peak of the untrailed PSF, DN/px) that gives this flux:
    /// F = 2πσ²A.
    pub fn untrailed_peak(&self) -> f64 {
        self.flux / (2.0 * std::f64::consts::PI * self.sigma * self.sigma)
    }

    /// Splits this source into a primary and a companion that share its total flux
    /// (F_p = F/(1+q), F_c = qF/(1+q), q = 10^(−0.4 Δm)) and its trail. The primary stays at
    /// (x, y); the companion sits `separation` px away at `angle + position_angle`.
    pub fn binary(&self, c: &Companion) -> [TrailedSource; 2] {
        let q = mag_to_flux_ratio(c.contrast_mag);
        let pa = self.angle + c.position_angle;
        let primary = TrailedSource {
            flux: self.flux / (1.0 + q),
            ..*self
        };
        let companion = TrailedSource {
            x: self.x + c.separation * pa.cos(),
            y: self.y + c.separation * pa.sin(),
            flux: self.flux * q / (1.0 + q),
            ..*self
        };
        [primary, companion]
    }
}

/// Surface brightness of a trailed Gaussian at the point (x, y), DN/px² (Vereš et al. 2012,
/// eq. 3, in our notation):
///
/// I(u, v) = F / (2 L σ √(2π)) · exp(−v²/2σ²) · [erf((u + L/2)/(σ√2)) − erf((u − L/2)/(σ√2))]
///
/// with (u, v) the offsets from the trail midpoint along and across the motion. For L → 0 it
/// tends to the circular Gaussian F/(2πσ²)·exp(−r²/2σ²), which is returned for L < 10⁻⁶ σ.
/// A point value, not a pixel integral: use [`render`] for images.
pub fn veres_intensity(src: &TrailedSource, x: f64, y: f64) -> f64 {
    let (s, c) = src.angle.sin_cos();
    let (dx, dy) = (x - src.x, y - src.y);
    let u = dx * c + dy * s;
    let v = -dx * s + dy * c;
    let sig = src.sigma;
    if src.length < 1e-6 * sig {
        let r2 = u * u + v * v;
        return src.flux / (2.0 * std::f64::consts::PI * sig * sig)
            * (-r2 / (2.0 * sig * sig)).exp();
    }
    let l = src.length;
    let k = sig * std::f64::consts::SQRT_2;
    let along = libm::erf((u + l / 2.0) / k) - libm::erf((u - l / 2.0) / k);
    src.flux / (2.0 * l * sig * (2.0 * std::f64::consts::PI).sqrt())
        * (-v * v / (2.0 * sig * sig)).exp()
        * along
}

/// Accuracy settings of [`render`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RenderParams {
    /// Pixels farther than this many σ from every point of the trail are skipped
    /// (the Gaussian tail beyond 8σ carries 6·10⁻¹⁶ of the flux).
    pub cutoff_sigma: f64,
    /// Gauss–Legendre nodes along the trail per σ of trail length; total nodes
    /// n = 4 + ⌈nodes_per_sigma · L/σ⌉ (at most 64).
    pub nodes_per_sigma: f64,
}

impl Default for RenderParams {
    /// Defaults chosen from the accuracy test `render_matches_exact_axis_aligned_trail`:
    /// max |error| < 10⁻⁹ of the peak pixel for L/σ ≤ 20.
    fn default() -> Self {
        RenderParams {
            cutoff_sigma: 8.0,
            nodes_per_sigma: 2.0,
        }
    }
}

impl RenderParams {
    /// Fewer trail nodes (one per σ of trail): max |error| < 10⁻⁵ of the peak pixel for
    /// L/σ ≤ 20 (same test), far below the photon noise of any simulated stamp; used by the
    /// Monte Carlo baselines, where rendering is a third of the work.
    pub fn monte_carlo() -> Self {
        RenderParams {
            nodes_per_sigma: 1.0,
            ..RenderParams::default()
        }
    }
}

/// Adds the pixel-integrated image of `src` to `image` (DN per pixel).
///
/// The trail integral is done by Gauss–Legendre quadrature along the motion; at each node the
/// Gaussian is integrated exactly over every pixel, separably:
///
/// pixel(i, j) = F · Σₖ wₖ · ½[erf((j+½−xₖ)/σ√2) − erf((j−½−xₖ)/σ√2)] · ½[erf((i+½−yₖ)/σ√2) − …]
///
/// Because each node's pixel integrals sum to exactly 1 over the plane and the weights sum to 1,
/// the image holds the total flux exactly (to rounding) whenever the stamp contains the trail
/// plus `cutoff_sigma`·σ; flux falling off the stamp is simply lost. Accuracy against the
/// exact pixel integral: see [`RenderParams::default`].
///
/// Non-positive σ or non-finite parameters add nothing.
pub fn render(image: &mut ArrayViewMut2<f64>, src: &TrailedSource, p: &RenderParams) {
    let sig = src.sigma;
    if !(sig > 0.0 && src.flux.is_finite() && src.x.is_finite() && src.y.is_finite()) {
        return;
    }
    let Some(fp) = Footprint::new(src, p, p.cutoff_sigma * sig, image.dim()) else {
        return;
    };
    let (nodes, weights, half, s, c) = (fp.nodes, fp.weights, fp.half, fp.sin, fp.cos);
    let ((bx0, bx1), (by0, by1)) = (fp.x, fp.y);
    let k = 1.0 / (sig * std::f64::consts::SQRT_2);
    let mut gx = vec![0.0; bx1 - bx0 + 1];
    let mut gy = vec![0.0; by1 - by0 + 1];
    for (t, w) in nodes.iter().zip(weights) {
        let xk = src.x + half * t * c;
        let yk = src.y + half * t * s;
        pixel_integrals(&mut gx, bx0, xk, k);
        pixel_integrals(&mut gy, by0, yk, k);
        // Weights sum to 2 on [−1, 1]; halve to sum to 1.
        let fw = src.flux * 0.5 * w;
        for (iy, &gyv) in gy.iter().enumerate() {
            let a = fw * gyv;
            if a == 0.0 {
                continue;
            }
            let mut row = image.row_mut(by0 + iy);
            if let Some(r) = row.as_slice_mut() {
                for (dst, &gxv) in r[bx0..=bx1].iter_mut().zip(&gx) {
                    *dst += a * gxv;
                }
            } else {
                for (ix, &gxv) in gx.iter().enumerate() {
                    row[bx0 + ix] += a * gxv;
                }
            }
        }
    }
}

/// The trail's quadrature and the pixels it can light: Gauss–Legendre nodes along the trail
/// (one node for a static source) and the bounding box of everything within `reach` px of
/// the trail, clipped to the image. `None` when the box is empty or the source is invalid.
struct Footprint {
    nodes: &'static [f64],
    weights: &'static [f64],
    half: f64,
    sin: f64,
    cos: f64,
    x: (usize, usize),
    y: (usize, usize),
}

impl Footprint {
    fn new(
        src: &TrailedSource,
        p: &RenderParams,
        reach: f64,
        (ny, nx): (usize, usize),
    ) -> Option<Footprint> {
        if nx == 0 || ny == 0 {
            return None;
        }
        let l = if src.length.is_finite() {
            src.length.max(0.0)
        } else {
            0.0
        };
        let n_nodes = if l == 0.0 {
            1
        } else {
            (4 + (p.nodes_per_sigma * l / src.sigma).ceil() as usize).min(MAX_ORDER)
        };
        let (nodes, weights) = gauss_legendre(n_nodes);
        let (s, c) = src.angle.sin_cos();
        let half = 0.5 * l;
        let bx0 = ((src.x - half * c.abs() - reach).floor().max(0.0)) as usize;
        let bx1 = ((src.x + half * c.abs() + reach).ceil().min(nx as f64 - 1.0)).max(-1.0);
        let by0 = ((src.y - half * s.abs() - reach).floor().max(0.0)) as usize;
        let by1 = ((src.y + half * s.abs() + reach).ceil().min(ny as f64 - 1.0)).max(-1.0);
        if bx1 < bx0 as f64 || by1 < by0 as f64 {
            return None;
        }
        Some(Footprint {
            nodes,
            weights,
            half,
            sin: s,
            cos: c,
            x: (bx0, bx1 as usize),
            y: (by0, by1 as usize),
        })
    }
}

/// Fills `g[m]` with ∫ over pixel (start + m) of a unit 1-D Gaussian centred at `mu`,
/// k = 1/(σ√2): ½[erf((j + ½ − μ)k) − erf((j − ½ − μ)k)].
fn pixel_integrals(g: &mut [f64], start: usize, mu: f64, k: f64) {
    let mut lo = libm::erf((start as f64 - 0.5 - mu) * k);
    for (m, gm) in g.iter_mut().enumerate() {
        let hi = libm::erf((start as f64 + m as f64 + 0.5 - mu) * k);
        *gm = 0.5 * (hi - lo);
        lo = hi;
    }
}

/// PSF anisotropy: the seeing Gaussian's covariance becomes σ²·R(φ)·diag(1 + η, 1 − η)·R(φ)ᵀ,
/// i.e. an intrinsic ellipticity (λ₁ − λ₂)/(λ₁ + λ₂) = η with its major axis at φ (rad). A
/// window of FWHM equal to the seeing measures about η/2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Anisotropy {
    /// Intrinsic ellipticity η, in [0, 1).
    pub eta: f64,
    /// Major-axis angle φ, rad.
    pub angle: f64,
}

/// Gauss–Legendre points per pixel side for [`render_anisotropic`].
const SUBPIXEL_NODES: usize = 4;

/// Like [`render`] with an anisotropic seeing PSF (see [`Anisotropy`]). The elliptical
/// Gaussian is not separable in pixel axes, so each pixel is integrated with a 4×4
/// Gauss–Legendre rule (relative error < 10⁻⁶ of the peak for σ ≥ 1.5 px) at each trail node.
/// η = 0 falls back to the exact [`render`]; η outside [0, 1) or non-finite adds nothing.
pub fn render_anisotropic(
    image: &mut ArrayViewMut2<f64>,
    src: &TrailedSource,
    aniso: &Anisotropy,
    p: &RenderParams,
) {
    let eta = aniso.eta;
    if eta == 0.0 {
        return render(image, src, p);
    }
    let sig = src.sigma;
    if !(sig > 0.0
        && (0.0..1.0).contains(&eta)
        && src.flux.is_finite()
        && src.x.is_finite()
        && src.y.is_finite())
    {
        return;
    }
    let (sub_u, sub_w) = gauss_legendre(SUBPIXEL_NODES);
    // Inverse covariance of the rotated elliptical Gaussian.
    let (sf, cf) = aniso.angle.sin_cos();
    let (l1, l2) = (sig * sig * (1.0 + eta), sig * sig * (1.0 - eta));
    let (a11, a22, a12) = (
        cf * cf / l1 + sf * sf / l2,
        sf * sf / l1 + cf * cf / l2,
        sf * cf * (1.0 / l1 - 1.0 / l2),
    );
    let norm = 1.0 / (2.0 * std::f64::consts::PI * (l1 * l2).sqrt());
    let Some(fp) = Footprint::new(
        src,
        p,
        p.cutoff_sigma * sig * (1.0 + eta).sqrt(),
        image.dim(),
    ) else {
        return;
    };
    let (nodes, weights, half, s, c) = (fp.nodes, fp.weights, fp.half, fp.sin, fp.cos);
    let ((bx0, bx1), (by0, by1)) = (fp.x, fp.y);
    for (t, w) in nodes.iter().zip(weights) {
        let xk = src.x + half * t * c;
        let yk = src.y + half * t * s;
        let fw = src.flux * 0.5 * w * norm;
        for i in by0..=by1 {
            for j in bx0..=bx1 {
                let mut acc = 0.0;
                for (ub, wb) in sub_u.iter().zip(sub_w) {
                    let dy = i as f64 + 0.5 * ub - yk;
                    for (ua, wa) in sub_u.iter().zip(sub_w) {
                        let dx = j as f64 + 0.5 * ua - xk;
                        let q = a11 * dx * dx + 2.0 * a12 * dx * dy + a22 * dy * dy;
                        acc += wa * wb * (-0.5 * q).exp();
                    }
                }
                // Sub-pixel weights sum to 2 per axis on [−1, 1], over a pixel of width 1.
                image[[i, j]] += fw * 0.25 * acc;
            }
        }
    }
}

/// A Moffat seeing profile (Moffat 1969; Trujillo et al. 2001, MNRAS 328, 977) of shape β,
/// elliptical as in [`Anisotropy`]: surface brightness
///
/// I(d) = F · (β − 1) / (π α² √(1 − η²)) · [1 + dᵀ A d / α²]^(−β),
///
/// with A = R(φ)·diag(1/(1 + η), 1/(1 − η))·R(φ)ᵀ (the Gaussian's metric of the same η and
/// φ), α = FWHM / (2 √(2^(1/β) − 1)), and FWHM = 2√(2 ln 2)·σ of the source, so a Moffat
/// and a Gaussian source of the same σ have the same FWHM (along the geometric mean axis).
/// Its integral over the plane is F for β > 1; the wings fall as r^(−2β), far heavier than a
/// Gaussian's (β → ∞ is the Gaussian).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Moffat {
    /// Shape β (> 1; ground-based seeing: 2.5–4.5).
    pub beta: f64,
}

impl Moffat {
    /// α of a source of Gaussian-equivalent σ (same FWHM), px.
    pub fn alpha(&self, sigma: f64) -> f64 {
        let fwhm = crate::core::units::sigma_to_fwhm(sigma);
        fwhm / (2.0 * (2f64.powf(1.0 / self.beta) - 1.0).sqrt())
    }

    /// Fraction of the flux within the ellipse dᵀ A d ≤ r² (r in px, circular for η = 0):
    /// 1 − (1 + r²/α²)^(1 − β).
    pub fn enclosed(&self, sigma: f64, r: f64) -> f64 {
        let a = self.alpha(sigma);
        1.0 - (1.0 + r * r / (a * a)).powf(1.0 - self.beta)
    }
}

/// Surface brightness of an untrailed [`Moffat`] source at the point (x, y), DN/px²; the
/// point value the pixel render integrates (and the slow reference of its tests).
pub fn moffat_intensity(
    src: &TrailedSource,
    m: &Moffat,
    aniso: &Anisotropy,
    x: f64,
    y: f64,
) -> f64 {
    let (metric, norm) = moffat_metric(src, m, aniso);
    let (dx, dy) = (x - src.x, y - src.y);
    src.flux * norm * (1.0 + metric.quad(dx, dy)).powf(-m.beta)
}

/// dᵀ A d / α² as a quadratic form, and the normalisation (β − 1)/(π α² √(1 − η²)).
#[derive(Debug, Clone, Copy)]
struct Metric {
    a11: f64,
    a22: f64,
    a12: f64,
}

impl Metric {
    #[inline]
    fn quad(&self, dx: f64, dy: f64) -> f64 {
        self.a11 * dx * dx + 2.0 * self.a12 * dx * dy + self.a22 * dy * dy
    }
}

fn moffat_metric(src: &TrailedSource, m: &Moffat, aniso: &Anisotropy) -> (Metric, f64) {
    let a = m.alpha(src.sigma);
    let eta = aniso.eta;
    let (sf, cf) = aniso.angle.sin_cos();
    let (l1, l2) = (a * a * (1.0 + eta), a * a * (1.0 - eta));
    let metric = Metric {
        a11: cf * cf / l1 + sf * sf / l2,
        a22: sf * sf / l1 + cf * cf / l2,
        a12: sf * cf * (1.0 / l1 - 1.0 / l2),
    };
    let norm = (m.beta - 1.0) / (std::f64::consts::PI * a * a * (1.0 - eta * eta).sqrt());
    (metric, norm)
}

/// Like [`render_anisotropic`] with a [`Moffat`] seeing profile. Pixels within two FWHM of
/// a trail node are integrated with a 4×4 Gauss–Legendre rule, the smooth wings beyond by
/// their centre value (the midpoint rule's error there, ∇²I/24, is below 10⁻⁵ of the
/// peak). The heavy wings are rendered out to where they fall below `floor_dn` DN/px (at
/// least 4 and at most 30 FWHM from the trail), so the flux beyond is lost: the fraction
/// 1 − [`Moffat::enclosed`] at that radius. β ≤ 1, η outside [0, 1) or non-finite
/// parameters add nothing.
pub fn render_moffat(
    image: &mut ArrayViewMut2<f64>,
    src: &TrailedSource,
    m: &Moffat,
    aniso: &Anisotropy,
    p: &RenderParams,
    floor_dn: f64,
) {
    let (sig, eta) = (src.sigma, aniso.eta);
    if !(sig > 0.0
        && m.beta > 1.0
        && (0.0..1.0).contains(&eta)
        && src.flux.is_finite()
        && src.x.is_finite()
        && src.y.is_finite())
    {
        return;
    }
    let (metric, norm) = moffat_metric(src, m, aniso);
    let fwhm = crate::core::units::sigma_to_fwhm(sig);
    // I(r) = F·norm·(1 + r²/α²)^−β along the major axis; solve I(R) = floor.
    let peak = src.flux.abs() * norm;
    let a_major = m.alpha(sig) * (1.0 + eta).sqrt();
    let ratio = (peak / floor_dn.max(f64::MIN_POSITIVE)).max(1.0);
    let r_floor = a_major * (ratio.powf(1.0 / m.beta) - 1.0).max(0.0).sqrt();
    let reach = r_floor.clamp(4.0 * fwhm, 30.0 * fwhm);
    let Some(fp) = Footprint::new(src, p, reach, image.dim()) else {
        return;
    };
    let (sub_u, sub_w) = gauss_legendre(SUBPIXEL_NODES);
    let core2 = (2.0 * fwhm).powi(2);
    let (nodes, weights, half, s, c) = (fp.nodes, fp.weights, fp.half, fp.sin, fp.cos);
    let ((bx0, bx1), (by0, by1)) = (fp.x, fp.y);
    let nb = -m.beta;
    for (t, w) in nodes.iter().zip(weights) {
        let xk = src.x + half * t * c;
        let yk = src.y + half * t * s;
        let fw = src.flux * 0.5 * w * norm;
        for i in by0..=by1 {
            let dy0 = i as f64 - yk;
            for j in bx0..=bx1 {
                let dx0 = j as f64 - xk;
                let v = if dx0 * dx0 + dy0 * dy0 > core2 {
                    (1.0 + metric.quad(dx0, dy0)).powf(nb)
                } else {
                    let mut acc = 0.0;
                    for (ub, wb) in sub_u.iter().zip(sub_w) {
                        let dy = dy0 + 0.5 * ub;
                        for (ua, wa) in sub_u.iter().zip(sub_w) {
                            let dx = dx0 + 0.5 * ua;
                            acc += wa * wb * (1.0 + metric.quad(dx, dy)).powf(nb);
                        }
                    }
                    0.25 * acc
                };
                image[[i, j]] += fw * v;
            }
        }
    }
}

/// Adds a binary (primary + companion, sharing `src`'s total flux and trail) to `image`.
/// See [`TrailedSource::binary`] for the flux split and geometry.
pub fn render_binary(
    image: &mut ArrayViewMut2<f64>,
    src: &TrailedSource,
    companion: &Companion,
    p: &RenderParams,
) {
    for part in src.binary(companion) {
        render(image, &part, p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn anisotropic_psf_has_the_stated_covariance_and_flux() {
        let src = TrailedSource {
            x: 30.2,
            y: 29.7,
            flux: 1e4,
            sigma: 2.0,
            length: 3.0,
            angle: 0.4,
        };
        let p = RenderParams::default();
        // η = 0 is the exact circular render; a tiny η is close to it.
        let mut a = Array2::zeros((61, 61));
        let mut b = Array2::zeros((61, 61));
        render(&mut a.view_mut(), &src, &p);
        render_anisotropic(
            &mut b.view_mut(),
            &src,
            &Anisotropy {
                eta: 1e-9,
                angle: 0.0,
            },
            &p,
        );
        let peak = a.iter().copied().fold(0.0, f64::max);
        assert!(a.iter().zip(&b).all(|(u, v)| (u - v).abs() < 1e-6 * peak));
        // η = 0.1 at φ = 1.1: unweighted covariance = C + trail L²/12 along the motion + 1/12.
        let an = Anisotropy {
            eta: 0.1,
            angle: 1.1,
        };
        let mut img = Array2::zeros((61, 61));
        render_anisotropic(&mut img.view_mut(), &src, &an, &p);
        let (mut f, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for ((i, j), &v) in img.indexed_iter() {
            f += v;
            sx += v * j as f64;
            sy += v * i as f64;
        }
        let (mx, my) = (sx / f, sy / f);
        let (mut cxx, mut cyy, mut cxy) = (0.0, 0.0, 0.0);
        for ((i, j), &v) in img.indexed_iter() {
            let (dx, dy) = (j as f64 - mx, i as f64 - my);
            cxx += v * dx * dx / f;
            cyy += v * dy * dy / f;
            cxy += v * dx * dy / f;
        }
        let (sf, cf) = an.angle.sin_cos();
        let (l1, l2) = (4.0 * 1.1, 4.0 * 0.9);
        let (st, ct) = src.angle.sin_cos();
        let t = 9.0 / 12.0;
        let want_xx = cf * cf * l1 + sf * sf * l2 + t * ct * ct + 1.0 / 12.0;
        let want_yy = sf * sf * l1 + cf * cf * l2 + t * st * st + 1.0 / 12.0;
        let want_xy = sf * cf * (l1 - l2) + t * st * ct;
        assert!((f - 1e4).abs() < 1e-6 * 1e4, "flux {f}");
        assert!((mx - 30.2).abs() < 1e-6 && (my - 29.7).abs() < 1e-6);
        assert!(
            (cxx - want_xx).abs() < 1e-4
                && (cyy - want_yy).abs() < 1e-4
                && (cxy - want_xy).abs() < 1e-4,
            "{cxx} {want_xx} {cyy} {want_yy} {cxy} {want_xy}"
        );
    }

    /// ∫ erf(u) du = u·erf(u) + e^(−u²)/√π.
    fn erf_antiderivative(u: f64) -> f64 {
        u * libm::erf(u) + (-u * u).exp() / std::f64::consts::PI.sqrt()
    }

    /// Exact pixel integral of a trail along +x (angle 0): the x part is
    /// (1/L)∫ pixel-integrated Gaussian dt, in closed form through ∫erf.
    fn exact_axis_aligned(nx: usize, ny: usize, src: &TrailedSource) -> Array2<f64> {
        let s2 = src.sigma * std::f64::consts::SQRT_2;
        let l = src.length;
        let gx: Vec<f64> = (0..nx)
            .map(|j| {
                // (1/L)∫_{−L/2}^{L/2} ½[erf((j+½−x0−t)/s2) − erf((j−½−x0−t)/s2)] dt
                let f = |a: f64| {
                    s2 * (erf_antiderivative((a + l / 2.0) / s2)
                        - erf_antiderivative((a - l / 2.0) / s2))
                };
                let a_hi = j as f64 + 0.5 - src.x;
                let a_lo = j as f64 - 0.5 - src.x;
                0.5 * (f(a_hi) - f(a_lo)) / l
            })
            .collect();
        let gy: Vec<f64> = (0..ny)
            .map(|i| {
                0.5 * (libm::erf((i as f64 + 0.5 - src.y) / s2)
                    - libm::erf((i as f64 - 0.5 - src.y) / s2))
            })
            .collect();
        Array2::from_shape_fn((ny, nx), |(i, j)| src.flux * gy[i] * gx[j])
    }

    #[test]
    fn render_matches_exact_axis_aligned_trail() {
        for &(sigma, length) in &[(1.0, 0.5), (1.0, 5.0), (2.1, 2.0), (1.0, 20.0), (3.4, 8.0)] {
            let src = TrailedSource {
                x: 30.3,
                y: 20.7,
                flux: 1e5,
                sigma,
                length,
                angle: 0.0,
            };
            let exact = exact_axis_aligned(61, 41, &src);
            let peak = exact.iter().cloned().fold(0.0, f64::max);
            for (p, tol) in [
                (RenderParams::default(), 1e-9),
                (RenderParams::monte_carlo(), 1e-5),
            ] {
                let mut img = Array2::zeros((41, 61));
                render(&mut img.view_mut(), &src, &p);
                let err = (&img - &exact).iter().map(|d| d.abs()).fold(0.0, f64::max);
                assert!(
                    err < tol * peak,
                    "{p:?} σ={sigma} L={length}: err {err:e} peak {peak}"
                );
            }
        }
    }

    #[test]
    fn total_flux_is_exact() {
        for angle in [0.0, 0.37, 1.2, -2.0] {
            let src = TrailedSource {
                x: 32.2,
                y: 31.9,
                flux: 12345.0,
                sigma: 1.8,
                length: 6.0,
                angle,
            };
            let mut img = Array2::zeros((64, 64));
            render(&mut img.view_mut(), &src, &RenderParams::default());
            let total: f64 = img.sum();
            assert!((total / 12345.0 - 1.0).abs() < 1e-12, "{angle}: {total}");
            let mut bin = Array2::zeros((64, 64));
            let comp = Companion {
                separation: 3.0,
                position_angle: 0.8,
                contrast_mag: 1.0,
            };
            render_binary(&mut bin.view_mut(), &src, &comp, &RenderParams::default());
            assert!((bin.sum() / 12345.0 - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn render_matches_veres_closed_form_at_any_angle() {
        // Sub-sample the Vereš closed form 16×16 per pixel (midpoint rule, error ∝ h²/σ²·f'')
        // and compare with the rendered pixel integrals.
        let src = TrailedSource {
            x: 15.4,
            y: 14.8,
            flux: 1e4,
            sigma: 1.6,
            length: 4.5,
            angle: 0.63,
        };
        let mut img = Array2::zeros((31, 31));
        render(&mut img.view_mut(), &src, &RenderParams::default());
        let n = 16;
        let peak = img.iter().cloned().fold(0.0, f64::max);
        for i in 0..31 {
            for j in 0..31 {
                let mut acc = 0.0;
                for a in 0..n {
                    for b in 0..n {
                        let x = j as f64 - 0.5 + (b as f64 + 0.5) / n as f64;
                        let y = i as f64 - 0.5 + (a as f64 + 0.5) / n as f64;
                        acc += veres_intensity(&src, x, y);
                    }
                }
                acc /= (n * n) as f64;
                assert!((acc - img[[i, j]]).abs() < 2e-4 * peak, "({i},{j})");
            }
        }
    }

    #[test]
    fn veres_tends_to_gaussian_for_short_trails() {
        let mut src = TrailedSource {
            x: 0.0,
            y: 0.0,
            flux: 1.0,
            sigma: 1.3,
            length: 1e-3,
            angle: 0.4,
        };
        let a = veres_intensity(&src, 0.7, -0.4);
        src.length = 0.0;
        let b = veres_intensity(&src, 0.7, -0.4);
        assert!((a / b - 1.0).abs() < 1e-6);
        assert!((src.untrailed_peak() - veres_intensity(&src, 0.0, 0.0)).abs() < 1e-15);
    }

    #[test]
    fn binary_geometry_and_flux_split() {
        let src = TrailedSource {
            x: 10.0,
            y: 10.0,
            flux: 100.0,
            sigma: 1.0,
            length: 2.0,
            angle: std::f64::consts::FRAC_PI_2,
        };
        let [p, c] = src.binary(&Companion {
            separation: 2.0,
            position_angle: std::f64::consts::FRAC_PI_2,
            contrast_mag: 2.5 * 2f64.log10(), // q = 1/2
        });
        assert!((p.flux - 200.0 / 3.0).abs() < 1e-9);
        assert!((c.flux - 100.0 / 3.0).abs() < 1e-9);
        // Trail along +y; companion 90° CCW of it is along −x.
        assert!((c.x - 8.0).abs() < 1e-12 && (c.y - 10.0).abs() < 1e-12);
    }

    #[test]
    fn off_stamp_source_is_harmless() {
        let src = TrailedSource {
            x: -500.0,
            y: 3.0,
            flux: 1.0,
            sigma: 1.0,
            length: 3.0,
            angle: 0.2,
        };
        let mut img = Array2::zeros((8, 8));
        render(&mut img.view_mut(), &src, &RenderParams::default());
        assert_eq!(img.sum(), 0.0);
        let bad = TrailedSource { sigma: 0.0, ..src };
        render(&mut img.view_mut(), &bad, &RenderParams::default());
        assert_eq!(img.sum(), 0.0);
    }

    /// A Moffat render against the slow reference (32×32 midpoint sub-samples of the point
    /// intensity per pixel), its flux against the closed-form enclosed fraction, and its
    /// half-maximum at FWHM/2.
    #[test]
    fn moffat_render_matches_the_point_profile_and_its_flux() {
        let src = TrailedSource {
            x: 40.3,
            y: 39.6,
            flux: 1e5,
            sigma: crate::core::units::fwhm_to_sigma(5.0),
            length: 0.0,
            angle: 0.0,
        };
        let m = Moffat { beta: 2.5 };
        let an = Anisotropy {
            eta: 0.1,
            angle: 0.7,
        };
        let mut img = Array2::zeros((81, 81));
        render_moffat(
            &mut img.view_mut(),
            &src,
            &m,
            &an,
            &RenderParams::default(),
            0.0,
        );
        let k = 32;
        let slow = Array2::from_shape_fn((81, 81), |(i, j)| {
            let mut acc = 0.0;
            for a in 0..k {
                for b in 0..k {
                    let (x, y) = (
                        j as f64 - 0.5 + (b as f64 + 0.5) / k as f64,
                        i as f64 - 0.5 + (a as f64 + 0.5) / k as f64,
                    );
                    acc += moffat_intensity(&src, &m, &an, x, y);
                }
            }
            acc / (k * k) as f64
        });
        let peak = slow.iter().copied().fold(0.0, f64::max);
        let worst = img
            .iter()
            .zip(&slow)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 2e-4 * peak,
            "max |render − reference| = {:.2e} of the peak",
            worst / peak
        );
        // Circular: the flux inside the stamp is the enclosed fraction of its inscribed circle
        // or more, and at most that of its circumscribed one.
        let round = Anisotropy {
            eta: 0.0,
            angle: 0.0,
        };
        let mut img = Array2::zeros((81, 81));
        render_moffat(
            &mut img.view_mut(),
            &src,
            &m,
            &round,
            &RenderParams::default(),
            0.0,
        );
        let f = img.sum() / src.flux;
        let (inner, outer) = (
            m.enclosed(src.sigma, 40.0),
            m.enclosed(src.sigma, 40.0 * 2f64.sqrt()),
        );
        assert!(
            f > inner - 1e-4 && f < outer + 1e-4,
            "flux {f} not in [{inner}, {outer}]"
        );
        let centre = moffat_intensity(&src, &m, &round, src.x, src.y);
        let half = moffat_intensity(&src, &m, &round, src.x + 2.5, src.y);
        assert!((half / centre - 0.5).abs() < 1e-12, "{}", half / centre);
        // A floor cuts the wings where they fall below it, and only there.
        let mut cut = Array2::zeros((81, 81));
        render_moffat(
            &mut cut.view_mut(),
            &src,
            &m,
            &round,
            &RenderParams::default(),
            1.0,
        );
        assert!(cut.sum() < img.sum() && cut.sum() > 0.99 * img.sum());
        assert_eq!(cut[[40, 40]], img[[40, 40]]);
    }
}
