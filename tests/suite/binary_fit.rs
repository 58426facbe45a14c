//! Technique (iii) kernels: the empirical PSF against the PSF that made the stars, and the
//! single-versus-binary fit against known singles and binaries. The images are drawn here with
//! an elliptical Moffat profile integrated over pixels and along the trail by brute-force
//! sub-sampling — not with binast's renderers — so the tests do not share the kernels'
//! assumptions (the ePSF starts from a Gaussian; these stars are not Gaussian).

use binast::core::config::MomentParams;
use binast::kernels::binary_fit::{
    BinaryFit, FitBackground, FitParams, Frame, TrailedPsf, fit_delta_chi2, fit_single_and_binary,
    null_delta_chi2, stamps,
};
use binast::kernels::epsf::{Epsf, EpsfParams, build_epsf};
use binast::kernels::injection::PsfReplicate;
use binast::kernels::moments::weighted_moments;
use binast::kernels::noise::{PixelVariance, item_rng};
use binast::kernels::tail::scaled_chi2_fit;
use binast::kernels::wings::Wing;
use ndarray::Array2;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// An elliptical Moffat PSF: FWHM along the major axis `fwhm`, axis ratio `q`, major axis at
/// `theta`, index `beta`; unit total flux (over the plane).
#[derive(Clone, Copy)]
struct Moffat {
    fwhm: f64,
    beta: f64,
    q: f64,
    theta: f64,
}

impl Moffat {
    fn intensity(&self, dx: f64, dy: f64) -> f64 {
        let alpha = self.fwhm / (2.0 * (2f64.powf(1.0 / self.beta) - 1.0).sqrt());
        let (s, c) = self.theta.sin_cos();
        let u = (dx * c + dy * s) / alpha;
        let v = (-dx * s + dy * c) / (alpha * self.q);
        let norm = (self.beta - 1.0) / (std::f64::consts::PI * alpha * alpha * self.q);
        norm * (1.0 + u * u + v * v).powf(-self.beta)
    }

    /// Flux in pixel (i, j) of a source of unit flux whose trail of length `l` at angle `phi`
    /// is centred on (x0, y0): 6×6 sub-pixels × 12 points along the trail.
    fn pixel(&self, i: usize, j: usize, x0: f64, y0: f64, l: f64, phi: f64) -> f64 {
        const SUB: usize = 6;
        const TRAIL: usize = 12;
        let mut acc = 0.0;
        for t in 0..TRAIL {
            let f = (t as f64 + 0.5) / TRAIL as f64 - 0.5;
            let (cx, cy) = (x0 + f * l * phi.cos(), y0 + f * l * phi.sin());
            for a in 0..SUB {
                for b in 0..SUB {
                    let x = i as f64 - 0.5 + (a as f64 + 0.5) / SUB as f64;
                    let y = j as f64 - 0.5 + (b as f64 + 0.5) / SUB as f64;
                    acc += self.intensity(x - cx, y - cy);
                }
            }
        }
        acc / (SUB * SUB * TRAIL) as f64
    }
}

/// Adds a source of `flux` DN to `img` within `r` px of (x0, y0).
fn add_source(
    img: &mut Array2<f64>,
    psf: &Moffat,
    (x0, y0): (f64, f64),
    flux: f64,
    trail: (f64, f64),
    r: usize,
) {
    let (ny, nx) = img.dim();
    let (cx, cy) = (x0.round() as usize, y0.round() as usize);
    for j in cy.saturating_sub(r)..(cy + r + 1).min(ny) {
        for i in cx.saturating_sub(r)..(cx + r + 1).min(nx) {
            img[[j, i]] += flux * psf.pixel(i, j, x0, y0, trail.0, trail.1);
        }
    }
}

const SKY_VAR: f64 = 2000.0 / 1.3;
const GAIN: f64 = 1.3;

/// Gaussian noise of the variance model (sky + the source's photons).
fn add_noise(img: &mut Array2<f64>, seed: u64, stream: u64) {
    let mut rng = item_rng(seed, stream);
    let n = Normal::new(0.0, 1.0).unwrap();
    for v in img.iter_mut() {
        let var = SKY_VAR + v.max(0.0) / GAIN;
        *v += var.sqrt() * n.sample(&mut rng);
    }
}

/// A 240×240 field of 24 bright stars of `psf` at random sub-pixel positions.
fn star_field(psf: &Moffat, seed: u64) -> (Array2<f64>, Vec<(f64, f64)>) {
    let mut img = Array2::zeros((240, 240));
    let mut rng = item_rng(seed, 0);
    let mut centres = Vec::new();
    for k in 0..24 {
        let (gx, gy) = (k % 6, k / 6);
        let x = 25.0 + gx as f64 * 38.0 + rng.random_range(-0.5..0.5);
        let y = 25.0 + gy as f64 * 50.0 + rng.random_range(-0.5..0.5);
        let flux = rng.random_range(1.5e5..6e5);
        add_source(&mut img, psf, (x, y), flux, (0.0, 0.0), 14);
        centres.push((x, y));
    }
    add_noise(&mut img, seed, 1);
    (img, centres)
}

fn psf() -> Moffat {
    Moffat {
        fwhm: 4.6,
        beta: 3.0,
        q: 0.93,
        theta: 0.6,
    }
}

fn variance<'a>() -> PixelVariance<'a> {
    PixelVariance::Model {
        sky_var: SKY_VAR,
        gain: GAIN,
    }
}

/// The ePSF of the stars at `centres` with default settings and no bad pixels.
fn epsf_of(img: &Array2<f64>, centres: &[(f64, f64)]) -> Epsf {
    epsf_at(img, centres, (120.0, 120.0), &EpsfParams::default())
}

/// The ePSF of the stars at `centres`, for the place `at`, with no bad pixels.
fn epsf_at(img: &Array2<f64>, centres: &[(f64, f64)], at: (f64, f64), p: &EpsfParams) -> Epsf {
    let bad = Array2::from_elem(img.dim(), false);
    build_epsf(
        img.view(),
        &variance(),
        bad.view(),
        centres,
        4.6,
        Some(at),
        p,
    )
    .unwrap()
}

/// ψ as `truth` makes it over the extent of `e`: the pixel-integrated PSF at offset
/// (dx, dy), renormalised to unit sum over the model's (2r + 1)² pixels; and its peak.
fn truth_over_extent(truth: &Moffat, e: &Epsf) -> (impl Fn(f64, f64) -> f64, f64) {
    let truth = *truth;
    let at = move |dx: f64, dy: f64| truth.pixel(40, 40, 40.0 - dx, 40.0 - dy, 0.0, 0.0);
    let r = e.radius_px as i64;
    let within: f64 = (-r..=r)
        .flat_map(|j| (-r..=r).map(move |i| (i as f64, j as f64)))
        .map(|(i, j)| at(i, j))
        .sum();
    (move |dx, dy| at(dx, dy) / within, at(0.0, 0.0) / within)
}

#[test]
fn epsf_reproduces_the_moffat_that_made_the_stars() {
    let truth = psf();
    let (img, centres) = star_field(&truth, 11);
    let e = epsf_of(&img, &centres);
    assert!(e.n_kept() >= 20, "kept {}", e.n_kept());
    // ψ against the true pixel-integrated PSF, renormalised over the model's extent, at
    // offsets on and between pixel centres.
    let r = e.radius_px as i64;
    let (want, peak) = truth_over_extent(&truth, &e);
    let mut worst: f64 = 0.0;
    for &(dx, dy) in &[
        (0.0, 0.0),
        (0.5, 0.0),
        (0.0, -0.5),
        (1.25, 0.75),
        (-2.0, 1.5),
        (3.0, -3.0),
        (5.5, 0.0),
    ] {
        worst = worst.max((e.value(dx, dy) - want(dx, dy)).abs() / peak);
    }
    assert!(
        worst < 0.01,
        "largest ψ error {worst:.4} of the peak (radius {r})"
    );
    // The stated uncertainty is of the size of the errors, not zero and not huge.
    let s0 = e.sigma_at(0.0, 0.0) / peak;
    assert!(
        s0 > 1e-5 && s0 < 0.02,
        "σ_ψ at the centre {s0:.5} of the peak"
    );
}

/// Windowed (I₁₁, I₂₂, I₁₂) of a stamp (row-major, `w` wide), measured at (x, y) in the
/// stamp's frame with the paper's window of the seeing.
fn stamp_moments(v: &[f64], w: usize, (x, y): (f64, f64)) -> [f64; 3] {
    let img = Array2::from_shape_vec((w, w), v.to_vec()).unwrap();
    let m = weighted_moments(img.view(), None, x, y, 4.6, &MomentParams::default()).unwrap();
    [m.i11, m.i22, m.i12]
}

/// z-scores of star `k`'s windowed (I₁₁, I₂₂, I₁₂) in `img` against those of its fit with the
/// ePSF of `stars` (in `model_img`), in units of the moments' noise: a Monte Carlo of the
/// star's own pixel noise on its fitted model.
fn held_out_z(
    img: &Array2<f64>,
    (model_img, stars): (&Array2<f64>, &[(f64, f64)]),
    at: (f64, f64),
    rng: &mut impl Rng,
) -> [f64; 3] {
    let bad = Array2::from_elem(img.dim(), false);
    let e = build_epsf(
        model_img.view(),
        &variance(),
        bad.view(),
        stars,
        4.6,
        Some(at),
        &EpsfParams::default(),
    )
    .unwrap();
    let frame = Frame {
        image: img.view(),
        variance: variance(),
        bad: bad.view(),
    };
    let model = TrailedPsf::new(&e, 0.0, 0.0);
    let params = FitParams::default();
    let fit = fit_single_and_binary(&frame, &model, at, &[], 4.6, &params).unwrap();
    let st = stamps(&frame, &model, &fit, 4.6, &params);
    let c = (fit.single.x - st.x0 as f64, fit.single.y - st.y0 as f64);
    let star = stamp_moments(&st.data, st.width, c);
    let predicted = stamp_moments(&st.single, st.width, c);
    let normal = Normal::new(0.0, 1.0).unwrap();
    let draws: Vec<[f64; 3]> = (0..40)
        .map(|_| {
            let noisy: Vec<f64> = st
                .single
                .iter()
                .zip(&st.sigma)
                .map(|(&m, &s)| m + s * normal.sample(rng))
                .collect();
            stamp_moments(&noisy, st.width, c)
        })
        .collect();
    std::array::from_fn(|q| {
        let mean = draws.iter().map(|d| d[q]).sum::<f64>() / 40.0;
        let sd = (draws.iter().map(|d| (d[q] - mean).powi(2)).sum::<f64>() / 39.0).sqrt();
        (star[q] - predicted[q]) / sd
    })
}

#[test]
fn epsf_predicts_held_out_stars_moments_within_their_noise() {
    // Each of 12 stars left out of the model in turn: the ePSF of the 23 others, fitted to
    // it, gives its windowed second moments within their noise.
    let (img, centres) = star_field(&psf(), 12);
    let mut rng = item_rng(5, 5);
    let mut z = Vec::new();
    for k in (0..24).step_by(2) {
        let others: Vec<(f64, f64)> = (0..24).filter(|&i| i != k).map(|i| centres[i]).collect();
        z.extend(held_out_z(&img, (&img, &others), centres[k], &mut rng));
    }
    let mean_z2 = z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
    println!(
        "held-out stars: mean z² {mean_z2:.2} over {} moments",
        z.len()
    );
    assert!(mean_z2 < 2.0, "mean z² {mean_z2}: {z:?}");
    assert!(z.iter().all(|v| v.abs() < 4.0), "{z:?}");
    // The check can fail: a model from stars 5 % wider misses the same stars' moments.
    let wider = Moffat {
        fwhm: 4.6 * 1.05,
        ..psf()
    };
    let (other_img, other_centres) = star_field(&wider, 13);
    let mut z = Vec::new();
    for k in (0..24).step_by(6) {
        z.extend(held_out_z(
            &img,
            (&other_img, &other_centres),
            centres[k],
            &mut rng,
        ));
    }
    let mean_z2 = z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
    println!(
        "a 5 % wider PSF: mean z² {mean_z2:.2} over {} moments",
        z.len()
    );
    assert!(
        mean_z2 > 4.0,
        "a wrong PSF passed: mean z² {mean_z2}: {z:?}"
    );
}

#[test]
fn epsf_rejects_a_blended_star() {
    let truth = psf();
    let (mut img, centres) = star_field(&truth, 12);
    // A neighbour 3 px from star 5 makes it a blend.
    let (x, y) = centres[5];
    add_source(&mut img, &truth, (x + 3.0, y + 1.0), 2e5, (0.0, 0.0), 14);
    let e = epsf_of(&img, &centres);
    assert!(
        !e.stars[5].kept,
        "the blend stayed in the model: {:?}",
        e.stars[5]
    );
    assert!(e.n_kept() >= 20);
}

/// The ePSF of the star field, trailed along (l, phi).
fn trailed_model(seed: u64, l: f64, phi: f64) -> TrailedPsf {
    let (img, centres) = star_field(&psf(), seed);
    let e = epsf_of(&img, &centres);
    TrailedPsf::new(&e, l, phi)
}

/// A 61×61 stamp holding a trailed single (companion flux 0) or binary, with noise.
fn target(
    primary: (f64, f64),
    flux: f64,
    companion: Option<((f64, f64), f64)>,
    trail: (f64, f64),
    stream: u64,
) -> Array2<f64> {
    let mut img = Array2::zeros((61, 61));
    add_source(&mut img, &psf(), primary, flux, trail, 18);
    if let Some((p, f)) = companion {
        add_source(&mut img, &psf(), p, f, trail, 18);
    }
    add_noise(&mut img, 99, stream);
    img
}

/// Fits a stamp with no bad pixels and the variance model.
fn fit_stamp(img: &Array2<f64>, model: &TrailedPsf, start: (f64, f64)) -> BinaryFit {
    let bad = Array2::from_elem(img.dim(), false);
    let frame = Frame {
        image: img.view(),
        variance: variance(),
        bad: bad.view(),
    };
    fit_single_and_binary(&frame, model, start, &[], 4.6, &FitParams::default()).unwrap()
}

/// The null draws' Δχ² alone (no uncertainties propagated) is the full fit's, bit for bit,
/// for a single and for a binary.
#[test]
fn the_delta_chi2_alone_is_the_full_fits() {
    let (l, phi) = (1.2, 0.3);
    let model = trailed_model(23, l, phi);
    let bad = Array2::from_elem((61, 61), false);
    for (k, companion) in [None, Some(((32.0, 31.5), 6e4))].into_iter().enumerate() {
        let img = target((30.2, 29.7), 1.5e5, companion, (l, phi), 40 + k as u64);
        let frame = Frame {
            image: img.view(),
            variance: variance(),
            bad: bad.view(),
        };
        let p = FitParams::default();
        let full = fit_single_and_binary(&frame, &model, (30.0, 30.0), &[], 4.6, &p).unwrap();
        let alone = fit_delta_chi2(&frame, &model, (30.0, 30.0), &[], 4.6, &p).unwrap();
        assert_eq!(
            alone.to_bits(),
            full.delta_chi2.to_bits(),
            "{alone} against {full:?}"
        );
        assert!(
            k == 0 || full.delta_chi2 > 25.0,
            "the binary is seen: {full:?}"
        );
    }
}

#[test]
fn a_known_binary_is_recovered_within_its_errors() {
    let (l, phi) = (2.0, 0.4);
    let model = trailed_model(21, l, phi);
    let (sep, pa, dm) = (3.0_f64, 1.9_f64, 0.75_f64);
    let (f1, f2) = (3.0e5, 3.0e5 * 10f64.powf(-0.4 * dm));
    let p1 = (30.2, 29.7);
    let p2 = (p1.0 + sep * pa.cos(), p1.1 + sep * pa.sin());
    let img = target(p1, f1, Some((p2, f2)), (l, phi), 1);
    let fit = fit_stamp(&img, &model, (31.0, 30.5));
    assert!(fit.delta_chi2 > 200.0, "Δχ² {}", fit.delta_chi2);
    let z = |got: f64, want: f64, err: f64| (got - want).abs() / err;
    assert!(
        z(fit.separation_px.0, sep, fit.separation_px.1) < 4.0,
        "separation {:?}",
        fit.separation_px
    );
    assert!(
        z(fit.position_angle_rad.0, pa, fit.position_angle_rad.1) < 4.0,
        "angle {:?}",
        fit.position_angle_rad
    );
    assert!(
        z(fit.delta_mag.0, dm, fit.delta_mag.1) < 4.0,
        "Δm {:?}",
        fit.delta_mag
    );
    assert!(
        fit.separation_px.1 < 0.3 && fit.delta_mag.1 < 0.3,
        "errors too loose to mean anything: {fit:?}"
    );
    assert!(
        (fit.primary.x - p1.0).hypot(fit.primary.y - p1.1) < 0.3,
        "primary at {:?}",
        fit.primary
    );
}

#[test]
fn stamps_hold_the_pixels_and_models_the_fit_judged() {
    let (l, phi) = (2.0, 0.4);
    let model = trailed_model(21, l, phi);
    let p1 = (30.2, 29.7);
    let p2 = (p1.0 + 3.0 * 1.9f64.cos(), p1.1 + 3.0 * 1.9f64.sin());
    let img = target(p1, 3e5, Some((p2, 1.5e5)), (l, phi), 7);
    let mut bad = Array2::from_elem(img.dim(), false);
    bad[[28, 33]] = true;
    let frame = Frame {
        image: img.view(),
        variance: variance(),
        bad: bad.view(),
    };
    let params = FitParams::default();
    let start = (30.0, 30.0);
    let fit = fit_single_and_binary(&frame, &model, start, &[], 4.6, &params).unwrap();
    let st = stamps(&frame, &model, &fit, 4.6, &params);
    // Box half-width ⌈2·4.6 + 1⌉ = 11 around the single fit.
    assert_eq!(st.width, 23);
    assert_eq!((st.x0, st.y0), (19, 19));
    let radius = 2.0 * 4.6 + 0.5 * l;
    let (mut chi2_s, mut chi2_b, mut n) = (0.0, 0.0, 0);
    for k in 0..st.width * st.width {
        let (i, j) = (st.x0 + k % st.width, st.y0 + k / st.width);
        if (i, j) == (33, 28) {
            assert!(st.data[k].is_nan() && st.sigma[k].is_nan());
            continue;
        }
        assert_eq!(st.data[k], img[[j, i]]);
        if (i as f64 - start.0).hypot(j as f64 - start.1) <= radius {
            chi2_s += ((st.data[k] - st.single[k]) / st.sigma[k]).powi(2);
            chi2_b += ((st.data[k] - st.binary[k]) / st.sigma[k]).powi(2);
            n += 1;
        }
    }
    // Over the fit's own pixels, the stamps give back the fit's χ² of both models.
    assert_eq!(n, fit.n_pixels);
    assert!(
        (chi2_s / fit.chi2_single - 1.0).abs() < 1e-9,
        "{chi2_s} vs {}",
        fit.chi2_single
    );
    assert!(
        (chi2_b / fit.chi2_binary - 1.0).abs() < 1e-9,
        "{chi2_b} vs {}",
        fit.chi2_binary
    );
}

#[test]
fn singles_give_small_delta_chi2_and_binaries_large() {
    let (l, phi) = (1.5, -0.9);
    let model = trailed_model(31, l, phi);
    let mut singles = Vec::new();
    let mut binaries = Vec::new();
    for k in 0..12u64 {
        let p = (30.0 + 0.37 * k as f64 % 1.0, 30.0 - 0.23 * k as f64 % 1.0);
        let img = target(p, 2e5, None, (l, phi), 100 + k);
        let fit = fit_stamp(&img, &model, p);
        // The single fits to its noise: χ²/n near 1 (PSF model errors included in the variance).
        let red = fit.chi2_single / fit.n_pixels as f64;
        assert!((0.7..1.4).contains(&red), "single χ²/n {red}");
        singles.push(fit.delta_chi2);
        let a = 0.5 * k as f64;
        let c = (p.0 + 2.5 * a.cos(), p.1 + 2.5 * a.sin());
        let img = target(p, 2e5, Some((c, 2e5 * 0.5)), (l, phi), 200 + k);
        let fit = fit_stamp(&img, &model, p);
        binaries.push(fit.delta_chi2);
    }
    singles.sort_by(f64::total_cmp);
    binaries.sort_by(f64::total_cmp);
    // Δχ² of singles: a few units (the search's look-elsewhere effect), never hundreds.
    assert!(singles[11] < 40.0, "singles' Δχ² {singles:?}");
    assert!(
        binaries[0] > 4.0 * singles[11],
        "binaries {binaries:?} vs singles {singles:?}"
    );
}

#[test]
fn a_bright_neighbours_wing_is_background_not_a_companion() {
    // A star 20× brighter than the target, 22 px away (outside the fit box of 2 FWHM + half
    // the trail, 9.9 px, so nothing excludes it), lays a sloped wing across the box.
    let (l, phi) = (1.5, -0.9);
    let model = trailed_model(31, l, phi);
    let bad = Array2::from_elem((61, 61), false);
    let fit = |img: &Array2<f64>, background| {
        let frame = Frame {
            image: img.view(),
            variance: variance(),
            bad: bad.view(),
        };
        let params = FitParams {
            background,
            ..FitParams::default()
        };
        fit_single_and_binary(&frame, &model, (30.0, 30.0), &[], 4.6, &params).unwrap()
    };
    let (mut plane, mut constant) = (Vec::new(), Vec::new());
    for k in 0..8u64 {
        let a = 0.8 * k as f64;
        let mut img = Array2::zeros((61, 61));
        add_source(&mut img, &psf(), (30.0, 30.0), 1e5, (l, phi), 18);
        let star = (30.0 + 22.0 * a.cos(), 30.0 + 22.0 * a.sin());
        add_source(&mut img, &psf(), star, 2e6, (0.0, 0.0), 40);
        add_noise(&mut img, 77, 300 + k);
        let f = fit(&img, FitBackground::Plane);
        // The plane's gradient points at the star.
        let (gx, gy) = (f.single_background.slope_x, f.single_background.slope_y);
        let cos = (gx * a.cos() + gy * a.sin()) / gx.hypot(gy);
        assert!(
            cos > 0.8,
            "gradient ({gx}, {gy}) not towards the star at {a} rad"
        );
        plane.push(f.delta_chi2);
        constant.push(fit(&img, FitBackground::Constant).delta_chi2);
    }
    plane.sort_by(f64::total_cmp);
    constant.sort_by(f64::total_cmp);
    assert!(plane[7] < 40.0, "Δχ² with a plane {plane:?}");
    // Without the slopes the wing passes for a companion.
    assert!(
        constant[4] > 2.0 * plane[4],
        "constant {constant:?} vs plane {plane:?}"
    );
}

#[test]
fn a_moffat_neighbours_reach_comes_from_the_images_own_psf() {
    // A star 40× (4 mag) brighter than the target, 4 FWHM away: its Moffat wing (β 3) is
    // still several σ per pixel inside the fit box where a Gaussian of the seeing has
    // fallen below the noise. Excluding the pixels within the reach the ePSF's own profile
    // gives (`kernels::wings`, to ½ σ) leaves singles with the Δχ² of a clean field;
    // excluding only to where a Gaussian falls to the noise (×1.5, the former rule) does not.
    let (l, phi) = (1.5, -0.9);
    let (field, centres) = star_field(&psf(), 31);
    let epsf = epsf_of(&field, &centres);
    let model = TrailedPsf::new(&epsf, l, phi);
    let wing = Wing::of(&epsf);
    let bad = Array2::from_elem((81, 81), false);
    let sigma = SKY_VAR.sqrt();
    let (mut profile, mut gaussian, mut clean) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..8u64 {
        let a = 0.8 * k as f64;
        let star = (40.0 + 18.4 * a.cos(), 40.0 + 18.4 * a.sin());
        let mut img = Array2::zeros((81, 81));
        add_source(&mut img, &psf(), (40.0, 40.0), 1e5, (l, phi), 18);
        let mut quiet = img.clone();
        add_source(&mut img, &psf(), star, 4e6, (0.0, 0.0), 40);
        add_noise(&mut img, 78, 400 + k);
        add_noise(&mut quiet, 78, 400 + k);
        let (si, sj) = (star.0.round() as usize, star.1.round() as usize);
        let peak = img[[sj, si]];
        let reach = wing.radius_at(0.5 * sigma / peak);
        let former = 0.75 * 4.6 * (peak / sigma).log2().sqrt();
        assert!(
            reach > 1.4 * former,
            "reach {reach} against the Gaussian's {former}"
        );
        let fit = |img: &Array2<f64>, exclude: &[(f64, f64, f64)]| {
            let frame = Frame {
                image: img.view(),
                variance: variance(),
                bad: bad.view(),
            };
            fit_single_and_binary(
                &frame,
                &model,
                (40.0, 40.0),
                exclude,
                4.6,
                &FitParams::default(),
            )
            .unwrap()
            .delta_chi2
        };
        profile.push(fit(&img, &[(star.0, star.1, reach)]));
        gaussian.push(fit(&img, &[(star.0, star.1, former)]));
        clean.push(fit(&quiet, &[]));
    }
    for v in [&mut profile, &mut gaussian, &mut clean] {
        v.sort_by(f64::total_cmp);
    }
    assert!(
        profile[4] < 2.0 * clean[4] + 2.0 && profile[7] < 40.0,
        "profile reach {profile:?}, clean field {clean:?}"
    );
    assert!(
        gaussian[4] > 2.0 * profile[4],
        "Gaussian reach {gaussian:?} against the profile's {profile:?}"
    );
}

/// One-sample Kolmogorov–Smirnov test of `ps` against U(0, 1) at the 5 % level.
fn assert_uniform(mut ps: Vec<f64>) {
    let n = ps.len() as f64;
    let (d, _) = binast::kernels::stats::ks_uniform(&ps).expect("no finite p");
    ps.sort_by(f64::total_cmp);
    assert!(d < 1.36 / n.sqrt(), "KS distance {d:.3} for p = {ps:?}");
}

/// The parametric null is a valid false-alarm probability: for singles drawn with a PSF the
/// model only approximates (Moffat stars, Gaussian-started ePSF), P(p_single < α) stays
/// within binomial noise of α for α = 0.01, 0.05, 0.1 over 200 singles, and a binary at
/// 2.5 px, Δm 0.75 gets p < 10⁻³. It is not uniform over the whole range (too few singles
/// near p = 1; Kolmogorov–Smirnov distance 0.13 at n = 200): the draws add the model's error
/// as white noise of σ_T, while a target meets it as one fixed, smooth pattern, which adds a
/// near-constant share to its Δχ² and narrows the spread. The injected null with bootstrap
/// replicates (`injected_null_gives_uniform_p_single_for_singles`) draws that pattern and is
/// held to uniformity.
#[test]
fn parametric_p_single_is_a_valid_false_alarm_probability() {
    let (l, phi) = (1.2, 0.3);
    let model = trailed_model(41, l, phi);
    let bad = Array2::from_elem((61, 61), false);
    let p_of = |img: &Array2<f64>, start: (f64, f64), seed: u64| {
        let frame = Frame {
            image: img.view(),
            variance: variance(),
            bad: bad.view(),
        };
        let params = FitParams::default();
        let f = fit_single_and_binary(&frame, &model, start, &[], 4.6, &params).unwrap();
        let mut rng = item_rng(7, seed);
        let draws = null_delta_chi2(&frame, &model, &f, &[], 4.6, &params, 24, &mut rng);
        let replicates = binast::core::config::CalibrationConfig::default().replicates;
        scaled_chi2_fit(&draws, f.delta_chi2, replicates, &mut rng)
            .unwrap()
            .p_single
    };
    let n = 200;
    let ps: Vec<f64> = (0..n as u64)
        .map(|k| {
            let p = (30.0 + 0.13 * k as f64 % 1.0, 30.0 + 0.29 * k as f64 % 1.0);
            p_of(&target(p, 1.5e5, None, (l, phi), 300 + k), p, k)
        })
        .collect();
    // Each limit is exceeded with probability ≈ 2–3 % by Binomial(200, α).
    for (alpha, most) in [(0.01, 5), (0.05, 16), (0.1, 28)] {
        let below = ps.iter().filter(|&&p| p < alpha).count();
        assert!(
            below <= most,
            "{below} of {n} singles below {alpha}: {ps:?}"
        );
    }
    let c = (30.0 + 2.5 * 1.1f64.cos(), 30.0 + 2.5 * 1.1f64.sin());
    let pb = p_of(
        &target((30.0, 30.0), 1.5e5, Some((c, 1.5e5 * 0.5)), (l, phi), 999),
        (30.0, 30.0),
        999,
    );
    assert!(pb < 1e-3, "binary p_single {pb}");
}

/// PSF-corrected moments (Henry 1998) against the closed form. For a Gaussian PSF of
/// variance σ², a Gaussian window of σ_w² and a binary of equal components ±a from the
/// centre, each component times the window is a Gaussian whose mean moves to a·f with
/// f = σ_w²/(σ² + σ_w²), so the windowed second moments exceed the single's by (a·f)² along
/// the companion's axis and by nothing across it. The target is point-sampled here, the model
/// is an ePSF made from the same Gaussian's nodes, so only the kernel is under test.
#[test]
fn psf_corrected_moments_give_the_binary_excess_along_its_axis() {
    use binast::core::config::MomentParams;
    use binast::kernels::psf_moments::moment_excess;
    let (fwhm, phi, flux) = (4.6, 0.4, 2e5);
    let s2 = (fwhm / (8.0f64 * std::f64::consts::LN_2).sqrt()).powi(2);
    let (os, r) = (2usize, 14usize);
    let n = 2 * r * os + 1;
    let nodes = binast::kernels::epsf::gaussian_nodes(fwhm, r, os);
    let epsf = Epsf::from_nodes(nodes, Array2::zeros((n, n)), os);
    let model = TrailedPsf::new(&epsf, 0.0, phi);
    let gauss = |img: &mut Array2<f64>, (x, y): (f64, f64), f: f64| {
        for ((j, i), v) in img.indexed_iter_mut() {
            let (dx, dy) = (i as f64 - x, j as f64 - y);
            *v += f / (2.0 * std::f64::consts::PI * s2) * (-(dx * dx + dy * dy) / (2.0 * s2)).exp();
        }
    };
    let window = 3.0 * fwhm;
    let sw2 = (window / (8.0f64 * std::f64::consts::LN_2).sqrt()).powi(2);
    let f = sw2 / (s2 + sw2);
    let c = (60.3, 59.6);
    for (d, psi) in [(0.0, 0.0), (2.0, 1.0), (2.0, -0.3), (3.0, 0.2)] {
        let u = (phi + psi).sin_cos();
        let a = 0.5 * d;
        let mut img = Array2::zeros((121, 121));
        gauss(&mut img, (c.0 - a * u.1, c.1 - a * u.0), 0.5 * flux);
        gauss(&mut img, (c.0 + a * u.1, c.1 + a * u.0), 0.5 * flux);
        let e = moment_excess(
            img.view(),
            None,
            &model,
            (c.0, c.1, flux),
            window,
            &MomentParams::default(),
        )
        .unwrap();
        let want = (a * f).powi(2);
        assert!(
            (e.excess_px2 - want).abs() < 0.01 + 0.02 * want,
            "d {d} ψ {psi}: {e:?} vs {want}"
        );
        if d > 0.0 {
            assert!(
                binast::core::angle::wrap_half_pi(e.axis_rad - psi).abs() < 0.02,
                "d {d} ψ {psi}: {e:?}"
            );
        }
    }
}

/// Second moment Σψ·r² / Σψ of a model over whole-pixel offsets within `r` px.
fn second_moment(value: impl Fn(f64, f64) -> f64, r: i32) -> f64 {
    let (mut s, mut m) = (0.0, 0.0);
    for j in -r..=r {
        for i in -r..=r {
            let v = value(i as f64, j as f64);
            s += v;
            m += v * f64::from(i * i + j * j);
        }
    }
    m / s
}

/// A PSF whose FWHM grows linearly to the east (8 % per 160 px), seen by bright stars east
/// of the target and faint ones west: the plain ePSF is biased towards the east's PSF; with
/// `linear_variation` (a local-linear fit per node) it approaches the target's.
#[test]
fn epsf_under_a_linear_psf_gradient_is_the_psf_at_the_target() {
    let at = (120.0, 120.0);
    let fwhm_at = |x: f64| 4.6 * (1.0 + 0.08 * (x - at.0) / 160.0);
    let mut img = Array2::zeros((240, 320));
    let mut rng = item_rng(5, 0);
    let mut centres = Vec::new();
    for k in 0..28 {
        let (gx, gy) = (k % 7, k / 7);
        let x = 25.0 + gx as f64 * 45.0 + rng.random_range(-0.5..0.5);
        let y = 30.0 + gy as f64 * 60.0 + rng.random_range(-0.5..0.5);
        let flux = if x > at.0 { 6e5 } else { 1e5 } * rng.random_range(0.8..1.2);
        let psf = Moffat {
            fwhm: fwhm_at(x),
            ..psf()
        };
        add_source(&mut img, &psf, (x, y), flux, (0.0, 0.0), 14);
        centres.push((x, y));
    }
    add_noise(&mut img, 5, 1);
    let build = |linear_variation: bool, iterations: usize| {
        let p = EpsfParams {
            linear_variation,
            iterations,
            ..EpsfParams::default()
        };
        epsf_at(&img, &centres, at, &p)
    };
    let truth = Moffat {
        fwhm: fwhm_at(at.0),
        ..psf()
    };
    let want = second_moment(|dx, dy| truth.pixel(0, 0, -dx, -dy, 0.0, 0.0), 10);
    let (plain, local) = (build(false, 8), build(true, 8));
    let got_plain = second_moment(|dx, dy| plain.value(dx, dy), 10);
    let got = second_moment(|dx, dy| local.value(dx, dy), 10);
    let (bias_plain, bias) = (got_plain - want, got - want);
    // The gradient converges more slowly than the mean (it starts at zero): 65 % of the
    // bias is left after 8 iterations, 21 % after 30 (with the sample clip about zero,
    // which slowed the mean instead, 45 % and 24 %).
    let e = build(true, 30);
    let bias_long = second_moment(|dx, dy| e.value(dx, dy), 10) - want;
    assert!(
        bias_plain > 0.3,
        "the test needs a biased plain model: {bias_plain}"
    );
    assert!(
        bias.abs() < 0.75 * bias_plain && bias_long.abs() < 0.3 * bias_plain,
        "local-linear {got} ({bias_long:+.3} after 30 iterations), plain {got_plain}, truth {want}"
    );
}

/// The calibration — the fitted single injected into the stamp's own sky at empty places,
/// each from a replicate of the ePSF — under a PSF that is the same everywhere: with
/// bootstrap replicates and with star replicates (the default) `p_single` of singles is
/// uniform (KS at 5 %) and not anti-conservative below 0.1; either way a binary at 2.5 px,
/// Δm 0.75 gets p < 10⁻³. (Forty singles cannot tell the star replicates' plain-mean noise
/// terms from decision 67's weighted ones — both pass; the survey can, ARCHITECTURE.)
#[test]
fn injected_null_gives_uniform_p_single_for_singles() {
    for replicate in [PsfReplicate::Bootstrap, PsfReplicate::Star] {
        injected_null_for(replicate);
    }
}

fn injected_null_for(replicate: PsfReplicate) {
    use binast::kernels::injection::{SiteScreen, injected_null, injection_sites};
    let (l, phi) = (1.2, 0.3);
    let (img_stars, centres) = star_field(&psf(), 41);
    let epsf = epsf_of(&img_stars, &centres);
    let model = TrailedPsf::new(&epsf, l, phi);
    let n_side = 200;
    let bad = Array2::from_elem((n_side, n_side), false);
    let params = FitParams::default();
    let p_of = |primary: (f64, f64), companion: Option<((f64, f64), f64)>, k: u64| {
        let mut img = Array2::zeros((n_side, n_side));
        add_source(&mut img, &psf(), primary, 1.5e5, (l, phi), 18);
        if let Some((c, f)) = companion {
            add_source(&mut img, &psf(), c, f, (l, phi), 18);
        }
        add_noise(&mut img, 77, 500 + k);
        let frame = Frame {
            image: img.view(),
            variance: variance(),
            bad: bad.view(),
        };
        let f = fit_single_and_binary(&frame, &model, primary, &[], 4.6, &params).unwrap();
        let radius = params.fit_radius_fwhm * 4.6 + 0.5 * l;
        let sites = injection_sites(
            &frame,
            &[],
            &SiteScreen::default(),
            (f.single.x, f.single.y),
            radius,
            1.5,
            24,
        );
        assert_eq!(sites.len(), 24);
        let mut rng = item_rng(8, k);
        let draws = injected_null(
            &frame, &epsf, &model, &f, &sites, GAIN, 4.6, &params, replicate, &mut rng,
        );
        let replicates = binast::core::config::CalibrationConfig::default().replicates;
        scaled_chi2_fit(&draws, f.delta_chi2, replicates, &mut rng)
            .unwrap()
            .p_single
    };
    let n = 40;
    let ps: Vec<f64> = (0..n as u64)
        .map(|k| {
            let p = (100.0 + 0.13 * k as f64 % 1.0, 100.0 + 0.29 * k as f64 % 1.0);
            p_of(p, None, k)
        })
        .collect();
    let low = ps.iter().filter(|&&p| p < 0.1).count();
    // Binomial(40, 0.1): P(≥ 9) = 4 %.
    assert!(
        low <= 8,
        "{replicate:?}: {low} of {n} singles below p 0.1: {ps:?}"
    );
    assert_uniform(ps);
    let c = (100.0 + 2.5 * 1.1f64.cos(), 100.0 + 2.5 * 1.1f64.sin());
    let pb = p_of((100.0, 100.0), Some((c, 1.5e5 * 0.5)), 999);
    assert!(pb < 1e-3, "{replicate:?}: binary p_single {pb}");
}

/// Star replicates carry the PSF's variation across the field and not the stars' noise:
/// under a PSF whose width differs from star to star (4 % rms), the replicates' second
/// moments spread several times wider than bootstrap replicates (the mean's error only) and
/// up to the stars' own spread (less: per node, variation below the noise is shrunk, which
/// in the wings is most of it); under one PSF for all stars, faint ones, they spread as the
/// bootstrap does — the stars' noise is not taken for variation.
#[test]
fn star_replicates_carry_the_psf_variation_not_the_stars_noise() {
    let field = |rms: f64, flux: f64, seed: u64| {
        let mut img = Array2::zeros((240, 240));
        let mut rng = item_rng(seed, 0);
        let n = Normal::new(0.0, 1.0).unwrap();
        let (mut centres, mut truth) = (Vec::new(), Vec::new());
        for k in 0..24 {
            let (gx, gy) = (k % 6, k / 6);
            let x = 25.0 + gx as f64 * 38.0 + rng.random_range(-0.5..0.5);
            let y = 25.0 + gy as f64 * 50.0 + rng.random_range(-0.5..0.5);
            let star = Moffat {
                fwhm: 4.6 * (1.0 + rms * n.sample(&mut rng)),
                ..psf()
            };
            truth.push(second_moment(
                |dx, dy| star.pixel(0, 0, -dx, -dy, 0.0, 0.0),
                10,
            ));
            add_source(&mut img, &star, (x, y), flux, (0.0, 0.0), 14);
            centres.push((x, y));
        }
        add_noise(&mut img, seed, 1);
        (epsf_of(&img, &centres), truth)
    };
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    };
    let spread = |epsf: &Epsf, star: bool| {
        let mut rng = item_rng(24, star as u64);
        let m2: Vec<f64> = (0..200)
            .map(|_| {
                let r = if star {
                    epsf.star_replicate(&mut rng)
                } else {
                    epsf.bootstrap(&mut rng)
                }
                .unwrap();
                second_moment(|dx, dy| r.value(dx, dy), 10)
            })
            .collect();
        sd(&m2)
    };
    let (varying, truth) = field(0.04, 3e5, 23);
    let (s_star, s_boot, s_true) = (spread(&varying, true), spread(&varying, false), sd(&truth));
    assert!(
        s_star > 2.0 * s_boot && s_star > 0.4 * s_true && s_star < 1.3 * s_true,
        "varying PSF: star replicates {s_star:.4} px², bootstrap {s_boot:.4}, stars {s_true:.4}"
    );
    let (same, _) = field(0.0, 3e4, 29);
    let (s_star, s_boot) = (spread(&same, true), spread(&same, false));
    assert!(
        s_star < 2.0 * s_boot,
        "one PSF, faint stars: star replicates {s_star:.4} px², bootstrap {s_boot:.4}"
    );
}

/// Star replicates are the PSF at the target's place, not at a random star's: under a PSF
/// whose FWHM grows linearly to the east (±6 % across the stars), a star's deviation from
/// the mean is mostly the gradient, which the mean of stars around the target cancels.
/// With the target at the stars' centre, the replicates' second moments centre on the
/// target's PSF and spread less than a fifth as wide as the stars' own (deviations taken
/// whole, as before the plane, spread half as wide); with the target far west (the plain
/// model still the stars' mean, biased east of it), they centre nearer the target's PSF
/// than the model does (within 0.22 of the model's bias here; deviations taken whole, 0.95).
#[test]
fn star_replicates_carry_a_linear_variation_to_the_targets_place() {
    let fwhm_at = |x: f64| 4.6 * (1.0 + 0.06 * (x - 120.0) / 95.0);
    let mut img = Array2::zeros((240, 240));
    let mut rng = item_rng(31, 0);
    let (mut centres, mut stars_m2) = (Vec::new(), Vec::new());
    let m2_of = |fwhm: f64| {
        let p = Moffat { fwhm, ..psf() };
        second_moment(|dx, dy| p.pixel(0, 0, -dx, -dy, 0.0, 0.0), 10)
    };
    for k in 0..24 {
        let (gx, gy) = (k % 6, k / 6);
        let x = 25.0 + gx as f64 * 38.0 + rng.random_range(-0.5..0.5);
        let y = 25.0 + gy as f64 * 50.0 + rng.random_range(-0.5..0.5);
        let star = Moffat {
            fwhm: fwhm_at(x),
            ..psf()
        };
        add_source(&mut img, &star, (x, y), 3e5, (0.0, 0.0), 14);
        centres.push((x, y));
        stars_m2.push(m2_of(fwhm_at(x)));
    }
    add_noise(&mut img, 31, 1);
    let replicates = |at: (f64, f64)| {
        let e = epsf_at(&img, &centres, at, &EpsfParams::default());
        let mut rng = item_rng(32, at.0 as u64);
        let m2: Vec<f64> = (0..200)
            .map(|_| {
                let r = e.star_replicate(&mut rng).unwrap();
                second_moment(|dx, dy| r.value(dx, dy), 10)
            })
            .collect();
        (second_moment(|dx, dy| e.value(dx, dy), 10), m2)
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let sd = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    };
    let s_stars = sd(&stars_m2);
    let (_, centred) = replicates((120.0, 100.0));
    let want = m2_of(fwhm_at(120.0));
    assert!(
        sd(&centred) < 0.2 * s_stars && (mean(&centred) - want).abs() < 0.5 * s_stars,
        "centred: replicates {:.4} ± {:.4} px², target {want:.4}, stars' spread {s_stars:.4}",
        mean(&centred),
        sd(&centred)
    );
    let (model, west) = replicates((30.0, 100.0));
    let want = m2_of(fwhm_at(30.0));
    assert!(
        (model - want).abs() > s_stars,
        "the test needs a biased model: {model:.4} against {want:.4}"
    );
    assert!(
        (mean(&west) - want).abs() < 0.5 * (model - want).abs(),
        "west: replicates {:.4}, model {model:.4}, target {want:.4}",
        mean(&west)
    );
}

/// Racing the binary starts (`race_steps`, successive halving) ends at the minimum that
/// converging every start finds for binaries the fit can see, and never below it (a raced
/// fit converges one of the same starts).
#[test]
fn racing_the_starts_ends_where_converging_them_all_does() {
    let (l, phi) = (1.5, 2.2);
    let model = trailed_model(21, l, phi);
    let full = FitParams {
        race_steps: 0,
        ..FitParams::default()
    };
    let raced = FitParams::default();
    assert!(raced.race_steps > 0, "the default races");
    let fit = |img: &Array2<f64>, p: &FitParams| {
        let bad = Array2::from_elem(img.dim(), false);
        let frame = Frame {
            image: img.view(),
            variance: variance(),
            bad: bad.view(),
        };
        fit_single_and_binary(&frame, &model, (30.0, 30.0), &[], 4.6, p).unwrap()
    };
    let mut cases = 0;
    for (k, &(sep, pa, dm)) in [
        (2.0, 0.3, 0.0),
        (2.5, 1.2, 0.5),
        (3.5, 2.6, 1.0),
        (5.0, 4.0, 0.3),
    ]
    .iter()
    .enumerate()
    {
        for stream in 0..3u64 {
            let p1 = (30.3, 29.6);
            let p2 = (p1.0 + sep * f64::cos(pa), p1.1 + sep * f64::sin(pa));
            let f2 = 2e5 * 10f64.powf(-0.4 * dm);
            let img = target(
                p1,
                2e5,
                Some((p2, f2)),
                (l, phi),
                100 + 10 * k as u64 + stream,
            );
            let (a, b) = (fit(&img, &full), fit(&img, &raced));
            assert!(a.delta_chi2 > 50.0, "a visible binary: {a:?}");
            assert!(
                (a.chi2_binary - b.chi2_binary).abs() < 1e-3,
                "sep {sep}, stream {stream}: converged {} raced {}",
                a.chi2_binary,
                b.chi2_binary
            );
            cases += 1;
        }
    }
    for stream in 0..6u64 {
        let img = target((30.3, 29.6), 2e5, None, (l, phi), 200 + stream);
        let (a, b) = (fit(&img, &full), fit(&img, &raced));
        assert!(
            b.chi2_binary >= a.chi2_binary - 1e-9,
            "a raced fit below every converged start: {} < {}",
            b.chi2_binary,
            a.chi2_binary
        );
        cases += 1;
    }
    assert_eq!(cases, 18);
}

/// The build converges in its default iterations at sharp seeing, where the PSF's core is
/// many σ above the sky for the bright stars: at FWHM 3.4 px ψ is within 1 % of the peak
/// of the Moffat that made the stars, and singles fitted with it give the Δχ² of the true
/// PSF. (With the sample clip about zero the build kept dropping the cores that carried
/// the correction: 5.8 % after 4 iterations, 2.2 % after 8, and a mean Δχ² of 186 and 10.8
/// against the true PSF's 4.4.)
#[test]
fn epsf_converges_at_sharp_seeing_in_its_default_iterations() {
    let (fwhm, (l, phi)) = (3.4, (1.2, 0.3));
    let truth = Moffat { fwhm, ..psf() };
    let (img, centres) = star_field(&truth, 11);
    let bad = Array2::from_elem(img.dim(), false);
    let p = EpsfParams::default();
    let e = build_epsf(
        img.view(),
        &variance(),
        bad.view(),
        &centres,
        fwhm,
        Some((120.0, 120.0)),
        &p,
    )
    .unwrap();
    let (want, peak) = truth_over_extent(&truth, &e);
    let mut worst: f64 = 0.0;
    for j in -8..=8 {
        for i in -8..=8 {
            let (dx, dy) = (i as f64 * 0.375, j as f64 * 0.375);
            worst = worst.max((e.value(dx, dy) - want(dx, dy)).abs() / peak);
        }
    }
    assert!(worst < 0.01, "largest ψ error {worst:.4} of the peak");
    // The true PSF as a model: its pixel-integrated values at the nodes, no uncertainty.
    let n = e.values.nrows();
    let c = ((n - 1) / 2) as f64;
    let os = e.oversampling as f64;
    let nodes = Array2::from_shape_fn((n, n), |(j, i)| {
        want((i as f64 - c) / os, (j as f64 - c) / os)
    });
    let exact = Epsf::from_nodes(nodes, Array2::zeros((n, n)), e.oversampling);
    let mean_dchi2 = |psf: &Epsf| {
        let model = TrailedPsf::new(psf, l, phi);
        let bad = Array2::from_elem((61, 61), false);
        let d: f64 = (0..15u64)
            .map(|k| {
                let primary = (30.0 + 0.13 * k as f64 % 1.0, 30.0 + 0.29 * k as f64 % 1.0);
                let mut img = Array2::zeros((61, 61));
                add_source(&mut img, &truth, primary, 1.5e5, (l, phi), 18);
                add_noise(&mut img, 99, 1000 + k);
                let frame = Frame {
                    image: img.view(),
                    variance: variance(),
                    bad: bad.view(),
                };
                fit_delta_chi2(&frame, &model, primary, &[], fwhm, &FitParams::default()).unwrap()
            })
            .sum();
        d / 15.0
    };
    let (got, want) = (mean_dchi2(&e), mean_dchi2(&exact));
    assert!(
        (got - want).abs() < 1.5,
        "mean Δχ² of singles {got:.2} with the ePSF, {want:.2} with the true PSF"
    );
}
