//! Stage *background*: the sky level and noise (a SExtractor-like mesh) and the
//! background-subtracted image every later stage measures on.

use ndarray::Array2;

use super::{BadPixels, Loaded, Rejection};
use crate::core::Config;
use crate::core::config::DetectionConfig;
use crate::kernels::background::{Background, estimate_background};
use crate::kernels::noise::PixelVariance;
use crate::table::Status;

/// The background model and the image with it subtracted.
pub struct Sky {
    /// The mesh background (level and σ per cell, global level and σ).
    pub background: Background,
    /// Image − background, DN (bad pixels keep their values; consult the bad-pixel map).
    pub sub: Array2<f64>,
    /// Background noise per pixel, DN (`background.global_rms`, > 0).
    pub rms: f64,
}

/// Estimates the background mesh on the good pixels.
pub fn estimate(
    l: &Loaded,
    bad: &BadPixels,
    det: &DetectionConfig,
) -> Result<Background, Rejection> {
    estimate_background(
        l.img.data.view(),
        bad.map.view(),
        det.back_size_px,
        det.back_filter,
        det.clip_sigma,
    )
    .map_err(|e| Rejection::at(Status::BackgroundFailed, &l.path, e))
}

impl Sky {
    /// Subtracts `bg` from the image; an image whose background has no noise is rejected
    /// (`flat_image`: no detection threshold exists).
    pub fn subtract(l: &Loaded, bg: Background) -> Result<Sky, Rejection> {
        let rms = bg.global_rms;
        if !(rms > 0.0) {
            return Err(Rejection::at(
                Status::FlatImage,
                &l.path,
                format!("background noise is {rms}; no detection possible"),
            ));
        }
        let sub = bg.subtracted(l.img.data.view());
        Ok(Sky {
            background: bg,
            sub,
            rms,
        })
    }

    /// The variance of each pixel of [`Sky::sub`]: the manifest's variance image when it
    /// gave one, else the sky noise plus the source's photons at the image's gain (the
    /// header's, else the survey profile's).
    pub fn variance<'a>(&self, bad: &'a BadPixels, l: &Loaded, cfg: &Config) -> PixelVariance<'a> {
        match &bad.variance {
            Some(v) => PixelVariance::Map(v.view()),
            None => PixelVariance::Model {
                sky_var: self.rms * self.rms,
                gain: l.meta.gain.unwrap_or(cfg.survey.gain_e_per_dn),
            },
        }
    }
}
