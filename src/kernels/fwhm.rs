//! Seeing FWHM as the paper measures it (§3.2): "taking the profiles of the field stars,
//! measuring the separation in each profile where pixels have DNs at half of the peak, and
//! determining the median".

use ndarray::ArrayView2;

/// Full width at half maximum of a 1-D, background-subtracted profile around its sample
/// `peak`: walk outwards to the first sample below half the peak value on each side and
/// interpolate the crossing linearly. `None` if the peak is not positive or a side never
/// drops below half (the profile is cut off), or the peak index is out of range.
pub fn half_max_width(values: &[f64], peak: usize) -> Option<f64> {
    let top = *values.get(peak)?;
    if !(top > 0.0) {
        return None;
    }
    let half = 0.5 * top;
    let crossing = |step: isize| -> Option<f64> {
        let mut i = peak as isize;
        loop {
            let j = i + step;
            let vj = *values.get(usize::try_from(j).ok()?)?;
            if !vj.is_finite() {
                return None;
            }
            if vj < half {
                let vi = values[i as usize];
                // Linear interpolation between samples i (≥ half) and j (< half).
                return Some(i as f64 + step as f64 * (vi - half) / (vi - vj));
            }
            i = j;
        }
    };
    Some(crossing(1)? - crossing(-1)?)
}

/// FWHM of a star whose brightest pixel is (`row`, `col`) in a background-subtracted image:
/// the mean of the half-maximum widths of the row and the column through that pixel, px.
/// `None` when either width is undefined.
pub fn star_fwhm(image: ArrayView2<f64>, row: usize, col: usize) -> Option<f64> {
    let (r, c) = row_column_widths(image, row, col, usize::MAX)?;
    Some(0.5 * (r? + c?))
}

/// The half-maximum widths ([`half_max_width`]) of the row and of the column through (`row`,
/// `col`), each read within `half_window` px of it (a width whose crossing lies farther is
/// `None`); `None` when the pixel is outside the image.
pub fn row_column_widths(
    image: ArrayView2<f64>,
    row: usize,
    col: usize,
    half_window: usize,
) -> Option<(Option<f64>, Option<f64>)> {
    let (ny, nx) = image.dim();
    if row >= ny || col >= nx {
        return None;
    }
    let (c0, r0) = (
        col.saturating_sub(half_window),
        row.saturating_sub(half_window),
    );
    let (c1, r1) = (
        col.saturating_add(half_window).saturating_add(1).min(nx),
        row.saturating_add(half_window).saturating_add(1).min(ny),
    );
    let r: Vec<f64> = image.slice(ndarray::s![row, c0..c1]).to_vec();
    let c: Vec<f64> = image.slice(ndarray::s![r0..r1, col]).to_vec();
    Some((half_max_width(&r, col - c0), half_max_width(&c, row - r0)))
}

/// The stellar locus of a set of widths: the width w with the most others within ±`tol`
/// (relative) of it — ties to the narrower, since blends and galaxies are only ever wider —
/// and then the median of those within ±`tol` of w. Among point sources the widths cluster
/// at the seeing; a median would be pulled by a galaxy nucleus or a blend when the stars are
/// few (two stars and a galaxy give the galaxy's width as the median of three). `None` for no
/// finite width. O(n²), for the tens of stars an image has.
pub fn locus_width(widths: &[f64], tol: f64) -> Option<f64> {
    let w: Vec<f64> = widths
        .iter()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let near = |c: f64| w.iter().filter(|&&v| (v / c - 1.0).abs() <= tol).count();
    let centre = w
        .iter()
        .copied()
        .map(|c| (near(c), c))
        .max_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)))?
        .1;
    let mut members: Vec<f64> = w
        .iter()
        .copied()
        .filter(|&v| (v / centre - 1.0).abs() <= tol)
        .collect();
    Some(crate::kernels::stats::median_finite(&mut members))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::units::sigma_to_fwhm;
    use ndarray::Array2;

    #[test]
    fn gaussian_profile_gives_its_fwhm() {
        // Finely sampled Gaussian: linear interpolation is accurate to O(h²).
        let sigma = 20.0;
        let v: Vec<f64> = (0..401)
            .map(|i| (-((i as f64 - 200.0).powi(2)) / (2.0 * sigma * sigma)).exp())
            .collect();
        let w = half_max_width(&v, 200).unwrap();
        assert!((w / sigma_to_fwhm(sigma) - 1.0).abs() < 1e-3, "{w}");
    }

    #[test]
    fn triangle_is_exact_and_bad_profiles_are_none() {
        let v = [0.0, 1.0, 2.0, 3.0, 4.0, 3.0, 2.0, 1.0, 0.0];
        assert_eq!(half_max_width(&v, 4), Some(4.0));
        assert_eq!(
            half_max_width(&[1.0, 2.0, 3.0], 2),
            None,
            "cut off on the right"
        );
        assert_eq!(
            half_max_width(&[0.0, -1.0, 0.0], 1),
            None,
            "no positive peak"
        );
        assert_eq!(half_max_width(&v, 40), None);
    }

    #[test]
    fn star_fwhm_of_a_sampled_round_gaussian() {
        let sigma = 2.0;
        let img = Array2::from_shape_fn((41, 41), |(i, j)| {
            let r2 = (i as f64 - 20.0).powi(2) + (j as f64 - 20.0).powi(2);
            1000.0 * (-r2 / (2.0 * sigma * sigma)).exp()
        });
        let f = star_fwhm(img.view(), 20, 20).unwrap();
        // Coarse sampling (σ = 2 px) with linear interpolation: within 3 %.
        assert!((f / sigma_to_fwhm(sigma) - 1.0).abs() < 0.03, "{f}");
    }

    #[test]
    fn the_locus_ignores_a_galaxy_among_few_stars() {
        assert_eq!(locus_width(&[2.41, 3.9], 0.15), Some(2.41));
        let w = [4.0, 4.1, 3.9, 4.05, 6.5, 7.0, 1.1];
        assert!((locus_width(&w, 0.15).unwrap() - 4.025).abs() < 1e-9);
        assert_eq!(locus_width(&[f64::NAN], 0.15), None);
        assert_eq!(locus_width(&[], 0.15), None);
    }
}
