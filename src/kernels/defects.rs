//! Pixels no measurement may use although no mask says so: constant no-data fill and
//! saturation with its bleed.
//!
//! Real archives fill the parts of a stamp that fall off the detector with one constant
//! (raw 0 under `BZERO = 32768`, 0 in a sky-subtracted coadd, an integer extreme) and leave
//! saturated stars and their bleed trails unmasked when the mask is not given. Both look like
//! data to a background mesh and a detector: a fill read as sky puts the background thousands
//! of DN off, a saturated plateau reads as a star with a flat top.
//!
//! Units are those of the image (DN); pixels are (row, column), 0-based.

use std::collections::HashMap;

use ndarray::{Array2, ArrayView2};

use super::fwhm::row_column_widths;
use super::pixel_maps::count_marked;

pub use crate::core::config::DefectParams;

/// Pixels at or above the saturation `level` (DN, raw image values), the pixels connected to
/// them (8-neighbours) that stay at or above `bleed_fraction × level`, all grown by
/// `saturation_grow_px`. Non-finite pixels are never saturated (they are bad already).
/// Returns the map and the number of pixels in it.
pub fn saturated(image: ArrayView2<f64>, level: f64, p: &DefectParams) -> (Array2<bool>, usize) {
    let (ny, nx) = image.dim();
    let mut map = Array2::from_elem((ny, nx), false);
    if !(level.is_finite() && level > 0.0) {
        return (map, 0);
    }
    let low = p.bleed_fraction.clamp(0.0, 1.0) * level;
    let mut stack: Vec<(usize, usize)> = Vec::new();
    for (i, row) in image.rows().into_iter().enumerate() {
        let row = super::row_slice(row);
        for (c, chunk) in row.chunks(8).enumerate() {
            // Saturation is rare: a branch-free test of eight pixels (it vectorises) first.
            if !chunk.iter().fold(false, |a, &v| a | (v >= level)) {
                continue;
            }
            for (k, &v) in chunk.iter().enumerate() {
                if v >= level {
                    stack.push((i, 8 * c + k));
                }
            }
        }
    }
    for &(i, j) in &stack {
        map[[i, j]] = true;
    }
    let mut marked = stack.clone();
    // Flood fill from the saturated pixels over pixels still above `low`.
    while let Some((i, j)) = stack.pop() {
        for (a, b) in neighbours8(i, j, ny, nx) {
            if !map[[a, b]] && image[[a, b]] >= low {
                map[[a, b]] = true;
                stack.push((a, b));
                marked.push((a, b));
            }
        }
    }
    grow(&mut map, &marked, p.saturation_grow_px);
    let n = count_marked(map.view());
    (map, n)
}

/// Constant no-data fill: a value `v` held by at least `fill_min_pixels` pixels in runs of
/// ≥ `fill_run_px` identical values along rows, where the other values within ±3σ of `v`
/// (σ: 1.4826 × MAD of the good pixels) hold fewer than a tenth as many run pixels, and
/// outside its runs `v` holds under 0.5 % of the good pixels — noise never repeats a value
/// that often, while a quantised sky of σ ≲ 1 DN repeats its level everywhere, and is so
/// told apart. The fill's pixels are its runs and every pixel
/// of the same value 4-connected to them (the region's ragged edge). Pixels already `bad`
/// are ignored. Returns the map, the number of pixels in it and the fill values found.
pub fn constant_fill(
    image: ArrayView2<f64>,
    bad: ArrayView2<bool>,
    p: &DefectParams,
) -> (Array2<bool>, usize, Vec<f64>) {
    let (ny, nx) = image.dim();
    let mut map = Array2::from_elem((ny, nx), false);
    let run_px = p.fill_run_px.max(2);
    let good = |i: usize, j: usize| !bad[[i, j]] && image[[i, j]].is_finite();
    // Run pixels per value (by bit pattern; −0 and +0 are folded together).
    let key = |v: f64| if v == 0.0 { 0u64 } else { v.to_bits() };
    let mut runs: HashMap<u64, usize> = HashMap::new();
    for_each_run(image, bad, run_px, |v, _, _, len| {
        *runs.entry(key(v)).or_default() += len;
    });
    if runs.values().all(|&n| n < p.fill_min_pixels) {
        return (map, 0, Vec::new());
    }
    let sigma = robust_sigma(image, &good);
    let n_good = ndarray::Zip::from(&image)
        .and(&bad)
        .fold(0usize, |n, v, b| n + usize::from(!*b && v.is_finite()));
    let fills: Vec<f64> = runs
        .iter()
        .filter(|&(_, &n)| n >= p.fill_min_pixels)
        .map(|(&k, &n)| (f64::from_bits(k), n))
        .filter(|&(v, n)| {
            let near: usize = runs
                .iter()
                .filter(|&(&k2, _)| k2 != key(v))
                .filter(|&(&k2, _)| (f64::from_bits(k2) - v).abs() <= 3.0 * sigma)
                .map(|(_, &m)| m)
                .sum();
            // Outside its runs a fill value is rare; a quantised sky's level is everywhere.
            let elsewhere = image
                .indexed_iter()
                .filter(|&((i, j), &x)| key(x) == key(v) && good(i, j))
                .count()
                - n;
            10 * near < n && 200 * elsewhere < n_good.saturating_sub(n).max(1)
        })
        .map(|(v, _)| v)
        .collect();
    if fills.is_empty() {
        return (map, 0, fills);
    }
    let is_fill = |v: f64| fills.iter().any(|&f| key(f) == key(v));
    let mut stack = Vec::new();
    for_each_run(image, bad, run_px, |v, i, j0, len| {
        if is_fill(v) {
            for j in j0..j0 + len {
                map[[i, j]] = true;
                stack.push((i, j));
            }
        }
    });
    while let Some((i, j)) = stack.pop() {
        let v = image[[i, j]];
        for (a, b) in neighbours4(i, j, ny, nx) {
            if !map[[a, b]] && good(a, b) && key(image[[a, b]]) == key(v) {
                map[[a, b]] = true;
                stack.push((a, b));
            }
        }
    }
    let n = count_marked(map.view());
    if n == n_good {
        // One value everywhere is a flat image, which the background stage names as such.
        return (Array2::from_elem((ny, nx), false), 0, Vec::new());
    }
    let mut fills = fills;
    fills.sort_by(f64::total_cmp);
    (map, n, fills)
}

/// Cosmic rays and hot pixels: local maxima above `t·rms` whose half-maximum width along the
/// row or the column through them (the paper's FWHM measure, `kernels::fwhm`; the narrower of
/// the two, so a streak along a row counts) is below `min_fwhm` and which stand above the
/// median of their 8 neighbours by more than [`MIN_SHARPNESS`] of their height — sharper
/// than any PSF, even a faint star's with noise — grown over the 8-connected pixels within 10 px whose excess over the median of their
/// 5 × 5 neighbourhood exceeds both 5·rms and a fifth of the seed's excess (so a streak is
/// followed along its length and a star's wing under it is not taken). A detection-level
/// version of L.A.Cosmic's idea (van Dokkum 2001): a cosmic ray is sharper than the PSF.
/// `sub` is background-subtracted; `bad` pixels are never seeds nor grown into. The seed
/// threshold t is 5, or more on large images: [`noise_free_threshold`] of the good pixels, so
/// that Gaussian sky noise gives a seed in fewer than one image of a hundred (a lone 5σ noise
/// pixel is as sharp as a hit, and 0.1–0.3 of them per 640² image were masked, one of them
/// inside a target's aperture). Returns the map and its number of pixels.
pub fn cosmic_rays(
    sub: ArrayView2<f64>,
    bad: ArrayView2<bool>,
    rms: f64,
    min_fwhm: f64,
) -> (Array2<bool>, usize) {
    let n_good = bad.iter().filter(|&&b| !b).count();
    let t = noise_free_threshold(n_good).max(5.0);
    cosmic_rays_above(sub, bad, rms, min_fwhm, t)
}

/// [`cosmic_rays`] with seeds above `t·rms`.
fn cosmic_rays_above(
    sub: ArrayView2<f64>,
    bad: ArrayView2<bool>,
    rms: f64,
    min_fwhm: f64,
    t: f64,
) -> (Array2<bool>, usize) {
    let (ny, nx) = sub.dim();
    let mut map = Array2::from_elem((ny, nx), false);
    if !(rms > 0.0) || bad.dim() != sub.dim() {
        return (map, 0);
    }
    let good = |i: usize, j: usize| !bad[[i, j]] && sub[[i, j]].is_finite();
    let excess = |i: usize, j: usize| {
        let mut v: Vec<f64> = (i.saturating_sub(2)..=(i + 2).min(ny - 1))
            .flat_map(|a| (j.saturating_sub(2)..=(j + 2).min(nx - 1)).map(move |b| (a, b)))
            .filter(|&(a, b)| good(a, b))
            .map(|(a, b)| sub[[a, b]])
            .collect();
        if v.is_empty() {
            return 0.0;
        }
        sub[[i, j]] - upper_median(&mut v)
    };
    let seeds: Vec<(usize, usize)> = super::detect::local_maxima(sub, bad, t * rms, 1)
        .into_iter()
        .filter(|p| {
            thinnest_width(sub, p.y, p.x).is_some_and(|w| w < min_fwhm)
                && sharpness(sub, bad, p.y, p.x) > MIN_SHARPNESS
        })
        .map(|p| (p.y, p.x))
        .collect();
    for (si, sj) in seeds {
        let floor = (5.0 * rms).max(0.2 * excess(si, sj));
        map[[si, sj]] = true;
        let mut stack = vec![(si, sj)];
        while let Some((i, j)) = stack.pop() {
            for (a, b) in neighbours8(i, j, ny, nx) {
                let near = a.abs_diff(si).max(b.abs_diff(sj)) <= 10;
                if near && !map[[a, b]] && good(a, b) && excess(a, b) > floor {
                    map[[a, b]] = true;
                    stack.push((a, b));
                }
            }
        }
    }
    let n = count_marked(map.view());
    (map, n)
}

/// Expected number of pure-noise cosmic-ray seeds per image that [`noise_free_threshold`]
/// allows.
pub const NOISE_SEEDS_PER_IMAGE: f64 = 0.01;

/// The z with P(N(0, 1) > z) = [`NOISE_SEEDS_PER_IMAGE`] / n: above it, n Gaussian noise
/// pixels give a seed with that expectation (upper tail ½·erfc(z/√2), solved by bisection to
/// 10⁻⁶ in z). 0 for n = 0.
pub fn noise_free_threshold(n: usize) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let p = NOISE_SEEDS_PER_IMAGE / n as f64;
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    while hi - lo > 1e-6 {
        let mid = 0.5 * (lo + hi);
        if 0.5 * libm::erfc(mid / std::f64::consts::SQRT_2) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Least sharpness of a cosmic ray: (peak − median of its 8 neighbours) / peak. A PSF of
/// 1.5 px FWHM, the narrowest a sampled image has, gives 0.81 (its neighbours hold 0.29 and
/// 0.085 of the peak); wider ones less, and noise on a faint star's neighbours does not lift
/// it that far, while a hit of one to three pixels, whose other neighbours are sky, gives ≈ 1.
const MIN_SHARPNESS: f64 = 0.8;

/// DAOFIND's sharpness idea with a median: (v − median of the good 8 neighbours) / v.
fn sharpness(sub: ArrayView2<f64>, bad: ArrayView2<bool>, row: usize, col: usize) -> f64 {
    let (ny, nx) = sub.dim();
    let mut v: Vec<f64> = neighbours8(row, col, ny, nx)
        .filter(|&(a, b)| !bad[[a, b]] && sub[[a, b]].is_finite())
        .map(|(a, b)| sub[[a, b]])
        .collect();
    let peak = sub[[row, col]];
    if v.len() < 4 || !(peak > 0.0) {
        return 0.0;
    }
    (peak - upper_median(&mut v)) / peak
}

/// The narrower of the half-maximum widths along the row and the column through (row, col),
/// read within ±16 px (wider than any half maximum a cosmic ray could have).
fn thinnest_width(sub: ArrayView2<f64>, row: usize, col: usize) -> Option<f64> {
    match row_column_widths(sub, row, col, 16)? {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Calls `f(value, row, first column, length)` for every run of ≥ `min_len` identical good
/// (not bad, finite) values along a row.
fn for_each_run(
    image: ArrayView2<f64>,
    bad: ArrayView2<bool>,
    min_len: usize,
    mut f: impl FnMut(f64, usize, usize, usize),
) {
    for (i, (row, brow)) in image.rows().into_iter().zip(bad.rows()).enumerate() {
        // Rows as slices (borrowed where contiguous): the same runs either way.
        let (row, brow) = (super::row_slice(row), super::row_slice(brow));
        runs_in_row(&row, &brow, min_len, |v, j, len| f(v, i, j, len));
    }
}

/// The runs of [`for_each_run`] in one row: `f(value, first column, length)`.
fn runs_in_row(row: &[f64], brow: &[bool], min_len: usize, mut f: impl FnMut(f64, usize, usize)) {
    let nx = row.len().min(brow.len());
    let (row, brow) = (&row[..nx], &brow[..nx]);
    let mut j = 0;
    while j < nx {
        // Noise seldom repeats a value: where no two neighbours in row[j..=j + 8] are
        // equal, every run starting at j..j + 8 has length 1, whatever is bad.
        if min_len > 1 && j + 8 < nx {
            let w = &row[j..=j + 8];
            if !w.windows(2).fold(false, |eq, p| eq | (p[0] == p[1])) {
                j += 8;
                continue;
            }
        }
        let v = row[j];
        if brow[j] || !v.is_finite() {
            j += 1;
            continue;
        }
        let len = row[j + 1..]
            .iter()
            .zip(&brow[j + 1..])
            .take_while(|&(&x, &b)| !b && x == v)
            .count()
            + 1;
        if len >= min_len {
            f(v, j, len);
        }
        j += len;
    }
}

/// The element of rank ⌊n/2⌋ (the upper of the two middles for even n), in O(n); reorders
/// `v`, which must not be empty. Unlike `stats::median_finite` it does not average the two
/// middles: these tests need a value of the sample, and one pass.
fn upper_median(v: &mut [f64]) -> f64 {
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// 1.4826 × MAD (or the scaled mean absolute deviation when the MAD is 0) of (a regular subsample of at most ≈ 40 000) good pixels; 0 when none.
fn robust_sigma(image: ArrayView2<f64>, good: &impl Fn(usize, usize) -> bool) -> f64 {
    let (ny, nx) = image.dim();
    let step = ((ny * nx) / 40_000).max(1);
    let mut v: Vec<f64> = (0..ny * nx)
        .step_by(step)
        .map(|k| (k / nx, k % nx))
        .filter(|&(i, j)| good(i, j))
        .map(|(i, j)| image[[i, j]])
        .collect();
    if v.is_empty() {
        return 0.0;
    }
    let med = upper_median(&mut v);
    let mut d: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
    let mad = upper_median(&mut d);
    if mad > 0.0 {
        1.4826 * mad
    } else {
        // A sky quantised to fewer than two levels per σ has MAD 0; the mean absolute
        // deviation (× √(π/2) for a Gaussian) still sees its spread.
        1.2533 * d.iter().sum::<f64>() / d.len() as f64
    }
}

fn neighbours4(i: usize, j: usize, ny: usize, nx: usize) -> impl Iterator<Item = (usize, usize)> {
    [(-1isize, 0isize), (1, 0), (0, -1), (0, 1)]
        .into_iter()
        .filter_map(move |(di, dj)| offset(i, j, di, dj, ny, nx))
}

fn neighbours8(i: usize, j: usize, ny: usize, nx: usize) -> impl Iterator<Item = (usize, usize)> {
    (-1isize..=1)
        .flat_map(|di| (-1isize..=1).map(move |dj| (di, dj)))
        .filter(|&d| d != (0, 0))
        .filter_map(move |(di, dj)| offset(i, j, di, dj, ny, nx))
}

fn offset(
    i: usize,
    j: usize,
    di: isize,
    dj: isize,
    ny: usize,
    nx: usize,
) -> Option<(usize, usize)> {
    let (a, b) = (i.checked_add_signed(di)?, j.checked_add_signed(dj)?);
    (a < ny && b < nx).then_some((a, b))
}

/// The pixels `marked` grown by `r` pixels (a (2r+1)² square) into `map`; sparse, since
/// saturated regions are a small part of an image.
fn grow(map: &mut Array2<bool>, marked: &[(usize, usize)], r: usize) {
    let (ny, nx) = map.dim();
    for &(i, j) in marked {
        for a in i.saturating_sub(r)..=(i + r).min(ny - 1) {
            for b in j.saturating_sub(r)..=(j + r).min(nx - 1) {
                map[[a, b]] = true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    /// The runs, found pixel by pixel with no shortcut: every maximal stretch of one good
    /// value along a row.
    fn runs_by_definition(
        image: ArrayView2<f64>,
        bad: ArrayView2<bool>,
        min_len: usize,
    ) -> Vec<(u64, usize, usize, usize)> {
        let mut out = Vec::new();
        for i in 0..image.nrows() {
            let mut j = 0;
            while j < image.ncols() {
                let v = image[[i, j]];
                let good = |k: usize| !bad[[i, k]] && image[[i, k]].is_finite();
                if !good(j) {
                    j += 1;
                    continue;
                }
                let mut k = j;
                while k < image.ncols() && good(k) && image[[i, k]] == v {
                    k += 1;
                }
                if k - j >= min_len {
                    out.push((v.to_bits(), i, j, k - j));
                }
                j = k;
            }
        }
        out
    }

    #[test]
    fn runs_are_found_as_by_definition_in_contiguous_and_strided_views() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        // Few distinct values, so runs of every length occur; NaNs and bad pixels break them.
        let img = Array2::from_shape_fn((37, 53), |_| match rng.random_range(0..20) {
            0 => f64::NAN,
            k => (k % 3) as f64,
        });
        let bad = Array2::from_shape_fn((37, 53), |(i, j)| (i * 7 + j * 3) % 11 == 0);
        let found = |im: ArrayView2<f64>, b: ArrayView2<bool>, m| {
            let mut out = Vec::new();
            for_each_run(im, b, m, |v, i, j, len| out.push((v.to_bits(), i, j, len)));
            out
        };
        for m in [1, 2, 3] {
            let (im, b) = (img.view(), bad.view());
            assert_eq!(found(im, b, m), runs_by_definition(im, b, m));
            let (im, b) = (
                img.slice(ndarray::s![.., ..;2]),
                bad.slice(ndarray::s![.., ..;2]),
            );
            assert!(im.row(0).as_slice().is_none(), "not a strided view");
            assert_eq!(found(im, b, m), runs_by_definition(im, b, m));
            let (im, b) = (img.t(), bad.t());
            assert_eq!(found(im, b, m), runs_by_definition(im, b, m));
        }
        assert!(!runs_by_definition(img.view(), bad.view(), 3).is_empty());
        // Mostly distinct values (noise, where rows are skipped eight pixels at a time) with
        // runs of 2 to 6 at random places, some broken by bad pixels or NaNs.
        let img = Array2::from_shape_fn((41, 97), |_| f64::from(rng.random_range(0..1000)));
        let mut img = img;
        for _ in 0..120 {
            let (i, j, len) = (
                rng.random_range(0..41),
                rng.random_range(0..90),
                rng.random_range(2..7),
            );
            let v = img[[i, j]];
            img.slice_mut(ndarray::s![i, j..j + len]).fill(v);
            if rng.random_range(0..4) == 0 {
                img[[i, j + 1]] = f64::NAN;
            }
        }
        let bad = Array2::from_shape_fn(img.dim(), |(i, j)| (i * 5 + j * 7) % 23 == 0);
        for m in [1, 2, 3, 5] {
            let (im, b) = (img.view(), bad.view());
            assert_eq!(found(im, b, m), runs_by_definition(im, b, m), "min_len {m}");
        }
        assert!(runs_by_definition(img.view(), bad.view(), 5).len() > 10);
    }

    #[test]
    fn pure_noise_gives_no_cosmic_ray_and_the_threshold_follows_the_tail() {
        // P(z > 5.612) = 1e-8 (tables: Φ(−5.612) = 1.0e−8), n = 10⁶ at 0.01 per image.
        assert!((noise_free_threshold(1_000_000) - 5.612).abs() < 2e-3);
        assert_eq!(noise_free_threshold(0), 0.0);
        assert!(noise_free_threshold(100) < 5.0);
        // 40 images of 500² Gaussian noise: a 5σ threshold finds ≈ 0.07 noise "hits" per
        // image (2.9 expected in all), the tail threshold (5.37σ) none (0.4 expected).
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let n = Normal::new(0.0, 1.0).unwrap();
        let bad = Array2::from_elem((500, 500), false);
        let (mut at5, mut tail) = (0, 0);
        for _ in 0..40 {
            let img = Array2::from_shape_fn((500, 500), |_| n.sample(&mut rng));
            at5 += cosmic_rays_above(img.view(), bad.view(), 1.0, 1.5, 5.0).1;
            tail += cosmic_rays(img.view(), bad.view(), 1.0, 1.5).1;
        }
        assert!(
            at5 > 0,
            "the test needs noise that a 5σ rule takes for hits"
        );
        assert_eq!(tail, 0);
    }

    fn params() -> DefectParams {
        DefectParams {
            fill_run_px: 8,
            fill_min_pixels: 64,
            bleed_fraction: 0.5,
            saturation_grow_px: 1,
        }
    }

    fn sky(n: usize, level: f64, sigma: f64, integer: bool, seed: u64) -> Array2<f64> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let g = Normal::new(level, sigma).unwrap();
        Array2::from_shape_fn((n, n), |_| {
            let v: f64 = g.sample(&mut rng);
            if integer { v.round() } else { v }
        })
    }

    #[test]
    fn a_constant_edge_is_fill_and_noise_is_not() {
        for (integer, fill) in [(true, 32768.0), (false, 0.0), (true, 0.0)] {
            let mut img = sky(120, 1200.0, 25.0, integer, 3);
            let clean = img.clone();
            // A ragged off-chip region: 20 % of the stamp on the left.
            for i in 0..120 {
                for j in 0..(20 + i % 7) {
                    img[[i, j]] = fill;
                }
            }
            let want = img.iter().filter(|&&v| v == fill).count();
            let bad = Array2::from_elem(img.dim(), false);
            let (map, n, values) = constant_fill(img.view(), bad.view(), &params());
            assert_eq!(values, vec![fill], "integer {integer}");
            assert_eq!(n, want);
            assert!(
                map.indexed_iter()
                    .all(|((i, j), &b)| b == (img[[i, j]] == fill))
            );
            let (_, n0, v0) = constant_fill(clean.view(), bad.view(), &params());
            assert_eq!(
                (n0, v0.len()),
                (0, 0),
                "noise taken as fill (integer {integer})"
            );
        }
    }

    #[test]
    fn a_quantised_low_noise_sky_is_not_fill() {
        // σ = 0.4 DN: runs of 8 equal values are common at the sky level and its neighbours.
        let img = sky(200, 100.0, 0.4, true, 9);
        let bad = Array2::from_elem(img.dim(), false);
        let (_, n, values) = constant_fill(img.view(), bad.view(), &params());
        assert_eq!((n, values), (0, vec![]));
    }

    #[test]
    fn saturation_takes_the_plateau_its_bleed_and_one_pixel_around() {
        let mut img = sky(60, 1000.0, 10.0, false, 4);
        let level = 60000.0;
        // A saturated core 3×3 at (30, 30) with a bleed column fading upwards.
        for i in 29..=31 {
            for j in 29..=31 {
                img[[i, j]] = level;
            }
        }
        for (k, i) in (10..29).rev().enumerate() {
            img[[i, 30]] = level * (1.0 - 0.03 * k as f64);
        }
        let (map, n) = saturated(img.view(), level, &params());
        // The bleed stays above half the level for 17 pixels (1 − 0.03k ≥ 0.5).
        let top = 28 - 16;
        assert!(map[[top, 30]] && map[[top - 1, 30]] && !map[[top - 2, 30]]);
        assert!(map[[32, 32]] && !map[[33, 33]]);
        assert!(map[[30, 28]] && !map[[30, 27]]);
        let want = 5 * 5 + (29 - top) * 3;
        assert_eq!(n, want);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let quiet = Array2::from_shape_fn((30, 30), |_| rng.random_range(0.0..100.0));
        assert_eq!(saturated(quiet.view(), level, &params()).1, 0);
        assert_eq!(saturated(img.view(), f64::NAN, &params()).1, 0);
    }

    #[test]
    fn cosmic_rays_are_sharper_than_the_psf_and_stars_are_not() {
        let n = 80;
        let mut img = sky(n, 0.0, 5.0, false, 11);
        let s2 = (3.7f64 / 2.3548).powi(2);
        let star = (40.0, 40.0);
        for ((i, j), v) in img.indexed_iter_mut() {
            let r2 = (j as f64 - star.0).powi(2) + (i as f64 - star.1).powi(2);
            *v += 3000.0 * (-0.5 * r2 / s2).exp();
        }
        // A hot pixel, a 5-pixel streak, and a hit on the star's wing.
        img[[10, 10]] += 900.0;
        for k in 0..5 {
            img[[60, 20 + k]] += 1200.0;
        }
        img[[40, 45]] += 2500.0;
        let bad = Array2::from_elem(img.dim(), false);
        let (map, count) = cosmic_rays(img.view(), bad.view(), 5.0, 1.5);
        assert!(map[[10, 10]] && (20..25).all(|j| map[[60, j]]) && map[[40, 45]]);
        // Faint stars near the detection threshold (peak 6σ) are never taken for cosmic rays.
        let mut faint = sky(n, 0.0, 5.0, false, 12);
        for k in 0..16 {
            let (cx, cy) = (
                10.0 + 18.0 * (k % 4) as f64 + 0.3 * k as f64 % 1.0,
                10.0 + 18.0 * (k / 4) as f64,
            );
            for ((i, j), v) in faint.indexed_iter_mut() {
                let r2 = (j as f64 - cx).powi(2) + (i as f64 - cy).powi(2);
                *v += 30.0 * (-0.5 * r2 / s2).exp();
            }
        }
        assert_eq!(cosmic_rays(faint.view(), bad.view(), 5.0, 1.5).1, 0);
        // The star itself (its core and wing) is untouched.
        assert!(
            !map[[40, 40]] && !map[[40, 43]] && !map[[38, 40]],
            "{count}"
        );
        assert!(count <= 1 + 5 + 3, "{count} pixels taken");
    }
}
