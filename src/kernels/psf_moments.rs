//! PSF-corrected second moments (technique iii, item 5; after Henry 1998, PASP 110, 186):
//! the target's windowed second moments minus those of its own trailed PSF model, measured
//! with the same window at the same place, in the frame of the trail.
//!
//! For an unresolved binary of flux ratio q = F₂/F₁ and separation d along the unit vector u,
//! the light's second-moment tensor exceeds that of a single source by
//! ΔM = q/(1+q)² · d² · u uᵀ: rank one, with eigenvalue q d²/(1+q)² along the companion's
//! axis and 0 across it. The estimate here is λ₊ − λ₋ of the measured ΔM (an isotropic
//! mismatch of the seeing cancels), with the axis of λ₊. A Gaussian window weights the wings
//! down, so with the paper's window (σ_w = σ of the seeing) the excess is attenuated; with a
//! window much wider than the source it tends to the unweighted value.

use ndarray::{Array2, ArrayView2};

use super::KernelError;
use super::binary_fit::TrailedPsf;
use super::moments::weighted_moments;
use crate::core::angle::wrap_half_pi;
use crate::core::config::MomentParams;

/// The excess of a source's second moments over its PSF model's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MomentExcess {
    /// ΔM along the trail, px².
    pub along_px2: f64,
    /// ΔM across the trail, px².
    pub across_px2: f64,
    /// ΔM off-diagonal (along × across), px².
    pub cross_px2: f64,
    /// λ₊ − λ₋ ≥ 0, px²: the estimate of q d²/(1+q)² (windowed).
    pub excess_px2: f64,
    /// Axis of λ₊ relative to the trail, rad in (−π/2, π/2] (0: along the motion).
    pub axis_rad: f64,
}

/// Measures [`MomentExcess`] of the source at (`x`, `y`) of flux `flux` (DN) in `image`
/// (background-subtracted, DN), against `model` (the trailed PSF, unit flux) placed at the
/// same point, both with a Gaussian window of FWHM `window_fwhm` px started at (`x`, `y`).
/// Bad pixels (`bad`, true = bad) and non-finite ones count as zero in both measurements.
///
/// Errors: the moments of either fail (see [`weighted_moments`]); a stamp that leaves the
/// image.
pub fn moment_excess(
    image: ArrayView2<f64>,
    bad: Option<ArrayView2<bool>>,
    model: &TrailedPsf,
    (x, y, flux): (f64, f64, f64),
    window_fwhm: f64,
    p: &MomentParams,
) -> Result<MomentExcess, KernelError> {
    let sw = window_fwhm / (8.0 * std::f64::consts::LN_2).sqrt();
    let half = (p.extent_sigma * sw + 0.5 * model.trail_px + 2.0).ceil() as isize;
    let (ny, nx) = image.dim();
    let (cx, cy) = (x.round() as isize, y.round() as isize);
    if !(x.is_finite() && y.is_finite())
        || cx - half < 0
        || cy - half < 0
        || cx + half >= nx as isize
        || cy + half >= ny as isize
    {
        return Err(KernelError::ApertureOffImage {
            x,
            y,
            side: (2 * half + 1).max(0) as usize,
        });
    }
    let side = (2 * half + 1) as usize;
    let (x0, y0) = ((cx - half) as usize, (cy - half) as usize);
    let (lx, ly) = (x - x0 as f64, y - y0 as f64);
    // Bad and non-finite pixels count as zero in both, so they bias neither differently.
    let excluded = |j: usize, i: usize| {
        !image[[y0 + j, x0 + i]].is_finite() || bad.is_some_and(|b| b[[y0 + j, x0 + i]])
    };
    let stamp = Array2::from_shape_fn((side, side), |(j, i)| {
        if excluded(j, i) {
            0.0
        } else {
            image[[y0 + j, x0 + i]]
        }
    });
    let rendered = Array2::from_shape_fn((side, side), |(j, i)| {
        if excluded(j, i) {
            0.0
        } else {
            flux * model.value(i as f64 - lx, j as f64 - ly)
        }
    });
    let m_t = weighted_moments(stamp.view(), None, lx, ly, window_fwhm, p)?;
    let m_m = weighted_moments(rendered.view(), None, lx, ly, window_fwhm, p)?;
    let (dxx, dyy, dxy) = (m_t.i11 - m_m.i11, m_t.i22 - m_m.i22, m_t.i12 - m_m.i12);
    Ok(in_trail_frame(dxx, dyy, dxy, model.angle_rad))
}

/// Rotates the image-frame tensor (dxx, dyy, dxy) into the frame of a trail at `angle` and
/// takes its eigen-decomposition.
fn in_trail_frame(dxx: f64, dyy: f64, dxy: f64, angle: f64) -> MomentExcess {
    let (s, c) = angle.sin_cos();
    let along = c * c * dxx + 2.0 * s * c * dxy + s * s * dyy;
    let across = s * s * dxx - 2.0 * s * c * dxy + c * c * dyy;
    let cross = (c * c - s * s) * dxy + s * c * (dyy - dxx);
    let half_diff = 0.5 * (along - across);
    MomentExcess {
        along_px2: along,
        across_px2: across,
        cross_px2: cross,
        excess_px2: 2.0 * half_diff.hypot(cross),
        axis_rad: wrap_half_pi(0.5 * cross.atan2(half_diff)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rank_one_excess_along_an_axis_is_found_in_the_trail_frame() {
        // ΔM = k u uᵀ with u at 0.9 rad in the image; trail at 0.4 rad → axis 0.5 rad.
        let (k, phi) = (1.7, 0.9f64);
        let (c, s) = (phi.cos(), phi.sin());
        let e = in_trail_frame(k * c * c, k * s * s, k * s * c, 0.4);
        assert!((e.excess_px2 - k).abs() < 1e-12, "{e:?}");
        assert!((e.axis_rad - 0.5).abs() < 1e-12, "{e:?}");
        assert!((e.along_px2 + e.across_px2 - k).abs() < 1e-12);
        // An isotropic mismatch adds nothing.
        let iso = in_trail_frame(0.3, 0.3, 0.0, 1.1);
        assert!(iso.excess_px2.abs() < 1e-12, "{iso:?}");
    }
}
