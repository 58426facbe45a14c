//! The synthetic PS1-like survey (`binast simulate survey`): targets drawn from main-belt
//! families, each observed at several epochs; every epoch a warp with mask and variance
//! companions, a TAN WCS of its own orientation (flips included), seeing and PSF anisotropy
//! that vary per image, a power-law star field (some saturated, some blended), defects
//! (masked bad columns, cosmic rays, NaN warp edges), static contaminants near some targets,
//! and the target — solitary or binary, its companion orbiting between epochs — trailed by its
//! ephemeris. Written alongside: `manifest.csv`, `catalog.csv` (every static source),
//! `targets.csv` and `truth.parquet` (per image: the injected truth).
//!
//! Distributions (stated so the tables can be judged against the paper):
//! - seeing: log-normal, median 1.2″, σ_ln 0.25, clipped to 0.8″–2.2″ (paper: medians
//!   1.02″–1.31″ by filter; figs. 13 ranges 3–8 px);
//! - seeing profile ([`PsfFamily`]): Moffat (the default) with β U(2.5, 4.5) per image, or
//!   Gaussian; the FWHM is the seeing either way; the wings are rendered down to 0.05 DN/px;
//! - PSF anisotropy η (intrinsic ellipticity, [`Anisotropy`]): log-normal, median 0.06,
//!   σ_ln 0.75, axis U(−1.5, 1.5) rad — chosen so that roughly 94 % and 73 % of images fail
//!   the 0.01 and 0.02 field-star filters, as the paper found on PS1 with a Gaussian PSF (the
//!   measured fractions are printed by `measure`'s tables, not assumed);
//! - PSF variation across the field: the FWHM changes linearly by up to ±4 % and each
//!   anisotropy component (η cos 2φ, η sin 2φ) by up to ±0.02 per half-side of the image
//!   along each axis (uniform draws per image); `truth` gives the values at the centre;
//! - target V: 14–16 at opposition (the paper's selection), ±0.2 mag per epoch; peak
//!   brightness through an exposure zero point of 26.9 mag for 45 s (1 DN), so V = 14 gives
//!   ≈ 5 000 DN at 1.2″ seeing (the paper's brightest baseline);
//! - exposure: 45 s (80 %), 30 s (12 %), 60 s (8 %) (paper §3.2);
//! - motion: the opposition rate of the target's a (circular orbit) × U(0.5, 1.1), westward
//!   ± 0.3 rad from the ecliptic;
//! - binaries: semi-major separation U(0.2″, 1.2″), contrast U(0, 3) mag, circular orbit of
//!   period U(0.5, 5) d, inclination uniform in cos i, line of nodes at a position angle
//!   U(0, π) on the sky (so companions lie in every direction relative to the motion, not
//!   mostly along it), so the projected separation and position angle change between epochs;
//! - contaminants: 8 % of images get a static star 0.5″–2.5″ from the target, 0–4 mag fainter
//!   (rejecting the image), 5 % a harmless one 6–8 mag fainter; the truth's `contaminant`
//!   flag is the contamination rule itself applied to the catalogue written, so it also
//!   flags field stars that fall within 3″ of the target.

use crate::core::angle::wrap_degrees;
use std::path::Path;
use std::sync::Arc;

use datafusion::arrow::array::{ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray};
use datafusion::arrow::datatypes::{DataType, Schema};
use ndarray::Array2;
use rand::Rng;
use rand_distr::{Distribution, Normal, Poisson};

use crate::core::Survey;
use crate::core::angle::separation_arcsec;
use crate::core::config::ContaminationConfig;
use crate::core::units::fwhm_to_sigma;
use crate::fits::FitsError;
use crate::fits::write::{KeyValue, PixelType, write_image};
use crate::kernels::noise::{NoiseModel, Sky, add_poisson_noise, item_rng};
use crate::kernels::psf::{
    Anisotropy, Companion, Moffat, RenderParams, TrailedSource, render_anisotropic, render_moffat,
};
use crate::orbit::brightness::{CERES, apparent_vmag};
use crate::orbit::hill::SpectralType;
use crate::orbit::motion::opposition_rate_arcsec_per_hr;
use crate::table::{TableError, field, schema_metadata, write_file_atomic, write_parquet_atomic};

use super::synthetic_warp::WarpSpec;

/// Exposure zero point (mag giving 1 DN in 45 s).
pub const ZP_45S: f64 = 26.9;
/// PS1 warp mask bits written (names as in real warps).
pub const MASK_BITS: &[(&str, i64)] = &[
    ("DETECTOR", 1),
    ("BLANK", 8),
    ("SAT", 32),
    ("CR", 256),
    ("MASK.VALUE", 1 | 8 | 32 | 256),
];

/// Families drawn from: (name, proper a in au, spectral type).
const FAMILIES: &[(&str, f64, SpectralType)] = &[
    ("Flora", 2.20, SpectralType::S),
    ("Vesta", 2.36, SpectralType::S),
    ("Koronis", 2.87, SpectralType::S),
    ("Eos", 3.01, SpectralType::S),
    ("Themis", 3.13, SpectralType::C),
    ("Hygiea", 3.15, SpectralType::C),
];

/// A static source for the catalogue: RA, Dec (deg), magnitude, flags.
pub type CatalogLine = (f64, f64, f64, &'static str);

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveySpec {
    /// Number of targets.
    pub targets: usize,
    /// Epochs per target.
    pub images_per_target: usize,
    /// Image side, px.
    pub size: usize,
    /// Mean number of field stars per image (scaled from 300 for a 1400-px warp by area).
    pub stars_per_image: f64,
    /// Fraction of targets that are binaries.
    pub binary_fraction: f64,
    /// Survey profile.
    pub survey: Survey,
    /// Seeing profile of every source.
    pub psf: PsfFamily,
    /// Run seed.
    pub seed: u64,
}

/// The seeing profile a survey is rendered with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PsfFamily {
    /// Moffat, β drawn per image (ground-based seeing; the default).
    #[default]
    Moffat,
    /// Gaussian (the profile of the paper's simulations and of the baselines).
    Gaussian,
}

/// One target.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// Identifier.
    pub id: String,
    /// Family.
    pub family: &'static str,
    /// Spectral type.
    pub spectral_type: SpectralType,
    /// Semi-major axis, au.
    pub a_au: f64,
    /// V at opposition.
    pub v_opposition: f64,
    /// Diameter from V, a and the type's albedo (paper eq. 1), km.
    pub diameter_km: f64,
    /// Companion, if any.
    pub companion: Option<Orbit>,
    /// Sky position at the first epoch, deg.
    pub radec: (f64, f64),
}

/// A companion's circular orbit about the primary (relative orbit, so the separation is the
/// primary–companion distance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    /// Semi-major axis (the separation), arcsec.
    pub a_arcsec: f64,
    /// Companion − primary, mag.
    pub contrast_mag: f64,
    /// Period, days.
    pub period_d: f64,
    /// cos of the inclination (1 = face-on).
    pub cos_i: f64,
    /// Orbital phase at the survey's first night, rad.
    pub phase_rad: f64,
    /// Position angle of the line of nodes on the sky, rad from east towards north.
    pub node_rad: f64,
}

impl Orbit {
    /// The companion's offset from the primary at `mjd`, arcsec (east, north): in the orbit's
    /// frame (cos φ, cos i · sin φ)·a, rotated by the line of nodes.
    pub fn offset_arcsec(&self, mjd: f64) -> (f64, f64) {
        let phi = self.phase_rad + std::f64::consts::TAU * (mjd - model::MJD0) / self.period_d;
        let (u, v) = (
            self.a_arcsec * phi.cos(),
            self.a_arcsec * self.cos_i * phi.sin(),
        );
        let (sn, cn) = self.node_rad.sin_cos();
        (u * cn - v * sn, u * sn + v * cn)
    }
}

/// The injected truth of one image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageTruth {
    /// Manifest path.
    pub image_path: String,
    /// Target.
    pub target_id: String,
    /// Epoch number.
    pub epoch: usize,
    /// MJD at exposure start.
    pub mjd: f64,
    /// Binary target.
    pub binary: bool,
    /// Projected separation, px (0 for singles).
    pub separation_px: f64,
    /// Contrast, mag (NaN for singles).
    pub contrast_mag: f64,
    /// Companion position angle from the motion direction, rad (NaN for singles).
    pub position_angle_rad: f64,
    /// Target V.
    pub vmag: f64,
    /// Seeing, px.
    pub fwhm_px: f64,
    /// PSF anisotropy η at the image centre.
    pub psf_eta: f64,
    /// Moffat β (NaN for a Gaussian PSF).
    pub psf_beta: f64,
    /// Trail, px.
    pub trail_px: f64,
    /// A contaminating static source was placed.
    pub contaminant: bool,
    /// A NaN warp edge was drawn.
    pub nan_edge: bool,
}

fn lognormal<R: Rng>(rng: &mut R, median: f64, sigma_ln: f64) -> f64 {
    let z: f64 = Normal::new(0.0, 1.0).map(|n| n.sample(rng)).unwrap_or(0.0);
    median * (sigma_ln * z).exp()
}

/// Draws target `k` (stream (seed, 2⁴⁰ + k)).
pub fn draw_target(s: &SurveySpec, k: usize) -> Target {
    let mut rng = item_rng(s.seed, (1 << 40) + k as u64);
    let (family, a0, ty) = FAMILIES[rng.random_range(0..FAMILIES.len())];
    let a_au = a0 + rng.random_range(-0.03..0.03);
    let v_opp = rng.random_range(14.0..16.0);
    // d from V at opposition (r = a, Δ = a − 1): V(d) = V(1 km) − 5 log₁₀ d.
    let v1 = apparent_vmag(1.0, ty.albedo(), a_au, a_au - 1.0, &CERES).unwrap_or(20.0);
    let diameter_km = 10f64.powf((v1 - v_opp) / 5.0);
    let binary = rng.random_bool(s.binary_fraction.clamp(0.0, 1.0));
    let companion = binary.then(|| Orbit {
        a_arcsec: rng.random_range(0.2..1.2),
        contrast_mag: rng.random_range(0.0..3.0),
        period_d: rng.random_range(0.5..5.0),
        cos_i: rng.random_range(0.0..1.0),
        phase_rad: rng.random_range(0.0..std::f64::consts::TAU),
        node_rad: rng.random_range(0.0..std::f64::consts::PI),
    });
    Target {
        id: format!("T{k:05}"),
        family,
        spectral_type: ty,
        a_au,
        v_opposition: v_opp,
        diameter_km,
        companion,
        radec: (rng.random_range(0.0..360.0), rng.random_range(-25.0..25.0)),
    }
}

/// Renders one epoch of one target: the warp spec (for its WCS and headers), the noisy image,
/// the mask, the variance, the catalogue lines of its static sources, and the truth.
pub struct Epoch {
    /// Header and WCS.
    pub spec: WarpSpec,
    /// Pixels, DN (sky included, NaN on warp edges).
    pub image: Array2<f64>,
    /// PS1-style bit mask.
    pub mask: Array2<f64>,
    /// Variance, DN².
    pub variance: Array2<f64>,
    /// Static sources (RA, Dec, mag, flags).
    pub catalog: Vec<CatalogLine>,
    /// Truth.
    pub truth: ImageTruth,
    /// Ephemeris at mid-exposure: RA, Dec, dRA·cosδ, dDec (″/h).
    pub ephemeris: (f64, f64, f64, f64),
}

/// The survey's epoch model: each number as documented at the top of the module, named once.
mod model {
    /// MJD of the survey's first night.
    pub const MJD0: f64 = 56_000.0;
    /// Days between consecutive targets' first epochs.
    pub const TARGET_STAGGER_D: f64 = 0.37;
    /// Fixed days between epochs, plus a uniform jitter of `EPOCH_JITTER_D`.
    pub const EPOCH_GAP_D: f64 = 2.0;
    /// Jitter of the gap between epochs, days.
    pub const EPOCH_JITTER_D: std::ops::Range<f64> = 0.8..3.5;
    /// Exposure times (s) with their cumulative probabilities (paper §3.2: mostly 45 s).
    pub const EXPOSURES: [(f64, f64); 3] = [(0.80, 45.0), (0.92, 30.0), (1.0, 60.0)];
    /// Log-normal spread of the seeing about the survey's median, and its clip, arcsec.
    pub const SEEING_SIGMA_LN: f64 = 0.25;
    /// Seeing clip, arcsec.
    pub const SEEING_CLIP_ARCSEC: (f64, f64) = (0.8, 2.2);
    /// PSF anisotropy η: log-normal median and spread, and its cap.
    pub const ETA_MEDIAN: f64 = 0.06;
    /// Spread of ln η.
    pub const ETA_SIGMA_LN: f64 = 0.75;
    /// Largest η drawn.
    pub const ETA_MAX: f64 = 0.5;
    /// Range of the anisotropy's axis angle, rad.
    pub const ETA_ANGLE: std::ops::Range<f64> = -1.5..1.5;
    /// Moffat β per image (ground-based seeing; Trujillo et al. 2001).
    pub const MOFFAT_BETA: std::ops::Range<f64> = 2.5..4.5;
    /// Largest relative change of the FWHM per half-side of the image, each axis.
    pub const FWHM_GRADIENT: f64 = 0.04;
    /// Largest change of each anisotropy component per half-side, each axis.
    pub const E_GRADIENT: f64 = 0.02;
    /// Moffat wings are rendered until they fall below this, DN/px (≈ 10⁻³ of the sky noise).
    pub const MOFFAT_FLOOR_DN: f64 = 0.05;
    /// Sky level relative to the survey's, per image.
    pub const SKY_SPREAD: std::ops::Range<f64> = 0.8..1.2;
    /// The rate relative to the opposition rate (slower away from opposition).
    pub const RATE_FACTOR: std::ops::Range<f64> = 0.5..1.1;
    /// Rate used when the orbit gives none, ″/h.
    pub const RATE_FALLBACK: f64 = 30.0;
    /// Spread of the motion direction about due west, rad.
    pub const MOTION_SIGMA_RAD: f64 = 0.3;
    /// Pointing offset of the warp centre from the target, arcsec (each axis).
    pub const POINTING_ARCSEC: std::ops::Range<f64> = -5.0..5.0;
    /// Epoch-to-epoch spread of the target's V, mag.
    pub const VMAG_SIGMA: f64 = 0.2;
    /// Saturation written in the headers, DN.
    pub const SATURATE_DN: f64 = 60_000.0;
    /// PS1 filters drawn from.
    pub const FILTERS: [&str; 6] = ["g", "r", "i", "z", "y", "w"];
    /// Side of the warp the star density is quoted for, px (PS1: ≈ 1400).
    pub const REFERENCE_SIDE_PX: f64 = 1400.0;
    /// Field-star peak amplitudes: power law from ≈ 3σ of the sky noise past saturation, DN.
    pub const STAR_AMPLITUDE: (f64, f64) = (300.0, 3.0e5);
    /// Power-law slope of the star amplitudes.
    pub const STAR_SLOPE: f64 = 0.6;
    /// Fraction of stars with a blended neighbour.
    pub const BLEND_FRACTION: f64 = 0.05;
    /// The neighbour's distance, FWHM.
    pub const BLEND_DISTANCE_FWHM: std::ops::Range<f64> = 0.5..1.5;
    /// The neighbour's flux relative to the star's.
    pub const BLEND_FLUX: std::ops::Range<f64> = 0.1..1.0;
    /// Images with a harmful contaminant (0–4 mag fainter), and with any contaminant.
    pub const CONTAMINANT_HARMFUL: f64 = 0.08;
    /// Images with any contaminant (harmful, or a harmless one 6–8 mag fainter).
    pub const CONTAMINANT_ANY: f64 = 0.13;
    /// Contaminant distance from the target, arcsec.
    pub const CONTAMINANT_DISTANCE_ARCSEC: std::ops::Range<f64> = 0.5..2.5;
    /// Harmful contaminants: magnitudes fainter than the target.
    pub const CONTAMINANT_HARMFUL_DMAG: std::ops::Range<f64> = 0.0..4.0;
    /// Harmless contaminants: magnitudes fainter than the target.
    pub const CONTAMINANT_HARMLESS_DMAG: std::ops::Range<f64> = 6.0..8.0;
    /// Images with masked bad columns, how many (1 or 2) and their excess, DN.
    pub const BAD_COLUMN_FRACTION: f64 = 0.3;
    /// Bad columns per affected image (upper bound exclusive).
    pub const BAD_COLUMNS: std::ops::Range<usize> = 1..3;
    /// A bad column's excess, DN.
    pub const BAD_COLUMN_DN: f64 = 800.0;
    /// Cosmic rays per 1400² px (Poisson mean; at least 5 % of that on small images).
    pub const COSMIC_RAYS: f64 = 5.0;
    /// Smallest area factor for the cosmic-ray rate.
    pub const COSMIC_RAY_MIN_AREA: f64 = 0.05;
    /// Cosmic-ray track length, px (upper bound exclusive).
    pub const COSMIC_RAY_LENGTH: std::ops::Range<usize> = 1..7;
    /// Cosmic-ray deposit per pixel, DN.
    pub const COSMIC_RAY_DN: std::ops::Range<f64> = 1000.0..8000.0;
    /// Images with a NaN warp edge, its depth (fraction of the side) and tilt.
    pub const NAN_EDGE_FRACTION: f64 = 0.2;
    /// Depth of a NaN edge, fraction of the side.
    pub const NAN_EDGE_DEPTH: std::ops::Range<f64> = 0.03..0.15;
    /// Tilt of a NaN edge's boundary.
    pub const NAN_EDGE_TILT: std::ops::Range<f64> = -0.2..0.2;
}

/// Simulates epoch `e` of target `t` (image index `idx`, stream (seed, idx)). The draws are
/// made in a fixed order (conditions, field stars, target, contaminant, noise, defects), so a
/// survey is reproducible image by image.
pub fn simulate_epoch(
    s: &SurveySpec,
    t: &Target,
    e: usize,
    idx: usize,
) -> Result<Epoch, FitsError> {
    let mut rng = item_rng(s.seed, idx as u64);
    let c = draw_conditions(&mut rng, s, t, e, idx);
    let wcs = c.spec.wcs()?;
    let n = s.size;
    let mut img = Array2::zeros((n, n));
    let mut catalog = Vec::new();
    add_field_stars(&mut rng, s, &c, &wcs, &mut img, &mut catalog);
    let (truth, target_px) = add_target(t, e, &c, &wcs, &mut img);
    let mut truth = truth;
    catalog.push((c.ra, c.dec, c.vmag, "sso"));
    add_contaminant(&mut rng, s, &c, target_px, &wcs, &mut img, &mut catalog);
    truth.contaminant = contaminated(&c, &catalog);
    let model = img.mapv(|v| v + c.sky);
    let noise = NoiseModel {
        gain_e_per_dn: s.survey.gain_e_per_dn,
        background_dn: c.sky,
    };
    add_poisson_noise(&mut img.view_mut(), &noise, Sky::Keep, &mut rng);
    let mut mask = Array2::<f64>::zeros((n, n));
    truth.nan_edge = add_defects(&mut rng, c.spec.saturate_dn, &mut img, &mut mask);
    let variance = Array2::from_shape_fn((n, n), |(i, j)| {
        if img[[i, j]].is_nan() {
            f64::NAN
        } else {
            model[[i, j]].max(0.0) / s.survey.gain_e_per_dn
        }
    });
    let Conditions {
        mut spec,
        ra,
        dec,
        dra,
        ddec,
        ..
    } = c;
    spec.target = None;
    Ok(Epoch {
        spec,
        image: img,
        mask,
        variance,
        catalog,
        truth,
        ephemeris: (ra, dec, dra, ddec),
    })
}

/// The observing conditions of one epoch and the target's ephemeris.
struct Conditions {
    spec: WarpSpec,
    mjd: f64,
    exptime: f64,
    fwhm_px: f64,
    psf: FieldPsf,
    sky: f64,
    zp: f64,
    ra: f64,
    dec: f64,
    dra: f64,
    ddec: f64,
    vmag: f64,
}

impl Conditions {
    /// Flux of a source of magnitude `mag` in this exposure, DN.
    fn flux_of(&self, mag: f64) -> f64 {
        10f64.powf(-0.4 * (mag - self.zp))
    }

    /// Renders a static star (the epoch's PSF at its place).
    fn star(&self, img: &mut Array2<f64>, x: f64, y: f64, flux: f64) {
        let src = TrailedSource {
            x,
            y,
            flux,
            sigma: self.psf.sigma,
            length: 0.0,
            angle: 0.0,
        };
        self.psf.render(img, src);
    }
}

/// An epoch's PSF and its variation across the field: the seeing and the anisotropy's
/// components (η cos 2φ, η sin 2φ) change linearly with position, by the stated gradients
/// per half-side of the image from their values at its centre.
#[derive(Debug, Clone, Copy)]
struct FieldPsf {
    /// Moffat β, or `None` for a Gaussian.
    beta: Option<f64>,
    /// Gaussian-equivalent σ (same FWHM) at the centre, px.
    sigma: f64,
    /// Anisotropy components at the centre.
    e: (f64, f64),
    /// Relative change of the FWHM per half-side along x and y.
    grad_fwhm: (f64, f64),
    /// Change of (e₁, e₂) per half-side along x, and along y.
    grad_e: [(f64, f64); 2],
    /// Image centre and half-side, px.
    centre: f64,
    half: f64,
}

impl FieldPsf {
    fn eta_at_centre(&self) -> f64 {
        self.e.0.hypot(self.e.1)
    }

    /// σ and anisotropy at (x, y).
    fn at(&self, x: f64, y: f64) -> (f64, Anisotropy) {
        let (u, v) = ((x - self.centre) / self.half, (y - self.centre) / self.half);
        let sigma = self.sigma * (1.0 + self.grad_fwhm.0 * u + self.grad_fwhm.1 * v).max(0.5);
        let [gx, gy] = self.grad_e;
        let (e1, e2) = (
            self.e.0 + gx.0 * u + gy.0 * v,
            self.e.1 + gx.1 * u + gy.1 * v,
        );
        let eta = e1.hypot(e2).min(model::ETA_MAX);
        (
            sigma,
            Anisotropy {
                eta,
                angle: 0.5 * e2.atan2(e1),
            },
        )
    }

    /// Renders `src` with the PSF at its place (its σ replaced by the local one).
    fn render(&self, img: &mut Array2<f64>, src: TrailedSource) {
        let (sigma, aniso) = self.at(src.x, src.y);
        let src = TrailedSource { sigma, ..src };
        let p = RenderParams::default();
        match self.beta {
            Some(beta) => render_moffat(
                &mut img.view_mut(),
                &src,
                &Moffat { beta },
                &aniso,
                &p,
                model::MOFFAT_FLOOR_DN,
            ),
            None => render_anisotropic(&mut img.view_mut(), &src, &aniso, &p),
        }
    }
}

fn draw_conditions<R: Rng>(
    rng: &mut R,
    s: &SurveySpec,
    t: &Target,
    e: usize,
    idx: usize,
) -> Conditions {
    use model::*;
    let sv = &s.survey;
    let scale = sv.pixel_scale_arcsec;
    let mjd = MJD0
        + (idx / s.images_per_target.max(1)) as f64 * TARGET_STAGGER_D
        + e as f64 * rng.random_range(EPOCH_JITTER_D)
        + e as f64 * EPOCH_GAP_D;
    let u: f64 = rng.random_range(0.0..1.0);
    let exptime = EXPOSURES
        .iter()
        .find(|(p, _)| u < *p)
        .map_or(EXPOSURES[EXPOSURES.len() - 1].1, |x| x.1);
    let fwhm_arcsec = lognormal(rng, sv.seeing_fwhm_arcsec, SEEING_SIGMA_LN)
        .clamp(SEEING_CLIP_ARCSEC.0, SEEING_CLIP_ARCSEC.1);
    let fwhm_px = fwhm_arcsec / scale;
    let eta = lognormal(rng, ETA_MEDIAN, ETA_SIGMA_LN).min(ETA_MAX);
    let phi: f64 = rng.random_range(ETA_ANGLE);
    let sky = sv.background_dn * rng.random_range(SKY_SPREAD) * exptime / 45.0;
    let zp = ZP_45S + 2.5 * (exptime / 45.0f64).log10();
    // Ephemeris: the opposition rate of a, slower away from opposition, westward.
    let rate = opposition_rate_arcsec_per_hr(t.a_au).unwrap_or(RATE_FALLBACK)
        * rng.random_range(RATE_FACTOR);
    let psi: f64 = Normal::new(0.0, MOTION_SIGMA_RAD)
        .map(|d| d.sample(rng))
        .unwrap_or(0.0);
    let (dra, ddec) = (-rate * psi.cos(), rate * psi.sin());
    let hours = (mjd - MJD0) * 24.0;
    let dec = (t.radec.1 + ddec * hours / 3600.0).clamp(-80.0, 80.0);
    let ra = wrap_degrees(t.radec.0 + dra * hours / 3600.0 / dec.to_radians().cos());
    let centre = (
        ra + rng.random_range(POINTING_ARCSEC) / 3600.0 / dec.to_radians().cos(),
        dec + rng.random_range(POINTING_ARCSEC) / 3600.0,
    );
    let vmag = t.v_opposition
        + Normal::new(0.0, VMAG_SIGMA)
            .map(|d| d.sample(rng))
            .unwrap_or(0.0);
    let spec = WarpSpec {
        nx: s.size,
        ny: s.size,
        pixel_scale_arcsec: scale,
        rotation_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        flip: rng.random_bool(0.5),
        centre_deg: centre,
        fwhm_px,
        sky_dn: sky,
        gain: sv.gain_e_per_dn,
        saturate_dn: SATURATE_DN,
        exptime_s: exptime,
        mjd: mjd - exptime / 2.0 / 86400.0,
        filter: FILTERS[rng.random_range(0..FILTERS.len())].into(),
        stars: Vec::new(),
        target: None,
    };
    let mut g = |r: f64| rng.random_range(-r..r);
    let psf = FieldPsf {
        beta: None,
        sigma: fwhm_to_sigma(fwhm_px),
        e: (eta * (2.0 * phi).cos(), eta * (2.0 * phi).sin()),
        grad_fwhm: (g(FWHM_GRADIENT), g(FWHM_GRADIENT)),
        grad_e: [
            (g(E_GRADIENT), g(E_GRADIENT)),
            (g(E_GRADIENT), g(E_GRADIENT)),
        ],
        centre: 0.5 * (s.size as f64 - 1.0),
        half: 0.5 * s.size as f64,
    };
    let psf = FieldPsf {
        beta: (s.psf == PsfFamily::Moffat).then(|| rng.random_range(MOFFAT_BETA)),
        ..psf
    };
    Conditions {
        spec,
        mjd,
        exptime,
        fwhm_px,
        psf,
        sky,
        zp,
        ra,
        dec,
        dra,
        ddec,
        vmag,
    }
}

/// Field stars: a power law of amplitudes, some blended; each goes into the catalogue.
fn add_field_stars<R: Rng>(
    rng: &mut R,
    s: &SurveySpec,
    c: &Conditions,
    wcs: &crate::fits::Wcs,
    img: &mut Array2<f64>,
    catalog: &mut Vec<CatalogLine>,
) {
    use model::*;
    let n = s.size;
    let area = (n * n) as f64 / (REFERENCE_SIDE_PX * REFERENCE_SIDE_PX);
    let n_stars = Poisson::new((s.stars_per_image * area).max(1e-9))
        .map(|d| d.sample(rng) as usize)
        .unwrap_or(0);
    let ((lo, hi), slope) = (STAR_AMPLITUDE, STAR_SLOPE);
    for _ in 0..n_stars {
        let (x, y) = (
            rng.random_range(0.0..n as f64 - 1.0),
            rng.random_range(0.0..n as f64 - 1.0),
        );
        let u: f64 = rng.random_range(0.0..1.0);
        let amp = (lo.powf(-slope) + u * (hi.powf(-slope) - lo.powf(-slope))).powf(-1.0 / slope);
        let flux = amp * 2.0 * std::f64::consts::PI * c.psf.sigma * c.psf.sigma;
        c.star(img, x, y, flux);
        let (sra, sdec) = wcs.pixel_to_world(x, y);
        catalog.push((sra, sdec, c.zp - 2.5 * flux.log10(), ""));
        if rng.random_bool(BLEND_FRACTION) {
            let (r, a) = (
                rng.random_range(BLEND_DISTANCE_FWHM) * c.fwhm_px,
                rng.random_range(0.0..std::f64::consts::TAU),
            );
            let (bx, by) = (x + r * a.cos(), y + r * a.sin());
            let bflux = flux * rng.random_range(BLEND_FLUX);
            c.star(img, bx, by, bflux);
            let (bra, bdec) = wcs.pixel_to_world(bx, by);
            catalog.push((bra, bdec, c.zp - 2.5 * bflux.log10(), ""));
        }
    }
}

/// The target, trailed by its ephemeris through the WCS, solitary or with its companion at
/// this epoch's orbital phase. Returns the truth and the target's pixel position.
fn add_target(
    t: &Target,
    e: usize,
    c: &Conditions,
    wcs: &crate::fits::Wcs,
    img: &mut Array2<f64>,
) -> (ImageTruth, (f64, f64)) {
    let n = img.nrows() as f64;
    let (tx, ty) = wcs
        .world_to_pixel(c.ra, c.dec)
        .unwrap_or((n / 2.0, n / 2.0));
    let (vx, vy) = wcs
        .motion_px_per_hr(c.ra, c.dec, c.dra, c.ddec)
        .unwrap_or((0.0, 0.0));
    let trail = vx.hypot(vy) * c.exptime / 3600.0;
    let motion = vy.atan2(vx);
    let tsrc = TrailedSource {
        x: tx,
        y: ty,
        flux: c.flux_of(c.vmag),
        sigma: c.psf.sigma,
        length: trail,
        angle: motion,
    };
    let mut truth = ImageTruth {
        image_path: String::new(),
        target_id: t.id.clone(),
        epoch: e,
        mjd: c.spec.mjd,
        binary: t.companion.is_some(),
        separation_px: 0.0,
        contrast_mag: f64::NAN,
        position_angle_rad: f64::NAN,
        vmag: c.vmag,
        fwhm_px: c.fwhm_px,
        psf_eta: c.psf.eta_at_centre(),
        psf_beta: c.psf.beta.unwrap_or(f64::NAN),
        trail_px: trail,
        contaminant: false,
        nan_edge: false,
    };
    match t.companion {
        Some(orbit) => {
            let dm = orbit.contrast_mag;
            let (east, north) = orbit.offset_arcsec(c.mjd);
            let [je, jn] = wcs.jacobian(c.ra, c.dec).unwrap_or([[0.0; 2]; 2]);
            let (cx, cy) = (je[0] * east + jn[0] * north, je[1] * east + jn[1] * north);
            let sep = cx.hypot(cy);
            let pa = cy.atan2(cx) - motion;
            let comp = Companion {
                separation: sep,
                position_angle: pa,
                contrast_mag: dm,
            };
            for part in tsrc.binary(&comp) {
                c.psf.render(img, part);
            }
            truth.separation_px = sep;
            truth.contrast_mag = dm;
            truth.position_angle_rad = crate::core::angle::wrap_pi(pa);
        }
        None => c.psf.render(img, tsrc),
    }
    (truth, (tx, ty))
}

/// Whether the contamination rule of the default configuration
/// ([`ContaminationConfig::contaminates`], the rule `measure` applies) flags the target among
/// this epoch's catalogued static sources: a placed contaminant or any field star.
fn contaminated(c: &Conditions, catalog: &[CatalogLine]) -> bool {
    let rule = ContaminationConfig::default();
    catalog.iter().any(|&(ra, dec, mag, flags)| {
        let sep = separation_arcsec(c.ra, c.dec, ra, dec);
        rule.contaminates(sep, mag, flags.split_whitespace(), Some(c.vmag))
    })
}

/// A static source near the target in some images (harmful, 0–4 mag fainter, or harmless,
/// 6–8 mag fainter).
fn add_contaminant<R: Rng>(
    rng: &mut R,
    s: &SurveySpec,
    c: &Conditions,
    (tx, ty): (f64, f64),
    wcs: &crate::fits::Wcs,
    img: &mut Array2<f64>,
    catalog: &mut Vec<CatalogLine>,
) {
    use model::*;
    let roll: f64 = rng.random_range(0.0..1.0);
    if roll >= CONTAMINANT_ANY {
        return;
    }
    let harmful = roll < CONTAMINANT_HARMFUL;
    let r = rng.random_range(CONTAMINANT_DISTANCE_ARCSEC) / s.survey.pixel_scale_arcsec;
    let a = rng.random_range(0.0..std::f64::consts::TAU);
    let (cx, cy) = (tx + r * a.cos(), ty + r * a.sin());
    let mag = c.vmag
        + if harmful {
            rng.random_range(CONTAMINANT_HARMFUL_DMAG)
        } else {
            rng.random_range(CONTAMINANT_HARMLESS_DMAG)
        };
    c.star(img, cx, cy, c.flux_of(mag));
    let (cra, cdec) = wcs.pixel_to_world(cx, cy);
    catalog.push((cra, cdec, mag, ""));
}

/// Saturation, bad columns, cosmic rays and a NaN warp edge, each with its mask bit. Returns
/// whether a NaN edge was drawn.
fn add_defects<R: Rng>(
    rng: &mut R,
    saturate_dn: f64,
    img: &mut Array2<f64>,
    mask: &mut Array2<f64>,
) -> bool {
    use model::*;
    let n = img.nrows();
    let area = (n * n) as f64 / (REFERENCE_SIDE_PX * REFERENCE_SIDE_PX);
    let bit = |name: &str| MASK_BITS.iter().find(|b| b.0 == name).map_or(0, |b| b.1) as f64;
    for (v, m) in img.iter_mut().zip(mask.iter_mut()) {
        if *v >= saturate_dn {
            *v = saturate_dn;
            *m = bit("SAT");
        }
    }
    if rng.random_bool(BAD_COLUMN_FRACTION) {
        for _ in 0..rng.random_range(BAD_COLUMNS) {
            let col = rng.random_range(0..n);
            for y in 0..n {
                img[[y, col]] += BAD_COLUMN_DN;
                mask[[y, col]] = bit("DETECTOR");
            }
        }
    }
    let n_cr = Poisson::new(COSMIC_RAYS * area.max(COSMIC_RAY_MIN_AREA))
        .map(|d| d.sample(rng) as usize)
        .unwrap_or(0);
    for _ in 0..n_cr {
        let (mut x, mut y) = (
            rng.random_range(0.0..n as f64),
            rng.random_range(0.0..n as f64),
        );
        let a = rng.random_range(0.0..std::f64::consts::TAU);
        let len = rng.random_range(COSMIC_RAY_LENGTH);
        let amp = rng.random_range(COSMIC_RAY_DN);
        for _ in 0..len {
            let (i, j) = (y as usize, x as usize);
            if i < n && j < n {
                img[[i, j]] += amp;
                mask[[i, j]] = bit("CR");
            }
            x += a.cos();
            y += a.sin();
        }
    }
    if !rng.random_bool(NAN_EDGE_FRACTION) {
        return false;
    }
    let side = rng.random_range(0..4);
    let depth = rng.random_range(NAN_EDGE_DEPTH) * n as f64;
    let tilt = rng.random_range(NAN_EDGE_TILT);
    for ((i, j), v) in img.indexed_iter_mut() {
        let (u, w) = match side {
            0 => (i as f64, j as f64),
            1 => ((n - 1 - i) as f64, j as f64),
            2 => (j as f64, i as f64),
            _ => ((n - 1 - j) as f64, i as f64),
        };
        if u < depth + tilt * (w - n as f64 / 2.0) {
            *v = f64::NAN;
            mask[[i, j]] = bit("BLANK");
        }
    }
    true
}

/// Writes an epoch's three FITS files under `dir` as `<stem>.fits`, `.mask.fits`, `.var.fits`.
pub fn write_epoch(ep: &Epoch, dir: &Path, stem: &str) -> Result<(), FitsError> {
    let mut keys = ep.spec.header_keys();
    keys.retain(|(k, _)| *k != "FPA.ZP");
    keys.push((
        "FPA.ZP",
        KeyValue::Real(ZP_45S + 2.5 * (ep.spec.exptime_s / 45.0f64).log10()),
    ));
    let mask_keys: Vec<(String, KeyValue)> = MASK_BITS
        .iter()
        .enumerate()
        .flat_map(|(i, (name, v))| {
            [
                (format!("MSKNAM{i:02}"), KeyValue::Text(name.to_string())),
                (format!("MSKVAL{i:02}"), KeyValue::Int(*v)),
            ]
        })
        .collect();
    let mk: Vec<(&str, KeyValue)> = mask_keys
        .iter()
        .map(|(k, v)| (k.as_str(), v.clone()))
        .collect();
    let mut img_keys = keys.clone();
    img_keys.extend(mk.iter().cloned());
    write_image(
        &dir.join(format!("{stem}.fits")),
        &ep.image,
        PixelType::Float32,
        &img_keys,
    )?;
    write_image(
        &dir.join(format!("{stem}.mask.fits")),
        &ep.mask,
        PixelType::Int32,
        &mk,
    )?;
    write_image(
        &dir.join(format!("{stem}.var.fits")),
        &ep.variance,
        PixelType::Float32,
        &[],
    )
}

/// The `truth` table (one row per image).
pub fn truth_batch(
    rows: &[ImageTruth],
) -> Result<RecordBatch, datafusion::arrow::error::ArrowError> {
    use DataType::*;
    let schema = Arc::new(Schema::new_with_metadata(
        vec![
            field(
                "image_id",
                Utf8,
                false,
                "",
                "image identifier (manifest image_path)",
            ),
            field("target_id", Utf8, false, "", "target"),
            field("epoch", Float64, false, "", "epoch number of the target"),
            field("mjd", Float64, false, "d", "MJD at exposure start"),
            field("binary", Boolean, false, "", "the target has a companion"),
            field(
                "separation_px",
                Float64,
                false,
                "px",
                "projected companion separation (0 for singles)",
            ),
            field("contrast_mag", Float64, true, "mag", "companion − primary"),
            field(
                "position_angle_rad",
                Float64,
                true,
                "rad",
                "companion direction from the motion",
            ),
            field("vmag", Float64, false, "mag", "target V"),
            field("fwhm_px", Float64, false, "px", "injected seeing"),
            field(
                "psf_eta",
                Float64,
                false,
                "",
                "injected PSF anisotropy η (intrinsic ellipticity)",
            ),
            field(
                "psf_beta",
                Float64,
                true,
                "",
                "injected Moffat β (NULL: Gaussian PSF)",
            ),
            field("trail_px", Float64, false, "px", "injected trail length"),
            field(
                "contaminant",
                Boolean,
                false,
                "",
                "the contamination rule (default configuration) flags the image: a catalogued static source within 3″, brighter than V + 5",
            ),
            field("nan_edge", Boolean, false, "", "a NaN warp edge was drawn"),
        ],
        schema_metadata(
            "truth",
            "injected truth of the synthetic survey, one row per image",
        ),
    ));
    let f = |g: &dyn Fn(&ImageTruth) -> f64| -> ArrayRef {
        Arc::new(rows.iter().map(|r| Some(g(r))).collect::<Float64Array>())
    };
    let fo = |g: &dyn Fn(&ImageTruth) -> f64| -> ArrayRef {
        Arc::new(
            rows.iter()
                .map(|r| Some(g(r)).filter(|v| v.is_finite()))
                .collect::<Float64Array>(),
        )
    };
    let b = |g: &dyn Fn(&ImageTruth) -> bool| -> ArrayRef {
        Arc::new(rows.iter().map(|r| Some(g(r))).collect::<BooleanArray>())
    };
    RecordBatch::try_new(
        schema,
        vec![
            Arc::new(
                rows.iter()
                    .map(|r| Some(r.image_path.as_str()))
                    .collect::<StringArray>(),
            ),
            Arc::new(
                rows.iter()
                    .map(|r| Some(r.target_id.as_str()))
                    .collect::<StringArray>(),
            ),
            f(&|r| r.epoch as f64),
            f(&|r| r.mjd),
            b(&|r| r.binary),
            f(&|r| r.separation_px),
            fo(&|r| r.contrast_mag),
            fo(&|r| r.position_angle_rad),
            f(&|r| r.vmag),
            f(&|r| r.fwhm_px),
            f(&|r| r.psf_eta),
            fo(&|r| r.psf_beta),
            f(&|r| r.trail_px),
            b(&|r| r.contaminant),
            b(&|r| r.nan_edge),
        ],
    )
}

/// Writes the whole survey into `dir` (created): `warps/`, `manifest.csv`, `catalog.csv`,
/// `targets.csv`, `truth.parquet`. Images in parallel; identical output for any thread count.
pub fn write_survey(
    s: &SurveySpec,
    dir: &Path,
    progress: &(dyn Fn() + Sync),
) -> Result<usize, SurveyError> {
    use rayon::prelude::*;
    let warps = dir.join("warps");
    std::fs::create_dir_all(&warps).map_err(|e| SurveyError::Io(warps.display().to_string(), e))?;
    let targets: Vec<Target> = (0..s.targets).map(|k| draw_target(s, k)).collect();
    let jobs: Vec<(usize, usize)> = (0..s.targets)
        .flat_map(|k| (0..s.images_per_target).map(move |e| (k, e)))
        .collect();
    let results: Vec<(String, ImageTruth, Vec<CatalogLine>)> = jobs
        .par_iter()
        .enumerate()
        .map(|(idx, &(k, e))| {
            let t = &targets[k];
            let mut ep = simulate_epoch(s, t, e, idx)?;
            let stem = format!("{}_e{e:02}", t.id);
            write_epoch(&ep, &warps, &stem)?;
            progress();
            let (ra, dec, dra, ddec) = ep.ephemeris;
            ep.truth.image_path = format!("warps/{stem}.fits");
            let line = format!(
                "warps/{stem}.fits,{},{ra:.9},{dec:.9},{dra:.6},{ddec:.6},{:.3},{:.8},{},{},warps/{stem}.mask.fits,warps/{stem}.var.fits",
                t.id, ep.truth.vmag, ep.spec.mjd, ep.spec.exptime_s, ep.spec.filter
            );
            Ok((line, ep.truth, ep.catalog))
        })
        .collect::<Result<_, FitsError>>()?;
    let atomic = |name: &str, text: String| -> Result<(), SurveyError> {
        write_file_atomic(&dir.join(name), text.as_bytes()).map_err(SurveyError::Table)
    };
    let mut manifest = String::from(
        "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,vmag,mjd,exptime_s,filter,mask_path,variance_path\n",
    );
    let mut catalog = String::from("ra,dec,mag,flags\n");
    for (line, _, cat) in &results {
        manifest.push_str(line);
        manifest.push('\n');
        for (ra, dec, mag, flags) in cat {
            catalog.push_str(&format!("{ra:.8},{dec:.8},{mag:.3},{flags}\n"));
        }
    }
    atomic("manifest.csv", manifest)?;
    atomic("catalog.csv", catalog)?;
    let mut tcsv = String::from(
        "target_id,family,type,a_au,v_opposition,diameter_km,binary,separation_arcsec,contrast_mag,period_days\n",
    );
    for t in &targets {
        let (sep, dm, per) =
            t.companion
                .map_or((String::new(), String::new(), String::new()), |c| {
                    (
                        format!("{:.4}", c.a_arcsec),
                        format!("{:.3}", c.contrast_mag),
                        format!("{:.3}", c.period_d),
                    )
                });
        tcsv.push_str(&format!(
            "{},{},{:?},{:.4},{:.3},{:.3},{},{sep},{dm},{per}\n",
            t.id,
            t.family,
            t.spectral_type,
            t.a_au,
            t.v_opposition,
            t.diameter_km,
            t.companion.is_some()
        ));
    }
    atomic("targets.csv", tcsv)?;
    let truth: Vec<ImageTruth> = results.into_iter().map(|r| r.1).collect();
    let batch = truth_batch(&truth).map_err(|e| {
        SurveyError::Table(TableError::Arrow {
            path: dir.join("truth.parquet"),
            source: e,
        })
    })?;
    write_parquet_atomic(&dir.join("truth.parquet"), batch.schema(), &[batch])
        .map_err(SurveyError::Table)?;
    Ok(truth.len())
}

/// Why a survey could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SurveyError {
    /// Writing a FITS file failed.
    #[error(transparent)]
    Fits(#[from] FitsError),
    /// Writing a text file failed.
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    /// Writing the truth table failed.
    #[error(transparent)]
    Table(TableError),
}
