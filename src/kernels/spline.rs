//! Cubic B-spline interpolation of images, as `scipy.ndimage` does it with `order=3`,
//! `prefilter=True` and mirror boundaries (Unser 1999, IEEE Signal Proc. Mag. 16(6), 22;
//! Thévenaz, Blu & Unser 2000, IEEE Trans. Med. Imaging 19, 739).
//!
//! Written here because no kept crate offers prefiltered cubic B-spline image interpolation
//! with scipy's boundary handling; the cross-track technique (paper §5) is defined by it.
//!
//! Prefiltering turns samples into B-spline coefficients with the recursive filter of pole
//! z = √3 − 2 (gain 6), applied along rows then columns; the signal is extended by whole-sample
//! mirroring (s₋ₖ = sₖ, s_{n−1+k} = s_{n−1−k}: scipy's `mirror`, which is also what its
//! `constant` mode uses inside the image). Interpolation evaluates the separable cubic B-spline
//! at the 4×4 coefficients around a point.

use ndarray::{Array2, ArrayView2, Axis};

/// Pole of the cubic B-spline prefilter.
const POLE: f64 = -0.267_949_192_431_122_7; // √3 − 2

/// In-place cubic B-spline prefilter of one line with mirror boundaries (exact initial
/// conditions, Thévenaz et al. 2000, Box 2). Lines of length 1 are unchanged.
pub fn prefilter_line(c: &mut [f64]) {
    let n = c.len();
    if n < 2 {
        return;
    }
    let z = POLE;
    let lambda = (1.0 - z) * (1.0 - 1.0 / z);
    for v in c.iter_mut() {
        *v *= lambda;
    }
    // Causal initialisation: the full mirrored sum, exact for any length.
    let mut zn = z;
    let iz = 1.0 / z;
    let mut z2n = z.powi(n as i32 - 1);
    let mut sum = c[0] + z2n * c[n - 1];
    z2n *= z2n * iz;
    for v in c.iter().take(n - 1).skip(1) {
        sum += (zn + z2n) * v;
        zn *= z;
        z2n *= iz;
    }
    c[0] = sum / (1.0 - zn * zn);
    for k in 1..n {
        c[k] += z * c[k - 1];
    }
    // Anti-causal initialisation and pass.
    c[n - 1] = (z / (z * z - 1.0)) * (z * c[n - 2] + c[n - 1]);
    for k in (0..n - 1).rev() {
        c[k] = z * (c[k + 1] - c[k]);
    }
}

/// B-spline coefficients of an image: [`prefilter_line`] along every row, then every column.
pub fn prefilter(image: ArrayView2<f64>) -> Array2<f64> {
    let mut c = image.to_owned();
    let mut line = Vec::new();
    for axis in [Axis(1), Axis(0)] {
        for mut lane in c.lanes_mut(axis) {
            line.clear();
            line.extend(lane.iter().copied());
            prefilter_line(&mut line);
            for (dst, &src) in lane.iter_mut().zip(&line) {
                *dst = src;
            }
        }
    }
    c
}

/// Cubic B-spline weights for the four samples ⌊x⌋−1 … ⌊x⌋+2, t = x − ⌊x⌋ ∈ [0, 1).
#[inline]
pub fn bspline_weights(t: f64) -> [f64; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    let omt = 1.0 - t;
    [
        omt * omt * omt / 6.0,
        (4.0 - 6.0 * t2 + 3.0 * t3) / 6.0,
        (1.0 + 3.0 * t + 3.0 * t2 - 3.0 * t3) / 6.0,
        t3 / 6.0,
    ]
}

/// Mirror an index into 0..n (whole-sample symmetric extension); n ≥ 1.
#[inline]
pub fn mirror_index(i: isize, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let period = 2 * (n as isize - 1);
    let mut k = i.rem_euclid(period);
    if k >= n as isize {
        k = period - k;
    }
    k as usize
}

/// Value at (x, y) (x = column, y = row, 0-based pixel centres) of the cubic spline with
/// coefficients `coef` (from [`prefilter`]). Valid anywhere; outside the image the mirrored
/// extension is evaluated, so callers decide what lies "inside".
pub fn interpolate(coef: &ArrayView2<f64>, x: f64, y: f64) -> f64 {
    let (ny, nx) = coef.dim();
    let fx = x.floor();
    let fy = y.floor();
    let wx = bspline_weights(x - fx);
    let wy = bspline_weights(y - fy);
    let (ix, iy) = (fx as isize - 1, fy as isize - 1);
    if ix >= 0 && iy >= 0 && (ix as usize) + 3 < nx && (iy as usize) + 3 < ny {
        // Interior: no boundary handling needed.
        let (ix, iy) = (ix as usize, iy as usize);
        let mut acc = 0.0;
        for (a, &wya) in wy.iter().enumerate() {
            let row = coef.row(iy + a);
            let r = wx[0] * row[ix] + wx[1] * row[ix + 1] + wx[2] * row[ix + 2] + wx[3] * row[ix + 3];
            acc += wya * r;
        }
        return acc;
    }
    let mut cols = [0usize; 4];
    for (k, c) in cols.iter_mut().enumerate() {
        *c = mirror_index(ix + k as isize, nx);
    }
    let mut acc = 0.0;
    for (a, &wya) in wy.iter().enumerate() {
        let row = coef.row(mirror_index(iy + a as isize, ny));
        let r = wx[0] * row[cols[0]] + wx[1] * row[cols[1]] + wx[2] * row[cols[2]] + wx[3] * row[cols[3]];
        acc += wya * r;
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn interpolates_the_samples_exactly() {
        let img = Array2::from_shape_fn((7, 9), |(i, j)| ((i * 31 + j * 17) % 11) as f64 - 3.0);
        let c = prefilter(img.view());
        for ((i, j), &v) in img.indexed_iter() {
            let got = interpolate(&c.view(), j as f64, i as f64);
            assert!((got - v).abs() < 1e-12, "({i},{j}) {got} vs {v}");
        }
    }

    #[test]
    fn reproduces_linear_functions() {
        // Cubic splines reproduce polynomials up to degree 3 away from the boundary; linear
        // ones everywhere under mirror extension only if symmetric, so test the interior.
        // The boundary's influence decays as |z|^d = 0.268^d with distance d from the edge.
        let img = Array2::from_shape_fn((60, 60), |(i, j)| 0.5 * i as f64 - 0.25 * j as f64);
        let c = prefilter(img.view());
        for &(x, y) in &[(25.3, 27.7), (30.5, 30.5), (28.01, 32.99)] {
            let got = interpolate(&c.view(), x, y);
            assert!((got - (0.5 * y - 0.25 * x)).abs() < 1e-9, "{x},{y}: {got}");
        }
    }

    #[test]
    fn mirror_index_reflects() {
        let n = 5;
        let got: Vec<usize> = (-6..12).map(|i| mirror_index(i, n)).collect();
        assert_eq!(got, vec![2, 3, 4, 3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1, 0, 1, 2, 3]);
        assert_eq!(mirror_index(-3, 1), 0);
    }
}
