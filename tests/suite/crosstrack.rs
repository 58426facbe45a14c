//! Cross-track profiles (paper §5): spline interpolation against scipy, rotation without
//! outside pixels, the star model, and the χ² separation of binaries from singles.

use binast::core::config::CrossTrackParams;
use binast::kernels::KernelError;
use binast::kernels::crosstrack::{
    Profile, StarModel, aperture_side, build_star_model, crosstrack_profile, fit_target,
    profile_centroid,
};
use binast::kernels::noise::NoiseModel;
use binast::kernels::psf::Companion;
use binast::kernels::spline::{interpolate, prefilter};
use binast::kernels::stats::quantile_finite;
use binast::sim::{StampSpec, noisy_stamp};
use ndarray::Array2;

#[test]
fn spline_interpolation_matches_scipy_ndimage() {
    let text = include_str!("../data/spline_golden.json");
    let g: serde_json::Value = serde_json::from_str(text).unwrap();
    let rows: Vec<Vec<f64>> = serde_json::from_value(g["image"].clone()).unwrap();
    let (ny, nx) = (rows.len(), rows[0].len());
    let img = Array2::from_shape_fn((ny, nx), |(i, j)| rows[i][j]);
    let xs: Vec<f64> = serde_json::from_value(g["x"].clone()).unwrap();
    let ys: Vec<f64> = serde_json::from_value(g["y"].clone()).unwrap();
    let want: Vec<f64> = serde_json::from_value(g["values"].clone()).unwrap();
    let coef = prefilter(img.view());
    for k in 0..xs.len() {
        let got = interpolate(&coef.view(), xs[k], ys[k]);
        assert!(
            (got - want[k]).abs() < 1e-12,
            "point {k}: {got} vs scipy {}",
            want[k]
        );
    }
}

/// A noise-free round star (FWHM 5 px, 1000 DN) centred on pixel (20, 20) of a 41-px stamp.
fn round_star() -> Array2<f64> {
    binast::sim::render_stamp(&StampSpec {
        size: 41,
        fwhm_px: 5.0,
        trail_px: 0.0,
        trail_angle: 0.0,
        amplitude_dn: 1000.0,
        offset: (0.0, 0.0),
        companion: None,
    })
}

#[test]
fn pixels_from_outside_the_aperture_never_enter_the_medians() {
    // A uniform image: every row median must be the uniform value at every angle. Filling
    // the rotated-in corners with zeros (scipy's cval) would pull rows near the edges down.
    let img = Array2::from_elem((40, 40), 7.0);
    let p = CrossTrackParams::default();
    for angle in [0.0, 0.3, std::f64::consts::FRAC_PI_4, 1.2, -2.5] {
        let prof = crosstrack_profile(img.view(), 20.0, 20.0, angle, 5.0, &p).unwrap();
        for (k, v) in prof.values.iter().enumerate() {
            assert!((v - 7.0).abs() < 1e-9, "angle {angle} bin {k}: {v}");
        }
    }
    // Every row holds the same number of samples, all interpolated from image data: a round
    // star centred on a pixel gives a profile centred on the aperture at every angle. (Its
    // shape does change with angle — row medians of block-replicated pixels are step-like,
    // paper §5 — which is why stars are rotated to the target's angle before comparison.)
    let star = round_star();
    for angle in [0.0, 0.3, std::f64::consts::FRAC_PI_4, 1.2] {
        let prof = crosstrack_profile(star.view(), 20.0, 20.0, angle, 5.0, &p).unwrap();
        let c = profile_centroid(&prof.values, 25);
        assert!((c - 37.0).abs() < 1e-6, "angle {angle}: centroid {c}");
    }
}

#[test]
fn profile_geometry() {
    let p = CrossTrackParams::default();
    assert_eq!(aperture_side(5.0, 3.0), 15);
    assert_eq!(aperture_side(4.2, 3.0), 13);
    assert_eq!(aperture_side(0.1, 3.0), 3);
    // A noise-free round star: symmetric profile peaking at the centre, 75 bins of 1/5 px.
    let img = round_star();
    let prof = crosstrack_profile(img.view(), 20.0, 20.0, 0.7, 5.0, &p).unwrap();
    assert_eq!(prof.values.len(), 75);
    let n = prof.values.len();
    for k in 0..n {
        let (a, b) = (prof.values[k], prof.values[n - 1 - k]);
        assert!(
            (a - b).abs() < 1e-6 * prof.values[n / 2],
            "bin {k}: {a} vs {b}"
        );
    }
    assert_eq!(prof.offset_px(n / 2), 0.0);
    // Errors, not panics.
    assert!(matches!(
        crosstrack_profile(img.view(), 8.0, 20.0, 0.0, 5.0, &p),
        Err(KernelError::ApertureOffImage { .. })
    ));
    let mut holed = img.clone();
    holed[[30, 10]] = f64::NAN; // outside the aperture, inside its rotation cutout
    assert!(matches!(
        crosstrack_profile(holed.view(), 20.0, 20.0, 0.0, 5.0, &p),
        Err(KernelError::NonFinitePixels { count: 1 })
    ));
}

const PS1: NoiseModel = NoiseModel {
    gain_e_per_dn: 1.3,
    background_dn: 2000.0,
};
const FWHM: f64 = 5.0;
const MOTION: f64 = 0.4;

fn profile_of(spec: &StampSpec, seed: u64, index: u64) -> Profile {
    let img = noisy_stamp(spec, &PS1, seed, index);
    let c = 0.5 * (spec.size as f64 - 1.0);
    let (x, y) = (c + spec.offset.0, c + spec.offset.1);
    crosstrack_profile(img.view(), x, y, MOTION, FWHM, &CrossTrackParams::default()).unwrap()
}

/// Fifteen round field stars, 3 000–20 000 DN, random sub-pixel positions.
fn star_model(seed: u64) -> StarModel {
    let stars: Vec<Profile> = (0..15u64)
        .map(|k| {
            let spec = StampSpec {
                size: 41,
                fwhm_px: FWHM,
                trail_px: 0.0,
                trail_angle: 0.0,
                amplitude_dn: 3000.0 + 1200.0 * k as f64,
                offset: (
                    ((k * 7) % 10) as f64 / 10.0 - 0.45,
                    ((k * 3) % 10) as f64 / 10.0 - 0.45,
                ),
                companion: None,
            };
            profile_of(&spec, seed, k)
        })
        .collect();
    build_star_model(&stars, FWHM, &CrossTrackParams::default()).unwrap()
}

fn target(k: u64, trail_px: f64, companion: Option<Companion>) -> StampSpec {
    StampSpec {
        size: 41,
        fwhm_px: FWHM,
        trail_px,
        trail_angle: MOTION,
        amplitude_dn: 5000.0,
        offset: (
            ((k * 13) % 10) as f64 / 10.0 - 0.45,
            ((k * 7) % 10) as f64 / 10.0 - 0.45,
        ),
        companion,
    }
}

#[test]
fn a_round_star_matches_the_star_model_within_noise() {
    let model = star_model(1);
    assert!(
        model.n_kept() >= 13 && model.n_kept() < 15,
        "kept {}",
        model.n_kept()
    );
    // Further stars of the same image, measured like the target, score like the model stars.
    let mut chi2 = Vec::new();
    for k in 0..40u64 {
        let spec = StampSpec {
            trail_px: 0.0,
            amplitude_dn: 8000.0,
            ..target(k, 0.0, None)
        };
        chi2.push(fit_target(&profile_of(&spec, 2, k), &model).unwrap().chi2);
    }
    let median = quantile_finite(&chi2, 0.5);
    let star_median = quantile_finite(&model.star_chi2, 0.5);
    assert!(
        median < 3.0 * star_median.max(1.0),
        "median χ² {median}, stars' {star_median}"
    );
}

#[test]
fn one_mag_binary_at_one_fwhm_is_far_outside_the_single_distribution() {
    // Single 2-px-trailed targets (PS1 inner belt) vs the same with a 1-mag companion one FWHM
    // away across the track. Numbers printed for the record (cargo test -- --nocapture).
    let model = star_model(3);
    let singles: Vec<f64> = (0..200u64)
        .map(|k| {
            fit_target(&profile_of(&target(k, 2.0, None), 4, k), &model)
                .unwrap()
                .chi2
        })
        .collect();
    let companion = Companion {
        separation: FWHM,
        position_angle: std::f64::consts::FRAC_PI_2,
        contrast_mag: 1.0,
    };
    let binaries: Vec<f64> = (0..50u64)
        .map(|k| {
            fit_target(&profile_of(&target(k, 2.0, Some(companion)), 5, k), &model)
                .unwrap()
                .chi2
        })
        .collect();
    let q50 = quantile_finite(&singles, 0.5);
    let q99 = quantile_finite(&singles, 0.99);
    let b_min = binaries.iter().cloned().fold(f64::INFINITY, f64::min);
    let b_med = quantile_finite(&binaries, 0.5);
    println!(
        "cross-track χ²: singles median {q50:.2}, 99 % {q99:.2}; 1-mag binary at 1 FWHM: \
         min {b_min:.1}, median {b_med:.1}"
    );
    assert!(b_min > 3.0 * q99, "binary min {b_min} vs single q99 {q99}");
}

/// The target's own noise through the profile (issue 12 item 9): the per-bin σ that
/// `profile_noise` propagates from one image's variance matches the spread of the profile
/// over 300 independent noise realisations of the same target.
#[test]
fn profile_noise_matches_the_spread_over_noise_realisations() {
    use binast::kernels::crosstrack::profile_noise;
    use binast::kernels::noise::{PixelVariance, item_rng};
    let spec = target(3, 1.5, None);
    let c = 0.5 * (spec.size as f64 - 1.0);
    let (x, y) = (c + spec.offset.0, c + spec.offset.1);
    let p = CrossTrackParams::default();
    let runs: Vec<Vec<f64>> = (0..300u64)
        .map(|k| profile_of(&spec, 7, k).values)
        .collect();
    let nb = runs[0].len();
    let spread: Vec<f64> = (0..nb)
        .map(|b| {
            let m = runs.iter().map(|r| r[b]).sum::<f64>() / runs.len() as f64;
            (runs.iter().map(|r| (r[b] - m).powi(2)).sum::<f64>() / (runs.len() - 1) as f64).sqrt()
        })
        .collect();
    let img = noisy_stamp(&spec, &PS1, 7, 999);
    let var = PixelVariance::Model {
        sky_var: 2000.0 / 1.3,
        gain: 1.3,
    };
    let mut rng = item_rng(11, 0);
    let sigma = profile_noise(img.view(), &var, (x, y), MOTION, FWHM, &p, 64, &mut rng).unwrap();
    let mut ratios: Vec<f64> = sigma.iter().zip(&spread).map(|(a, b)| a / b).collect();
    let med = quantile_finite(&ratios, 0.5);
    ratios.retain(|r| !(0.6..1.6).contains(r));
    assert!(
        (0.8..1.25).contains(&med) && ratios.len() <= nb / 10,
        "median σ ratio {med:.3}; bins far off: {ratios:?}"
    );
}

/// Issue 12 item 9: for single targets the paper's χ² (σ from the stars' scatter alone)
/// falls with brightness, so its upper band selects faint targets; with the target's own
/// noise in σ the dependence mostly goes. Fitted slope of ln χ² against ln amplitude over
/// 1 000–32 000 DN (six amplitudes × 30 singles); numbers printed for the record (cargo
/// test -- --nocapture). Measured: paper −1.15 (median χ² 24.7 → 0.57), noise-aware −0.21
/// (0.98 → 0.52). What is left is the stars' own noise inside their scatter: for bright
/// targets σ_model, made from fainter stars, overstates what the target's profile can vary
/// by, so χ² falls below 1 (separating the stars' noise from their intrinsic scatter is the
/// next step, see ARCHITECTURE decision 40).
#[test]
fn noise_aware_chi2_of_singles_does_not_depend_on_brightness() {
    use binast::kernels::crosstrack::{profile_noise, reduced_chi2_with_noise};
    use binast::kernels::noise::{PixelVariance, item_rng};
    let model = star_model(6);
    let p = CrossTrackParams::default();
    let var = PixelVariance::Model {
        sky_var: PS1.background_dn / PS1.gain_e_per_dn,
        gain: PS1.gain_e_per_dn,
    };
    let (mut lx, mut lp, mut ln) = (Vec::new(), Vec::new(), Vec::new());
    for (a, amp) in [1000.0, 2000.0, 4000.0, 8000.0, 16000.0, 32000.0]
        .iter()
        .enumerate()
    {
        for k in 0..30u64 {
            let spec = StampSpec {
                amplitude_dn: *amp,
                ..target(k, 1.5, None)
            };
            let index = 100 * a as u64 + k;
            let img = noisy_stamp(&spec, &PS1, 8, index);
            let c = 0.5 * (spec.size as f64 - 1.0);
            let at = (c + spec.offset.0, c + spec.offset.1);
            let prof = crosstrack_profile(img.view(), at.0, at.1, MOTION, FWHM, &p).unwrap();
            let fit = fit_target(&prof, &model).unwrap();
            let mut rng = item_rng(9, index);
            let noise =
                profile_noise(img.view(), &var, at, MOTION, FWHM, &p, 24, &mut rng).unwrap();
            let (chi2_noise, _) =
                reduced_chi2_with_noise(&prof.values, &fit.model, &fit.model_sigma, &noise);
            lx.push(amp.ln());
            lp.push(fit.chi2.ln());
            ln.push(chi2_noise.ln());
        }
    }
    let slope = |y: &[f64]| {
        let n = lx.len() as f64;
        let (mx, my) = (lx.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
        let sxy: f64 = lx.iter().zip(y).map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
        sxy / sxx
    };
    let (paper, noisy) = (slope(&lp), slope(&ln));
    let median = quantile_finite(&ln.iter().map(|v| v.exp()).collect::<Vec<_>>(), 0.5);
    for (a, chunk) in lp.chunks(30).zip(ln.chunks(30)).enumerate() {
        let med = |c: &[f64]| quantile_finite(&c.iter().map(|v| v.exp()).collect::<Vec<_>>(), 0.5);
        println!(
            "  amplitude {:>6.0} DN: median χ² paper {:.2}, noise-aware {:.2}",
            1000.0 * 2f64.powi(a as i32),
            med(chunk.0),
            med(chunk.1)
        );
    }
    println!(
        "ln χ² against ln amplitude, singles: paper slope {paper:.2}, noise-aware {noisy:.2} \
         (median noise-aware χ² {median:.2})"
    );
    assert!(
        paper < -0.8,
        "the paper's χ² should fall with brightness: slope {paper:.2}"
    );
    assert!(
        noisy.abs() < 0.3 && noisy.abs() < 0.25 * paper.abs(),
        "noise-aware χ² depends on brightness: slope {noisy:.2} (paper {paper:.2})"
    );
    assert!(
        (0.3..3.0).contains(&median),
        "noise-aware χ² of singles ≈ 1, got {median:.2}"
    );
}
