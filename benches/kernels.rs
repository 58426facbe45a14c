//! Kernel benchmarks (criterion): windowed moments of a 31×31 stamp with centroid iteration,
//! a cross-track profile of a 75×75 upscaled aperture, the star model + χ², trailed-PSF
//! rendering, photon noise, one Monte Carlo baseline iteration, and technique (iii)'s trailed
//! template and single-versus-binary fit (the fit once per target and 24 times per image for
//! its null), and the sky background of a whole 1400×1400 warp.
//! `benches/reference/compare.py` runs the numpy/scipy/sep reference on the same inputs and
//! prints both side by side with their ratio.

use binast::core::config::{CrossTrackParams, MomentParams};
use binast::kernels::background::estimate_background;
use binast::kernels::binary_fit::{FitParams, Frame, TrailedPsf, fit_single_and_binary};
use binast::kernels::crosstrack::{build_star_model, crosstrack_profile, fit_target};
use binast::kernels::epsf::{Epsf, gaussian_nodes};
use binast::kernels::moments::weighted_moments;
use binast::kernels::noise::{NoiseModel, PixelVariance, Sky, add_poisson_noise, item_rng};
use binast::kernels::psf::{RenderParams, render};
use binast::sim::baseline::{BaselineSpec, draw_single};
use binast::sim::{StampSpec, noisy_stamp};
use criterion::{Criterion, criterion_main};
use ndarray::Array2;
use rand::Rng;
use rand_distr::{Distribution, Normal};
use std::hint::black_box;

const PS1: NoiseModel = NoiseModel {
    gain_e_per_dn: 1.3,
    background_dn: 2000.0,
};

fn spec(size: usize) -> StampSpec {
    StampSpec {
        size,
        fwhm_px: 5.0,
        trail_px: 2.0,
        trail_angle: 0.4,
        amplitude_dn: 5000.0,
        offset: (0.3, -0.2),
        companion: None,
    }
}

fn bench(c: &mut Criterion) {
    let img = noisy_stamp(&spec(31), &PS1, 1, 0);
    let mp = MomentParams::default();
    c.bench_function("moments_31x31", |b| {
        b.iter(|| weighted_moments(black_box(img.view()), None, 15.0, 15.0, 5.0, &mp).unwrap())
    });

    let big = noisy_stamp(&spec(41), &PS1, 1, 1);
    let cp = CrossTrackParams::default();
    c.bench_function("crosstrack_profile_75x75", |b| {
        b.iter(|| crosstrack_profile(black_box(big.view()), 20.3, 19.8, 0.4, 5.0, &cp).unwrap())
    });

    let stars: Vec<_> = (0..15)
        .map(|k| {
            let s = StampSpec {
                trail_px: 0.0,
                ..spec(41)
            };
            let im = noisy_stamp(&s, &PS1, 2, k);
            crosstrack_profile(im.view(), 20.3, 19.8, 0.4, 5.0, &cp).unwrap()
        })
        .collect();
    let target = crosstrack_profile(big.view(), 20.3, 19.8, 0.4, 5.0, &cp).unwrap();
    c.bench_function("star_model_15_and_chi2", |b| {
        b.iter(|| {
            let m = build_star_model(black_box(&stars), 5.0, &cp).unwrap();
            fit_target(&target, &m).unwrap()
        })
    });

    let clean = binast::sim::render_stamp(&spec(23));
    let mut noisy = clean.clone();
    let mut rng = item_rng(1, 2);
    c.bench_function("noise_23x23", |b| {
        b.iter(|| {
            noisy.assign(&clean);
            add_poisson_noise(&mut noisy.view_mut(), &PS1, Sky::Subtract, &mut rng);
        })
    });

    let bspec = BaselineSpec {
        amplitudes_dn: vec![5000.0],
        fwhms_px: vec![5.0],
        ..BaselineSpec::paper(binast::core::Survey::ps1())
    };
    let mut scratch = Array2::zeros((0, 0));
    let mut i = 0u64;
    c.bench_function("baseline_iteration_fwhm5", |b| {
        b.iter(|| {
            i += 1;
            draw_single(&bspec, 0, i, 5000.0, 5.0, &mut scratch)
        })
    });

    // Technique (iii): a Gaussian ePSF of the seeing (2.5 FWHM, 2 nodes per px), its template
    // along a 2-px trail, and the fit of a single target at S/N ≈ 300 in a 61×61 stamp.
    let (os, r) = (2usize, 13usize);
    let n = 2 * r * os + 1;
    let nodes = gaussian_nodes(5.0, r, os);
    let epsf = Epsf::from_nodes(nodes, Array2::from_elem((n, n), 1e-5), os);
    c.bench_function("trailed_template_fwhm5", |b| {
        b.iter(|| TrailedPsf::new(black_box(&epsf), 2.0, 0.4))
    });
    let model = TrailedPsf::new(&epsf, 2.0, 0.4);
    let stamp = noisy_stamp(&spec(61), &PS1, 3, 0);
    let bad = Array2::from_elem((61, 61), false);
    let frame = Frame {
        image: stamp.view(),
        variance: PixelVariance::Model {
            sky_var: PS1.background_dn / PS1.gain_e_per_dn,
            gain: PS1.gain_e_per_dn,
        },
        bad: bad.view(),
    };
    let fp = FitParams::default();
    c.bench_function("binary_fit_fwhm5", |b| {
        b.iter(|| {
            fit_single_and_binary(black_box(&frame), &model, (30.3, 29.8), &[], 5.0, &fp).unwrap()
        })
    });

    let (sky, bad) = warp_sky(1400, 300);
    c.bench_function("background_1400x1400", |b| {
        b.iter(|| estimate_background(black_box(sky.view()), bad.view(), 64, 3, 3.0).unwrap())
    });

    let src = spec(31).source();
    let rp = RenderParams::default();
    let mut out = Array2::zeros((31, 31));
    c.bench_function("render_trailed_31x31", |b| {
        b.iter(|| {
            out.fill(0.0);
            render(&mut out.view_mut(), black_box(&src), &rp);
        })
    });
}

/// A PS1-like warp's sky for the background bench: 2000 DN with a 2 % gradient, Gaussian
/// noise of its photons (gain 1.3 e⁻/DN), `n_stars` Gaussian stars of FWHM 5 px and 10²–10⁵
/// DN peak, values rounded to f32 as a warp stores them; no bad pixels.
fn warp_sky(size: usize, n_stars: u64) -> (Array2<f64>, Array2<bool>) {
    let mut rng = item_rng(17, 0);
    let noise = Normal::new(0.0, (PS1.background_dn / PS1.gain_e_per_dn).sqrt()).unwrap();
    let mut sky = Array2::from_shape_fn((size, size), |(y, x)| {
        PS1.background_dn * (1.0 + 0.02 * (x + y) as f64 / (2 * size) as f64)
    });
    sky.mapv_inplace(|v| v + noise.sample(&mut rng));
    let s2 = (5.0f64 / 2.3548).powi(2);
    for k in 0..n_stars {
        let mut r = item_rng(18, k);
        let (x0, y0) = (
            r.random::<f64>() * size as f64,
            r.random::<f64>() * size as f64,
        );
        let peak = 10f64.powf(2.0 + 3.0 * r.random::<f64>());
        let (xa, xb) = (
            (x0 - 15.0).max(0.0) as usize,
            ((x0 + 15.0) as usize).min(size),
        );
        let (ya, yb) = (
            (y0 - 15.0).max(0.0) as usize,
            ((y0 + 15.0) as usize).min(size),
        );
        for y in ya..yb {
            for x in xa..xb {
                let d2 = (x as f64 - x0).powi(2) + (y as f64 - y0).powi(2);
                sky[[y, x]] += peak * (-0.5 * d2 / s2).exp();
            }
        }
    }
    sky.mapv_inplace(|v| v as f32 as f64);
    (sky, Array2::from_elem((size, size), false))
}

// criterion_group! generates an undocumented public function.
#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::bench);
}
use group::benches;
criterion_main!(benches);
