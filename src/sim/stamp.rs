//! One simulated stamp: a trailed Gaussian asteroid, optionally binary, with photon noise —
//! the unit of the paper's Monte Carlo simulations (§4.2).

use ndarray::Array2;
use serde::Serialize;

use crate::core::units::fwhm_to_sigma;
use crate::kernels::noise::{NoiseModel, Sky, add_poisson_noise, item_rng};
use crate::kernels::psf::{Companion, RenderParams, TrailedSource, render, render_binary};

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
}

/// Noise-free, sky-free image of `spec`, DN per pixel.
pub fn render_stamp(spec: &StampSpec) -> Array2<f64> {
    let mut img = Array2::zeros((spec.size, spec.size));
    let src = spec.source();
    let p = RenderParams::default();
    match &spec.companion {
        Some(c) => render_binary(&mut img.view_mut(), &src, c, &p),
        None => render(&mut img.view_mut(), &src, &p),
    }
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
