//! A folder of synthetic PS1-like warps with a manifest, for benchmarks and tests of the
//! measurement pipeline: every image has its own orientation (flips included), seeing, star
//! field and a solitary trailed target at the centre. (The full synthetic survey, with
//! binaries, defects, contaminants and truth tables, builds on this.)

use std::path::Path;

use rand::Rng;

use super::synthetic_warp::{SpecError, TargetSpec, WarpSpec, random_stars};
use crate::core::Survey;
use crate::fits::FitsError;
use crate::kernels::noise::item_rng;

/// Parameters of a warp set.
#[derive(Debug, Clone, PartialEq)]
pub struct WarpSetSpec {
    /// Number of images.
    pub images: usize,
    /// Image side, px.
    pub size: usize,
    /// Field stars per image.
    pub stars: usize,
    /// Survey profile (pixel scale, gain, sky, exposure, seeing).
    pub survey: Survey,
    /// Run seed.
    pub seed: u64,
}

/// The warp of image `i` (drawn from stream (seed, i), so any subset can be regenerated).
pub fn warp_spec(s: &WarpSetSpec, i: usize) -> Result<WarpSpec, SpecError> {
    let mut rng = item_rng(s.seed, i as u64);
    let sv = &s.survey;
    let fwhm_px = sv.seeing_fwhm_arcsec / sv.pixel_scale_arcsec * rng.random_range(0.8..1.25);
    let margin = 4.0 * fwhm_px;
    // PS1 star fields: amplitudes 300 DN (≈ 20σ of the sky noise) up to saturation.
    let stars = random_stars(
        &mut rng, s.stars, s.size, s.size, margin, 300.0, 60_000.0, 0.6,
    )?;
    let ra0: f64 = rng.random_range(0.0..360.0);
    let dec0: f64 = rng.random_range(-30.0..60.0);
    let speed: f64 = rng.random_range(20.0..60.0);
    let dir: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    Ok(WarpSpec {
        nx: s.size,
        ny: s.size,
        pixel_scale_arcsec: sv.pixel_scale_arcsec,
        rotation_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        flip: rng.random_bool(0.5),
        centre_deg: (ra0, dec0),
        fwhm_px,
        sky_dn: sv.background_dn,
        gain: sv.gain_e_per_dn,
        saturate_dn: 60_000.0,
        exptime_s: sv.exptime_s,
        mjd: 56000.0 + i as f64 * 0.01,
        filter: ["g", "r", "i", "z"][i % 4].into(),
        stars,
        target: Some(TargetSpec {
            ra_deg: ra0 + rng.random_range(-5.0..5.0) / 3600.0 / dec0.to_radians().cos(),
            dec_deg: dec0 + rng.random_range(-5.0..5.0) / 3600.0,
            dra_cosdec_arcsec_per_hr: speed * dir.cos(),
            ddec_arcsec_per_hr: speed * dir.sin(),
            amplitude_dn: rng.random_range(2000.0..5000.0),
            companion: None,
        }),
    })
}

/// Writes `images` warps `warp-NNNNNN.fits` and `manifest.csv` into `dir`; calls `progress`
/// after each image.
pub fn write_warp_set(
    s: &WarpSetSpec,
    dir: &Path,
    progress: &(dyn Fn() + Sync),
) -> Result<(), WarpSetError> {
    use rayon::prelude::*;
    let rows: Vec<String> = (0..s.images)
        .into_par_iter()
        .map(|i| {
            let w = warp_spec(s, i)?;
            let name = format!("warp-{i:06}.fits");
            w.write(&dir.join(&name), s.seed, 1_000_000 + i as u64)?;
            progress();
            let t = w.target.as_ref().expect("warp_spec always sets a target");
            Ok(format!(
                "{name},T{i:06},{:.9},{:.9},{},{},{},{},{}",
                t.ra_deg,
                t.dec_deg,
                t.dra_cosdec_arcsec_per_hr,
                t.ddec_arcsec_per_hr,
                15.0,
                w.mjd,
                w.exptime_s
            ))
        })
        .collect::<Result<_, WarpSetError>>()?;
    let mut text = String::from(
        "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,vmag,mjd,exptime_s\n",
    );
    for r in rows {
        text.push_str(&r);
        text.push('\n');
    }
    let path = dir.join("manifest.csv");
    Ok(crate::table::write_file_atomic(&path, text.as_bytes())?)
}

/// Why a warp set could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WarpSetError {
    /// The specification cannot be drawn.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// Writing a warp failed.
    #[error(transparent)]
    Fits(#[from] FitsError),
    /// Writing the manifest failed.
    #[error(transparent)]
    Manifest(#[from] crate::table::TableError),
}
