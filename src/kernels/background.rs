//! Sky background and its noise, SExtractor style (Bertin & Arnouts 1996, §3.1; as in SEP's
//! `sep.Background`): statistics in a mesh of `box × box` pixel cells, a median filter over
//! the mesh, and bilinear interpolation between cell centres.
//!
//! In each cell, unmasked finite pixels are σ-clipped about the median: the mean and standard
//! deviation are iterated on pixels within `clip`·σ of the median (σ starting from
//! 1.4826 × MAD) until the kept set stops changing (at most 8 passes). The cell's level is
//! SExtractor's mode estimate `2.5·median − 1.5·mean` when the clipped distribution is nearly
//! symmetric (|mean − median| < 0.3σ) and the median otherwise (crowded cells). Cells with
//! fewer than half their pixels usable take the median of their usable neighbours, ring after
//! ring (SExtractor's rule), so an off-chip corner takes the sky beside it.
//!
//! Units are those of the image (DN); σ is per pixel.

use ndarray::{Array2, ArrayView2};

use super::KernelError;
use super::stats::median_in_place;

/// A background model.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    /// Level per mesh cell (after the median filter), rows × columns of cells.
    pub mesh_level: Array2<f64>,
    /// Clipped σ per mesh cell (after the median filter).
    pub mesh_rms: Array2<f64>,
    /// Cell side, px.
    pub box_px: usize,
    /// Median of the cell levels.
    pub global_level: f64,
    /// Median of the cell σ: the image's background noise per pixel.
    pub global_rms: f64,
}

/// The integer that orders as `x` does under [`f64::total_cmp`] (the same bit map). The
/// mesh statistics select on these keys: integer comparisons are cheaper than
/// `total_cmp`'s, and the selection, comparing the same way, leaves the elements in the
/// same order as on the values, so every later sum adds them in the same order. The map is
/// its own inverse ([`key_value`]).
#[inline]
fn order_key(x: f64) -> i64 {
    let b = x.to_bits() as i64;
    b ^ ((((b >> 63) as u64) >> 1) as i64)
}

/// The value of an [`order_key`].
#[inline]
fn key_value(k: i64) -> f64 {
    f64::from_bits((k ^ ((((k >> 63) as u64) >> 1) as i64)) as u64)
}

/// [`median_in_place`] of the values whose keys are `k`, reordering `k` as [`median_in_place`] would
/// reorder the values (the same selection, the same comparisons).
fn median_of_keys(k: &mut [i64]) -> f64 {
    let n = k.len();
    if n == 0 {
        return f64::NAN;
    }
    let (lo, mid, _) = k.select_nth_unstable(n / 2);
    let hi = key_value(*mid);
    if n % 2 == 1 {
        hi
    } else {
        let below = lo.iter().map(|&k| key_value(k));
        0.5 * (below.fold(f64::NEG_INFINITY, f64::max) + hi)
    }
}

/// The median of the values (keys `v`) within `lim` of `med`, where `v` is as
/// [`median_of_keys`] left it when it found `med` (v[..n/2] ≤ v[n/2] ≤ v[n/2 + 1..]);
/// `None` when none is kept. The kept values are a run of the sorted values (|x − med| is
/// monotone on each side of `med`), so with r₀ values below the run and m in it their
/// median is the order statistic of rank r₀ + ⌊m/2⌋ (and, m even, the one before it) of
/// all the values: selected on one side of the split, found by counting, with no kept value
/// moved out first.
fn kept_median(v: &mut [i64], med: f64, lim: f64) -> Option<f64> {
    let half = v.len() / 2;
    let keep = |k: i64| (key_value(k) - med).abs() <= lim;
    // Every value below `med` lies before the split; `med` itself is always kept.
    let (mut under, mut m) = (0, 0);
    for (i, &k) in v.iter().enumerate() {
        let kept = keep(k);
        m += usize::from(kept);
        under += usize::from(!kept & (i < half) && key_value(k) < med);
    }
    if m == 0 {
        return None;
    }
    let (at, before) = ranked(v, under + m / 2);
    Some(if m % 2 == 1 {
        key_value(at)
    } else {
        0.5 * (key_value(before) + key_value(at))
    })
}

/// The key of rank `g` in `v`, split at n/2 as [`median_of_keys`] leaves it, and the key of
/// rank g − 1 (`i64::MIN` for g = 0): selected on the side that holds rank g (at most half
/// the keys).
fn ranked(v: &mut [i64], g: usize) -> (i64, i64) {
    let half = v.len() / 2;
    let (lo, rest) = v.split_at_mut(half);
    let (&mut mid, hi) = rest.split_first_mut().expect("a split cell has a median");
    let largest = |s: &[i64], or: i64| s.iter().copied().max().unwrap_or(or);
    if g < half {
        let (below, &mut at, _) = lo.select_nth_unstable(g);
        (at, largest(below, i64::MIN))
    } else if g == half {
        (mid, largest(lo, i64::MIN))
    } else {
        let (below, &mut at, _) = hi.select_nth_unstable(g - half - 1);
        (at, largest(below, mid))
    }
}

/// σ-clipped (level, σ) of `v` (see the module docs); `None` for fewer than 3 values.
pub fn clipped_stats(v: &[f64], clip: f64) -> Option<(f64, f64)> {
    clipped_stats_of_keys(
        &mut v.iter().map(|&x| order_key(x)).collect::<Vec<_>>(),
        clip,
    )
}

/// [`clipped_stats`] of the values whose [`order_key`]s are `v` (reorders `v`).
fn clipped_stats_of_keys(v: &mut [i64], clip: f64) -> Option<(f64, f64)> {
    let mut c = Clipping::start(v, &mut Vec::new())?;
    while !c.over {
        c.update(pass_sums(v, c.med, c.lim(clip)));
    }
    Some(c.finish(v, clip))
}

/// [`clipped_stats_of_keys`] of every cell in `cells` (`None` where `skip(index, length)`
/// says so or a cell has fewer than 3 values), the same values bit for bit, with the
/// clipping passes of [`LANES`] cells at a time in one loop. A pass is a running sum, whose
/// order is fixed (each addition waits for the one before); the cells' sums are
/// independent, so side by side they fill the processor's vector lanes and pipelines that
/// one cell leaves idle.
fn clipped_stats_of_cells(
    cells: &mut [Vec<i64>],
    skip: impl Fn(usize, usize) -> bool,
    clip: f64,
) -> Vec<Option<(f64, f64)>> {
    let mut out = vec![None; cells.len()];
    let mut dev = Vec::new();
    let mut state: Vec<Option<Clipping>> = cells
        .iter_mut()
        .enumerate()
        .map(|(i, v)| {
            if skip(i, v.len()) {
                None
            } else {
                Clipping::start(v, &mut dev)
            }
        })
        .collect();
    let started: Vec<usize> = (0..cells.len()).filter(|&i| state[i].is_some()).collect();
    let mut queue = started.into_iter();
    let mut lanes: [Option<usize>; LANES] = [None; LANES];
    loop {
        for lane in lanes.iter_mut().filter(|l| l.is_none()) {
            *lane = queue.next();
        }
        let Some(first) = lanes.iter().flatten().next().copied() else {
            break;
        };
        // A lane with no cell left repeats another's pass; its sums are not used.
        let at: [usize; LANES] = lanes.map(|l| l.unwrap_or(first));
        let c = at.map(|i| state[i].as_ref().expect("a queued cell has a state"));
        let sums = pass_sums_lanes(
            at.map(|i| &cells[i][..]),
            c.map(|c| c.med),
            c.map(|c| c.lim(clip)),
        );
        for (lane, sums) in lanes.iter_mut().zip(sums) {
            let Some(i) = *lane else { continue };
            let c = state[i].as_mut().expect("a queued cell has a state");
            c.update(sums);
            if c.over {
                let c = state[i].take().expect("a queued cell has a state");
                out[i] = Some(c.finish(&mut cells[i], clip));
                *lane = None;
            }
        }
    }
    out
}

/// Cells clipped side by side in [`clipped_stats_of_cells`].
const LANES: usize = 4;

/// One cell's σ-clipping between passes (see the module docs). From [`Clipping::start`]
/// to [`Clipping::finish`] the cell's keys hold its values' bits instead (`f64::to_bits`,
/// in the order the median's selection left the keys, which every pass sums in): the
/// passes read values, and no second buffer per cell is allocated.
struct Clipping {
    med: f64,
    sigma: f64,
    kept: usize,
    mean: f64,
    std: f64,
    pass: usize,
    /// No pass is left to do.
    over: bool,
}

impl Clipping {
    /// The median and the MAD's σ of the values whose keys are `v` (`dev`: scratch);
    /// `None` for fewer than 3 values. Leaves the values' bits in `v`.
    fn start(v: &mut [i64], dev: &mut Vec<i64>) -> Option<Clipping> {
        if v.len() < 3 {
            return None;
        }
        let med = median_of_keys(v);
        // One pass: each value's deviation for the MAD, and its bits left in place.
        dev.clear();
        dev.extend(v.iter_mut().map(|k| {
            let x = key_value(*k);
            *k = x.to_bits() as i64;
            order_key((x - med).abs())
        }));
        let sigma = 1.4826 * median_of_keys(dev);
        Some(Clipping {
            med,
            sigma,
            kept: v.len(),
            mean: med,
            std: sigma,
            pass: 0,
            over: false,
        })
    }

    /// The next pass's limit on |x − median|.
    fn lim(&self, clip: f64) -> f64 {
        clip * self.sigma.max(f64::MIN_POSITIVE)
    }

    /// Takes a pass's count and sums of (x − median) and (x − median)² within the limit.
    fn update(&mut self, (n, s, s2): (usize, f64, f64)) {
        let pass = self.pass;
        self.pass += 1;
        // The kept sets are nested in the limit: the same count is the same set as the
        // last pass, whose sums (the same values in the same order) gave `mean` and `std`.
        if n < 3 || (pass > 0 && n == self.kept) {
            self.over = true;
            return;
        }
        let m = s / n as f64;
        self.mean = self.med + m;
        self.std = (s2 / n as f64 - m * m).max(0.0).sqrt();
        let done = n == self.kept;
        self.kept = n;
        self.sigma = self.std;
        self.over = done || self.sigma == 0.0 || self.pass == 8;
    }

    /// (level, σ): the mode estimate from the kept values' median (`v` as
    /// [`Clipping::start`] left it, keys again after) and mean, or that median in a crowded
    /// cell.
    fn finish(self, v: &mut [i64], clip: f64) -> (f64, f64) {
        for k in v.iter_mut() {
            *k = order_key(value(*k));
        }
        let kmed = kept_median(v, self.med, self.lim(clip)).unwrap_or(self.med);
        let level = if self.std > 0.0 && (self.mean - kmed).abs() < 0.3 * self.std {
            2.5 * kmed - 1.5 * self.mean
        } else {
            kmed
        };
        (level, self.std)
    }
}

/// The value whose bits [`Clipping::start`] left in a cell.
#[inline]
fn value(bits: i64) -> f64 {
    f64::from_bits(bits as u64)
}

/// One clipping pass: the count and the sums, in order, of d = x − `med` and d² over the
/// values x (bits, as [`Clipping::start`] leaves them) with |d| ≤ `lim`.
fn pass_sums(values: &[i64], med: f64, lim: f64) -> (usize, f64, f64) {
    pass_sums_from(values, med, lim, (0, 0.0, 0.0))
}

/// [`pass_sums`] added on to a count and sums already made.
fn pass_sums_from(
    values: &[i64],
    med: f64,
    lim: f64,
    (mut n, mut s, mut s2): (usize, f64, f64),
) -> (usize, f64, f64) {
    for &x in values {
        let d = value(x) - med;
        if d.abs() <= lim {
            n += 1;
            s += d;
            s2 += d * d;
        }
    }
    (n, s, s2)
}

/// [`pass_sums`] of [`LANES`] cells in one loop, each cell's sums bit for bit its own: a
/// value left out adds +0.0, which changes no sum (a running sum from +0.0 is never −0.0,
/// and every d is finite).
fn pass_sums_lanes(
    values: [&[i64]; LANES],
    med: [f64; LANES],
    lim: [f64; LANES],
) -> [(usize, f64, f64); LANES] {
    let m = values.iter().map(|v| v.len()).min().unwrap_or(0);
    let [a, b, c, d] = values.map(|v| &v[..m]);
    let (mut n, mut s, mut s2) = ([0usize; LANES], [0.0f64; LANES], [0.0f64; LANES]);
    for (((&xa, &xb), &xc), &xd) in a.iter().zip(b).zip(c).zip(d) {
        let x = [xa, xb, xc, xd];
        for k in 0..LANES {
            let d = value(x[k]) - med[k];
            let keep = d.abs() <= lim[k];
            n[k] += usize::from(keep);
            s[k] += if keep { d } else { 0.0 };
            s2[k] += if keep { d * d } else { 0.0 };
        }
    }
    // Each cell's values beyond the shortest one's, summed on from its first m.
    std::array::from_fn(|k| pass_sums_from(&values[k][m..], med[k], lim[k], (n[k], s[k], s2[k])))
}

/// Median filter of size `k` (odd) over a small 2-D mesh, NaN-aware, edges truncated.
fn median_filter(m: &Array2<f64>, k: usize) -> Array2<f64> {
    if k <= 1 {
        return m.clone();
    }
    let (ny, nx) = m.dim();
    let h = (k / 2) as isize;
    let mut out = m.clone();
    let mut buf = Vec::with_capacity(k * k);
    for i in 0..ny as isize {
        for j in 0..nx as isize {
            buf.clear();
            for a in (i - h).max(0)..=(i + h).min(ny as isize - 1) {
                for b in (j - h).max(0)..=(j + h).min(nx as isize - 1) {
                    let v = m[[a as usize, b as usize]];
                    if v.is_finite() {
                        buf.push(v);
                    }
                }
            }
            out[[i as usize, j as usize]] = median_in_place(&mut buf);
        }
    }
    out
}

/// Replaces each non-finite cell by the median of the finite cells among its 8 neighbours,
/// ring after ring (cells filled in one pass serve the next), as SExtractor replaces cells
/// dominated by bad pixels from their neighbours: an off-chip corner takes the sky next to
/// it, not the image's median. Needs at least one finite cell.
fn fill_from_neighbours(m: &mut Array2<f64>) {
    let (ny, nx) = m.dim();
    let mut buf = Vec::with_capacity(8);
    while m.iter().any(|v| !v.is_finite()) {
        let prev = m.clone();
        for i in 0..ny {
            for j in 0..nx {
                if prev[[i, j]].is_finite() {
                    continue;
                }
                buf.clear();
                for a in i.saturating_sub(1)..=(i + 1).min(ny - 1) {
                    for b in j.saturating_sub(1)..=(j + 1).min(nx - 1) {
                        if prev[[a, b]].is_finite() {
                            buf.push(prev[[a, b]]);
                        }
                    }
                }
                if !buf.is_empty() {
                    m[[i, j]] = median_in_place(&mut buf);
                }
            }
        }
    }
}

/// Estimates the background of `image`, ignoring pixels where `bad` is true or the value is
/// not finite (see the module docs).
///
/// Errors: `box_px` < 4, a mask of another shape, or no usable pixel in the image
/// ([`KernelError::NonFinitePixels`]).
pub fn estimate_background(
    image: ArrayView2<f64>,
    bad: ArrayView2<bool>,
    box_px: usize,
    filter: usize,
    clip: f64,
) -> Result<Background, KernelError> {
    if box_px < 4 {
        return Err(KernelError::InvalidParameter {
            name: "box_px",
            value: box_px as f64,
            reason: "must be ≥ 4",
        });
    }
    if bad.dim() != image.dim() {
        return Err(KernelError::ShapeMismatch {
            what: "mask",
            expected: image.dim(),
            got: bad.dim(),
        });
    }
    let (ny, nx) = image.dim();
    let (my, mx) = (ny.div_ceil(box_px), nx.div_ceil(box_px));
    let mut level = Array2::from_elem((my, mx), f64::NAN);
    let mut rms = Array2::from_elem((my, mx), f64::NAN);
    // One band of cells at a time, read row by row (the cells' values in row-major
    // order within each cell, as a cell-by-cell walk gathers them): a 1400-px warp is read
    // in long runs the prefetcher follows, not 64 short ones per cell.
    let mut cells: Vec<Vec<i64>> = (0..mx)
        .map(|_| Vec::with_capacity(box_px * box_px))
        .collect();
    for ci in 0..my {
        let (y0, y1) = (ci * box_px, ((ci + 1) * box_px).min(ny));
        cells.iter_mut().for_each(Vec::clear);
        for y in y0..y1 {
            let (row, flags) = (super::row_slice(image.row(y)), super::row_slice(bad.row(y)));
            for (cj, buf) in cells.iter_mut().enumerate() {
                let (x0, x1) = (cj * box_px, ((cj + 1) * box_px).min(nx));
                gather_usable(buf, &row[x0..x1], &flags[x0..x1]);
            }
        }
        let area = |cj: usize| (y1 - y0) * (((cj + 1) * box_px).min(nx) - cj * box_px);
        let stats = clipped_stats_of_cells(&mut cells, |cj, len| len * 2 < area(cj), clip);
        for (cj, st) in stats.into_iter().enumerate() {
            if let Some((l, s)) = st {
                level[[ci, cj]] = l;
                rms[[ci, cj]] = s;
            }
        }
    }
    let finite =
        |m: &Array2<f64>| -> Vec<f64> { m.iter().copied().filter(|v| v.is_finite()).collect() };
    if !level.iter().any(|v| v.is_finite()) || !rms.iter().any(|v| v.is_finite()) {
        return Err(KernelError::NonFinitePixels { count: ny * nx });
    }
    fill_from_neighbours(&mut level);
    fill_from_neighbours(&mut rms);
    let level = median_filter(&level, filter);
    let rms = median_filter(&rms, filter);
    let global_level = median_in_place(&mut finite(&level));
    let global_rms = median_in_place(&mut finite(&rms));
    Ok(Background {
        mesh_level: level,
        mesh_rms: rms,
        box_px,
        global_level,
        global_rms,
    })
}

/// Appends the keys of the usable pixels (finite, not `bad`) of a row segment to `buf`. A
/// segment is usually all usable: its keys are then converted in one vectorised pass. One
/// that is not is compacted branch free (every key is written, the slot advances past
/// usable ones only), since which pixels are usable is not predictable.
fn gather_usable(buf: &mut Vec<i64>, row: &[f64], bad: &[bool]) {
    let usable = |(&v, &b): (&f64, &bool)| v.is_finite() & !b;
    let all = row.iter().zip(bad).fold(true, |all, p| all & usable(p));
    if all {
        buf.extend(row.iter().map(|&v| order_key(v)));
        return;
    }
    let mut w = buf.len();
    buf.resize(w + row.len(), 0);
    for p in row.iter().zip(bad) {
        buf[w] = order_key(*p.0);
        w += usize::from(usable(p));
    }
    buf.truncate(w);
}

impl Background {
    /// Interpolated level at pixel (x, y): bilinear between cell centres, constant beyond
    /// the outermost centres.
    pub fn level_at(&self, x: f64, y: f64) -> f64 {
        let (my, mx) = self.mesh_level.dim();
        let b = self.box_px as f64;
        let coord = |p: f64, n: usize| -> (usize, usize, f64) {
            let c = (p + 0.5) / b - 0.5;
            if n == 1 || c <= 0.0 {
                return (0, 0, 0.0);
            }
            let hi = (n - 1) as f64;
            if c >= hi {
                return (n - 1, n - 1, 0.0);
            }
            let i = c.floor() as usize;
            (i, i + 1, c - i as f64)
        };
        let (i0, i1, fy) = coord(y, my);
        let (j0, j1, fx) = coord(x, mx);
        let m = &self.mesh_level;
        let top = m[[i0, j0]] * (1.0 - fx) + m[[i0, j1]] * fx;
        let bot = m[[i1, j0]] * (1.0 - fx) + m[[i1, j1]] * fx;
        top * (1.0 - fy) + bot * fy
    }

    /// Subtracts the interpolated background from `image` in place (the same values as
    /// [`Background::level_at`] at every pixel centre).
    pub fn subtract_from(&self, image: &mut Array2<f64>) {
        self.for_each_row(image.dim(), |y, levels| {
            for (v, l) in image.row_mut(y).iter_mut().zip(levels) {
                *v -= l;
            }
        });
    }

    /// `image` minus the interpolated background, as a new array: the values of
    /// [`Background::subtract_from`], written in one pass without a copy of `image` first.
    pub fn subtracted(&self, image: ArrayView2<f64>) -> Array2<f64> {
        let mut out = Vec::with_capacity(image.len());
        self.for_each_row(image.dim(), |y, levels| {
            let row = image.row(y);
            match row.as_slice() {
                Some(r) => out.extend(r.iter().zip(levels).map(|(v, l)| v - l)),
                None => out.extend(row.iter().zip(levels).map(|(v, l)| v - l)),
            }
        });
        Array2::from_shape_vec(image.dim(), out).expect("one value per pixel")
    }

    /// Calls `each(y, levels)` for every row y of an image of shape `(ny, nx)`, `levels`
    /// being the interpolated background at each pixel centre of the row.
    fn for_each_row(&self, (ny, nx): (usize, usize), mut each: impl FnMut(usize, &[f64])) {
        let (my, mx) = self.mesh_level.dim();
        // Interpolation index and weight along each axis, computed once.
        let axis = |n: usize, m: usize| -> Vec<(usize, usize, f64)> {
            let b = self.box_px as f64;
            (0..n)
                .map(|p| {
                    let c = (p as f64 + 0.5) / b - 0.5;
                    if m == 1 || c <= 0.0 {
                        (0, 0, 0.0)
                    } else if c >= (m - 1) as f64 {
                        (m - 1, m - 1, 0.0)
                    } else {
                        let i = c.floor() as usize;
                        (i, i + 1, c - i as f64)
                    }
                })
                .collect()
        };
        let (ax, ay) = (axis(nx, mx), axis(ny, my));
        // Along x, runs of pixels between the same two cell centres: within a run the
        // interpolation is `a·(1 − f) + b·f` with fixed a, b, which vectorises.
        let (near, far): (Vec<f64>, Vec<f64>) = ax.iter().map(|&(_, _, f)| (1.0 - f, f)).unzip();
        let mut runs: Vec<(usize, usize, usize, usize)> = Vec::new();
        for (x, &(j0, j1, _)) in ax.iter().enumerate() {
            match runs.last_mut() {
                Some(r) if (r.2, r.3) == (j0, j1) => r.1 = x + 1,
                _ => runs.push((x, x + 1, j0, j1)),
            }
        }
        let mut row_mesh = vec![0.0; mx];
        let mut levels = vec![0.0; nx];
        for (y, &(i0, i1, fy)) in ay.iter().enumerate() {
            for (j, r) in row_mesh.iter_mut().enumerate() {
                *r = self.mesh_level[[i0, j]] * (1.0 - fy) + self.mesh_level[[i1, j]] * fy;
            }
            for &(x0, x1, j0, j1) in &runs {
                let (a, b) = (row_mesh[j0], row_mesh[j1]);
                let weights = near[x0..x1].iter().zip(&far[x0..x1]);
                for (l, (&p, &q)) in levels[x0..x1].iter_mut().zip(weights) {
                    *l = a * p + b * q;
                }
            }
            each(y, &levels);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// The one-sided selection of the kept values' median is the median of the kept values
    /// (retain, then [`median_in_place`]) bit for bit: odd and even counts, ties at the median,
    /// clipping that keeps everything, one side only, or nothing. The selection on order
    /// keys finds the same median and leaves the keys in the values' order.
    #[test]
    fn the_kept_median_is_the_median_of_the_kept_values() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = Normal::new(0.0, 10.0).unwrap();
        for case in 0..400 {
            let len = 3 + case % 97;
            let mut v: Vec<f64> = (0..len)
                .map(|_| {
                    let x: f64 = n.sample(&mut rng);
                    if case % 3 == 0 { x.round() } else { x }
                })
                .collect();
            let mut keys: Vec<i64> = v.iter().map(|&x| order_key(x)).collect();
            let med = median_in_place(&mut v);
            assert_eq!(
                median_of_keys(&mut keys).to_bits(),
                med.to_bits(),
                "case {case}"
            );
            // The keys are left in the order of the values: the same selection moved them.
            assert!(
                v.iter().zip(&keys).all(|(&x, &k)| order_key(x) == k),
                "case {case}"
            );
            let lim = [0.0, 0.5, 3.0, 15.0, 1e9][case % 5];
            let mut want: Vec<f64> = v
                .iter()
                .copied()
                .filter(|x| (x - med).abs() <= lim)
                .collect();
            let want = (!want.is_empty()).then(|| median_in_place(&mut want));
            let got = kept_median(&mut keys, med, lim);
            assert_eq!(
                got.map(f64::to_bits),
                want.map(f64::to_bits),
                "case {case}: {got:?} against {want:?}"
            );
        }
    }

    /// The σ-clipped statistics as first written, on the values with `total_cmp` and one
    /// full pass per iteration: the slow reference for [`clipped_stats`].
    fn reference_clipped_stats(v: &mut Vec<f64>, clip: f64) -> Option<(f64, f64)> {
        if v.len() < 3 {
            return None;
        }
        let med = median_in_place(v);
        let mut dev: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
        let mut sigma = 1.4826 * median_in_place(&mut dev);
        let mut kept = v.len();
        let (mut mean, mut std) = (med, sigma);
        for _ in 0..8 {
            let lim = clip * sigma.max(f64::MIN_POSITIVE);
            let (mut n, mut s, mut s2) = (0usize, 0.0, 0.0);
            for &x in v.iter() {
                let d = x - med;
                if d.abs() <= lim {
                    n += 1;
                    s += d;
                    s2 += d * d;
                }
            }
            if n < 3 {
                break;
            }
            let m = s / n as f64;
            mean = med + m;
            std = (s2 / n as f64 - m * m).max(0.0).sqrt();
            let done = n == kept;
            kept = n;
            sigma = std;
            if done || sigma == 0.0 {
                break;
            }
        }
        let lim = clip * sigma.max(f64::MIN_POSITIVE);
        v.retain(|x| (x - med).abs() <= lim);
        let kmed = if v.is_empty() {
            med
        } else {
            median_in_place(v)
        };
        let level = if std > 0.0 && (mean - kmed).abs() < 0.3 * std {
            2.5 * kmed - 1.5 * mean
        } else {
            kmed
        };
        Some((level, std))
    }

    /// The clipped statistics on order keys, with the last pass skipped when it keeps the
    /// same set, are the reference's bit for bit: sky with stars and cosmic rays, ties
    /// (integer DN), negative values, clip widths that keep everything or little, and
    /// cells of 3 to 5 000 values.
    #[test]
    fn clipped_stats_are_the_reference_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let sky = Normal::new(-5.0, 30.0).unwrap();
        for case in 0..300 {
            let len = [3, 4, 17, 640, 4096, 5000][case % 6];
            let mut v: Vec<f64> = (0..len)
                .map(|i| {
                    let x: f64 = sky.sample(&mut rng);
                    let x = if case % 4 == 0 { x.round() } else { x };
                    if i % (7 + case % 13) == 0 {
                        x + 3e3 * (i % 5) as f64
                    } else {
                        x
                    }
                })
                .collect();
            let clip = [3.0, 2.5, 0.5, 1e6][case % 4];
            let got = clipped_stats(&v, clip);
            let want = reference_clipped_stats(&mut v, clip);
            let bits = |r: Option<(f64, f64)>| r.map(|(a, b)| (a.to_bits(), b.to_bits()));
            assert_eq!(
                bits(got),
                bits(want),
                "case {case}: {got:?} against {want:?}"
            );
        }
    }

    /// The cells clipped side by side are each clipped alone, bit for bit: cells of
    /// different lengths (the shorter's end, the lanes left without a cell at the end),
    /// skipped cells, cells too small to clip, and clip widths that end after one pass or
    /// many.
    #[test]
    fn cells_clipped_side_by_side_are_each_clipped_alone() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        let sky = Normal::new(100.0, 12.0).unwrap();
        for case in 0..40 {
            let n_cells = 1 + case % 11;
            let cells: Vec<Vec<i64>> = (0..n_cells)
                .map(|c| {
                    let len = [0, 2, 3, 17, 640, 4096, 4000, 1][(c + case) % 8];
                    (0..len)
                        .map(|i| {
                            let x: f64 = sky.sample(&mut rng);
                            let x = if i % (5 + c) == 0 { x + 900.0 } else { x };
                            order_key(if case % 3 == 0 { x.round() } else { x })
                        })
                        .collect()
                })
                .collect();
            let clip = [3.0, 2.0, 0.3, 1e6][case % 4];
            let skip = |c: usize, _len: usize| (c + case) % 5 == 4;
            let got = clipped_stats_of_cells(&mut cells.clone(), skip, clip);
            let want: Vec<_> = (0..n_cells)
                .map(|c| {
                    (!skip(c, cells[c].len()))
                        .then(|| clipped_stats_of_keys(&mut cells[c].clone(), clip))
                        .flatten()
                })
                .collect();
            let bits = |r: &[Option<(f64, f64)>]| -> Vec<_> {
                r.iter()
                    .map(|r| r.map(|(a, b)| (a.to_bits(), b.to_bits())))
                    .collect()
            };
            assert_eq!(bits(&got), bits(&want), "case {case}");
        }
    }

    /// The usable pixels of a row segment are gathered as filtering would: a clean
    /// segment, one with bad pixels, one with NaN and ±∞.
    #[test]
    fn a_segment_gives_the_keys_of_its_usable_pixels() {
        let row = [
            1.0,
            f64::NAN,
            -2.5,
            f64::INFINITY,
            0.0,
            -0.0,
            f64::NEG_INFINITY,
            7.0,
        ];
        for bad in [
            [false; 8],
            [true, false, false, false, true, false, false, true],
        ] {
            let mut buf = vec![42];
            gather_usable(&mut buf, &row, &bad);
            let want: Vec<i64> = std::iter::once(42)
                .chain(
                    row.iter()
                        .zip(&bad)
                        .filter(|(v, b)| v.is_finite() && !**b)
                        .map(|(&v, _)| order_key(v)),
                )
                .collect();
            assert_eq!(buf, want);
        }
        let clean = [3.0, -1.0, 2.0];
        let mut buf = Vec::new();
        gather_usable(&mut buf, &clean, &[false; 3]);
        assert_eq!(buf, clean.map(order_key).to_vec());
    }

    /// The background as first interpolated, pixel by pixel: along y between the mesh rows,
    /// then along x (the reference for the vectorised rows).
    fn reference_level(bg: &Background, x: usize, y: usize) -> f64 {
        let (my, mx) = bg.mesh_level.dim();
        let coord = |p: usize, m: usize| {
            let c = (p as f64 + 0.5) / bg.box_px as f64 - 0.5;
            if m == 1 || c <= 0.0 {
                (0, 0, 0.0)
            } else if c >= (m - 1) as f64 {
                (m - 1, m - 1, 0.0)
            } else {
                let i = c.floor() as usize;
                (i, i + 1, c - i as f64)
            }
        };
        let ((i0, i1, fy), (j0, j1, fx)) = (coord(y, my), coord(x, mx));
        let m = &bg.mesh_level;
        let r0 = m[[i0, j0]] * (1.0 - fy) + m[[i1, j0]] * fy;
        let r1 = m[[i0, j1]] * (1.0 - fy) + m[[i1, j1]] * fy;
        r0 * (1.0 - fx) + r1 * fx
    }

    /// Both subtractions give the pixel-by-pixel reference bit for bit, on a mesh of 7 × 9
    /// cells with partial last cells, and agree with [`Background::level_at`] to rounding.
    #[test]
    fn the_subtracted_rows_are_the_reference_interpolation() {
        let img = Array2::from_shape_fn((100, 130), |(y, x)| {
            3.0 * x as f64 - 0.7 * y as f64 + ((x * 7 + y * 3) % 11) as f64 / 3.0
        });
        let bad = Array2::from_elem(img.dim(), false);
        let bg = estimate_background(img.view(), bad.view(), 16, 3, 3.0).unwrap();
        assert_eq!(bg.mesh_level.dim(), (7, 9));
        let mut in_place = img.clone();
        bg.subtract_from(&mut in_place);
        let copy = bg.subtracted(img.view());
        for ((y, x), &v) in img.indexed_iter() {
            let want = v - reference_level(&bg, x, y);
            assert_eq!(copy[[y, x]].to_bits(), want.to_bits(), "({x}, {y})");
            assert_eq!(in_place[[y, x]].to_bits(), want.to_bits(), "({x}, {y})");
            let scalar = v - bg.level_at(x as f64, y as f64);
            assert!((copy[[y, x]] - scalar).abs() < 1e-9, "({x}, {y})");
        }
    }

    #[test]
    fn gaussian_noise_gives_its_mean_and_sigma() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let n = Normal::new(1000.0, 20.0).unwrap();
        let img = Array2::from_shape_fn((256, 200), |_| n.sample(&mut rng));
        let bad = Array2::from_elem((256, 200), false);
        let bg = estimate_background(img.view(), bad.view(), 64, 3, 3.0).unwrap();
        assert_eq!(bg.mesh_level.dim(), (4, 4));
        assert!(
            (bg.global_level - 1000.0).abs() < 1.0,
            "{}",
            bg.global_level
        );
        // 3σ clipping of a Gaussian keeps 99.73 %, whose σ is 0.9866 of the true one.
        assert!(
            (bg.global_rms / 20.0 - 0.9866).abs() < 0.02,
            "{}",
            bg.global_rms
        );
    }

    #[test]
    fn a_gradient_is_followed_and_stars_are_clipped() {
        let img = Array2::from_shape_fn((128, 256), |(y, x)| {
            let star = if (x % 32 == 5) && (y % 32 == 7) {
                5e4
            } else {
                0.0
            };
            100.0 + 0.5 * x as f64 + 0.01 * ((x * 7 + y * 13) % 17) as f64 + star
        });
        let bad = Array2::from_elem(img.dim(), false);
        let bg = estimate_background(img.view(), bad.view(), 32, 1, 3.0).unwrap();
        for &(x, y) in &[(48.0, 48.0), (100.0, 70.0), (200.0, 20.0)] {
            let want = 100.0 + 0.5 * x;
            assert!(
                (bg.level_at(x, y) - want).abs() < 1.0,
                "{x} {y} {}",
                bg.level_at(x, y)
            );
        }
        let mut sub = img.clone();
        bg.subtract_from(&mut sub);
        assert!((sub[[70, 100]] - (img[[70, 100]] - bg.level_at(100.0, 70.0))).abs() < 1e-9);
    }

    #[test]
    fn masked_and_nan_pixels_are_ignored() {
        let mut img = Array2::from_elem((64, 64), 50.0);
        let mut bad = Array2::from_elem((64, 64), false);
        for i in 0..64 {
            img[[i, 3]] = 1e6;
            bad[[i, 3]] = true;
            img[[i, 9]] = f64::NAN;
        }
        let bg = estimate_background(img.view(), bad.view(), 16, 3, 3.0).unwrap();
        assert!((bg.global_level - 50.0).abs() < 1e-9);
        let all_nan = Array2::from_elem((8, 8), f64::NAN);
        let none = Array2::from_elem((8, 8), false);
        assert!(estimate_background(all_nan.view(), none.view(), 8, 1, 3.0).is_err());
    }

    #[test]
    fn cells_off_the_chip_take_the_sky_beside_them() {
        // A gradient of 2 DN/px along x; the left third is no-data (bad). Its cells must take
        // the level of the nearest good cells, not the image's median.
        let img = Array2::from_shape_fn((128, 192), |(_, x)| 1000.0 + 2.0 * x as f64);
        let bad = Array2::from_shape_fn(img.dim(), |(_, x)| x < 64);
        let bg = estimate_background(img.view(), bad.view(), 32, 1, 3.0).unwrap();
        let first_good = 1000.0 + 2.0 * (64.0 + 15.5);
        assert!(
            (bg.mesh_level[[2, 0]] - first_good).abs() < 1e-6,
            "{}",
            bg.mesh_level
        );
        assert!(
            (bg.mesh_level[[2, 1]] - first_good).abs() < 1e-6,
            "{}",
            bg.mesh_level
        );
        assert!(bg.global_level > first_good);
    }
}
