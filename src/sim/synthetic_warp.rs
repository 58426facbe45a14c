//! Synthetic PS1-like warps: a TAN WCS of any orientation (flips included), field stars, a
//! trailed target (solitary or binary) placed and trailed through the WCS from its ephemeris,
//! sky and Poisson noise, written as FITS with the headers a real warp carries. Used by the
//! end-to-end tests, the pipeline benchmark and the synthetic survey.

use std::path::Path;

use ndarray::Array2;
use rand::Rng;
use rand_distr::{Distribution, Uniform};

use crate::core::units::fwhm_to_sigma;
use crate::fits::header::Header;
use crate::fits::write::{KeyValue, PixelType, write_image};
use crate::fits::{FitsError, Wcs};
use crate::kernels::noise::{NoiseModel, Sky, add_poisson_noise, item_rng};
use crate::kernels::psf::{Companion, RenderParams, TrailedSource, render, render_binary};

/// A simulation specification that cannot be drawn (sizes, margins, ranges), with why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("simulation spec: {0}")]
pub struct SpecError(pub String);

/// The target of a warp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetSpec {
    /// RA at mid-exposure, deg.
    pub ra_deg: f64,
    /// Dec at mid-exposure, deg.
    pub dec_deg: f64,
    /// dRA·cos δ, arcsec/h.
    pub dra_cosdec_arcsec_per_hr: f64,
    /// dDec/dt, arcsec/h.
    pub ddec_arcsec_per_hr: f64,
    /// PSF amplitude (peak of the untrailed Gaussian holding the total flux), DN.
    pub amplitude_dn: f64,
    /// Optional companion.
    pub companion: Option<Companion>,
}

/// One synthetic warp.
#[derive(Debug, Clone, PartialEq)]
pub struct WarpSpec {
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// Pixel scale, arcsec/px.
    pub pixel_scale_arcsec: f64,
    /// Rotation of the sky on the detector, rad (0: north = +y, east = −x).
    pub rotation_rad: f64,
    /// Mirror image (east = +x at rotation 0).
    pub flip: bool,
    /// Sky position of the image centre (CRVAL), deg.
    pub centre_deg: (f64, f64),
    /// Seeing FWHM, px.
    pub fwhm_px: f64,
    /// Sky, DN/px.
    pub sky_dn: f64,
    /// Gain, e⁻/DN.
    pub gain: f64,
    /// Saturation written to the header, DN.
    pub saturate_dn: f64,
    /// Exposure, s.
    pub exptime_s: f64,
    /// MJD at exposure start.
    pub mjd: f64,
    /// Filter name.
    pub filter: String,
    /// Field stars: (x, y, amplitude DN).
    pub stars: Vec<(f64, f64, f64)>,
    /// The target.
    pub target: Option<TargetSpec>,
}

/// What was drawn where (the truth for tests).
#[derive(Debug, Clone, PartialEq)]
pub struct WarpTruth {
    /// The WCS written.
    pub wcs: Wcs,
    /// Target pixel position (0-based).
    pub target_xy: Option<(f64, f64)>,
    /// Trail length, px.
    pub trail_px: f64,
    /// Trail direction in the image, rad.
    pub trail_angle: f64,
}

impl WarpSpec {
    /// The header cards of the WCS: CD = s·R(rotation)·diag(∓1, 1), CRPIX at the centre.
    pub fn wcs_keys(&self) -> Vec<(&'static str, KeyValue)> {
        let s = self.pixel_scale_arcsec / 3600.0;
        let (sn, cs) = self.rotation_rad.sin_cos();
        let fx = if self.flip { 1.0 } else { -1.0 };
        let cd = [[s * cs * fx, -s * sn], [s * sn * fx, s * cs]];
        vec![
            ("CTYPE1", KeyValue::Text("RA---TAN".into())),
            ("CTYPE2", KeyValue::Text("DEC--TAN".into())),
            ("CRPIX1", KeyValue::Real((self.nx as f64 + 1.0) / 2.0)),
            ("CRPIX2", KeyValue::Real((self.ny as f64 + 1.0) / 2.0)),
            ("CRVAL1", KeyValue::Real(self.centre_deg.0)),
            ("CRVAL2", KeyValue::Real(self.centre_deg.1)),
            ("CD1_1", KeyValue::Real(cd[0][0])),
            ("CD1_2", KeyValue::Real(cd[0][1])),
            ("CD2_1", KeyValue::Real(cd[1][0])),
            ("CD2_2", KeyValue::Real(cd[1][1])),
        ]
    }

    /// The WCS these keys describe.
    pub fn wcs(&self) -> Result<Wcs, FitsError> {
        let mut h = Header::new();
        for (k, v) in self.wcs_keys() {
            h.set(
                k,
                &match v {
                    KeyValue::Real(x) => format!("{x:e}"),
                    KeyValue::Int(i) => i.to_string(),
                    KeyValue::Text(t) => t,
                },
            );
        }
        Wcs::from_header(&h).map_err(|e| FitsError::Header {
            key: "WCS".into(),
            reason: e.to_string(),
        })
    }

    /// Renders the noise-free image (sky included) and the truth.
    pub fn render(&self) -> Result<(Array2<f64>, WarpTruth), FitsError> {
        let wcs = self.wcs()?;
        let sigma = fwhm_to_sigma(self.fwhm_px);
        let flux = |amp: f64| 2.0 * std::f64::consts::PI * sigma * sigma * amp;
        let mut img = Array2::from_elem((self.ny, self.nx), 0.0);
        let p = RenderParams::default();
        for &(x, y, a) in &self.stars {
            let src = TrailedSource {
                x,
                y,
                flux: flux(a),
                sigma,
                length: 0.0,
                angle: 0.0,
            };
            render(&mut img.view_mut(), &src, &p);
        }
        let mut truth = WarpTruth {
            wcs: wcs.clone(),
            target_xy: None,
            trail_px: 0.0,
            trail_angle: 0.0,
        };
        if let Some(t) = &self.target {
            if let (Some((x, y)), Some((vx, vy))) = (
                wcs.world_to_pixel(t.ra_deg, t.dec_deg),
                wcs.motion_px_per_hr(
                    t.ra_deg,
                    t.dec_deg,
                    t.dra_cosdec_arcsec_per_hr,
                    t.ddec_arcsec_per_hr,
                ),
            ) {
                let len = vx.hypot(vy) * self.exptime_s / 3600.0;
                let angle = vy.atan2(vx);
                let src = TrailedSource {
                    x,
                    y,
                    flux: flux(t.amplitude_dn),
                    sigma,
                    length: len,
                    angle,
                };
                match &t.companion {
                    Some(c) => render_binary(&mut img.view_mut(), &src, c, &p),
                    None => render(&mut img.view_mut(), &src, &p),
                }
                truth.target_xy = Some((x, y));
                truth.trail_px = len;
                truth.trail_angle = angle;
            }
        }
        Ok((img, truth))
    }

    /// Renders with Poisson noise on source + sky from stream (`seed`, `index`), sky kept.
    pub fn render_noisy(
        &self,
        seed: u64,
        index: u64,
    ) -> Result<(Array2<f64>, WarpTruth), FitsError> {
        let (mut img, truth) = self.render()?;
        let noise = NoiseModel {
            gain_e_per_dn: self.gain,
            background_dn: self.sky_dn,
        };
        add_poisson_noise(
            &mut img.view_mut(),
            &noise,
            Sky::Keep,
            &mut item_rng(seed, index),
        );
        Ok((img, truth))
    }

    /// Header cards of a PS1-like warp besides the WCS.
    pub fn header_keys(&self) -> Vec<(&'static str, KeyValue)> {
        let mut k = self.wcs_keys();
        k.extend([
            ("EXPTIME", KeyValue::Real(self.exptime_s)),
            ("MJD-OBS", KeyValue::Real(self.mjd)),
            (
                "FPA.FILTERID",
                KeyValue::Text(format!("{}.00000", self.filter)),
            ),
            ("CELL.GAIN", KeyValue::Real(self.gain)),
            ("CELL.SATURATION", KeyValue::Real(self.saturate_dn)),
            ("FPA.ZP", KeyValue::Real(25.0)),
        ]);
        k
    }

    /// Writes the noisy image to `path` (float32) with [`WarpSpec::header_keys`].
    pub fn write(&self, path: &Path, seed: u64, index: u64) -> Result<WarpTruth, FitsError> {
        let (img, truth) = self.render_noisy(seed, index)?;
        write_image(path, &img, PixelType::Float32, &self.header_keys())?;
        Ok(truth)
    }
}

/// `n` field stars uniformly over the image (a margin of `margin` px), amplitudes from a
/// power law dN/dA ∝ A^−(1+`slope`) between `a_min` and `a_max` DN (slope 0.6 ≈ star counts
/// rising 10^0.24 per magnitude). Errors when the margins leave no room or the amplitude
/// range is empty.
#[allow(clippy::too_many_arguments)]
pub fn random_stars<R: Rng>(
    rng: &mut R,
    n: usize,
    nx: usize,
    ny: usize,
    margin: f64,
    a_min: f64,
    a_max: f64,
    slope: f64,
) -> Result<Vec<(f64, f64, f64)>, SpecError> {
    let room = |n: usize| {
        Uniform::new(margin, n as f64 - 1.0 - margin).map_err(|_| {
            SpecError(format!(
                "a {n}-px axis leaves no room inside {margin}-px margins"
            ))
        })
    };
    let (ux, uy) = (room(nx)?, room(ny)?);
    if !(a_min > 0.0 && a_max > a_min && slope > 0.0) {
        return Err(SpecError(format!(
            "need 0 < a_min < a_max and slope > 0 (got {a_min}, {a_max}, {slope})"
        )));
    }
    let u = Uniform::new(0.0f64, 1.0).map_err(|e| SpecError(e.to_string()))?;
    Ok((0..n)
        .map(|_| {
            let x = ux.sample(rng);
            let y = uy.sample(rng);
            // Inverse CDF of the truncated power law.
            let (lo, hi) = (a_min.powf(-slope), a_max.powf(-slope));
            let a = (lo + u.sample(rng) * (hi - lo)).powf(-1.0 / slope);
            (x, y, a)
        })
        .collect())
}
