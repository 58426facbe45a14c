//! Tail probabilities for technique (iii): the per-image null distribution of Δχ² as a scaled
//! χ², and Fisher's combination of independent p-values.
//!
//! **Scaled χ².** The maximum over companion positions of the Δχ² of a source that is not
//! there is not χ²-distributed with a fixed number of degrees of freedom (the companion's
//! position exists only under the alternative; Davies 1977, Biometrika 64, 247), but a scaled
//! χ², Δχ² ≈ a·χ²_k, matched to the mean μ and variance v of simulated null draws
//! (a = v / 2μ, k = 2μ² / v; Satterthwaite 1946) describes it well and extends it beyond the
//! last draw. `p_single` = Q(k/2, Δχ²/2a), with Q the regularised upper incomplete gamma
//! function; its precision is the jackknife standard error over the draws. The rank-based
//! p = (1 + #{draws ≥ Δχ²}) / (n + 1) is reported beside it.
//!
//! **The scale is at least 1.** The tail of a·χ²_k decays as e^{−x/2a}; the tail of a maximum
//! of Δχ² over companion positions decays no faster than that of one position's Δχ², a χ²
//! with at least one degree of freedom, e^{−x/2}. A moment match from a few tens of draws
//! with a < 1 (a sample whose spread came out small) would promise a lighter tail than any
//! such maximum can have, so a is floored at [`MIN_SCALE`] and k = μ/a keeps the mean.
//! Measured on 121 Moffat singles of the synthetic survey: 3 below p 0.01 without the
//! floor, 2 with it (1.2 expected), the bulk unchanged (KS p 0.35 and 0.29).
//!
//! **Calibrated by a bootstrap of the fit itself.** Even when the null *is* a·χ²_k, the
//! plug-in tail Q(k̂/2, Δχ²/2â) with â, k̂ from n ≈ 24 draws is anti-conservative where it
//! matters: the variance that sets â is itself noisy, and an underestimate thins the tail
//! (measured by simulation, a = 2, k = 3, n = 24: 2.0 % below 0.01, 6.2 % below 0.05). So
//! the plug-in p₀ is prepivoted (Beran 1987, Biometrika 74, 457; Hall 1986): B replicates
//! of the whole procedure are drawn from the fitted â·χ²_k̂ — n null draws and one
//! "target" each, the same moment fit, the same tail — and p_single is the fraction of
//! replicate p's at or below p₀, the probability that a single's plug-in p comes out as
//! small as the target's. Below the m-th smallest replicate p, q_m (m =
//! [`TAIL_REPLICATES`]), where the fraction runs out of replicates, the calibration curve is
//! carried on as a power law, p_single = (m/B)·(p₀/q_m)^s, its log-log slope s from q_m to
//! q_4m (1 for a plug-in that needs no calibration; below 1 where the plug-in's tail is too
//! thin, and it thins further out): continuous and monotone in p₀, so strong detections
//! keep their order and Fisher's combination keeps their strength. Simulated as above
//! (3 000 images, B = 400): 1.4 % below 0.01 and 4.8 % below 0.05, against the plug-in's
//! 2.0 % and 6.2 % — most of the excess removed; the rest is second order (the replicates
//! are drawn from â, k̂, not a, k). B = `calibration.replicates` (0: the plug-in p₀).
//!
//! **Fisher's method** (Fisher 1932): for n independent p-values, X = −2 Σ ln pᵢ is χ²_{2n}
//! under the null, so the combined p = Q(n, −Σ ln pᵢ).

use rand::Rng;
use rand_distr::{Distribution, Gamma};

/// Replicate p's below p₀ that the calibrated fraction rests on before it is carried into
/// the tail as a ratio (see the module docs).
pub const TAIL_REPLICATES: usize = 10;

/// Smallest p-value kept (ln 0 would be −∞).
const P_FLOOR: f64 = 1e-300;

/// Smallest scale a of the fitted a·χ²_k (see the module docs).
pub const MIN_SCALE: f64 = 1.0;

/// Q(a, x), the regularised upper incomplete gamma function; NaN outside a > 0, x ≥ 0.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if !(a > 0.0 && a.is_finite() && x >= 0.0) {
        return f64::NAN;
    }
    if x.is_infinite() {
        return 0.0;
    }
    puruspe::gammq(a, x)
}

/// The null distribution of an image's Δχ² and the target's false-alarm probability.
#[derive(Debug, Clone, PartialEq)]
pub struct NullFit {
    /// Draws used.
    pub n_draws: usize,
    /// Mean of the draws.
    pub mean: f64,
    /// Scale a of a·χ²_k (v / 2μ, at least [`MIN_SCALE`]).
    pub scale: f64,
    /// Degrees of freedom k of a·χ²_k.
    pub dof: f64,
    /// The probability that a single gives evidence at least this strong: the plug-in tail
    /// Q(k/2, Δχ²/2a) calibrated by the bootstrap of the fit (module docs).
    pub p_single: f64,
    /// Jackknife standard error of the plug-in tail over the draws, scaled by the
    /// calibration's ratio p_single / plug-in.
    pub p_single_err: f64,
    /// (1 + #{draws ≥ Δχ²}) / (n + 1).
    pub p_empirical: f64,
}

fn moments(d: &[f64]) -> Option<(f64, f64, f64)> {
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    if !(mean > 0.0 && var > 0.0) {
        return None;
    }
    let scale = (var / (2.0 * mean)).max(MIN_SCALE);
    Some((mean, scale, mean / scale))
}

/// Fewest finite null draws that define a·χ²_k (its mean and variance, and a jackknife).
pub use crate::core::config::MIN_NULL_DRAWS as MIN_DRAWS;

/// Fits a·χ²_k to the null `draws` (at least [`MIN_DRAWS`] finite, positive spread) by their
/// mean and variance, the scale floored at [`MIN_SCALE`], evaluates the tail at `observed`
/// and calibrates it with `replicates` bootstrap replicates of the fit drawn from `rng` (0:
/// the plug-in tail); `None` when the draws cannot define it.
pub fn scaled_chi2_fit<R: Rng>(
    draws: &[f64],
    observed: f64,
    replicates: usize,
    rng: &mut R,
) -> Option<NullFit> {
    let d: Vec<f64> = draws.iter().copied().filter(|x| x.is_finite()).collect();
    if d.len() < MIN_DRAWS || !observed.is_finite() {
        return None;
    }
    let (mean, scale, dof) = moments(&d)?;
    let tail = |scale: f64, dof: f64| gamma_q(dof / 2.0, observed.max(0.0) / (2.0 * scale));
    let p = tail(scale, dof);
    let n = d.len();
    let jack: Vec<f64> = (0..n)
        .filter_map(|k| {
            let rest: Vec<f64> = d
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != k)
                .map(|(_, &x)| x)
                .collect();
            moments(&rest).map(|(_, a, k)| tail(a, k))
        })
        .collect();
    let jm = jack.iter().sum::<f64>() / jack.len().max(1) as f64;
    let jvar = jack.iter().map(|x| (x - jm).powi(2)).sum::<f64>() * (n as f64 - 1.0) / n as f64;
    let above = d.iter().filter(|&&x| x >= observed).count();
    let calibrated = prepivot(p, scale, dof, n, replicates, rng);
    let ratio = if p > 0.0 { calibrated / p } else { 1.0 };
    Some(NullFit {
        n_draws: n,
        mean,
        scale,
        dof,
        p_single: calibrated,
        p_single_err: jvar.sqrt() * ratio,
        p_empirical: (1 + above) as f64 / (n + 1) as f64,
    })
}

/// The plug-in tail `p0` of a fit with `scale`, `dof` from `n` draws, calibrated by `b`
/// replicates of the fit drawn from a·χ²_k itself (module docs); `p0` for `b` too small to
/// count [`TAIL_REPLICATES`] replicates or a distribution that cannot be drawn.
fn prepivot<R: Rng>(p0: f64, scale: f64, dof: f64, n: usize, b: usize, rng: &mut R) -> f64 {
    // a·χ²_k is Gamma(shape k/2, scale 2a).
    let Ok(null) = Gamma::new(dof / 2.0, 2.0 * scale) else {
        return p0;
    };
    if b < 4 * TAIL_REPLICATES || !p0.is_finite() {
        return p0;
    }
    let mut draws = vec![0.0; n];
    let mut ps: Vec<f64> = (0..b)
        .filter_map(|_| {
            draws.iter_mut().for_each(|v| *v = null.sample(rng));
            let x: f64 = null.sample(rng);
            let (_, a, k) = moments(&draws)?;
            Some(gamma_q(k / 2.0, x / (2.0 * a)))
        })
        .filter(|p| p.is_finite())
        .collect();
    if ps.len() < 4 * TAIL_REPLICATES {
        return p0;
    }
    ps.sort_by(f64::total_cmp);
    let m = ps.len() as f64;
    let (q, q4) = (ps[TAIL_REPLICATES - 1], ps[4 * TAIL_REPLICATES - 1]);
    if p0 >= q {
        return ps.partition_point(|&p| p <= p0) as f64 / m;
    }
    // The calibration curve's log-log slope between the m-th and 4m-th replicate p.
    let slope = if q > 0.0 && q4 > q {
        (4f64.ln() / (q4 / q).ln()).clamp(0.1, 1.0)
    } else {
        1.0
    };
    if q > 0.0 {
        (TAIL_REPLICATES as f64 / m) * (p0 / q).powf(slope)
    } else {
        p0
    }
}

/// Fisher's combined p-value of independent p-values (NaN for none).
pub fn fisher_combined_p(ps: &[f64]) -> f64 {
    if ps.is_empty() {
        return f64::NAN;
    }
    let s: f64 = ps.iter().map(|p| -(p.clamp(P_FLOOR, 1.0)).ln()).sum();
    gamma_q(ps.len() as f64, s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::noise::item_rng;

    #[test]
    fn calibrated_p_is_uniform_in_the_tail_where_the_plug_in_is_not() {
        // The null exactly 2·χ²_3, 24 draws per "image": the fraction of single targets
        // below 0.01 and 0.05, plug-in against calibrated (3 000 images; binomial σ 0.18 %
        // at 1 %). Measured: plug-in 60 and 185 (2.0 %, 6.2 %), calibrated 43 and 143
        // (1.4 %, 4.8 %): most of the excess removed, a second-order part left at 1 %.
        let null = Gamma::new(1.5, 4.0).unwrap();
        let (mut plug, mut cal) = ([0usize; 2], [0usize; 2]);
        let n = 3000;
        for k in 0..n as u64 {
            let mut rng = item_rng(5, k);
            let draws: Vec<f64> = (0..24).map(|_| null.sample(&mut rng)).collect();
            let x: f64 = null.sample(&mut rng);
            let p0 = scaled_chi2_fit(&draws, x, 0, &mut rng).unwrap().p_single;
            let p = scaled_chi2_fit(&draws, x, 400, &mut rng).unwrap().p_single;
            for (i, level) in [0.01, 0.05].into_iter().enumerate() {
                plug[i] += usize::from(p0 < level);
                cal[i] += usize::from(p < level);
            }
        }
        let pct = |c: usize| 100.0 * c as f64 / n as f64;
        assert!(pct(plug[0]) > 1.5 && pct(plug[1]) > 5.7, "plug-in {plug:?}");
        assert!(
            4 * cal[0] <= 3 * plug[0] && pct(cal[1]) < 5.4,
            "calibrated {cal:?}, plug-in {plug:?}"
        );
        assert!(pct(cal[0]) > 0.5 && pct(cal[1]) > 4.0, "calibrated {cal:?}");
    }

    #[test]
    fn the_calibration_keeps_strong_detections_in_order() {
        let draws: Vec<f64> = (0..24).map(|i| 2.0 + 0.25 * i as f64).collect();
        let p = |x: f64| scaled_chi2_fit(&draws, x, 400, &mut item_rng(3, 0)).unwrap();
        let [a, b, c, d] = [30.0, 40.0, 50.0, 60.0].map(p);
        assert!(a.p_single > b.p_single && b.p_single > c.p_single && c.p_single > d.p_single);
        assert!(d.p_single > 0.0);
        // Far in the tail the calibration is a power law of the plug-in p (same replicates,
        // same law): ln p_single is linear in ln p₀ with a slope in (0, 1].
        let plug = |x: f64| gamma_q(a.dof / 2.0, x / (2.0 * a.scale));
        let slope = |f: &NullFit, g: &NullFit, x: f64, y: f64| {
            (f.p_single / g.p_single).ln() / (plug(x) / plug(y)).ln()
        };
        let (s1, s2) = (slope(&b, &c, 40.0, 50.0), slope(&c, &d, 50.0, 60.0));
        assert!((s1 - s2).abs() < 1e-9 && s1 > 0.0 && s1 <= 1.0, "{s1} {s2}");
    }

    #[test]
    fn gamma_q_matches_closed_forms() {
        // Q(1, x) = e^{-x}; Q(1/2, x) = erfc(√x); relative accuracy as puruspe's series and
        // continued fraction give it (≈ 1e-10 and better).
        for &x in &[0.0, 0.3, 1.0, 4.0, 20.0] {
            let (a, b) = (gamma_q(1.0, x), (-x).exp());
            assert!((a - b).abs() <= 1e-9 * b, "Q(1, {x}) = {a} vs {b}");
            let (a, b) = (gamma_q(0.5, x), libm::erfc(x.sqrt()));
            assert!((a - b).abs() <= 1e-9 * b, "Q(1/2, {x}) = {a} vs {b}");
        }
        assert!(gamma_q(-1.0, 1.0).is_nan());
    }

    #[test]
    fn fisher_of_one_p_is_that_p_and_of_many_nulls_is_not_small() {
        assert!((fisher_combined_p(&[0.03]) - 0.03).abs() < 1e-12);
        // Two p of 0.05: X = −2(2 ln 0.05) = 11.98 on 4 dof → 0.0175.
        assert!((fisher_combined_p(&[0.05, 0.05]) - 0.017_479).abs() < 1e-5);
        assert!(fisher_combined_p(&[0.5; 8]) > 0.3);
    }

    #[test]
    fn scaled_chi2_recovers_a_scaled_chi2() {
        // Draws of 2·χ²_3 by the inverse CDF on a regular grid of probabilities.
        let draws: Vec<f64> = (1..400)
            .map(|i| {
                let u = i as f64 / 400.0;
                // Bisection on Q(1.5, x/4) = 1 − u.
                let (mut lo, mut hi) = (0.0, 200.0);
                for _ in 0..80 {
                    let mid = 0.5 * (lo + hi);
                    if gamma_q(1.5, mid / 4.0) > 1.0 - u {
                        lo = mid
                    } else {
                        hi = mid
                    }
                }
                0.5 * (lo + hi)
            })
            .collect();
        let f = scaled_chi2_fit(&draws, 20.0, 0, &mut item_rng(1, 0)).unwrap();
        assert!(
            (f.scale - 2.0).abs() < 0.1 && (f.dof - 3.0).abs() < 0.2,
            "{f:?}"
        );
        let want = gamma_q(1.5, 5.0);
        assert!(
            (f.p_single - want).abs() < 0.2 * want,
            "{} vs {want}",
            f.p_single
        );
    }

    #[test]
    fn a_narrow_null_is_given_the_tail_of_one_chi2_at_least() {
        // Draws of mean 4 and variance 2 (a = 0.25, k = 16 by moments): the floor keeps the
        // mean with a = 1, k = 4, and the tail at 14 is χ²_4's, not 0.25·χ²_16's.
        let draws: Vec<f64> = (0..40)
            .map(|i| 4.0 + if i % 2 == 0 { 1.0 } else { -1.0 } * 2f64.sqrt())
            .collect();
        let f = scaled_chi2_fit(&draws, 14.0, 0, &mut item_rng(1, 0)).unwrap();
        assert_eq!(f.scale, MIN_SCALE);
        assert!((f.dof - 4.0).abs() < 1e-12, "{f:?}");
        // χ²_4 survival at 14: e^{-7}(1 + 7).
        let want = (-7.0f64).exp() * 8.0;
        assert!((f.p_single - want).abs() < 1e-9 * want, "{}", f.p_single);
        assert!(gamma_q(8.0, 14.0 / 0.5) < 1e-3 * want);
    }
}
