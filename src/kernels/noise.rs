//! Photon noise (paper §4.2: "Poisson pixel noise (with 1.3 e⁻/DN gain and 2000 DN
//! background)") and per-item random streams.
//!
//! Reproducibility (design §3): each simulated item draws from its own stream, identified by
//! (run seed, item index), so a result never depends on how work is split across threads.

use ndarray::ArrayViewMut2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp1, StandardNormal};
use serde::{Deserialize, Serialize};

/// The random stream of item `index` in a run seeded with `seed`: ChaCha8 keyed by the seed,
/// on stream number `index` (2⁶⁴ independent streams of 2⁶⁸ bytes each).
pub fn item_rng(seed: u64, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    rng
}

/// Gain and sky of a detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Electrons per DN.
    pub gain_e_per_dn: f64,
    /// Sky background, DN per pixel.
    pub background_dn: f64,
}

impl From<&crate::core::Survey> for NoiseModel {
    /// The survey profile's gain and typical sky.
    fn from(s: &crate::core::Survey) -> Self {
        NoiseModel {
            gain_e_per_dn: s.gain_e_per_dn,
            background_dn: s.background_dn,
        }
    }
}

/// The variance of each pixel of a background-subtracted image, DN².
#[derive(Debug, Clone, Copy)]
pub enum PixelVariance<'a> {
    /// A variance image of the same shape (PS1 `.var`, DECam's inverse `oow`).
    Map(ndarray::ArrayView2<'a, f64>),
    /// Sky noise plus the source's own photon noise: σ² = `sky_var` + max(v, 0)/`gain`
    /// for a pixel of value v DN above the background, gain in e⁻/DN.
    Model {
        /// Background variance per pixel, DN².
        sky_var: f64,
        /// Gain, e⁻/DN.
        gain: f64,
    },
}

impl PixelVariance<'_> {
    /// Variance of pixel (row `j`, column `i`) whose background-subtracted value is `v`;
    /// NaN where the map has no such pixel.
    #[inline]
    pub fn at(&self, j: usize, i: usize, v: f64) -> f64 {
        match self {
            PixelVariance::Map(m) => m.get((j, i)).copied().unwrap_or(f64::NAN),
            PixelVariance::Model { sky_var, gain } => sky_var + v.max(0.0) / gain,
        }
    }
}

/// Whether the noisy image keeps the sky level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sky {
    /// Return source + sky, as a raw image.
    Keep,
    /// Return source + sky − (known) sky: a background-subtracted image.
    Subtract,
}

/// How Poisson deviates are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum PoissonMethod {
    /// Exact Poisson (rand_distr) at every pixel.
    #[default]
    Exact,
    /// For means λ ≥ `min_lambda` electrons, round(λ + √λ·Z) with Z standard normal (clamped
    /// at 0); exact below. The normal approximation's skewness error is 1/√λ (≤ 3 % at
    /// λ ≥ 10³) and its cost a third of the exact draw's; whether it changes a result is
    /// tested, not assumed (`tests/suite/baseline.rs`).
    Normal {
        /// Smallest mean, electrons, drawn from the normal approximation.
        min_lambda: f64,
    },
}

impl PoissonMethod {
    /// A short stable name for tables: `exact` or `normal>=<min_lambda>`.
    pub fn label(&self) -> String {
        match self {
            PoissonMethod::Exact => "exact".to_string(),
            PoissonMethod::Normal { min_lambda } => format!("normal>={min_lambda}"),
        }
    }

    /// Parses a [`PoissonMethod::label`].
    pub fn from_label(s: &str) -> Option<PoissonMethod> {
        match s {
            "exact" => Some(PoissonMethod::Exact),
            _ => s
                .strip_prefix("normal>=")
                .and_then(|v| v.parse().ok())
                .filter(|v: &f64| *v > 0.0)
                .map(|min_lambda| PoissonMethod::Normal { min_lambda }),
        }
    }
}

/// Replaces each pixel's expected source signal s (DN, sky excluded) with a Poisson
/// realisation in electrons of the source plus sky, converted back to DN:
///
/// value = Poisson(g·(s + b)) / g  [− b with [`Sky::Subtract`]]
///
/// Negative expectations (s + b < 0) are treated as 0; non-finite pixels stay non-finite.
/// Pixels are drawn in row-major order from `rng`, so a given stream gives a given image.
pub fn add_poisson_noise<R: Rng>(
    image: &mut ArrayViewMut2<f64>,
    model: &NoiseModel,
    sky: Sky,
    rng: &mut R,
) {
    add_noise(image, model, PoissonMethod::Exact, sky, rng);
}

/// [`add_poisson_noise`] with a choice of [`PoissonMethod`].
pub fn add_noise<R: Rng>(
    image: &mut ArrayViewMut2<f64>,
    model: &NoiseModel,
    method: PoissonMethod,
    sky: Sky,
    rng: &mut R,
) {
    let g = model.gain_e_per_dn;
    let b = model.background_dn;
    let offset = match sky {
        Sky::Keep => 0.0,
        Sky::Subtract => b,
    };
    let min_normal = match method {
        PoissonMethod::Exact => f64::INFINITY,
        PoissonMethod::Normal { min_lambda } => min_lambda,
    };
    for v in image.iter_mut() {
        if !v.is_finite() {
            continue;
        }
        let lambda = g * (*v + b);
        let electrons = if lambda >= min_normal {
            let z: f64 = StandardNormal.sample(rng);
            let e = lambda + lambda.sqrt() * z;
            // Round half up by truncation (e ≥ 0 here): `f64::round` is a library call on
            // baseline x86-64 and showed up in profiles of this loop.
            if e > 0.0 {
                (e + 0.5) as u64 as f64
            } else {
                0.0
            }
        } else {
            // Outside the sampler's domain (λ ≤ 0, or beyond 1.8·10¹⁹ e⁻): no electrons.
            poisson_deviate(lambda, rng).unwrap_or(0.0)
        };
        *v = electrons / g - offset;
    }
}

/// A Poisson deviate of mean `lambda`, as a float: exactly the value, and exactly the draws
/// from `rng`, of `rand_distr::Poisson::new(lambda)?.sample(rng)` (rand_distr 0.5; tested
/// bit for bit), and `None` with no draw where that constructor fails: λ not finite, not
/// above 0, or above [`MAX_POISSON_MEAN`] (beyond it the rejection steps below could loop
/// for ever). Knuth's multiplication method below λ = 12, above it
/// Ahrens & Dieter's algorithm PD (1982, ACM TOMS 8, 163: a normal deviate accepted
/// outright in most draws, else a squeeze, else a table-free exponential rejection).
///
/// Why not rand_distr's own: its distribution is built per λ and computes the constants of
/// every branch up front (three divisions, two square roots), and takes `floor` as a library
/// call on baseline x86-64. A simulated image has a different λ in every pixel, so that set-up
/// was most of a draw; here the fast path computes only √λ, and the rare branches' constants
/// ([`PdTail`]) are computed when reached. ≈ 1.5× faster per draw on this machine.
pub fn poisson_deviate<R: Rng + ?Sized>(lambda: f64, rng: &mut R) -> Option<f64> {
    if !(lambda > 0.0 && lambda <= MAX_POISSON_MEAN) {
        return None;
    }
    Some(if lambda < 12.0 {
        knuth(lambda, rng)
    } else {
        ahrens_dieter(lambda, rng)
    })
}

/// The largest mean [`poisson_deviate`] draws from: rand_distr's `Poisson::MAX_LAMBDA`
/// (a deviate above it would pass 2⁶⁴).
pub const MAX_POISSON_MEAN: f64 = 1.844e19;

/// Knuth's method for 0 < λ < 12: multiply uniforms until the product falls below e^−λ.
fn knuth<R: Rng + ?Sized>(lambda: f64, rng: &mut R) -> f64 {
    let exp_lambda = (-lambda).exp();
    let mut result = 1.0;
    let mut p: f64 = rng.random();
    while p > exp_lambda {
        p *= rng.random::<f64>();
        result += 1.0;
    }
    result - 1.0
}

/// Ahrens & Dieter's algorithm PD for 12 ≤ λ ≤ [`MAX_POISSON_MEAN`].
fn ahrens_dieter<R: Rng + ?Sized>(lambda: f64, rng: &mut R) -> f64 {
    let s = lambda.sqrt();
    // Step N: a normal deviate of the same mean and variance.
    let z: f64 = StandardNormal.sample(rng);
    let g = lambda + s * z;
    let mut tail = None;
    if g >= 0.0 {
        let k1 = floor_non_negative(g);
        // Step I: at or above the mode's neighbourhood the normal deviate is accepted.
        if k1 >= floor_non_negative(lambda - 1.1484) {
            return k1;
        }
        // Step S: the squeeze.
        let u: f64 = rng.random();
        if 6.0 * lambda.powi(2) * u >= (lambda - k1).powi(3) {
            return k1;
        }
        let t = PdTail::new(lambda, s);
        let (px, py, fx, fy) = t.f(k1);
        if fy * (1.0 - u) <= py * (px - fx).exp() {
            return k1;
        }
        tail = Some(t);
    }
    // Step E: rejection from a double exponential.
    let t = tail.unwrap_or_else(|| PdTail::new(lambda, s));
    loop {
        let e: f64 = Exp1.sample(rng);
        let u: f64 = rng.random::<f64>() * 2.0 - 1.0;
        let sign = if u.is_sign_negative() { -1.0 } else { 1.0 };
        let tt = 1.8 + e * sign;
        if tt > -0.6744 {
            let k2 = floor_non_negative(lambda + s * tt);
            let (px, py, fx, fy) = t.f(k2);
            if t.c * u.abs() <= py * (px + e).exp() - fy * (fx + e).exp() {
                return k2;
            }
        }
    }
}

/// ⌊x⌋ for x ≥ 0, by truncation (exact: above 2⁵² every f64 is an integer).
#[inline]
fn floor_non_negative(x: f64) -> f64 {
    if x < 4_503_599_627_370_496.0 {
        x as u64 as f64
    } else {
        x
    }
}

/// The constants of algorithm PD's steps F, E and H for one λ (Ahrens & Dieter 1982,
/// table 1 and §3), in rand_distr 0.5's arithmetic.
struct PdTail {
    lambda: f64,
    s: f64,
    /// Step H's bound on the hat's excess, 0.1069/λ.
    c: f64,
    /// The correction polynomial c₀ + c₁x² + c₂x⁴ + c₃x⁶ of the normal density (step F).
    poly: [f64; 4],
    /// 1/√(2πλ).
    omega: f64,
}

impl PdTail {
    fn new(lambda: f64, s: f64) -> PdTail {
        let b1 = (1.0 / 24.0) / lambda;
        let b2 = 0.3 * b1 * b1;
        let c3 = (1.0 / 7.0) * b1 * b2;
        let c2 = b2 - 15.0 * c3;
        let c1 = b1 - 6.0 * b2 + 45.0 * c3;
        let c0 = 1.0 - b1 + 3.0 * b2 - 15.0 * c3;
        PdTail {
            lambda,
            s,
            c: 0.1069 / lambda,
            poly: [c0, c1, c2, c3],
            omega: 1.0 / (2.0 * std::f64::consts::PI).sqrt() / lambda.sqrt(),
        }
    }

    /// Step F at k: (pₓ, p_y), the Poisson probability of k as p_y·e^{pₓ}, and (fₓ, f_y), the
    /// corrected normal density there likewise.
    fn f(&self, k: f64) -> (f64, f64, f64, f64) {
        const FACT: [f64; 10] = [
            1.0, 1.0, 2.0, 6.0, 24.0, 120.0, 720.0, 5040.0, 40320.0, 362880.0,
        ];
        // Ahrens & Dieter's table 1: ln(1 + v) − v as v²·Σ aᵢvⁱ for |v| ≤ ¼.
        const A: [f64; 10] = [
            -0.5000000002,
            0.3333333343,
            -0.2499998565,
            0.1999997049,
            -0.1666848753,
            0.1428833286,
            -0.1241963125,
            0.1101687109,
            -0.1142650302,
            0.1055093006,
        ];
        let lambda = self.lambda;
        let (px, py) = if k < 10.0 {
            (-lambda, lambda.powf(k) / FACT[k as usize])
        } else {
            let delta = (12.0 * k).recip();
            let delta = delta - 4.8 * delta.powi(3);
            let v = (lambda - k) / k;
            let px = if v.abs() <= 0.25 {
                k * v.powi(2) * A.iter().rev().fold(0.0, |acc, &a| acc * v + a) - delta
            } else {
                k * (1.0 + v).ln() - (lambda - k) - delta
            };
            (px, 1.0 / (2.0 * std::f64::consts::PI).sqrt() / k.sqrt())
        };
        let x = (k - lambda + 0.5) / self.s;
        let fx = -0.5 * x * x;
        let [c0, c1, c2, c3] = self.poly;
        let fy = self.omega * (((c3 * x * x + c2) * x * x + c1) * x * x + c0);
        (px, py, fx, fy)
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;
    use rand_distr::Poisson;

    #[test]
    fn mean_and_variance_follow_poisson_in_electrons() {
        // Var(DN) = (s + b)/g; mean = s (sky subtracted). 200×200 pixels → the sample mean has
        // σ = √((s+b)/g/N) ≈ 0.22 DN; the sample variance has relative σ ≈ √(2/N) = 0.7 %.
        let model = NoiseModel {
            gain_e_per_dn: 1.3,
            background_dn: 2000.0,
        };
        let s = 500.0;
        let mut img = Array2::from_elem((200, 200), s);
        add_poisson_noise(
            &mut img.view_mut(),
            &model,
            Sky::Subtract,
            &mut item_rng(7, 0),
        );
        let n = img.len() as f64;
        let mean = img.sum() / n;
        let var = img.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        let expect_var = (s + 2000.0) / 1.3;
        assert!((mean - s).abs() < 5.0 * 0.22, "{mean}");
        assert!(
            (var / expect_var - 1.0).abs() < 5.0 * 0.007,
            "{var} vs {expect_var}"
        );
    }

    #[test]
    fn normal_method_has_poisson_moments_and_stays_exact_below_its_threshold() {
        let model = NoiseModel {
            gain_e_per_dn: 1.3,
            background_dn: 2000.0,
        };
        let mut img = Array2::from_elem((300, 300), 500.0);
        let m = PoissonMethod::Normal { min_lambda: 1000.0 };
        add_noise(
            &mut img.view_mut(),
            &model,
            m,
            Sky::Subtract,
            &mut item_rng(9, 0),
        );
        let n = img.len() as f64;
        let mean = img.sum() / n;
        let var = img.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        assert!(
            (mean - 500.0).abs() < 5.0 * (2500.0f64 / 1.3 / n).sqrt(),
            "{mean}"
        );
        assert!(
            (var / (2500.0 / 1.3) - 1.0).abs() < 5.0 * (2.0 / n).sqrt(),
            "{var}"
        );
        // Below the threshold the exact sampler runs: same stream, same image.
        let low = NoiseModel {
            gain_e_per_dn: 1.0,
            background_dn: 5.0,
        };
        let mut a = Array2::from_elem((20, 20), 3.0);
        let mut b = a.clone();
        add_noise(&mut a.view_mut(), &low, m, Sky::Keep, &mut item_rng(1, 2));
        add_poisson_noise(&mut b.view_mut(), &low, Sky::Keep, &mut item_rng(1, 2));
        assert_eq!(a, b);
        assert_eq!(PoissonMethod::Exact.label(), "exact");
        assert_eq!(m.label(), "normal>=1000");
        assert_eq!(PoissonMethod::from_label(&m.label()), Some(m));
        assert_eq!(
            PoissonMethod::from_label("exact"),
            Some(PoissonMethod::Exact)
        );
        assert_eq!(PoissonMethod::from_label("normal>=x"), None);
    }

    #[test]
    fn poisson_deviate_is_rand_distrs_draw_bit_for_bit() {
        // Every regime: Knuth's (λ < 12), the edge, means where PD's squeeze and steps F, E
        // and H run often (12–50), the PS1 sky, and means so large that k ≥ 2⁵².
        let means = [
            1e-3, 0.3, 3.0, 11.999, 12.0, 12.5, 14.0, 19.7, 33.0, 47.3, 100.0, 2600.0, 3.3e4, 1e9,
            1e17,
        ];
        for (i, &lambda) in means.iter().enumerate() {
            let mut a = item_rng(31, i as u64);
            let mut b = a.clone();
            let d = Poisson::new(lambda).unwrap();
            for _ in 0..20_000 {
                let want: f64 = d.sample(&mut a);
                let got = poisson_deviate(lambda, &mut b).unwrap();
                assert_eq!(got.to_bits(), want.to_bits(), "λ {lambda}");
            }
            // The same draws were taken from the stream, no more, no fewer.
            assert_eq!(a.random::<u64>(), b.random::<u64>(), "λ {lambda}");
        }
        // Where rand_distr refuses the mean, no deviate and no draw (a mean past the
        // largest once sent the rejection loop round for ever).
        for lambda in [0.0, -1.0, f64::NAN, f64::INFINITY, 2e19, 1e300] {
            assert!(Poisson::new(lambda).is_err(), "λ {lambda}");
            let mut a = item_rng(32, 0);
            assert_eq!(poisson_deviate(lambda, &mut a), None, "λ {lambda}");
            assert_eq!(a.random::<u64>(), item_rng(32, 0).random::<u64>());
        }
        let mut a = item_rng(33, 0);
        assert!(poisson_deviate(MAX_POISSON_MEAN, &mut a).is_some());
        assert_eq!(MAX_POISSON_MEAN, Poisson::<f64>::MAX_LAMBDA);
    }

    #[test]
    fn values_are_quantised_in_electrons() {
        let model = NoiseModel {
            gain_e_per_dn: 2.0,
            background_dn: 10.0,
        };
        let mut img = Array2::from_elem((10, 10), 5.0);
        add_poisson_noise(&mut img.view_mut(), &model, Sky::Keep, &mut item_rng(1, 1));
        for v in img.iter() {
            let e = v * 2.0;
            assert!((e - e.round()).abs() < 1e-9);
        }
    }

    #[test]
    fn same_seed_and_index_same_image_other_index_differs() {
        let model = NoiseModel {
            gain_e_per_dn: 1.3,
            background_dn: 2000.0,
        };
        let draw = |seed, index| {
            let mut img = Array2::from_elem((16, 16), 100.0);
            add_poisson_noise(
                &mut img.view_mut(),
                &model,
                Sky::Subtract,
                &mut item_rng(seed, index),
            );
            img
        };
        assert_eq!(draw(3, 42), draw(3, 42));
        assert_ne!(draw(3, 42), draw(3, 43));
        assert_ne!(draw(3, 42), draw(4, 42));
    }

    #[test]
    fn non_finite_pixels_survive_and_negative_expectation_is_zero() {
        let model = NoiseModel {
            gain_e_per_dn: 1.0,
            background_dn: 0.0,
        };
        let mut img = Array2::from_shape_vec((1, 3), vec![f64::NAN, -5.0, 0.0]).unwrap();
        add_poisson_noise(&mut img.view_mut(), &model, Sky::Keep, &mut item_rng(0, 0));
        assert!(img[[0, 0]].is_nan());
        assert_eq!(img[[0, 1]], 0.0);
        assert_eq!(img[[0, 2]], 0.0);
    }
}
