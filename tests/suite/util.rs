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

/// A folder of the shared real-data collection (`shared/data/real/NAME`, found beside the
/// project or beside any of its ancestors; `BINAST_SHARED_DATA` names the `data` folder
/// directly). `None` when it is absent — unless `CI` is set, where the data is always present
/// and its absence must fail the test rather than skip it.
pub fn shared_real_data(name: &str) -> Option<std::path::PathBuf> {
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut roots: Vec<std::path::PathBuf> = std::env::var_os("BINAST_SHARED_DATA")
        .map(std::path::PathBuf::from)
        .into_iter()
        .collect();
    roots.extend(manifest.ancestors().skip(1).map(|a| a.join("shared/data")));
    let found = roots
        .iter()
        .map(|r| r.join("real").join(name))
        .find(|p| p.is_dir());
    if found.is_none() && std::env::var_os("CI").is_some() {
        panic!(
            "shared real data `{name}` not found (looked in {roots:?}); CI is set, so this test may not skip"
        );
    }
    found
}
