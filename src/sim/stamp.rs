//! One simulated stamp: a trailed Gaussian asteroid, optionally binary, with photon noise —
//! the unit of the paper's Monte Carlo simulations (§4.2) — and its measurement.

use ndarray::Array2;
use rand::Rng;
use serde::Serialize;

use crate::core::angle::residual_angle;
use crate::core::config::MomentParams;
use crate::core::units::fwhm_to_sigma;
use crate::kernels::moments::{Moments, weighted_moments};
use crate::kernels::noise::{
    NoiseModel, PoissonMethod, Sky, add_noise, add_poisson_noise, item_rng,
};
use crate::kernels::psf::{Companion, RenderParams, TrailedSource, render, render_binary};

use super::paper_checks::Spread;

/// What to draw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StampSpec {
    /// Stamp side, px.
    pub size: usize,
    /// Seeing FWHM, px.
    pub fwhm_px: f64,
    /// Trail length, px.
    pub trail_px: f64,
    /// Trail direction, rad.
    pub trail_angle: f64,
    /// PSF amplitude: peak of the untrailed Gaussian holding the system's total flux, DN
    /// (paper: "peak pixel brightness of 1000 to 5000 DN"); total flux = 2πσ²·amplitude.
    pub amplitude_dn: f64,
    /// Sub-pixel offset of the trail midpoint from the stamp centre ((size−1)/2), px.
    pub offset: (f64, f64),
    /// Optional companion (shares the total flux; see [`TrailedSource::binary`]).
    pub companion: Option<Companion>,
}

impl StampSpec {
    /// The (primary) source the spec describes.
    pub fn source(&self) -> TrailedSource {
        let sigma = fwhm_to_sigma(self.fwhm_px);
        let c = 0.5 * (self.size as f64 - 1.0);
        TrailedSource {
            x: c + self.offset.0,
            y: c + self.offset.1,
            flux: 2.0 * std::f64::consts::PI * sigma * sigma * self.amplitude_dn,
            sigma,
            length: self.trail_px,
            angle: self.trail_angle,
        }
    }

    /// Adds the noise-free, sky-free image of the spec to `img` (DN per pixel).
    pub fn render_into(&self, img: &mut Array2<f64>, p: &RenderParams) {
        let src = self.source();
        match &self.companion {
            Some(c) => render_binary(&mut img.view_mut(), &src, c, p),
            None => render(&mut img.view_mut(), &src, p),
        }
    }
}

/// Noise-free, sky-free image of `spec`, DN per pixel.
pub fn render_stamp(spec: &StampSpec) -> Array2<f64> {
    let mut img = Array2::zeros((spec.size, spec.size));
    spec.render_into(&mut img, &RenderParams::default());
    img
}

/// Background-subtracted image of `spec` with Poisson noise on source + sky, drawn from the
/// random stream (`seed`, `index`) so it is the same whatever the thread count.
pub fn noisy_stamp(spec: &StampSpec, noise: &NoiseModel, seed: u64, index: u64) -> Array2<f64> {
    let mut img = render_stamp(spec);
    add_poisson_noise(
        &mut img.view_mut(),
        noise,
        Sky::Subtract,
        &mut item_rng(seed, index),
    );
    img
}

/// Renders `spec` into `img` (reused; resized as needed) with `render`, adds Poisson noise
/// drawn with `method` from `rng` when `noise` is given, and measures windowed moments started
/// at the stamp centre (where an ephemeris would put the target) with a window of the true
/// FWHM.
pub fn simulate_and_measure<R: Rng>(
    spec: &StampSpec,
    render: &RenderParams,
    noise: Option<&NoiseModel>,
    method: PoissonMethod,
    moments: &MomentParams,
    rng: &mut R,
    img: &mut Array2<f64>,
) -> Option<Moments> {
    if img.dim() != (spec.size, spec.size) {
        *img = Array2::zeros((spec.size, spec.size));
    } else {
        img.fill(0.0);
    }
    spec.render_into(img, render);
    if let Some(n) = noise {
        add_noise(&mut img.view_mut(), n, method, Sky::Subtract, rng);
    }
    let c = 0.5 * (spec.size as f64 - 1.0);
    weighted_moments(img.view(), None, c, c, spec.fwhm_px, moments)
        .ok()
        .filter(|m| m.flags.usable())
}

/// The per-asteroid draw of the Monte Carlo studies: `template` with its trail direction
/// replaced by one uniform in [0, π/2] and its offset by one uniform within the pixel (drawn
/// from `rng` in that order), then simulated and measured as [`simulate_and_measure`] does
/// with Monte Carlo rendering accuracy. Returns the stamp drawn and its measurement.
pub fn random_orientation_draw<R: Rng>(
    template: &StampSpec,
    noise: &NoiseModel,
    poisson: PoissonMethod,
    moments: &MomentParams,
    rng: &mut R,
    img: &mut Array2<f64>,
) -> (StampSpec, Option<Moments>) {
    let trail_angle = std::f64::consts::FRAC_PI_2 * rng.random::<f64>();
    let offset = (rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5);
    let stamp = StampSpec {
        trail_angle,
        offset,
        ..*template
    };
    let m = simulate_and_measure(
        &stamp,
        &RenderParams::monte_carlo(),
        Some(noise),
        poisson,
        moments,
        rng,
        img,
    );
    (stamp, m)
}

/// Distribution of shape measurements over noise realisations of one stamp.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StampSummary {
    /// Realisations simulated.
    pub realisations: usize,
    /// Of those, usable measurements.
    pub usable: usize,
    /// e₁ = (I₁₁ − I₂₂)/(I₁₁ + I₂₂).
    pub e1: Spread,
    /// e₂ = 2I₁₂/(I₁₁ + I₂₂).
    pub e2: Spread,
    /// Ellipticity.
    pub e: Spread,
    /// Major-axis angle from +x, rad.
    pub theta_rad: Spread,
    /// Major-axis angle minus trail angle, rad.
    pub residual_rad: Spread,
}

/// Measures `n` realisations of `spec` (stream `i` of `seed` for realisation `i`; without
/// noise every realisation is the same image).
pub fn summarise(
    spec: &StampSpec,
    noise: Option<&NoiseModel>,
    moments: &MomentParams,
    n: usize,
    seed: u64,
) -> StampSummary {
    let mut img = Array2::zeros((0, 0));
    let mut cols: [Vec<f64>; 5] = Default::default();
    let mut usable = 0;
    for i in 0..n as u64 {
        let mut rng = item_rng(seed, i);
        if let Some(m) = simulate_and_measure(
            spec,
            &RenderParams::default(),
            noise,
            PoissonMethod::Exact,
            moments,
            &mut rng,
            &mut img,
        ) {
            usable += 1;
            let s = m.shape;
            let vals = [
                s.e1,
                s.e2,
                s.e,
                s.theta,
                residual_angle(s.theta, spec.trail_angle),
            ];
            for (c, v) in cols.iter_mut().zip(vals) {
                c.push(v);
            }
        }
    }
    StampSummary {
        realisations: n,
        usable,
        e1: Spread::of(&cols[0]),
        e2: Spread::of(&cols[1]),
        e: Spread::of(&cols[2]),
        theta_rad: Spread::of(&cols[3]),
        residual_rad: Spread::of(&cols[4]),
    }
}
