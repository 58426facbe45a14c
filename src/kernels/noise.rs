//! Photon noise (paper §4.2: "Poisson pixel noise (with 1.3 e⁻/DN gain and 2000 DN
//! background)") and per-item random streams.
//!
//! Reproducibility (design §3): each simulated item draws from its own stream, identified by
//! (run seed, item index), so a result never depends on how work is split across threads.

use ndarray::ArrayViewMut2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson, StandardNormal};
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
        } else if lambda > 0.0 {
            // `Poisson::new` only fails for λ ≤ 0 or non-finite λ, excluded here.
            Poisson::new(lambda).map(|d| d.sample(rng)).unwrap_or(0.0)
        } else {
            0.0
        };
        *v = electrons / g - offset;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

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
