//! Kernels against closed forms: windowed moments of an elliptical Gaussian, a trail's
//! variance L²/12, a binary's extra variance q/(1+q)²·d², exact flux.

use binast::core::angle::wrap_half_pi;
use binast::core::config::MomentParams;
use binast::core::units::{fwhm_to_sigma, mag_to_flux_ratio};
use binast::kernels::moments::{unweighted_moments, weighted_moments};
use binast::kernels::psf::{Companion, RenderParams, TrailedSource, render_binary};
use ndarray::Array2;

use crate::util::{close, elliptical_gaussian, rendered, wide_params};

/// Window-convolved covariance of an elliptical Gaussian: (C⁻¹ + σ_w⁻²𝟙)⁻¹ keeps the axes and
/// maps each variance λ to (1/λ + 1/σ_w²)⁻¹.
fn windowed_covariance(a: f64, b: f64, theta: f64, sw: f64) -> (f64, f64, f64) {
    let l1 = 1.0 / (1.0 / (a * a) + 1.0 / (sw * sw));
    let l2 = 1.0 / (1.0 / (b * b) + 1.0 / (sw * sw));
    let (s, c) = theta.sin_cos();
    (
        l1 * c * c + l2 * s * s,
        l1 * s * s + l2 * c * c,
        (l1 - l2) * s * c,
    )
}

#[test]
fn elliptical_gaussian_windowed_moments_match_the_analytic_formula() {
    let fwhm_w = 5.0;
    let sw = fwhm_to_sigma(fwhm_w);
    for &(a, b, theta) in &[
        (2.5, 1.8, 0.4),
        (3.0, 2.9, -1.2),
        (2.2, 1.5, std::f64::consts::FRAC_PI_2),
        (2.0, 2.0, 0.0),
    ] {
        let (x0, y0) = (32.3, 31.6);
        let img = elliptical_gaussian(64, x0, y0, a, b, theta);
        let m = weighted_moments(img.view(), None, x0, y0, fwhm_w, &wide_params()).unwrap();
        let (i11, i22, i12) = windowed_covariance(a, b, theta, sw);
        assert!(close(m.i11, i11, 1e-9) && close(m.i22, i22, 1e-9), "{m:?}");
        assert!((m.i12 - i12).abs() < 1e-9, "{m:?}");
        let l1 = 1.0 / (1.0 / (a * a) + 1.0 / (sw * sw));
        let l2 = 1.0 / (1.0 / (b * b) + 1.0 / (sw * sw));
        let e = (l1 - l2) / (l1 + l2);
        assert!((m.shape.e - e).abs() < 1e-9, "e {} vs {e}", m.shape.e);
        if a != b {
            assert!(
                (wrap_half_pi(m.shape.theta - theta)).abs() < 1e-9,
                "θ {} vs {theta}",
                m.shape.theta
            );
        }
        assert!((m.x - x0).abs() < 1e-9 && (m.y - y0).abs() < 1e-9);
        assert!(m.flags.is_empty(), "{:?}", m.flags);
    }
}

#[test]
fn centroid_iteration_converges_from_an_offset_start() {
    let img = elliptical_gaussian(48, 24.2, 23.7, 2.4, 1.7, 0.7);
    let m = weighted_moments(img.view(), None, 25.0, 23.0, 4.5, &MomentParams::default()).unwrap();
    assert!(
        (m.x - 24.2).abs() < 1e-4 && (m.y - 23.7).abs() < 1e-4,
        "{m:?}"
    );
    assert!(m.iterations >= 2 && m.iterations <= 16);
    assert!(m.flags.is_empty(), "{:?}", m.flags);
}

/// Expected unweighted covariance of a pixel-integrated trailed Gaussian:
/// R·diag(σ² + L²/12, σ²)·Rᵀ + 𝟙/12 (the pixel box adds 1/12 px² on each axis).
fn trail_covariance(sigma: f64, l: f64, phi: f64) -> (f64, f64, f64) {
    let along = sigma * sigma + l * l / 12.0;
    let across = sigma * sigma;
    let (s, c) = phi.sin_cos();
    (
        along * c * c + across * s * s + 1.0 / 12.0,
        along * s * s + across * c * c + 1.0 / 12.0,
        (along - across) * s * c,
    )
}

#[test]
fn trail_variance_is_l_squared_over_12_along_its_axis() {
    for &(sigma, l, phi) in &[
        (1.5, 4.0, 0.0),
        (2.0, 7.5, 0.6),
        (1.2, 2.0, -1.1),
        (2.5, 12.0, 2.8),
    ] {
        let src = TrailedSource {
            x: 40.4,
            y: 39.8,
            flux: 1e4,
            sigma,
            length: l,
            angle: phi,
        };
        let m = unweighted_moments(rendered(80, &src).view());
        let (i11, i22, i12) = trail_covariance(sigma, l, phi);
        assert!((m.flux / 1e4 - 1.0).abs() < 1e-12, "flux {}", m.flux);
        assert!((m.x - 40.4).abs() < 1e-9 && (m.y - 39.8).abs() < 1e-9);
        assert!((m.i11 - i11).abs() < 1e-8, "{} vs {i11}", m.i11);
        assert!((m.i22 - i22).abs() < 1e-8, "{} vs {i22}", m.i22);
        assert!((m.i12 - i12).abs() < 1e-8, "{} vs {i12}", m.i12);
        // The variance along the trail exceeds the one across by exactly L²/12.
        let (s, c) = phi.sin_cos();
        let along = m.i11 * c * c + m.i22 * s * s + 2.0 * m.i12 * s * c;
        let across = m.i11 * s * s + m.i22 * c * c - 2.0 * m.i12 * s * c;
        assert!((along - across - l * l / 12.0).abs() < 1e-8);
    }
}

#[test]
fn binary_adds_q_over_one_plus_q_squared_d_squared_along_its_separation() {
    for &(d, psi, dm) in &[
        (3.0, 0.0, 0.0),
        (2.0, 1.0, 1.0),
        (4.0, -2.2, 3.0),
        (1.5, std::f64::consts::FRAC_PI_2, 2.0),
    ] {
        let src = TrailedSource {
            x: 40.0,
            y: 40.0,
            flux: 5e4,
            sigma: 1.7,
            length: 2.0,
            angle: 0.3,
        };
        let comp = Companion {
            separation: d,
            position_angle: psi,
            contrast_mag: dm,
        };
        let mut bin = Array2::zeros((80, 80));
        render_binary(&mut bin.view_mut(), &src, &comp, &RenderParams::default());
        let single = unweighted_moments(rendered(80, &src).view());
        let m = unweighted_moments(bin.view());
        assert!((m.flux / 5e4 - 1.0).abs() < 1e-12);
        let q = mag_to_flux_ratio(dm);
        let extra = q / (1.0 + q).powi(2) * d * d;
        let (s, c) = (0.3 + psi).sin_cos();
        let proj =
            |a: f64, b: f64, ab: f64, s: f64, c: f64| a * c * c + b * s * s + 2.0 * ab * s * c;
        let along_b = proj(m.i11, m.i22, m.i12, s, c);
        let along_s = proj(single.i11, single.i22, single.i12, s, c);
        let perp_b = proj(m.i11, m.i22, m.i12, c, -s);
        let perp_s = proj(single.i11, single.i22, single.i12, c, -s);
        assert!(
            (along_b - along_s - extra).abs() < 1e-8,
            "Δ {} vs {extra}",
            along_b - along_s
        );
        assert!((perp_b - perp_s).abs() < 1e-8);
        // Photocentre moves by q/(1+q)·d towards the companion.
        let shift = q / (1.0 + q) * d;
        assert!((m.x - 40.0 - shift * c).abs() < 1e-9 && (m.y - 40.0 - shift * s).abs() < 1e-9);
    }
}
