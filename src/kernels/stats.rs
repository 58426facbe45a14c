//! Small order statistics on slices (NaN-aware).

/// Median of the finite values of `v` (reorders `v`); NaN when none are finite.
/// For an even count, the mean of the two middle values.
pub fn median_finite(v: &mut Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    median_in_place(v)
}

/// Median of `v`, which holds no NaN (reorders `v`); NaN when empty. For an even count,
/// the mean of the two middle values.
pub fn median_in_place(v: &mut [f64]) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let mid = n / 2;
    let (lower, &mut hi, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    if n % 2 == 1 {
        hi
    } else {
        // The largest of the lower half is the other middle value.
        0.5 * (lower.iter().copied().fold(f64::NEG_INFINITY, f64::max) + hi)
    }
}

/// Quantile `q` ∈ [0, 1] of the finite values of `v` with linear interpolation between order
/// statistics (Hyndman & Fan type 7, numpy's default); NaN when none are finite.
pub fn quantile_finite(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() || !(0.0..=1.0).contains(&q) {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let h = q * (s.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    s[lo] + (h - lo as f64) * (s[hi] - s[lo])
}

/// Sample mean and standard deviation (n − 1 denominator) of the finite values; NaN σ for
/// fewer than two values.
pub fn mean_std_finite(v: &[f64]) -> (f64, f64) {
    let (mut n, mut sum) = (0usize, 0.0);
    for &x in v.iter().filter(|x| x.is_finite()) {
        n += 1;
        sum += x;
    }
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = sum / n as f64;
    if n < 2 {
        return (mean, f64::NAN);
    }
    let ss: f64 = v
        .iter()
        .filter(|x| x.is_finite())
        .map(|x| (x - mean) * (x - mean))
        .sum();
    (mean, (ss / (n - 1) as f64).sqrt())
}

/// The Kolmogorov distribution's survival function Q(λ) = 2 Σⱼ₌₁^∞ (−1)ʲ⁻¹ e^(−2j²λ²),
/// P(√n·D > λ) for n → ∞ (Kolmogorov 1933). Below λ = 1.18 it is summed in its Jacobi-theta
/// form 1 − (√(2π)/λ) Σⱼ e^(−(2j−1)²π²/(8λ²)), which converges where the first does not;
/// either way to < 10⁻¹⁵ (five terms). 1 for λ ≤ 0 (and NaN for NaN).
pub fn kolmogorov_q(lambda: f64) -> f64 {
    if lambda.is_nan() {
        return f64::NAN;
    }
    if lambda <= 0.0 {
        return 1.0;
    }
    let terms = 1..=5;
    if lambda < 1.18 {
        let a = std::f64::consts::PI * std::f64::consts::PI / (8.0 * lambda * lambda);
        let s: f64 = terms
            .map(|j: i32| (-((2 * j - 1) as f64).powi(2) * a).exp())
            .sum();
        1.0 - (2.0 * std::f64::consts::PI).sqrt() / lambda * s
    } else {
        let s: f64 = terms
            .map(|j: i32| {
                let sign = if j % 2 == 1 { 1.0 } else { -1.0 };
                sign * (-2.0 * (j * j) as f64 * lambda * lambda).exp()
            })
            .sum();
        (2.0 * s).clamp(0.0, 1.0)
    }
}

/// One-sample Kolmogorov–Smirnov test of the finite values of `v` against U(0, 1): the
/// distance D = supₓ |Fₙ(x) − x| and its p-value Q((√n + 0.12 + 0.11/√n)·D), the asymptotic
/// distribution with Stephens' (1970) small-sample correction (Numerical Recipes §14.3.3).
/// Values outside [0, 1] count as 0 or 1. `None` when no value is finite.
pub fn ks_uniform(v: &[f64]) -> Option<(f64, f64)> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let n = s.len() as f64;
    let d = s
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let x = x.clamp(0.0, 1.0);
            (x - i as f64 / n).max((i + 1) as f64 / n - x)
        })
        .fold(0.0, f64::max);
    let sn = n.sqrt();
    Some((d, kolmogorov_q((sn + 0.12 + 0.11 / sn) * d)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_odd_even_nan() {
        assert_eq!(median_finite(&mut vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median_finite(&mut vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median_finite(&mut vec![f64::NAN, 1.0, 5.0]), 3.0);
        assert!(median_finite(&mut vec![f64::NAN]).is_nan());
        assert_eq!(median_in_place(&mut [5.0, -1.0, 2.0, 7.0, 0.5]), 2.0);
        assert_eq!(median_in_place(&mut [2.0, -1.0]), 0.5);
        assert!(median_in_place(&mut []).is_nan());
    }

    #[test]
    fn quantile_matches_numpy_linear() {
        let v = [1.0, 2.0, 3.0, 4.0, 10.0];
        // numpy.quantile([1,2,3,4,10], 0.9) = 7.6
        assert!((quantile_finite(&v, 0.9) - 7.6).abs() < 1e-12);
        assert_eq!(quantile_finite(&v, 0.0), 1.0);
        assert_eq!(quantile_finite(&v, 1.0), 10.0);
    }

    #[test]
    fn mean_std() {
        let (m, s) = mean_std_finite(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(m, 5.0);
        assert!((s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
    }

    /// Q(λ) against scipy.special.kolmogorov on both sides of the switch of series.
    #[test]
    fn kolmogorov_q_matches_scipy() {
        for (x, q) in [
            (0.2, 0.999999999999495),
            (0.5, 0.9639452436648751),
            (1.0, 0.26999967167735456),
            (1.18, 0.1234538094297657),
            (1.36, 0.049485876755377876),
            (1.63, 0.009846364888486529),
            (2.5, 7.453306344157342e-06),
        ] {
            let got = kolmogorov_q(x);
            assert!(
                (got - q).abs() < 1e-12 * q.max(1e-3),
                "Q({x}) = {got}, scipy {q}"
            );
        }
        assert_eq!(kolmogorov_q(0.0), 1.0);
        assert!(kolmogorov_q(f64::NAN).is_nan());
    }

    /// D against the definition evaluated on a fine grid, and p from D as documented.
    #[test]
    fn ks_uniform_gives_the_distance_and_its_p() {
        let v = [0.01, 0.2, 0.33, 0.5, 0.51, 0.77, 0.9, 0.95, f64::NAN];
        let (d, p) = ks_uniform(&v).unwrap();
        assert!((d - 0.15).abs() < 1e-12, "{d}");
        let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        let n = finite.len() as f64;
        let brute = (0..=100_000)
            .map(|k| k as f64 / 100_000.0)
            .flat_map(|x| {
                let below = finite.iter().filter(|&&p| p < x).count() as f64 / n;
                let upto = finite.iter().filter(|&&p| p <= x).count() as f64 / n;
                [(below - x).abs(), (upto - x).abs()]
            })
            .fold(0.0, f64::max);
        assert!((d - brute).abs() < 1e-4, "{d} against {brute}");
        let lambda = (n.sqrt() + 0.12 + 0.11 / n.sqrt()) * d;
        assert_eq!(p, kolmogorov_q(lambda));
        assert!(p > 0.9, "{p}");
        // A sample piled at zero is far from uniform.
        let (d, p) = ks_uniform(&[0.001; 50]).unwrap();
        assert!(d > 0.99 && p < 1e-20, "{d} {p}");
        assert!(ks_uniform(&[f64::NAN]).is_none());
    }
}
