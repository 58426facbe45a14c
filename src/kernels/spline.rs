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

use ndarray::{Array2, ArrayView2};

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
    z2n = z2n * z2n * iz;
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

/// B-spline coefficients of an image: the [`prefilter_line`] filter along every row, then down
/// every column.
pub fn prefilter(image: ArrayView2<f64>) -> Array2<f64> {
    let mut c = image.as_standard_layout().into_owned();
    let (ny, nx) = c.dim();
    if let Some(data) = c.as_slice_mut() {
        prefilter_rows(data, nx);
        prefilter_columns(data, ny, nx);
    }
    c
}

/// Weights a_k of the mirrored causal initial value c⁺₀ = Σ a_k·s_k (length-n line):
/// a_0 = 1, a_k = (z^k + z^(2n−2−k)) (0 < k < n−1), a_(n−1) = z^(n−1), all over 1 − z^(2n−2).
fn causal_init_weights(n: usize) -> Vec<f64> {
    let z = POLE;
    let m = n as i32;
    let denom = 1.0 - z.powi(2 * m - 2);
    (0..n)
        .map(|k| {
            let a = if k == 0 {
                1.0
            } else if k == n - 1 {
                z.powi(m - 1)
            } else {
                z.powi(k as i32) + z.powi(2 * m - 2 - k as i32)
            };
            a / denom
        })
        .collect()
}

/// Gain of the cubic B-spline prefilter, (1 − z)(1 − 1/z) = 6.
const GAIN: f64 = 6.0;

/// [`prefilter`] of `image` block-replicated `u` × `u` (pixel (j, i) filling rows
/// j·u … j·u + u − 1 and columns i·u … i·u + u − 1), bit for bit, without building and
/// filtering the replicated rows one by one: a block's u rows are one row before the row
/// pass, so the pass runs once per distinct row (u times less work) and its result is
/// copied. The row pass treats the last ny mod 4 rows of the replicated image by
/// [`prefilter_line`], whose arithmetic differs in the last bits from the four-row kernel's,
/// so those rows are filtered that way here too.
pub fn prefilter_replicated(image: ArrayView2<f64>, u: usize) -> Array2<f64> {
    let (ny0, nx0) = image.dim();
    let (ny, nx) = (ny0 * u, nx0 * u);
    if nx < 2 || ny < 2 {
        let up = Array2::from_shape_fn((ny, nx), |(j, i)| image[[j / u, i / u]]);
        return prefilter(up.view());
    }
    // Row k of the image, each value u times, appended to `out` (a loop per value: nested
    // `flat_map` iterators were 7 % of a 75×75 profile).
    let replicate_row = |k: usize, out: &mut Vec<f64>| {
        for &v in image.row(k) {
            out.extend(std::iter::repeat_n(v, u));
        }
    };
    // The four-row kernel on every distinct row (padded to whole blocks of four).
    let mut filtered: Vec<f64> = Vec::with_capacity(ny0.next_multiple_of(4) * nx);
    for k in 0..ny0 {
        replicate_row(k, &mut filtered);
    }
    filtered.resize(ny0.next_multiple_of(4) * nx, 0.0);
    prefilter_row_blocks(&mut filtered, nx);
    let by_line = ny - ny % 4;
    let mut out = Vec::with_capacity(ny * nx);
    let mut line: Option<(usize, Vec<f64>)> = None;
    for j in 0..ny {
        let k = j / u;
        if j < by_line {
            out.extend_from_slice(&filtered[k * nx..(k + 1) * nx]);
            continue;
        }
        if line.as_ref().is_none_or(|(at, _)| *at != k) {
            let mut v = Vec::with_capacity(nx);
            replicate_row(k, &mut v);
            prefilter_line(&mut v);
            line = Some((k, v));
        }
        if let Some((_, v)) = &line {
            out.extend_from_slice(v);
        }
    }
    prefilter_columns(&mut out, ny, nx);
    Array2::from_shape_vec((ny, nx), out).unwrap_or_else(|_| Array2::zeros((ny, nx)))
}

/// The line filter on every row of a row-major buffer with rows of `nx` values: whole
/// blocks of four rows by [`prefilter_row_blocks`], the rest by [`prefilter_line`].
fn prefilter_rows(d: &mut [f64], nx: usize) {
    if nx < 2 {
        return;
    }
    let blocks = d.len() / (4 * nx) * (4 * nx);
    prefilter_row_blocks(&mut d[..blocks], nx);
    for row in d[blocks..].chunks_exact_mut(nx) {
        prefilter_line(row);
    }
}

/// The line filter on the rows of whole blocks of four (a trailing part shorter than a
/// block is left as it is). Rows go four at a time so that four independent recursions
/// overlap (one row alone is bound by the recursion's latency). `nx` ≥ 2.
fn prefilter_row_blocks(d: &mut [f64], nx: usize) {
    let z = POLE;
    let a = causal_init_weights(nx);
    let f = z / (z * z - 1.0);
    for block in d.chunks_exact_mut(4 * nx) {
        let (r0, rest) = block.split_at_mut(nx);
        let (r1, rest) = rest.split_at_mut(nx);
        let (r2, r3) = rest.split_at_mut(nx);
        let rows = [r0, r1, r2, r3];
        let mut c = [0.0f64; 4];
        for (ci, r) in c.iter_mut().zip(rows.iter()) {
            *ci = GAIN * r.iter().zip(&a).map(|(v, w)| v * w).sum::<f64>();
        }
        let [r0, r1, r2, r3] = rows;
        r0[0] = c[0];
        r1[0] = c[1];
        r2[0] = c[2];
        r3[0] = c[3];
        for k in 1..nx {
            r0[k] = GAIN * r0[k] + z * r0[k - 1];
            r1[k] = GAIN * r1[k] + z * r1[k - 1];
            r2[k] = GAIN * r2[k] + z * r2[k - 1];
            r3[k] = GAIN * r3[k] + z * r3[k - 1];
        }
        for r in [&mut *r0, &mut *r1, &mut *r2, &mut *r3] {
            r[nx - 1] = f * (z * r[nx - 2] + r[nx - 1]);
        }
        for k in (0..nx - 1).rev() {
            r0[k] = z * (r0[k + 1] - r0[k]);
            r1[k] = z * (r1[k + 1] - r1[k]);
            r2[k] = z * (r2[k + 1] - r2[k]);
            r3[k] = z * (r3[k + 1] - r3[k]);
        }
    }
}

/// The line filter down every column of a row-major `ny × nx` buffer, run across whole rows
/// at a time (independent lanes, contiguous memory: the compiler vectorises it).
fn prefilter_columns(d: &mut [f64], ny: usize, nx: usize) {
    if ny < 2 || nx == 0 {
        return;
    }
    let z = POLE;
    let a = causal_init_weights(ny);
    let mut init = vec![0.0; nx];
    for (k, &ak) in a.iter().enumerate() {
        for (acc, &v) in init.iter_mut().zip(&d[k * nx..(k + 1) * nx]) {
            *acc += ak * v;
        }
    }
    for (dst, v) in d[..nx].iter_mut().zip(&init) {
        *dst = GAIN * v;
    }
    for k in 1..ny {
        let (prev, cur) = d[(k - 1) * nx..(k + 1) * nx].split_at_mut(nx);
        for (c, p) in cur.iter_mut().zip(prev.iter()) {
            *c = GAIN * *c + z * p;
        }
    }
    let f = z / (z * z - 1.0);
    {
        let (prev, last) = d[(ny - 2) * nx..ny * nx].split_at_mut(nx);
        for (l, p) in last.iter_mut().zip(prev.iter()) {
            *l = f * (z * p + *l);
        }
    }
    for k in (0..ny - 1).rev() {
        let (cur, next) = d[k * nx..(k + 2) * nx].split_at_mut(nx);
        for (c, nxt) in cur.iter_mut().zip(next.iter()) {
            *c = z * (nxt - *c);
        }
    }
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

/// Derivatives d/dt of the [`bspline_weights`] at t ∈ [0, 1): −(1−t)²/2, −2t + 3t²/2,
/// ½ + t − 3t²/2, t²/2 (they sum to 0, so constants have zero slope).
#[inline]
pub fn bspline_derivative_weights(t: f64) -> [f64; 4] {
    let t2 = t * t;
    let omt = 1.0 - t;
    [
        -0.5 * omt * omt,
        -2.0 * t + 1.5 * t2,
        0.5 + t - 1.5 * t2,
        0.5 * t2,
    ]
}

/// ⌊x⌋ as an integer without a libm call (baseline x86-64 has no rounding instruction, and
/// `f64::floor` becomes a function call in this hot loop). Saturates far outside ±2⁶³ and
/// at ±∞ (NaN gives 0), so that no coordinate makes the index arithmetic overflow.
#[inline]
fn fast_floor(x: f64) -> isize {
    let t = x as isize;
    if (t as f64) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// The first of the four coefficients the cubic B-spline reads at `x` (⌊x⌋ − 1, possibly
/// outside the grid) and their [`bspline_weights`]: what [`interpolate`] computes per axis,
/// for callers that evaluate many points sharing a column or a row.
#[inline]
pub fn taps(x: f64) -> (isize, [f64; 4]) {
    let fx = fast_floor(x);
    (fx.saturating_sub(1), bspline_weights(x - fx as f64))
}

/// [`taps`] with the derivative weights ([`bspline_derivative_weights`]) at the same phase:
/// what [`interpolate_with_gradient`] computes per axis.
#[inline]
pub fn taps_with_derivative(x: f64) -> (isize, [f64; 4], [f64; 4]) {
    let fx = fast_floor(x);
    let t = x - fx as f64;
    (
        fx.saturating_sub(1),
        bspline_weights(t),
        bspline_derivative_weights(t),
    )
}

/// The interior sum of [`interpolate_with_gradient`]: value and derivatives (per coefficient
/// sample) from the four rows starting at `rows[a]` of the flat row-major `flat`, weights
/// `wx`, `wy` and derivative weights `dwx`, `dwy` (the same products in the same order as
/// that function, so the same numbers to the last bit).
#[inline]
pub fn interior_sum_with_gradient(
    flat: &[f64],
    rows: [usize; 4],
    (wx, dwx): (&[f64; 4], &[f64; 4]),
    (wy, dwy): (&[f64; 4], &[f64; 4]),
) -> [f64; 3] {
    let row = |a: usize| -> [f64; 4] {
        let c = &flat[rows[a]..rows[a] + 4];
        [c[0], c[1], c[2], c[3]]
    };
    sum_with_gradient(row, (wx, dwx), (wy, dwy))
}

/// Σₐ over the four coefficient rows `row(a)` of the value and both derivatives, in the
/// order every gradient evaluation uses (one rule for the interior and the mirrored edge).
#[inline]
fn sum_with_gradient(
    row: impl Fn(usize) -> [f64; 4],
    (wx, dwx): (&[f64; 4], &[f64; 4]),
    (wy, dwy): (&[f64; 4], &[f64; 4]),
) -> [f64; 3] {
    let (mut v, mut gx, mut gy) = (0.0, 0.0, 0.0);
    for a in 0..4 {
        let c = row(a);
        let r = wx[0] * c[0] + wx[1] * c[1] + wx[2] * c[2] + wx[3] * c[3];
        let dr = dwx[0] * c[0] + dwx[1] * c[1] + dwx[2] * c[2] + dwx[3] * c[3];
        v += wy[a] * r;
        gx += wy[a] * dr;
        gy += dwy[a] * r;
    }
    [v, gx, gy]
}

/// The interior sum of [`interpolate`]: Σₐ wyₐ·Σ_b wx_b·c[iy + a, ix + b], with the four
/// rows starting at `rows[a]` in the flat row-major coefficients `flat` (the same products
/// in the same order, so the same value to the last bit).
#[inline]
pub fn interior_sum(flat: &[f64], rows: [usize; 4], wx: &[f64; 4], wy: &[f64; 4]) -> f64 {
    let at = |a: usize| -> f64 {
        let r = &flat[rows[a]..rows[a] + 4];
        wx[0] * r[0] + wx[1] * r[1] + wx[2] * r[2] + wx[3] * r[3]
    };
    wy[0] * at(0) + wy[1] * at(1) + wy[2] * at(2) + wy[3] * at(3)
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
#[inline]
pub fn interpolate(coef: &ArrayView2<f64>, x: f64, y: f64) -> f64 {
    Interpolator::new(coef.view()).at(x, y)
}

/// [`interpolate`]'s sum where the flat interior sum does not apply: the interior of a grid
/// not laid out row-major, or any grid's mirrored extension.
fn strided_sum(
    coef: &ArrayView2<f64>,
    (ix, wx): (isize, [f64; 4]),
    (iy, wy): (isize, [f64; 4]),
    interior: bool,
) -> f64 {
    let (ny, nx) = coef.dim();
    if interior {
        let (ix, iy) = (ix as usize, iy as usize);
        let mut acc = 0.0;
        for (a, &wya) in wy.iter().enumerate() {
            let row = coef.row(iy + a);
            let r =
                wx[0] * row[ix] + wx[1] * row[ix + 1] + wx[2] * row[ix + 2] + wx[3] * row[ix + 3];
            acc += wya * r;
        }
        return acc;
    }
    let mut cols = [0usize; 4];
    for (k, c) in cols.iter_mut().enumerate() {
        *c = mirror_index(ix.saturating_add(k as isize), nx);
    }
    let mut acc = 0.0;
    for (a, &wya) in wy.iter().enumerate() {
        let row = coef.row(mirror_index(iy.saturating_add(a as isize), ny));
        let r = wx[0] * row[cols[0]]
            + wx[1] * row[cols[1]]
            + wx[2] * row[cols[2]]
            + wx[3] * row[cols[3]];
        acc += wya * r;
    }
    acc
}

/// [`interpolate`] at many points of one coefficient grid, its memory layout looked up once
/// instead of per point (`interpolate` is one point of it).
pub struct Interpolator<'a> {
    coef: ArrayView2<'a, f64>,
    flat: Option<&'a [f64]>,
}

impl<'a> Interpolator<'a> {
    /// The interpolator of the coefficients `coef` (from [`prefilter`]).
    pub fn new(coef: ArrayView2<'a, f64>) -> Self {
        Interpolator {
            flat: coef.to_slice(),
            coef,
        }
    }

    /// [`interpolate`] at (x, y).
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let (ny, nx) = self.coef.dim();
        let (ix, wx) = taps(x);
        let (iy, wy) = taps(y);
        // Interior: no boundary handling needed.
        let interior = ix >= 0 && iy >= 0 && (ix as usize) + 3 < nx && (iy as usize) + 3 < ny;
        match self.flat {
            Some(flat) if interior => {
                let rows = [0, 1, 2, 3].map(|a| (iy as usize + a) * nx + ix as usize);
                interior_sum(flat, rows, &wx, &wy)
            }
            _ => strided_sum(&self.coef, (ix, wx), (iy, wy), interior),
        }
    }
}

/// Points per batch of [`Interpolator::at_each`]: the batch's taps (5 × 64 f64 per axis) stay
/// in L1 between the pass that computes them and the pass that sums.
const BATCH: usize = 64;

/// ⌊x⌋ as an f64 for 0 ≤ x < 2⁵² by rounding to the nearest integer with 2⁵² (the default
/// rounding mode; above 2⁵² doubles are integers 1 apart) and stepping down where that
/// rounded up: the same value as [`fast_floor`] there, and branch-free so a batch of them
/// vectorises. Elsewhere the result is not ⌊x⌋ (below 0, x + 2⁵² falls where doubles are ½
/// apart, so −0.3 gives −0.5; NaN stays NaN), and [`Interpolator::at_each`] never takes
/// such a point as interior (that needs ⌊x⌋ ≥ 1 and ⌊x⌋ + 2 < n).
#[inline]
fn batch_floor(x: f64) -> f64 {
    const TWO52: f64 = 4_503_599_627_370_496.0;
    let r = (x + TWO52) - TWO52;
    if r > x { r - 1.0 } else { r }
}

/// One axis's taps for a batch of points, laid out per weight (structure of arrays), so that
/// computing them is one vectorised loop instead of one scalar [`taps`] call per point.
struct BatchTaps {
    floor: [f64; BATCH],
    w: [[f64; BATCH]; 4],
}

impl BatchTaps {
    fn new() -> Self {
        BatchTaps {
            floor: [0.0; BATCH],
            w: [[0.0; BATCH]; 4],
        }
    }

    /// The taps of the (at most [`BATCH`]) coordinates `xs`, in place (a batch's arrays are
    /// reused, not zeroed and moved per batch): ⌊x⌋ ([`batch_floor`]) and the
    /// [`bspline_weights`] at x − ⌊x⌋, the same arithmetic as [`taps`].
    #[inline]
    fn fill(&mut self, xs: &[f64]) {
        for (f, &x) in self.floor.iter_mut().zip(xs) {
            *f = batch_floor(x);
        }
        for (k, &x) in xs.iter().enumerate() {
            let w = bspline_weights(x - self.floor[k]);
            for (a, wa) in w.into_iter().enumerate() {
                self.w[a][k] = wa;
            }
        }
    }

    #[inline]
    fn weights(&self, k: usize) -> [f64; 4] {
        [self.w[0][k], self.w[1][k], self.w[2][k], self.w[3][k]]
    }
}

impl Interpolator<'_> {
    /// [`Interpolator::at`] at the points (`xs[k]`, `ys[k]`) into `out[k]`, bit for bit the
    /// same values (test `at_each_is_at_bit_for_bit`), faster where many points share one grid
    /// (a rotated aperture, [`super::crosstrack::crosstrack_profile`]): the taps of 64 points
    /// at a time are computed as arrays, which vectorises the weights' divisions that limit
    /// one-point evaluation, then summed per point. Points whose 4×4 support is not inside a
    /// row-major grid (edges, outside, NaN, ±∞) go through [`Interpolator::at`].
    ///
    /// Panics if the three slices differ in length (a caller's bug, never user input).
    pub fn at_each(&self, xs: &[f64], ys: &[f64], out: &mut [f64]) {
        assert!(
            xs.len() == ys.len() && ys.len() == out.len(),
            "at_each: {} x, {} y and {} outputs",
            xs.len(),
            ys.len(),
            out.len()
        );
        let Some(flat) = self.flat else {
            for ((o, &x), &y) in out.iter_mut().zip(xs).zip(ys) {
                *o = self.at(x, y);
            }
            return;
        };
        let (ny, nx) = self.coef.dim();
        let (nxf, nyf) = (nx as f64, ny as f64);
        let (mut tx, mut ty) = (BatchTaps::new(), BatchTaps::new());
        let chunks = xs.chunks(BATCH).zip(ys.chunks(BATCH));
        for ((xs, ys), out) in chunks.zip(out.chunks_mut(BATCH)) {
            tx.fill(xs);
            ty.fill(ys);
            for (k, o) in out.iter_mut().enumerate() {
                let (fx, fy) = (tx.floor[k], ty.floor[k]);
                // ⌊x⌋ − 1 ≥ 0 and ⌊x⌋ − 1 + 3 < nx, as in `at`; false for NaN.
                *o = if fx >= 1.0 && fy >= 1.0 && fx + 2.0 < nxf && fy + 2.0 < nyf {
                    let (ix, iy) = (fx as usize - 1, fy as usize - 1);
                    let rows = [0, 1, 2, 3].map(|a| (iy + a) * nx + ix);
                    interior_sum(flat, rows, &tx.weights(k), &ty.weights(k))
                } else {
                    self.at(xs[k], ys[k])
                };
            }
        }
    }
}

/// Value and gradient `[s, ∂s/∂x, ∂s/∂y]` at (x, y) of the spline of [`interpolate`] (same
/// conventions; derivatives per coefficient-grid sample). One pass over the 4×4
/// coefficients serves all three: about the cost of two [`interpolate`] calls, where central
/// differences cost four more. The spline is C², so the gradient is continuous.
#[inline]
pub fn interpolate_with_gradient(coef: &ArrayView2<f64>, x: f64, y: f64) -> [f64; 3] {
    let (ny, nx) = coef.dim();
    let (ix, wx, dwx) = taps_with_derivative(x);
    let (iy, wy, dwy) = taps_with_derivative(y);
    let interior = ix >= 0 && iy >= 0 && (ix as usize) + 3 < nx && (iy as usize) + 3 < ny;
    if let (true, Some(flat)) = (interior, coef.as_slice()) {
        let rows = [0, 1, 2, 3].map(|a| (iy as usize + a) * nx + ix as usize);
        return interior_sum_with_gradient(flat, rows, (&wx, &dwx), (&wy, &dwy));
    }
    let index = |i: isize, k: usize, n: usize| {
        if interior {
            i as usize + k
        } else {
            mirror_index(i.saturating_add(k as isize), n)
        }
    };
    let cols: [usize; 4] = std::array::from_fn(|k| index(ix, k, nx));
    let row = |a: usize| -> [f64; 4] {
        let r = coef.row(index(iy, a, ny));
        [r[cols[0]], r[cols[1]], r[cols[2]], r[cols[3]]]
    };
    sum_with_gradient(row, (&wx, &dwx), (&wy, &dwy))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    /// `prefilter_replicated` is `prefilter` of the block-replicated image bit for bit, for
    /// every number of trailing rows the row pass leaves to `prefilter_line` (ny·u mod 4 =
    /// 0 … 3), a factor of 1, and a non-square image; a row slice of a wider image too.
    #[test]
    fn the_replicated_prefilter_is_the_prefilter_of_the_replicated_image_bit_for_bit() {
        for (ny, nx, u) in [
            (27, 27, 5),
            (9, 11, 1),
            (7, 5, 3),
            (6, 9, 2),
            (5, 5, 5),
            (3, 4, 7),
            (1, 6, 1),
        ] {
            let img = Array2::from_shape_fn((ny, nx), |(j, i)| {
                ((j * 37 + i * 11) % 13) as f64 * 0.37 - (j as f64 * 0.1).sin()
            });
            let up = Array2::from_shape_fn((ny * u, nx * u), |(j, i)| img[[j / u, i / u]]);
            let (want, got) = (prefilter(up.view()), prefilter_replicated(img.view(), u));
            assert_eq!(want.dim(), got.dim());
            let same = want
                .iter()
                .zip(&got)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{ny}×{nx} ×{u}");
        }
        let wide = Array2::from_shape_fn((9, 20), |(j, i)| (j * 20 + i) as f64 % 7.0);
        let part = wide.slice(ndarray::s![2..8, 3..10]);
        let up = Array2::from_shape_fn((30, 35), |(j, i)| part[[j / 5, i / 5]]);
        let (want, got) = (prefilter(up.view()), prefilter_replicated(part, 5));
        assert!(
            want.iter()
                .zip(&got)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }

    /// The interpolator (and so `interpolate`, one point of it) is the B-spline sum
    /// Σᵢⱼ c[j, i]·β(x − i)·β(y − j) with the centred cubic β and mirrored indices, written
    /// out directly: inside the grid, near and past its edges, on a row-major and a transposed
    /// layout (the flat and the strided paths).
    #[test]
    fn the_interpolator_is_the_bspline_sum() {
        let beta = |t: f64| {
            let a = t.abs();
            if a < 1.0 {
                2.0 / 3.0 - a * a + 0.5 * a * a * a
            } else if a < 2.0 {
                (2.0 - a).powi(3) / 6.0
            } else {
                0.0
            }
        };
        let img = Array2::from_shape_fn((13, 17), |(i, j)| ((i * 31 + j * 17) % 11) as f64 - 3.0);
        let c = prefilter(img.view());
        let t = c.t();
        for coef in [c.view(), t] {
            let (ny, nx) = coef.dim();
            let fast = Interpolator::new(coef);
            for k in 0..400 {
                let (x, y) = (-2.3 + 0.0537 * k as f64, 15.1 - 0.0419 * k as f64);
                let (fx, fy) = (x.floor() as isize, y.floor() as isize);
                let mut want = 0.0;
                for j in fy - 1..=fy + 2 {
                    for i in fx - 1..=fx + 2 {
                        let v = coef[[mirror_index(j, ny), mirror_index(i, nx)]];
                        want += v * beta(x - i as f64) * beta(y - j as f64);
                    }
                }
                let got = fast.at(x, y);
                assert!((got - want).abs() < 1e-12, "({x}, {y}): {got} vs {want}");
            }
        }
    }

    /// `at_each` gives `at`'s bits at every point: random points inside, near and past the
    /// edges of a row-major and a transposed grid, and NaN, ±∞, huge and −0 coordinates; any
    /// number of points (batches full and partial).
    #[test]
    fn at_each_is_at_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let img = Array2::from_shape_fn((23, 31), |(i, j)| ((i * 31 + j * 17) % 11) as f64 - 3.2);
        let c = prefilter(img.view());
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let special = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -1e300,
            2f64.powi(51) + 0.5,
            -0.0,
            0.0,
            1.0,
            0.999_999_999_999_999_9,
            27.999_999_999_999_996,
            28.0,
        ];
        for coef in [c.view(), c.t()] {
            let spline = Interpolator::new(coef);
            for n in [0, 1, 63, 64, 65, 300] {
                let mut pick = |hi: f64| -> f64 {
                    if rng.random_bool(0.1) {
                        special[rng.random_range(0..special.len())]
                    } else {
                        rng.random_range(-3.0..hi + 3.0)
                    }
                };
                let pts: Vec<(f64, f64)> = (0..n).map(|_| (pick(31.0), pick(23.0))).collect();
                let (xs, ys): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
                let mut out = vec![0.0; n];
                spline.at_each(&xs, &ys, &mut out);
                for (k, &(x, y)) in pts.iter().enumerate() {
                    let want = spline.at(x, y);
                    assert_eq!(out[k].to_bits(), want.to_bits(), "({x}, {y}): {}", out[k]);
                }
            }
        }
    }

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
    fn column_pass_equals_line_filter() {
        // The row-at-a-time column filter must equal prefilter_line on each column.
        let img = Array2::from_shape_fn((13, 6), |(i, j)| ((i * 7 + j * 5) % 9) as f64 - 4.0);
        let c = prefilter(img.view());
        let mut reference = img.clone();
        for mut row in reference.rows_mut() {
            let mut v = row.to_vec();
            prefilter_line(&mut v);
            row.assign(&ndarray::Array1::from(v));
        }
        for mut col in reference.columns_mut() {
            let mut v = col.to_vec();
            prefilter_line(&mut v);
            col.assign(&ndarray::Array1::from(v));
        }
        for (a, b) in c.iter().zip(reference.iter()) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn the_gradient_is_the_derivative_of_the_interpolant() {
        // Against central differences of `interpolate` (error O(h²) ≈ 1e-10 here), inside,
        // near and across the mirrored boundary, and the value against `interpolate` itself.
        let img = Array2::from_shape_fn((11, 13), |(i, j)| {
            (0.7 * i as f64).sin() * (0.4 * j as f64).cos() + 0.05 * (i * j) as f64
        });
        let c = prefilter(img.view());
        let h = 1e-5;
        for &(x, y) in &[
            (5.3, 4.7),
            (0.2, 0.9),
            (12.4, 10.1),
            (-0.6, 3.3),
            (6.0, 5.0),
        ] {
            let [v, gx, gy] = interpolate_with_gradient(&c.view(), x, y);
            let at = |x: f64, y: f64| interpolate(&c.view(), x, y);
            assert!((v - at(x, y)).abs() < 1e-12, "value at {x},{y}");
            let fx = (at(x + h, y) - at(x - h, y)) / (2.0 * h);
            let fy = (at(x, y + h) - at(x, y - h)) / (2.0 * h);
            assert!((gx - fx).abs() < 1e-7, "∂x at {x},{y}: {gx} vs {fx}");
            assert!((gy - fy).abs() < 1e-7, "∂y at {x},{y}: {gy} vs {fy}");
        }
    }

    #[test]
    fn the_gradient_of_a_linear_function_is_its_slope() {
        let img = Array2::from_shape_fn((60, 60), |(i, j)| 0.5 * i as f64 - 0.25 * j as f64);
        let c = prefilter(img.view());
        for &(x, y) in &[(25.3, 27.7), (30.5, 30.5), (28.01, 32.99)] {
            let [_, gx, gy] = interpolate_with_gradient(&c.view(), x, y);
            assert!(
                (gx + 0.25).abs() < 1e-9 && (gy - 0.5).abs() < 1e-9,
                "{gx}, {gy}"
            );
        }
        let w = bspline_derivative_weights(0.37);
        assert!(w.iter().sum::<f64>().abs() < 1e-15);
    }

    #[test]
    fn mirror_index_reflects() {
        let n = 5;
        let got: Vec<usize> = (-6..12).map(|i| mirror_index(i, n)).collect();
        assert_eq!(
            got,
            vec![2, 3, 4, 3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1, 0, 1, 2, 3]
        );
        assert_eq!(mirror_index(-3, 1), 0);
    }
}
