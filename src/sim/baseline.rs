//! Monte Carlo baselines of solitary trailed asteroids (paper §4.2, fig. 11).
//!
//! For each (amplitude, FWHM) configuration, `iterations` single asteroids are drawn with a
//! trail length uniform in `trail_range_px`, a direction uniform in [0, π/2] (ellipses have two
//! axes of symmetry, so this covers every direction up to reflection), and a sub-pixel position
//! uniform in the pixel; each is rendered, given Poisson noise from the survey's gain and sky,
//! and measured with the windowed moments started at the stamp centre (as the ephemeris
//! position would be). The residual of the major axis against the true motion is binned with
//! the trail length in a fixed hex lattice.
//!
//! Asteroid `i` of configuration `c` draws everything from random stream `c·2⁴⁰ + i` of the run
//! seed, and counts are integer sums, so a map is identical for any thread count. Memory is one
//! count vector and one stamp per worker, whatever the number of iterations.

use rayon::prelude::*;
use serde::Serialize;

use crate::core::angle::residual_angle;
use crate::core::config::MomentParams;
use crate::core::survey::Survey;
use crate::core::units::fwhm_to_sigma;
use crate::kernels::KernelError;
use crate::kernels::baseline::BaselineMap;
use crate::kernels::hexbin::HexGrid;
use crate::kernels::noise::{NoiseModel, PoissonMethod, item_rng};
use crate::table::baselines::BaselineRun;
use rand::Rng;

use super::stamp::{StampSpec, random_orientation_draw};

/// Largest number of iterations per configuration (the stream layout reserves 2⁴⁰).
pub const MAX_ITERATIONS: u64 = 1 << 40;

/// Everything that defines a set of baselines.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BaselineSpec {
    /// Gain and sky come from here.
    pub survey: Survey,
    /// PSF amplitudes, DN.
    pub amplitudes_dn: Vec<f64>,
    /// Seeing FWHMs, px.
    pub fwhms_px: Vec<f64>,
    /// Asteroids per configuration.
    pub iterations: u64,
    /// Run seed.
    pub seed: u64,
    /// Trail lengths are uniform in [min, max], px; also the map's x extent.
    pub trail_range_px: (f64, f64),
    /// Hexagons across the trail axis and the residual axis.
    pub grid_size: (usize, usize),
    /// Windowed-moment parameters.
    pub moments: MomentParams,
    /// How the Poisson noise is drawn.
    pub poisson: PoissonMethod,
}

impl BaselineSpec {
    /// The paper's grid (amplitudes 5000, 4000, 3000, 2000 DN × FWHM 4–8 px), 10⁶ iterations,
    /// trails up to [`default_max_trail_px`], a 20 × 36 lattice (≈ 0.2 px × 5° cells).
    pub fn paper(survey: Survey) -> BaselineSpec {
        let max = default_max_trail_px(&survey);
        BaselineSpec {
            survey,
            amplitudes_dn: vec![5000.0, 4000.0, 3000.0, 2000.0],
            fwhms_px: vec![4.0, 5.0, 6.0, 7.0, 8.0],
            iterations: 1_000_000,
            seed: 1,
            trail_range_px: (0.0, max),
            grid_size: (20, 36),
            moments: MomentParams::default(),
            poisson: PoissonMethod::Exact,
        }
    }

    /// The hex lattice every map of this spec uses: trail range × (−π/2, π/2].
    pub fn grid(&self) -> Result<HexGrid, KernelError> {
        let h = std::f64::consts::FRAC_PI_2;
        HexGrid::new(
            self.trail_range_px,
            (-h, h),
            self.grid_size.0,
            self.grid_size.1,
        )
    }

    /// The run-level parameters the baselines table stores.
    pub fn run_record(&self) -> BaselineRun {
        BaselineRun {
            survey: self.survey.name.clone(),
            seed: self.seed,
            gain_e_per_dn: self.survey.gain_e_per_dn,
            background_dn: self.survey.background_dn,
            moments: self.moments.clone(),
            poisson: self.poisson,
        }
    }

    /// (amplitude, FWHM) pairs in table order: FWHM outer, amplitude inner.
    pub fn configurations(&self) -> Vec<(f64, f64)> {
        self.fwhms_px
            .iter()
            .flat_map(|&f| self.amplitudes_dn.iter().map(move |&a| (a, f)))
            .collect()
    }

    /// Checks the spec; errors name the offending field.
    pub fn validate(&self) -> Result<(), KernelError> {
        let bad = |name, value, reason| {
            Err(KernelError::InvalidParameter {
                name,
                value,
                reason,
            })
        };
        if self.iterations == 0 || self.iterations > MAX_ITERATIONS {
            return bad("iterations", self.iterations as f64, "must be 1..=2^40");
        }
        let (lo, hi) = self.trail_range_px;
        if !(lo >= 0.0 && hi > lo && hi.is_finite()) {
            return bad("trail_range_px", hi, "must satisfy 0 ≤ min < max");
        }
        if self.amplitudes_dn.is_empty() || self.fwhms_px.is_empty() {
            return bad(
                "configurations",
                0.0,
                "need at least one amplitude and one FWHM",
            );
        }
        for &a in &self.amplitudes_dn {
            if !(a > 0.0 && a.is_finite()) {
                return bad("amplitude_dn", a, "must be > 0");
            }
        }
        for &f in &self.fwhms_px {
            if !(f >= 1.0 && f.is_finite()) {
                return bad("fwhm_px", f, "must be ≥ 1 px");
            }
        }
        self.grid().map(|_| ())
    }
}

/// Longest default trail: twice the opposition trail of an a = 2 au circular orbit in the
/// survey's exposure (covers the inner belt at opposition and the longer exposures in the
/// archive), rounded up to 0.5 px. PS1 (45 s): 4.5 px; LSST (15 s): 2.0 px.
pub fn default_max_trail_px(survey: &Survey) -> f64 {
    let t = crate::orbit::opposition_trail(2.0, survey.exptime_s, survey.pixel_scale_arcsec)
        .map(|t| t.trail_px)
        .unwrap_or(2.0);
    (2.0 * t / 0.5).ceil() * 0.5
}

/// One simulated single asteroid: the drawn trail and the measured residual (NaN if the
/// measurement was unusable).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SingleDraw {
    /// Trail length, px.
    pub trail_px: f64,
    /// Trail direction, rad.
    pub trail_angle: f64,
    /// Major axis minus motion, rad.
    pub residual: f64,
    /// Ellipticity.
    pub e: f64,
}

/// Side of the square stamp for a configuration: the moment box (extent·σ) plus 1 px slack on
/// each side for the centroid's movement, odd. Noise is the dominant cost of an iteration and
/// scales with the pixel count, so the stamp holds no pixel the measurement cannot reach (a
/// centroid that moves further is flagged `WINDOW_OFF_STAMP`, and its box loses only pixels of
/// weight ≤ e^(−8)).
pub fn stamp_size(fwhm_px: f64, p: &MomentParams) -> usize {
    let reach = p.extent_sigma * fwhm_to_sigma(fwhm_px);
    2 * (reach + 1.0).ceil() as usize + 1
}

/// Draws and measures asteroid `index` of configuration `config` (see the module docs), using
/// `img` as scratch.
pub fn draw_single(
    spec: &BaselineSpec,
    config: u64,
    index: u64,
    amplitude_dn: f64,
    fwhm_px: f64,
    img: &mut ndarray::Array2<f64>,
) -> SingleDraw {
    let mut rng = item_rng(spec.seed, (config << 40) | index);
    let (lo, hi) = spec.trail_range_px;
    let trail_px = lo + (hi - lo) * rng.random::<f64>();
    let template = StampSpec {
        size: stamp_size(fwhm_px, &spec.moments),
        fwhm_px,
        trail_px,
        trail_angle: 0.0,
        amplitude_dn,
        offset: (0.0, 0.0),
        companion: None,
    };
    let noise = NoiseModel::from(&spec.survey);
    let (stamp, m) = random_orientation_draw(
        &template,
        &noise,
        spec.poisson,
        &spec.moments,
        &mut rng,
        img,
    );
    let trail_angle = stamp.trail_angle;
    let (residual, e) = match m {
        Some(m) => (residual_angle(m.shape.theta, trail_angle), m.shape.e),
        None => (f64::NAN, f64::NAN),
    };
    SingleDraw {
        trail_px,
        trail_angle,
        residual,
        e,
    }
}

/// Iterations handed to a worker at a time (also the progress granularity).
const CHUNK: u64 = 4096;

/// Runs configuration number `config` of `spec` (amplitude, FWHM), in parallel on the current
/// rayon pool. `progress` is called with the number of iterations finished since its last call.
pub fn run_configuration(
    spec: &BaselineSpec,
    config: u64,
    amplitude_dn: f64,
    fwhm_px: f64,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<BaselineMap, KernelError> {
    spec.validate()?;
    let grid = spec.grid()?;
    let n_chunks = spec.iterations.div_ceil(CHUNK);
    let empty = || BaselineMap::new(amplitude_dn, fwhm_px, grid);
    let map = (0..n_chunks)
        .into_par_iter()
        .fold(
            || (empty(), ndarray::Array2::zeros((0, 0))),
            |(mut map, mut img), chunk| {
                let start = chunk * CHUNK;
                let end = (start + CHUNK).min(spec.iterations);
                for i in start..end {
                    let d = draw_single(spec, config, i, amplitude_dn, fwhm_px, &mut img);
                    map.iterations += 1;
                    if !d.residual.is_finite() {
                        map.failed += 1;
                    } else if let Some(cell) = grid.cell_of(d.trail_px, d.residual) {
                        map.counts[cell] += 1;
                    } else {
                        map.outside += 1;
                    }
                }
                progress(end - start);
                (map, img)
            },
        )
        .map(|(m, _)| m)
        .reduce(empty, |mut a, b| {
            a.merge(&b);
            a
        });
    Ok(map)
}

/// Runs every configuration of `spec` in table order.
pub fn run_all(
    spec: &BaselineSpec,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Vec<BaselineMap>, KernelError> {
    spec.configurations()
        .iter()
        .enumerate()
        .map(|(c, &(a, f))| run_configuration(spec, c as u64, a, f, progress))
        .collect()
}
