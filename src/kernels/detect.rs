//! Source detection for field stars: local maxima of a background-subtracted image above a
//! threshold, and the isolation test (paper §5: the star model needs isolated point sources;
//! the paper does not give its detection rule, so this is the simplest one that serves).

use ndarray::ArrayView2;

/// A local maximum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Column, px.
    pub x: usize,
    /// Row, px.
    pub y: usize,
    /// Background-subtracted value at the peak.
    pub value: f64,
}

/// Pixels strictly above `threshold` that are the maximum of their 3×3 neighbourhood (ties
/// go to the first pixel in row-major order), unmasked, finite, and at least `border` pixels
/// from every edge. Returned in row-major order.
pub fn local_maxima(
    sub: ArrayView2<f64>,
    bad: ArrayView2<bool>,
    threshold: f64,
    border: usize,
) -> Vec<Peak> {
    let (ny, nx) = sub.dim();
    let b = border.max(1);
    let mut out = Vec::new();
    if ny <= 2 * b || nx <= 2 * b || bad.dim() != sub.dim() {
        return out;
    }
    for y in b..ny - b {
        let (r0, r1, r2) = (sub.row(y - 1), sub.row(y), sub.row(y + 1));
        for x in b..nx - b {
            let v = r1[x];
            if !(v > threshold) || bad[[y, x]] {
                continue;
            }
            // Earlier neighbours (row above, left) must be strictly lower, later ones ≤.
            let earlier = [r0[x - 1], r0[x], r0[x + 1], r1[x - 1]];
            let later = [r1[x + 1], r2[x - 1], r2[x], r2[x + 1]];
            if earlier.iter().all(|&u| u < v) && later.iter().all(|&u| !(u > v)) {
                out.push(Peak { x, y, value: v });
            }
        }
    }
    out
}

/// For each peak, whether no *other* peak brighter than `fraction` × its value lies within
/// `radius` px. `peaks` in any order; O(n log n + n·k) with k the neighbours in a row band.
pub fn isolated(peaks: &[Peak], radius: f64, fraction: f64) -> Vec<bool> {
    let mut order: Vec<usize> = (0..peaks.len()).collect();
    order.sort_by_key(|&i| (peaks[i].y, peaks[i].x));
    let ys: Vec<f64> = order.iter().map(|&i| peaks[i].y as f64).collect();
    let r2 = radius * radius;
    let mut out = vec![true; peaks.len()];
    for (k, &i) in order.iter().enumerate() {
        let p = peaks[i];
        let lo = ys.partition_point(|&y| y < p.y as f64 - radius);
        for (kk, &j) in order.iter().enumerate().skip(lo) {
            if ys[kk] > p.y as f64 + radius {
                break;
            }
            if kk == k {
                continue;
            }
            let q = peaks[j];
            let (dx, dy) = (q.x as f64 - p.x as f64, q.y as f64 - p.y as f64);
            if dx * dx + dy * dy <= r2 && q.value > fraction * p.value {
                out[i] = false;
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn maxima_and_plateaus() {
        let mut img = Array2::<f64>::zeros((20, 20));
        img[[5, 5]] = 10.0;
        img[[5, 6]] = 9.0;
        img[[12, 12]] = 7.0;
        img[[12, 13]] = 7.0; // plateau: one peak only
        img[[1, 1]] = 50.0; // inside the border
        let bad = Array2::from_elem((20, 20), false);
        let p = local_maxima(img.view(), bad.view(), 1.0, 2);
        assert_eq!(p.len(), 2, "{p:?}");
        assert_eq!((p[0].x, p[0].y), (5, 5));
        assert_eq!((p[1].x, p[1].y), (12, 12));
        let mut bad2 = bad.clone();
        bad2[[5, 5]] = true;
        assert_eq!(local_maxima(img.view(), bad2.view(), 1.0, 2).len(), 1);
    }

    #[test]
    fn isolation_respects_radius_and_fraction() {
        let pk = |x, y, value| Peak { x, y, value };
        let peaks = [
            pk(10, 10, 100.0),
            pk(14, 10, 0.5),
            pk(40, 40, 100.0),
            pk(43, 40, 50.0),
        ];
        let iso = isolated(&peaks, 5.0, 0.01);
        assert_eq!(iso, vec![true, false, false, false]);
        let iso = isolated(&peaks, 5.0, 0.6);
        // 0.5 < 0.6·100: the first is isolated; the faint one has a bright neighbour.
        assert_eq!(iso, vec![true, false, true, false]);
    }
}
