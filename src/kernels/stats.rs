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
}
