//! Windowed moments against a slow reference, property tests, and failure flags.

use binast::core::angle::wrap_half_pi;
use binast::core::config::MomentParams;
use binast::core::units::fwhm_to_sigma;
use binast::kernels::moments::{MomentFlags, Moments, weighted_moments};
use binast::kernels::noise::NoiseModel;
use binast::kernels::psf::TrailedSource;
use binast::sim::{StampSpec, noisy_stamp};
use ndarray::{Array2, ArrayView2, ShapeBuilder, s};
use proptest::prelude::*;

use crate::util::{close, rendered, wide_params};

/// Straightforward windowed moments: a full 2-D exp per pixel over the whole stamp, the same
/// iteration rule (design §3), no separability, no truncation.
fn reference(img: ArrayView2<f64>, x0: f64, y0: f64, fwhm: f64) -> (f64, f64, f64, f64, f64) {
    let sig = fwhm_to_sigma(fwhm);
    let sums = |xc: f64, yc: f64| {
        let mut s = [0.0f64; 6];
        for ((i, j), &v) in img.indexed_iter() {
            let (dx, dy) = (j as f64 - xc, i as f64 - yc);
            let w = (-(dx * dx + dy * dy) / (2.0 * sig * sig)).exp() * v;
            s[0] += w;
            s[1] += w * dx;
            s[2] += w * dy;
            s[3] += w * dx * dx;
            s[4] += w * dy * dy;
            s[5] += w * dx * dy;
        }
        s
    };
    let (mut xc, mut yc) = (x0, y0);
    for _ in 0..16 {
        let s = sums(xc, yc);
        let (dx, dy) = (2.0 * s[1] / s[0], 2.0 * s[2] / s[0]);
        xc += dx;
        yc += dy;
        if dx.hypot(dy) < 1e-4 {
            break;
        }
    }
    let s = sums(xc, yc);
    (xc, yc, s[3] / s[0], s[4] / s[0], s[5] / s[0])
}

#[test]
fn fast_moments_equal_the_slow_reference_on_noisy_stamps() {
    let noise = NoiseModel {
        gain_e_per_dn: 1.3,
        background_dn: 2000.0,
    };
    for k in 0..20u64 {
        let spec = StampSpec {
            size: 41,
            fwhm_px: 4.0 + 0.2 * k as f64,
            trail_px: 0.3 * k as f64,
            trail_angle: 0.37 * k as f64,
            amplitude_dn: 3000.0,
            offset: (0.05 * k as f64 - 0.4, 0.3 - 0.03 * k as f64),
            companion: None,
        };
        let img = noisy_stamp(&spec, &noise, 11, k);
        let c = 20.0;
        let fast = weighted_moments(img.view(), None, c, c, spec.fwhm_px, &wide_params()).unwrap();
        let (x, y, i11, i22, i12) = reference(img.view(), c, c, spec.fwhm_px);
        assert!(close(fast.x, x, 1e-10) && close(fast.y, y, 1e-10), "k={k}");
        assert!(close(fast.i11, i11, 1e-9), "k={k}: {} vs {i11}", fast.i11);
        assert!(close(fast.i22, i22, 1e-9), "k={k}");
        assert!(close(fast.i12, i12, 1e-9), "k={k}");
        // The default 4σ box changes the shape by far less than photon noise does.
        let def = weighted_moments(
            img.view(),
            None,
            c,
            c,
            spec.fwhm_px,
            &MomentParams::default(),
        )
        .unwrap();
        assert!((def.shape.e1 - fast.shape.e1).abs() < 2e-3, "k={k}");
        assert!((def.shape.e2 - fast.shape.e2).abs() < 2e-3, "k={k}");
    }
}

fn measure(img: &Array2<f64>, x: f64, y: f64, fwhm: f64) -> Moments {
    weighted_moments(img.view(), None, x, y, fwhm, &MomentParams::default()).unwrap()
}

fn source(x: f64, y: f64, sigma: f64, length: f64, angle: f64) -> TrailedSource {
    TrailedSource {
        x,
        y,
        flux: 1e4,
        sigma,
        length,
        angle,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn translation_invariance(
        sigma in 1.3f64..2.5, length in 0.0f64..5.0, angle in -3.2f64..3.2,
        dx in -4.0f64..4.0, dy in -4.0f64..4.0,
    ) {
        // A wide box: the default 4σ box gains and loses edge pixels (weight e^-8) as the source
        // moves, which alone changes e by up to ~1e-5 for trailed sources.
        let fwhm = 2.3548 * sigma;
        let wide = |img: &Array2<f64>, x: f64, y: f64| {
            weighted_moments(img.view(), None, x, y, fwhm, &wide_params()).unwrap()
        };
        let a = wide(&rendered(48, &source(23.5, 23.5, sigma, length, angle)), 23.5, 23.5);
        let b = wide(
            &rendered(48, &source(23.5 + dx, 23.5 + dy, sigma, length, angle)),
            23.5 + dx, 23.5 + dy,
        );
        prop_assert!((a.shape.e1 - b.shape.e1).abs() < 1e-5, "{a:?} {b:?}");
        prop_assert!((a.shape.e2 - b.shape.e2).abs() < 1e-5);
        prop_assert!((b.x - a.x - dx).abs() < 1e-4 && (b.y - a.y - dy).abs() < 1e-4);
    }

    #[test]
    fn rotating_the_source_by_alpha_rotates_theta_by_alpha(
        sigma in 1.3f64..2.2, length in 2.0f64..6.0, angle in -1.6f64..1.6, alpha in -3.2f64..3.2,
    ) {
        let fwhm = 2.3548 * sigma;
        let a = measure(&rendered(48, &source(24.0, 24.0, sigma, length, angle)), 24.0, 24.0, fwhm);
        let b = measure(&rendered(48, &source(24.0, 24.0, sigma, length, angle + alpha)), 24.0, 24.0, fwhm);
        prop_assert!(wrap_half_pi(b.shape.theta - a.shape.theta - alpha).abs() < 1e-3,
            "θa {} θb {} α {}", a.shape.theta, b.shape.theta, alpha);
        prop_assert!((a.shape.e - b.shape.e).abs() < 1e-4);
    }

    #[test]
    fn mirroring_in_y_flips_theta(
        sigma in 1.3f64..2.5, length in 0.5f64..6.0, angle in -1.6f64..1.6, y0 in 20.0f64..27.0,
    ) {
        let fwhm = 2.3548 * sigma;
        let img = rendered(48, &source(24.0, y0, sigma, length, angle));
        let flipped = img.slice(s![..;-1, ..]).to_owned();
        let a = measure(&img, 24.0, y0, fwhm);
        let b = measure(&flipped, 24.0, 47.0 - y0, fwhm);
        prop_assert!(wrap_half_pi(a.shape.theta + b.shape.theta).abs() < 1e-9);
        prop_assert!((a.shape.e1 - b.shape.e1).abs() < 1e-12 && (a.shape.e2 + b.shape.e2).abs() < 1e-12);
    }

    #[test]
    fn flux_scaling_leaves_shape_unchanged(
        sigma in 1.3f64..2.5, length in 0.0f64..6.0, angle in -3.2f64..3.2, k in 0.01f64..100.0,
    ) {
        let fwhm = 2.3548 * sigma;
        let img = rendered(48, &source(24.2, 23.9, sigma, length, angle));
        let a = measure(&img, 24.0, 24.0, fwhm);
        let b = measure(&(&img * k), 24.0, 24.0, fwhm);
        prop_assert!((a.shape.e1 - b.shape.e1).abs() < 1e-12 && (a.shape.e2 - b.shape.e2).abs() < 1e-12);
        prop_assert!((b.flux_w / a.flux_w / k - 1.0).abs() < 1e-12);
    }
}

#[test]
fn noise_free_single_asteroid_has_zero_residual() {
    for angle in [0.0, 0.4, 1.0, -0.8, 1.5] {
        let img = rendered(41, &source(20.3, 19.8, 2.0, 3.0, angle));
        let m = measure(&img, 20.0, 20.0, 4.7);
        let r = binast::core::angle::residual_angle(m.shape.theta, angle);
        assert!(r.abs() < 1e-3, "angle {angle}: residual {r}");
    }
}

#[test]
fn flags_instead_of_panics() {
    let p = MomentParams::default();
    // Nothing but zeros: no positive flux.
    let zeros = Array2::<f64>::zeros((21, 21));
    let m = weighted_moments(zeros.view(), None, 10.0, 10.0, 4.0, &p).unwrap();
    assert!(m.flags.contains(MomentFlags::NON_POSITIVE_FLUX) && !m.flags.usable());
    assert!(m.shape.e.is_nan());
    // Start far off the stamp.
    let m = weighted_moments(zeros.view(), None, 500.0, -300.0, 4.0, &p).unwrap();
    assert!(m.flags.contains(MomentFlags::WINDOW_OFF_STAMP));
    // Source near the edge: the window is truncated.
    let img = rendered(21, &source(2.0, 10.0, 1.5, 0.0, 0.0));
    let m = weighted_moments(img.view(), None, 2.0, 10.0, 3.5, &p).unwrap();
    assert!(m.flags.contains(MomentFlags::WINDOW_OFF_STAMP) && m.flags.usable());
    // A masked pixel and a NaN pixel inside the window are excluded and flagged.
    let mut img = rendered(31, &source(15.0, 15.0, 1.5, 0.0, 0.0));
    let mut mask = Array2::from_elem((31, 31), false);
    mask[[16, 15]] = true;
    let m = weighted_moments(img.view(), Some(mask.view()), 15.0, 15.0, 3.5, &p).unwrap();
    assert!(m.flags.contains(MomentFlags::MASKED_IN_WINDOW));
    img[[14, 16]] = f64::NAN;
    let m = weighted_moments(img.view(), None, 15.0, 15.0, 3.5, &p).unwrap();
    assert!(m.flags.contains(MomentFlags::MASKED_IN_WINDOW) && m.x.is_finite());
    // A cosmic ray on masked pixels of a centred, point-symmetric source changes nothing:
    // masked pixels take their mirror images' values (SExtractor MASK_TYPE CORRECT).
    let clean = rendered(31, &source(15.0, 15.0, 1.5, 3.0, 0.7));
    let mut hit = clean.clone();
    let mut mask = Array2::from_elem((31, 31), false);
    for (i, j) in [(16, 17), (17, 17), (17, 18), (12, 10)] {
        hit[[i, j]] += 5e3;
        mask[[i, j]] = true;
    }
    let a = weighted_moments(clean.view(), None, 15.0, 15.0, 3.5, &p).unwrap();
    let b = weighted_moments(hit.view(), Some(mask.view()), 15.0, 15.0, 3.5, &p).unwrap();
    assert!(b.flags.contains(MomentFlags::MASKED_IN_WINDOW));
    assert!((a.shape.e - b.shape.e).abs() < 1e-9 && (a.shape.theta - b.shape.theta).abs() < 1e-9);
    assert!(
        (a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9,
        "{a:?} {b:?}"
    );
    // A brighter neighbour pulls the centroid away: flagged as wandering.
    let mut img = rendered(41, &source(14.0, 20.0, 1.5, 0.0, 0.0));
    img = img + rendered(41, &source(20.0, 20.0, 1.5, 0.0, 0.0)) * 50.0;
    let m = weighted_moments(img.view(), None, 14.0, 20.0, 3.5, &p).unwrap();
    assert!(
        m.flags.contains(MomentFlags::CENTROID_WANDERED) && !m.flags.usable(),
        "{m:?}"
    );
    // Errors for bad arguments.
    assert!(weighted_moments(img.view(), None, 1.0, 1.0, 0.0, &p).is_err());
    assert!(weighted_moments(img.view(), None, f64::NAN, 1.0, 3.0, &p).is_err());
    let small = Array2::from_elem((3, 3), false);
    assert!(weighted_moments(img.view(), Some(small.view()), 1.0, 1.0, 3.0, &p).is_err());
}

#[test]
fn any_memory_layout_gives_the_same_moments_bit_for_bit() {
    // A view whose rows are not contiguous (column-major storage) takes the per-element
    // copy, a standard-layout one the row slices: the same numbers, NaN and mask included.
    let p = MomentParams::default();
    let mut img = rendered(31, &source(15.3, 14.6, 1.7, 2.5, 0.6));
    img[[13, 17]] = f64::NAN;
    let mut mask = Array2::from_elem((31, 31), false);
    mask[[16, 14]] = true;
    let mut img_f = Array2::zeros(img.raw_dim().f());
    img_f.assign(&img);
    let mut mask_f = Array2::from_elem(mask.raw_dim().f(), false);
    mask_f.assign(&mask);
    let (img_c, mask_c) = (img_f.view(), mask_f.view());
    assert!(
        img_c.row(0).as_slice().is_none(),
        "the view must be column-major"
    );
    let a = weighted_moments(img.view(), Some(mask.view()), 15.0, 15.0, 3.8, &p).unwrap();
    let b = weighted_moments(img_c, Some(mask_c), 15.0, 15.0, 3.8, &p).unwrap();
    assert!(a.flags.contains(MomentFlags::MASKED_IN_WINDOW));
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    assert_eq!(a.x.to_bits(), b.x.to_bits());
    assert_eq!(a.shape.e.to_bits(), b.shape.e.to_bits());
}
