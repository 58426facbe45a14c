//! Gauss–Legendre quadrature nodes and weights.
//!
//! Written here rather than taken from a crate: the few quadrature crates on crates.io either
//! pull in a large numerics stack or return nodes for one fixed order; we need every order up
//! to [`MAX_ORDER`], computed once and shared across threads.

use std::sync::OnceLock;

/// Highest order served by [`gauss_legendre`].
pub const MAX_ORDER: usize = 64;

/// Nodes `x_k` in (−1, 1), ascending, and weights `w_k` (Σ w_k = 2) of the `n`-point
/// Gauss–Legendre rule, exact for polynomials of degree ≤ 2n − 1.
///
/// `n` is clamped to 1..=[`MAX_ORDER`]. Nodes come from Newton iteration on Pₙ started at the
/// Chebyshev-like guess cos(π(k − ¼)/(n + ½)) (Abramowitz & Stegun 25.4.29), to machine
/// precision.
pub fn gauss_legendre(n: usize) -> (&'static [f64], &'static [f64]) {
    static TABLE: OnceLock<Vec<(Vec<f64>, Vec<f64>)>> = OnceLock::new();
    let table = TABLE.get_or_init(|| (1..=MAX_ORDER).map(compute).collect());
    let (x, w) = &table[n.clamp(1, MAX_ORDER) - 1];
    (x, w)
}

fn compute(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    let nf = n as f64;
    for k in 0..n.div_ceil(2) {
        let mut z = (std::f64::consts::PI * (k as f64 + 0.75) / (nf + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            // Legendre recurrence for P_n(z) and its derivative.
            let (mut p0, mut p1) = (1.0, z);
            for j in 2..=n {
                let jf = j as f64;
                let p2 = ((2.0 * jf - 1.0) * z * p1 - (jf - 1.0) * p0) / jf;
                p0 = p1;
                p1 = p2;
            }
            // For n = 1 the loop is empty and (p0, p1) = (P₀, P₁) already.
            dp = nf * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        let wk = 2.0 / ((1.0 - z * z) * dp * dp);
        x[k] = -z;
        x[n - 1 - k] = z;
        w[k] = wk;
        w[n - 1 - k] = wk;
    }
    if n % 2 == 1 {
        x[n / 2] = 0.0;
    }
    (x, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_polynomials_exactly() {
        for n in 1..=MAX_ORDER {
            let (x, w) = gauss_legendre(n);
            assert!((w.iter().sum::<f64>() - 2.0).abs() < 1e-13, "n={n}");
            // ∫ x^d over [−1, 1] = 2/(d+1) for even d, 0 for odd; exact up to d = 2n − 1.
            for d in 0..(2 * n).min(30) {
                let q: f64 = x.iter().zip(w).map(|(xi, wi)| wi * xi.powi(d as i32)).sum();
                let exact = if d % 2 == 0 {
                    2.0 / (d as f64 + 1.0)
                } else {
                    0.0
                };
                assert!((q - exact).abs() < 1e-13, "n={n} d={d}: {q} vs {exact}");
            }
        }
    }
}
