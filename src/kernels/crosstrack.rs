//! Cross-track profiles and their comparison with a field-star model (paper §5).
//!
//! **Profile.** Take a square aperture of side 3 × seeing FWHM (rounded up to an odd number of
//! pixels) centred on the pixel nearest the source; block-replicate it ×5; rotate it with a
//! prefiltered cubic spline ([`super::spline`], as `scipy.ndimage.rotate(order=3)`) so the
//! direction of motion lies along +x; take the median of each row (fixed cross-track offset);
//! smooth with a 5-sample moving average. The median, not the mean, because it is more
//! sensitive to a companion that is not at right angles to the motion (paper §5).
//!
//! **Pixels from outside the aperture.** `scipy.ndimage.rotate` of a grid-aligned cutout
//! fills the rotated square's corners with zeros, and even leaving those pixels out does not
//! help: rows near the edge then hold a shorter chord of the source, so their medians come from
//! nearer its core and the profile grows spurious shoulders whose size depends on the angle.
//! Here the aperture is instead defined in the rotated frame: a square of the same side,
//! aligned with the motion, sampled from a cutout large enough (side·√2 plus a 2-px margin for
//! the spline's support) that every output pixel interpolates real image data. Every row then
//! spans the same along-track extent and no pixel from outside the image data enters a median,
//! at any angle (test `pixels_from_outside_the_aperture_never_enter_the_medians`).
//!
//! **Model and χ².** Star profiles (same aperture, rotated to the target's angle) are each
//! normalised to unit sum and shifted (linear interpolation) so their centroids sit on the
//! profile centre; per bin, the median and the standard deviation over stars form the model.
//! Each star's χ² against that median is computed, stars above the 90 % quantile of those χ²
//! are clipped, and the median and σ are recomputed. The model is then scaled to the target's
//! sum and shifted to the target's centroid, and
//!
//! χ² = (1/n) Σᵢ (xᵢ − x̄ᵢ)² / σᵢ²
//!
//! over the n bins where target, model and σ > 0 are all defined. Profile bins are upscaled
//! pixels (1/5 px by default); values are in the image's unit per upscaled pixel row median.

use ndarray::{Array2, ArrayView2, s};
use serde::Serialize;

use super::KernelError;
use super::spline::{Interpolator, prefilter_replicated};
use super::stats::{mean_std_finite, median_finite, median_in_place, quantile_finite};
use crate::core::config::CrossTrackParams;

/// A cross-track profile.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Profile {
    /// Smoothed row medians, one per upscaled row (cross-track offset).
    pub values: Vec<f64>,
    /// Block-replication factor.
    pub upscale: usize,
    /// Aperture side, original pixels (odd).
    pub aperture_px: usize,
    /// Aperture centre pixel (x, y).
    pub centre_pixel: (usize, usize),
    /// Motion angle the aperture was rotated by, rad.
    pub angle: f64,
}

impl Profile {
    /// Cross-track offset of bin `k` from the aperture centre pixel, original px (positive =
    /// 90° counter-clockwise from the motion).
    pub fn offset_px(&self, k: usize) -> f64 {
        (k as f64 - 0.5 * (self.values.len() as f64 - 1.0)) / self.upscale as f64
    }

    /// Sum of the finite values.
    pub fn sum(&self) -> f64 {
        self.values.iter().filter(|v| v.is_finite()).sum()
    }
}

/// Extra original pixels around the rotated aperture (beyond the spline's 2-sample support), so
/// the mirrored boundary of the prefilter, whose influence falls as 0.268^d over d upscaled
/// samples, reaches the aperture at < 3·10⁻⁶ of the edge values (d ≥ 10 at ×5).
const CUTOUT_MARGIN_PX: isize = 2;

/// Aperture side in pixels: ⌈factor × FWHM⌉, made odd, at least 3.
pub fn aperture_side(fwhm_px: f64, factor: f64) -> usize {
    let s = (factor * fwhm_px).ceil().max(3.0) as usize;
    if s % 2 == 0 { s + 1 } else { s }
}

/// Cross-track profile of the source at (`x`, `y`) moving at `motion_angle` (rad), in an
/// image of seeing `fwhm_px` (see the module docs). `image` is background-subtracted.
///
/// Errors: the rotated aperture's cutout (side·√2 + 4 px) does not fit in the image
/// ([`KernelError::ApertureOffImage`]); the cutout holds non-finite pixels ([`KernelError::NonFinitePixels`]: callers replace or reject
/// masked pixels first, since a spline prefilter spreads a NaN over the whole aperture);
/// invalid parameters.
pub fn crosstrack_profile(
    image: ArrayView2<f64>,
    x: f64,
    y: f64,
    motion_angle: f64,
    fwhm_px: f64,
    p: &CrossTrackParams,
) -> Result<Profile, KernelError> {
    if !(fwhm_px > 0.0 && fwhm_px.is_finite()) {
        return Err(KernelError::InvalidParameter {
            name: "fwhm_px",
            value: fwhm_px,
            reason: "must be a finite number > 0",
        });
    }
    if !(x.is_finite() && y.is_finite() && motion_angle.is_finite()) {
        return Err(KernelError::InvalidParameter {
            name: "position/angle",
            value: f64::NAN,
            reason: "must be finite",
        });
    }
    let side = aperture_side(fwhm_px, p.aperture_fwhm_factor);
    // Half-side of the cutout that holds the rotated aperture plus the spline's margin.
    let h = ((side as f64 * 0.5 * std::f64::consts::SQRT_2).ceil() as isize) + CUTOUT_MARGIN_PX;
    let (ny, nx) = image.dim();
    let (cx, cy) = (x.round() as isize, y.round() as isize);
    if cx - h < 0 || cy - h < 0 || cx + h >= nx as isize || cy + h >= ny as isize {
        return Err(KernelError::ApertureOffImage { x, y, side });
    }
    let cut = image.slice(s![cy - h..=cy + h, cx - h..=cx + h]);
    let bad = cut.iter().filter(|v| !v.is_finite()).count();
    if bad > 0 {
        return Err(KernelError::NonFinitePixels { count: bad });
    }
    let u = p.upscale.max(1);
    let n_in = cut.nrows() * u;
    // Each pixel replicated u × u, and the spline's coefficients of that: one row pass per
    // input row, not per upsampled row (bit for bit the coefficients of the replicated
    // image; `spline::prefilter_replicated`).
    let coef = prefilter_replicated(cut, u);
    let spline = Interpolator::new(coef.view());

    let n = side * u;
    let c_in = 0.5 * (n_in as f64 - 1.0);
    let c = 0.5 * (n as f64 - 1.0);
    let (sn, cs) = motion_angle.sin_cos();
    // Output (u along the motion, v across it) ← position in the upscaled cutout, row by
    // row; all n² points at once through the spline (bit for bit `spline.at` at each).
    let (mut xs, mut ys) = (Vec::with_capacity(n * n), Vec::with_capacity(n * n));
    for r in 0..n {
        let v = r as f64 - c;
        for q in 0..n {
            let uu = q as f64 - c;
            xs.push(c_in + uu * cs - v * sn);
            ys.push(c_in + uu * sn + v * cs);
        }
    }
    let mut samples = vec![0.0; n * n];
    spline.at_each(&xs, &ys, &mut samples);
    let raw: Vec<f64> = samples.chunks_mut(n).map(median_in_place).collect();
    Ok(Profile {
        values: moving_average(&raw, p.smoothing_px),
        upscale: u,
        aperture_px: side,
        centre_pixel: (cx as usize, cy as usize),
        angle: motion_angle,
    })
}

/// Centred moving average of width `w` over finite values; at the ends and next to NaNs the
/// window holds fewer values (the mean of those present). NaN stays NaN.
pub fn moving_average(v: &[f64], w: usize) -> Vec<f64> {
    let w = w.max(1);
    let left = (w - 1) / 2;
    let right = w - 1 - left;
    (0..v.len())
        .map(|k| {
            if !v[k].is_finite() {
                return f64::NAN;
            }
            let a = k.saturating_sub(left);
            let b = (k + right).min(v.len() - 1);
            let (sum, cnt) = v[a..=b]
                .iter()
                .filter(|x| x.is_finite())
                .fold((0.0, 0usize), |(s, c), &x| (s + x, c + 1));
            sum / cnt as f64
        })
        .collect()
}

/// Centroid (bin units) of a profile: first moment of the values within ±`half_window` bins
/// of the peak, iterated twice about the new centre. NaN if no positive signal.
pub fn profile_centroid(v: &[f64], half_window: usize) -> f64 {
    let peak = v
        .iter()
        .enumerate()
        .filter(|(_, x)| x.is_finite())
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(k, _)| k as f64);
    let Some(mut centre) = peak else {
        return f64::NAN;
    };
    for _ in 0..3 {
        let a = (centre - half_window as f64).round().max(0.0) as usize;
        let b = ((centre + half_window as f64).round() as usize).min(v.len() - 1);
        let (mut s, mut sx) = (0.0, 0.0);
        for (k, &x) in v.iter().enumerate().take(b + 1).skip(a) {
            if x.is_finite() {
                s += x;
                sx += x * k as f64;
            }
        }
        if !(s > 0.0) {
            return f64::NAN;
        }
        centre = sx / s;
    }
    centre
}

/// `v` resampled so that bin `k` of the result holds `v` at `k + shift` (linear interpolation);
/// NaN outside.
pub fn shift_profile(v: &[f64], shift: f64) -> Vec<f64> {
    let n = v.len();
    (0..n)
        .map(|k| {
            let t = k as f64 + shift;
            if t < 0.0 || t > (n - 1) as f64 {
                return f64::NAN;
            }
            let i = t.floor() as usize;
            let f = t - i as f64;
            if i + 1 >= n {
                v[n - 1]
            } else {
                v[i] * (1.0 - f) + v[i + 1] * f
            }
        })
        .collect()
}

/// Per-bin noise σ of the target's profile from the target's own photon and sky noise (the
/// term the paper's χ² leaves out; issue 12 item 9). The profile is a row median of
/// interpolated pixels followed by a moving average, which no closed form propagates noise
/// through, so the noise is propagated by the kernel itself: `draws` copies of the target's
/// cutout each get independent Gaussian noise of the per-pixel variance (`variance.at`, the
/// map or sky + source photons), their profiles are made exactly as the target's, and σ is
/// the per-bin standard deviation of profile(copy) − profile(target) over the copies. Since
/// the added noise has the variance the data already carry, σ estimates the profile's own
/// noise with relative precision ≈ 1/√(2·draws).
///
/// Errors: those of [`crosstrack_profile`] on the target; `draws` < 2.
#[allow(clippy::too_many_arguments)]
pub fn profile_noise<R: rand::Rng>(
    image: ArrayView2<f64>,
    variance: &super::noise::PixelVariance,
    (x, y): (f64, f64),
    motion_angle: f64,
    fwhm_px: f64,
    p: &CrossTrackParams,
    draws: usize,
    rng: &mut R,
) -> Result<Vec<f64>, KernelError> {
    use rand_distr::{Distribution, StandardNormal};
    if draws < 2 {
        return Err(KernelError::InvalidParameter {
            name: "draws",
            value: draws as f64,
            reason: "must be ≥ 2",
        });
    }
    let base = crosstrack_profile(image, x, y, motion_angle, fwhm_px, p)?;
    let side = base.aperture_px;
    let h = ((side as f64 * 0.5 * std::f64::consts::SQRT_2).ceil() as isize) + CUTOUT_MARGIN_PX;
    let (cx, cy) = (x.round() as isize, y.round() as isize);
    let (i0, j0) = ((cx - h) as usize, (cy - h) as usize);
    let n = (2 * h + 1) as usize;
    let cut = image.slice(s![j0..j0 + n, i0..i0 + n]).to_owned();
    let sd = Array2::from_shape_fn((n, n), |(j, i)| {
        variance.at(j0 + j, i0 + i, cut[[j, i]]).max(0.0).sqrt()
    });
    let (lx, ly) = (x - i0 as f64, y - j0 as f64);
    let nb = base.values.len();
    let (mut s1, mut s2) = (vec![0.0; nb], vec![0.0; nb]);
    for _ in 0..draws {
        let mut noisy = cut.clone();
        for (v, &sg) in noisy.iter_mut().zip(sd.iter()) {
            let z: f64 = StandardNormal.sample(rng);
            *v += sg * z;
        }
        let q = crosstrack_profile(noisy.view(), lx, ly, motion_angle, fwhm_px, p)?;
        for (k, (a, b)) in q.values.iter().zip(&base.values).enumerate() {
            let d = a - b;
            s1[k] += d;
            s2[k] += d * d;
        }
    }
    let m = draws as f64;
    Ok(s1
        .iter()
        .zip(&s2)
        .map(|(a, b)| ((b - a * a / m) / (m - 1.0)).max(0.0).sqrt())
        .collect())
}

/// χ² of the target against the model with the target's own noise added to the model's
/// star-to-star scatter: (1/n) Σ (x − m)² / (σ_m² + σ_x²). Returns (χ², n); NaN if n = 0.
pub fn reduced_chi2_with_noise(
    x: &[f64],
    model: &[f64],
    sigma: &[f64],
    noise: &[f64],
) -> (f64, usize) {
    let total: Vec<f64> = sigma
        .iter()
        .zip(noise)
        .map(|(s, e)| (s * s + e * e).sqrt())
        .collect();
    reduced_chi2(x, model, &total)
}

/// The field-star model of one image (paper §5).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StarModel {
    /// Per-bin median of the kept stars' unit-sum, centred profiles.
    pub profile: Vec<f64>,
    /// Per-bin standard deviation over the kept stars (same scale).
    pub sigma: Vec<f64>,
    /// Each input star's χ² against the first-pass median.
    pub star_chi2: Vec<f64>,
    /// Whether each input star survived the quantile clip.
    pub kept: Vec<bool>,
    /// The clip threshold (the `star_clip_quantile` of `star_chi2`).
    pub clip_threshold: f64,
    /// Half-width of the centroid window, bins.
    pub centroid_window: usize,
}

impl StarModel {
    /// Number of stars in the final model.
    pub fn n_kept(&self) -> usize {
        self.kept.iter().filter(|&&k| k).count()
    }
}

/// χ² of `x` against `model` with per-bin `sigma`: (1/n)Σ(x−m)²/σ² over bins where all three
/// are finite and σ > 0; returns (χ², n). NaN if n = 0.
pub fn reduced_chi2(x: &[f64], model: &[f64], sigma: &[f64]) -> (f64, usize) {
    let (mut acc, mut n) = (0.0, 0usize);
    for ((&a, &m), &s) in x.iter().zip(model).zip(sigma) {
        if a.is_finite() && m.is_finite() && s.is_finite() && s > 0.0 {
            acc += (a - m) * (a - m) / (s * s);
            n += 1;
        }
    }
    if n == 0 {
        (f64::NAN, 0)
    } else {
        (acc / n as f64, n)
    }
}

fn normalised_centred(p: &Profile, window: usize) -> Result<Vec<f64>, KernelError> {
    let sum = p.sum();
    if !(sum > 0.0) {
        return Err(KernelError::NonPositiveFlux);
    }
    let unit: Vec<f64> = p.values.iter().map(|v| v / sum).collect();
    let cen = profile_centroid(&unit, window);
    if !cen.is_finite() {
        return Err(KernelError::NonPositiveFlux);
    }
    let centre = 0.5 * (unit.len() as f64 - 1.0);
    Ok(shift_profile(&unit, cen - centre))
}

fn median_and_sigma(profiles: &[&Vec<f64>], nbins: usize) -> (Vec<f64>, Vec<f64>) {
    let mut med = vec![f64::NAN; nbins];
    let mut sig = vec![f64::NAN; nbins];
    let mut col = Vec::with_capacity(profiles.len());
    for b in 0..nbins {
        col.clear();
        col.extend(profiles.iter().map(|p| p[b]));
        sig[b] = mean_std_finite(&col).1;
        med[b] = median_finite(&mut col);
    }
    (med, sig)
}

/// Builds the model from star profiles made with the same aperture, upscale and angle as the
/// target's (paper §5). `fwhm_px` sets the centroid window (±1 FWHM).
///
/// Errors: fewer than `min_model_stars` usable profiles; profiles of different lengths.
/// Stars with no positive signal are dropped before counting.
pub fn build_star_model(
    stars: &[Profile],
    fwhm_px: f64,
    p: &CrossTrackParams,
) -> Result<StarModel, KernelError> {
    let nbins = stars.first().map_or(0, |s| s.values.len());
    if stars.iter().any(|s| s.values.len() != nbins) {
        return Err(KernelError::ProfileMismatch);
    }
    let window =
        ((fwhm_px * stars.first().map_or(1, |s| s.upscale) as f64).round() as usize).max(1);
    let prepared: Vec<Option<Vec<f64>>> = stars
        .iter()
        .map(|s| normalised_centred(s, window).ok())
        .collect();
    let usable: Vec<&Vec<f64>> = prepared.iter().flatten().collect();
    if usable.len() < p.min_model_stars.max(2) {
        return Err(KernelError::TooFewStars {
            need: p.min_model_stars.max(2),
            got: usable.len(),
        });
    }
    let (med, sig) = median_and_sigma(&usable, nbins);
    let star_chi2: Vec<f64> = prepared
        .iter()
        .map(|s| {
            s.as_ref()
                .map_or(f64::NAN, |v| reduced_chi2(v, &med, &sig).0)
        })
        .collect();
    let clip = quantile_finite(&star_chi2, p.star_clip_quantile);
    let kept: Vec<bool> = star_chi2
        .iter()
        .map(|&c| c.is_finite() && c <= clip)
        .collect();
    let kept_profiles: Vec<&Vec<f64>> = prepared
        .iter()
        .zip(&kept)
        .filter_map(|(s, &k)| if k { s.as_ref() } else { None })
        .collect();
    let (profile, sigma) = median_and_sigma(&kept_profiles, nbins);
    Ok(StarModel {
        profile,
        sigma,
        star_chi2,
        kept,
        clip_threshold: clip,
        centroid_window: window,
    })
}

/// The comparison of a target profile with its image's star model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CrossTrackFit {
    /// (1/n) Σ (x − x̄)²/σ².
    pub chi2: f64,
    /// Bins used (n).
    pub n_bins: usize,
    /// The model scaled to the target's sum and centred on the target's centroid.
    pub model: Vec<f64>,
    /// The model σ on the same scale.
    pub model_sigma: Vec<f64>,
    /// Target centroid, bins.
    pub target_centroid: f64,
}

/// Compares `target` with `model` (paper §5): the model is normalised to the target's sum and
/// centred on the target's centroid, then χ² is computed. Errors: no positive target signal,
/// mismatched lengths, no bin in common.
pub fn fit_target(target: &Profile, model: &StarModel) -> Result<CrossTrackFit, KernelError> {
    let n = target.values.len();
    if model.profile.len() != n {
        return Err(KernelError::ProfileMismatch);
    }
    let sum = target.sum();
    if !(sum > 0.0) {
        return Err(KernelError::NonPositiveFlux);
    }
    let cen = profile_centroid(&target.values, model.centroid_window);
    if !cen.is_finite() {
        return Err(KernelError::NonPositiveFlux);
    }
    let shift = 0.5 * (n as f64 - 1.0) - cen;
    let scaled =
        |v: &[f64]| -> Vec<f64> { shift_profile(v, shift).iter().map(|x| x * sum).collect() };
    let m = scaled(&model.profile);
    let sg = scaled(&model.sigma);
    let (chi2, n_bins) = reduced_chi2(&target.values, &m, &sg);
    if n_bins == 0 {
        return Err(KernelError::NoCommonBins);
    }
    Ok(CrossTrackFit {
        chi2,
        n_bins,
        model: m,
        model_sigma: sg,
        target_centroid: cen,
    })
}
