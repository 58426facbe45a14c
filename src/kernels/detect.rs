//! Source detection for field stars: local maxima of a background-subtracted image above a
//! threshold, and the isolation test (paper §5: the star model needs isolated point sources;
//! the paper does not give its detection rule, so this is the simplest one that serves).

use ndarray::ArrayView2;

use super::row_slice;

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
/// from every edge. Returned in row-major order. A non-finite neighbour vetoes the pixel when
/// it comes first in row-major order and not after (the comparisons as they fall: earlier
/// neighbours must be strictly lower, later ones not higher).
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
    // Rows as slices (borrowed where the view is contiguous, as every image read from
    // FITS is), scanned in chunks: almost every pixel is below the threshold, and a chunk's
    // test, branch-free, vectorises; only a chunk holding a value above it is looked at
    // pixel by pixel, in order, so the peaks and their order are the definition's.
    const CHUNK: usize = 8;
    for y in b..ny - b {
        let (r0, r1, r2) = (
            row_slice(sub.row(y - 1)),
            row_slice(sub.row(y)),
            row_slice(sub.row(y + 1)),
        );
        let flags = bad.row(y);
        for (c, chunk) in r1[b..nx - b].chunks(CHUNK).enumerate() {
            if !chunk.iter().fold(false, |any, &v| any | (v > threshold)) {
                continue;
            }
            let x0 = b + c * CHUNK;
            for x in x0..x0 + chunk.len() {
                let v = r1[x];
                if !(v > threshold) || flags[x] {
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

/// Where a faint source near a predicted place is found, and how significant it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchedDetection {
    /// PSF-matched signal-to-noise ratio at the best pixel.
    pub snr: f64,
    /// Column of the best pixel, px.
    pub x: usize,
    /// Row of the best pixel, px.
    pub y: usize,
}

/// The PSF-matched signal-to-noise ratio of a point source, maximised over the pixels within
/// `search_px` of (`x`, `y`): at each centre c, with w the circular Gaussian of the seeing
/// `fwhm` over a box of ±1.5 FWHM,
///
/// S/N(c) = Σ w·d / (σ·√Σ w²)   (good pixels of the box only),
///
/// the optimal linear detection statistic for a Gaussian PSF on white noise of σ = `rms`
/// (SExtractor's filtered detection; for a point source of flux F it is F·√Σψ²/σ, ≈ √(π)σ_psf
/// times the peak pixel's S/N). The maximum over the search area is biased upwards by the
/// look-elsewhere effect (≈ 3 for pure noise over one FWHM's radius), so thresholds near 3
/// mean nothing. Photon noise of the source is left out (faint sources are the ones whose
/// detection is in question). `None` when no centre has a good pixel, or for a
/// non-positive `fwhm` or `rms`. `sub` is background-subtracted; pixels are 0-based, x =
/// column.
pub fn matched_snr(
    sub: ArrayView2<f64>,
    bad: ArrayView2<bool>,
    (x, y): (f64, f64),
    fwhm: f64,
    rms: f64,
    search_px: f64,
) -> Option<MatchedDetection> {
    if !(fwhm > 0.0 && rms > 0.0 && x.is_finite() && y.is_finite()) || bad.dim() != sub.dim() {
        return None;
    }
    let (ny, nx) = sub.dim();
    let s2 = (fwhm / (8.0 * std::f64::consts::LN_2).sqrt()).powi(2);
    let h = (1.5 * fwhm).ceil() as isize;
    let r = search_px.max(0.0).ceil() as isize;
    let (x0, y0) = (x.round() as isize, y.round() as isize);
    let mut best: Option<MatchedDetection> = None;
    for cy in y0 - r..=y0 + r {
        for cx in x0 - r..=x0 + r {
            let inside = cx >= 0 && cy >= 0 && (cx as usize) < nx && (cy as usize) < ny;
            if !inside || ((cx as f64 - x).hypot(cy as f64 - y) > search_px) {
                continue;
            }
            let (mut sw, mut sww) = (0.0, 0.0);
            for i in (cy - h).max(0)..=(cy + h).min(ny as isize - 1) {
                for j in (cx - h).max(0)..=(cx + h).min(nx as isize - 1) {
                    let (iu, ju) = (i as usize, j as usize);
                    let d = sub[[iu, ju]];
                    if bad[[iu, ju]] || !d.is_finite() {
                        continue;
                    }
                    let r2 = ((j - cx).pow(2) + (i - cy).pow(2)) as f64;
                    let w = (-0.5 * r2 / s2).exp();
                    sw += w * d;
                    sww += w * w;
                }
            }
            if sww > 0.0 {
                let snr = sw / (rms * sww.sqrt());
                if best.is_none_or(|b| snr > b.snr) {
                    best = Some(MatchedDetection {
                        snr,
                        x: cx as usize,
                        y: cy as usize,
                    });
                }
            }
        }
    }
    best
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

    /// The maxima are those of the definition, pixel by pixel over the 3 × 3 neighbourhood
    /// (ties to the first in row-major order), on noise with plateaus and bad pixels, for a
    /// contiguous image and a strided view of it.
    #[test]
    fn maxima_are_those_of_the_definition_in_contiguous_and_strided_views() {
        let img = Array2::from_shape_fn((60, 90), |(y, x)| ((x * 37 + y * 91) % 17) as f64);
        let bad = Array2::from_shape_fn(img.dim(), |(y, x)| (x * 3 + y * 5) % 29 == 0);
        let by_definition = |im: ArrayView2<f64>, b: ArrayView2<bool>, border: usize| {
            let (ny, nx) = im.dim();
            let mut out = Vec::new();
            for y in border..ny - border {
                for x in border..nx - border {
                    let v = im[[y, x]];
                    let wins = (0..3).all(|a| {
                        (0..3).all(|c| {
                            let u = im[[y + a - 1, x + c - 1]];
                            let earlier = (a, c) < (1, 1);
                            (a, c) == (1, 1) || if earlier { u < v } else { !(u > v) }
                        })
                    });
                    if v > 10.0 && !b[[y, x]] && wins {
                        out.push(Peak { x, y, value: v });
                    }
                }
            }
            out
        };
        // Sparse peaks on a flat floor (most chunks of a row hold nothing above the
        // threshold): at the first and last phase of a chunk and between, in the last
        // column scanned, two side by side, a plateau, on a bad pixel and before a NaN.
        let mut sparse = Array2::<f64>::zeros((40, 83));
        for (k, (y, x)) in [
            (3, 1),
            (3, 2),
            (5, 8),
            (9, 15),
            (12, 16),
            (20, 81),
            (30, 40),
        ]
        .into_iter()
        .enumerate()
        {
            sparse[[y, x]] = 20.0 + k as f64;
        }
        sparse[[25, 30]] = 30.0;
        sparse[[25, 31]] = 30.0;
        sparse[[33, 50]] = 25.0;
        sparse[[33, 51]] = f64::NAN;
        let mut sparse_bad = Array2::from_elem(sparse.dim(), false);
        sparse_bad[[30, 40]] = true;
        let got = local_maxima(sparse.view(), sparse_bad.view(), 10.0, 1);
        assert_eq!(got.len(), 7, "{got:?}");
        assert_eq!(got, by_definition(sparse.view(), sparse_bad.view(), 1));
        for border in [1, 3] {
            let (im, b) = (img.view(), bad.view());
            let got = local_maxima(im, b, 10.0, border);
            assert!(got.len() > 20, "{}", got.len());
            assert_eq!(got, by_definition(im, b, border));
            let (im, b) = (
                img.slice(ndarray::s![.., ..;2]),
                bad.slice(ndarray::s![.., ..;2]),
            );
            assert!(im.row(0).as_slice().is_none(), "not a strided view");
            assert_eq!(
                local_maxima(im, b, 10.0, border),
                by_definition(im, b, border)
            );
        }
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

    #[test]
    fn matched_snr_of_a_gaussian_is_its_closed_form_and_finds_it() {
        // F·√Σψ²/σ with Σψ² = 1/(4πσ_psf²) for a well-sampled Gaussian.
        let (fwhm, flux, rms) = (4.7, 400.0, 5.0);
        let s2 = (fwhm / (8.0f64 * std::f64::consts::LN_2).sqrt()).powi(2);
        let (cx, cy) = (31.0, 28.0);
        let img = ndarray::Array2::from_shape_fn((60, 64), |(i, j)| {
            let r2 = (j as f64 - cx).powi(2) + (i as f64 - cy).powi(2);
            flux / (2.0 * std::f64::consts::PI * s2) * (-0.5 * r2 / s2).exp()
        });
        let bad = ndarray::Array2::from_elem(img.dim(), false);
        let d = matched_snr(img.view(), bad.view(), (29.6, 29.2), fwhm, rms, fwhm).unwrap();
        let want = flux / (4.0 * std::f64::consts::PI * s2).sqrt() / rms;
        assert_eq!((d.x, d.y), (31, 28));
        assert!((d.snr / want - 1.0).abs() < 0.01, "{} vs {want}", d.snr);
        // Its peak pixel is √(π)·σ_psf times less significant.
        let peak = flux / (2.0 * std::f64::consts::PI * s2) / rms;
        assert!((d.snr / peak - (std::f64::consts::PI * s2).sqrt()).abs() < 0.05);
        let all_bad = ndarray::Array2::from_elem(img.dim(), true);
        assert!(matched_snr(img.view(), all_bad.view(), (30.0, 30.0), fwhm, rms, 3.0).is_none());
    }
}
