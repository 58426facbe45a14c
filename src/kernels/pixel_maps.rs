//! Whole-image boolean maps (bad pixels, saturation, fill, cosmic rays): counting and
//! merging them, passes every measured image makes several times over all its pixels.
//!
//! Both work a chunk at a time with 32-bit counters, which the compiler vectorises over the
//! map's bytes; a per-pixel `usize` counter (what `iter().filter().count()` gives) widens
//! each byte to 64 bits and was 2–4× slower on a 1400 × 1400 map. A view that is not
//! contiguous takes the same arithmetic element by element.

use ndarray::{ArrayView2, ArrayViewMut2, Zip};

/// Pixels per chunk: its count fits a `u32` many times over.
const CHUNK: usize = 4096;

/// The number of `true` pixels of `map`.
pub fn count_marked(map: ArrayView2<bool>) -> usize {
    match map.to_slice() {
        Some(s) => s
            .chunks(CHUNK)
            .map(|c| c.iter().map(|&b| u32::from(b)).sum::<u32>() as usize)
            .sum(),
        None => map.iter().filter(|&&b| b).count(),
    }
}

/// Marks `extra`'s pixels in `map` (`map |= extra`); returns how many were not marked
/// already. The maps must have the same shape (panics otherwise, as ndarray's `Zip`).
pub fn merge_marked(mut map: ArrayViewMut2<bool>, extra: ArrayView2<bool>) -> usize {
    assert_eq!(map.dim(), extra.dim(), "maps of different shapes");
    let merge = |m: &mut [bool], x: &[bool]| -> usize {
        // Most chunks of a saturation or fill map hold nothing: one vectorised test skips them.
        if !x.iter().fold(false, |a, &e| a | e) {
            return 0;
        }
        let mut k: u32 = 0;
        for (b, &e) in m.iter_mut().zip(x) {
            k += u32::from(e & !*b);
            *b |= e;
        }
        k as usize
    };
    if let (Some(m), Some(x)) = (map.as_slice_mut(), extra.to_slice()) {
        return m
            .chunks_mut(CHUNK)
            .zip(x.chunks(CHUNK))
            .map(|(m, x)| merge(m, x))
            .sum();
    }
    let mut n = 0;
    Zip::from(&mut map).and(&extra).for_each(|b, &e| {
        n += usize::from(e & !*b);
        *b |= e;
    });
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array2, ShapeBuilder};
    use rand::{Rng, SeedableRng};

    fn random_map(ny: usize, nx: usize, p: f64, seed: u64) -> Array2<bool> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        Array2::from_shape_fn((ny, nx), |_| rng.random::<f64>() < p)
    }

    #[test]
    fn counts_and_merges_as_the_pixel_by_pixel_definition_in_any_layout() {
        // Sparse, dense and empty maps; a size that is not a multiple of the chunk.
        for (k, (p, q)) in [(0.001, 0.002), (0.4, 0.6), (0.0, 0.0), (0.0, 0.01)]
            .into_iter()
            .enumerate()
        {
            let a = random_map(301, 277, p, k as u64);
            let b = random_map(301, 277, q, 100 + k as u64);
            let want_count = a.iter().filter(|&&v| v).count();
            let want_new = a.iter().zip(&b).filter(|&(&x, &y)| y && !x).count();
            let want_map = Array2::from_shape_fn(a.dim(), |ij| a[ij] | b[ij]);
            assert_eq!(count_marked(a.view()), want_count);
            let mut m = a.clone();
            assert_eq!(merge_marked(m.view_mut(), b.view()), want_new);
            assert_eq!(m, want_map);
            // Column-major storage: the element-by-element path, the same answers.
            let mut f = Array2::from_elem(a.raw_dim().f(), false);
            f.assign(&a);
            assert!(f.view().to_slice().is_none());
            assert_eq!(count_marked(f.view()), want_count);
            assert_eq!(merge_marked(f.view_mut(), b.view()), want_new);
            assert_eq!(f, want_map);
        }
    }
}
