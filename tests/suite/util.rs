//! Shared helpers for the integration tests.

use binast::core::config::MomentParams;
use binast::kernels::psf::{RenderParams, TrailedSource, render};
use ndarray::Array2;

/// Pixel-integrated image of one trailed source.
pub fn rendered(n: usize, src: &TrailedSource) -> Array2<f64> {
    let mut img = Array2::zeros((n, n));
    render(&mut img.view_mut(), src, &RenderParams::default());
    img
}

/// Elliptical Gaussian sampled at pixel centres: σ `a` along `theta`, `b` across.
pub fn elliptical_gaussian(n: usize, x0: f64, y0: f64, a: f64, b: f64, theta: f64) -> Array2<f64> {
    let (s, c) = theta.sin_cos();
    Array2::from_shape_fn((n, n), |(i, j)| {
        let (dx, dy) = (j as f64 - x0, i as f64 - y0);
        let u = dx * c + dy * s;
        let v = -dx * s + dy * c;
        (-0.5 * (u * u / (a * a) + v * v / (b * b))).exp()
    })
}

/// Moment parameters with a summation box wide enough that truncation is negligible.
pub fn wide_params() -> MomentParams {
    MomentParams {
        extent_sigma: 12.0,
        ..MomentParams::default()
    }
}

/// |a − b| ≤ tol·max(1, |b|).
pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}
