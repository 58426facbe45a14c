//! The paper's headline numbers, recomputed from our kernels: opposition trails and Hill
//! angles (§3.1), the major-axis deviation of a close binary (§4.2, fig. 6) and the χ²
//! separation of a binary's cross-track profile (§5). Used by `binast demo` and the tests.

use serde::Serialize;

use crate::core::angle::residual_angle;
use crate::core::config::{CrossTrackParams, MomentParams};
use crate::core::error::CoreError;
use crate::kernels::KernelError;
use crate::kernels::crosstrack::{Profile, build_star_model, crosstrack_profile, fit_target};
use crate::kernels::noise::{NoiseModel, PoissonMethod};
use crate::kernels::psf::Companion;
use crate::kernels::psf::RenderParams;
use crate::kernels::stats::quantile_finite;
use crate::orbit::{SpectralType, hill_angle, opposition_trail};

use super::baseline::{BaselineSpec, run_configuration};
use super::stamp::{StampSpec, noisy_stamp, simulate_and_measure};

/// Median and 16/84 % quantiles of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// 16 % quantile.
    pub q16: f64,
    /// Median.
    pub median: f64,
    /// 84 % quantile.
    pub q84: f64,
}

impl Spread {
    /// Of the finite values of `v` (NaN fields when there are none).
    pub fn of(v: &[f64]) -> Spread {
        Spread {
            q16: quantile_finite(v, 0.16),
            median: quantile_finite(v, 0.5),
            q84: quantile_finite(v, 0.84),
        }
    }
}

/// Trail lengths at opposition for one survey.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrailRow {
    /// Survey profile name.
    pub survey: &'static str,
    /// Semi-major axis, au.
    pub a_au: f64,
    /// Trail, arcsec.
    pub trail_arcsec: f64,
    /// Trail, px.
    pub trail_px: f64,
}

/// Residual angles of one simulated configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResidualRow {
    /// What was simulated.
    pub label: String,
    /// Companion position angle from the trail, rad (NaN for a single asteroid).
    pub companion_angle_rad: f64,
    /// Residual angle of the measured major axis against the motion, rad.
    pub residual: Spread,
    /// Ellipticity.
    pub e: Spread,
}

/// Everything `binast demo` prints at this stage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperChecks {
    /// Opposition trails, PS1 (45 s) and LSST (15 s), a = 2 and 3 au.
    pub trails: Vec<TrailRow>,
    /// 0.5 r_H of a 10 km body at opposition, arcsec: (type, a, angle).
    pub half_hill_10km: Vec<(SpectralType, f64, f64)>,
    /// Realisations per simulated configuration.
    pub realisations: usize,
    /// Technique (i): single vs the fig. 6 binary (1 mag, 1.5 px, 2 px trail, ψ = ±1 rad).
    pub residuals: Vec<ResidualRow>,
    /// Technique (ii): χ² of single 2-px-trailed targets against a 15-star model.
    pub chi2_single: Spread,
    /// 99 % quantile of the single-target χ².
    pub chi2_single_q99: f64,
    /// χ² of a 1-mag binary one FWHM across the track.
    pub chi2_binary: Spread,
    /// Technique (i) hits against a Monte Carlo baseline of the same configuration.
    pub hits: HitCheck,
}

/// Hit rates of singles and of the fig. 6 binary against a freshly simulated baseline.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HitCheck {
    /// Baseline iterations (single asteroids in the map).
    pub baseline_iterations: u64,
    /// Non-empty cells of the map.
    pub nonempty_cells: usize,
    /// Hit fractions of the mean count (paper: 10 %, 1 %).
    pub bin_fractions: Vec<f64>,
    /// Fraction of single asteroids (2 px trail) that are hits, per fraction.
    pub single_hit_rate: Vec<f64>,
    /// Fraction of fig. 6 binaries (ψ = +1 rad) that are hits, per fraction.
    pub binary_hit_rate: Vec<f64>,
}

/// The PS1-like stamp of the paper's fig. 6 simulations: FWHM 5 px (1.3″), amplitude
/// 5000 DN, 2-px trail at 0.4 rad, in a 41-px stamp.
pub fn fig6_spec(k: u64, companion: Option<Companion>) -> StampSpec {
    StampSpec {
        size: 41,
        fwhm_px: 5.0,
        trail_px: 2.0,
        trail_angle: 0.4,
        amplitude_dn: 5000.0,
        // Sub-pixel positions cycle over a 10 × 10 grid.
        offset: (
            (k % 10) as f64 / 10.0 - 0.45,
            ((k / 10) % 10) as f64 / 10.0 - 0.45,
        ),
        companion,
    }
}

fn ps1_noise() -> NoiseModel {
    NoiseModel {
        gain_e_per_dn: 1.3,
        background_dn: 2000.0,
    }
}

fn residuals(label: &str, companion: Option<Companion>, n: usize, seed: u64) -> ResidualRow {
    // Fig. 6 cycles sub-pixel positions; `summarise` takes one spec, so run one per position.
    let p = MomentParams::default();
    let (mut r, mut e) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut img = ndarray::Array2::zeros((0, 0));
    for k in 0..n as u64 {
        let spec = fig6_spec(k, companion);
        let mut rng = crate::kernels::noise::item_rng(seed, k);
        if let Some(m) = simulate_and_measure(
            &spec,
            &RenderParams::default(),
            Some(&ps1_noise()),
            PoissonMethod::Exact,
            &p,
            &mut rng,
            &mut img,
        ) {
            r.push(residual_angle(m.shape.theta, spec.trail_angle));
            e.push(m.shape.e);
        }
    }
    ResidualRow {
        label: label.to_string(),
        companion_angle_rad: companion.map_or(f64::NAN, |c| c.position_angle),
        residual: Spread::of(&r),
        e: Spread::of(&e),
    }
}

fn profile(spec: &StampSpec, seed: u64, k: u64) -> Result<Profile, KernelError> {
    let img = noisy_stamp(spec, &ps1_noise(), seed, k);
    let c = 0.5 * (spec.size as f64 - 1.0);
    crosstrack_profile(
        img.view(),
        c + spec.offset.0,
        c + spec.offset.1,
        spec.trail_angle,
        spec.fwhm_px,
        &CrossTrackParams::default(),
    )
}

/// Recomputes the checks with `n` noise realisations per configuration, seeded by `seed`.
pub fn run(n: usize, seed: u64) -> Result<PaperChecks, PaperCheckError> {
    let mut trails = Vec::new();
    for (survey, exptime, scale) in [("ps1", 45.0, 0.26), ("lsst", 15.0, 0.20)] {
        for a in [2.0, 3.0] {
            let t = opposition_trail(a, exptime, scale)?;
            trails.push(TrailRow {
                survey,
                a_au: a,
                trail_arcsec: t.trail_arcsec,
                trail_px: t.trail_px,
            });
        }
    }
    let mut half_hill_10km = Vec::new();
    for t in [SpectralType::S, SpectralType::C] {
        for a in [2.0, 3.0] {
            half_hill_10km.push((t, a, hill_angle(10.0, t, a)?.half_hill_angle_arcsec));
        }
    }
    let fig6 = |psi: f64| Companion {
        separation: 1.5,
        position_angle: psi,
        contrast_mag: 1.0,
    };
    let residuals = vec![
        residuals("single asteroid", None, n, seed),
        residuals(
            "1-mag binary, 1.5 px, ψ = +1 rad",
            Some(fig6(1.0)),
            n,
            seed + 1,
        ),
        residuals(
            "1-mag binary, 1.5 px, ψ = −1 rad",
            Some(fig6(-1.0)),
            n,
            seed + 2,
        ),
    ];

    // Technique (ii): 15 round field stars of 3 000–20 000 DN make the model.
    let stars: Vec<Profile> = (0..15u64)
        .map(|k| {
            let spec = StampSpec {
                trail_px: 0.0,
                amplitude_dn: 3000.0 + 1200.0 * k as f64,
                ..fig6_spec(k * 7, None)
            };
            profile(&spec, seed + 3, k)
        })
        .collect::<Result<_, _>>()?;
    let model = build_star_model(&stars, 5.0, &CrossTrackParams::default())?;
    let chi2 = |companion: Option<Companion>, s: u64| -> Result<Vec<f64>, KernelError> {
        (0..n as u64)
            .map(|k| Ok(fit_target(&profile(&fig6_spec(k, companion), s, k)?, &model)?.chi2))
            .collect()
    };
    let singles = chi2(None, seed + 4)?;
    let across = Companion {
        separation: 5.0,
        position_angle: std::f64::consts::FRAC_PI_2,
        contrast_mag: 1.0,
    };
    let binaries = chi2(Some(across), seed + 5)?;
    let hits = hit_check(n, seed + 6)?;
    Ok(PaperChecks {
        hits,
        trails,
        half_hill_10km,
        realisations: n,
        residuals,
        chi2_single: Spread::of(&singles),
        chi2_single_q99: quantile_finite(&singles, 0.99),
        chi2_binary: Spread::of(&binaries),
    })
}

/// Simulates a 100·n-iteration baseline at the fig. 6 configuration (A 5000 DN, FWHM 5 px) and
/// looks n singles and n fig. 6 binaries (1 mag, 1.5 px, ψ = +1 rad), all with 2 px trails, up.
fn hit_check(n: usize, seed: u64) -> Result<HitCheck, KernelError> {
    let spec = BaselineSpec {
        amplitudes_dn: vec![5000.0],
        fwhms_px: vec![5.0],
        iterations: 100 * n as u64,
        seed,
        ..BaselineSpec::paper(crate::core::Survey::ps1())
    };
    let map = run_configuration(&spec, 0, 5000.0, 5.0, &|_| {})?;
    let fractions = vec![0.10, 0.01];
    let rate = |companion: Option<Companion>, s: u64| -> Vec<f64> {
        let mut img = ndarray::Array2::zeros((0, 0));
        let mut hits = vec![0usize; fractions.len()];
        for k in 0..n as u64 {
            let stamp = fig6_spec(k, companion);
            let mut rng = crate::kernels::noise::item_rng(s, k);
            let m = simulate_and_measure(
                &stamp,
                &RenderParams::default(),
                Some(&ps1_noise()),
                PoissonMethod::Exact,
                &spec.moments,
                &mut rng,
                &mut img,
            );
            let res = m.map(|m| residual_angle(m.shape.theta, stamp.trail_angle));
            if let Some(l) = res.and_then(|r| map.lookup(stamp.trail_px, r, &fractions)) {
                for (h, &hit) in hits.iter_mut().zip(&l.hits) {
                    *h += usize::from(hit);
                }
            }
        }
        hits.iter().map(|&h| h as f64 / n as f64).collect()
    };
    let fig6 = Companion {
        separation: 1.5,
        position_angle: 1.0,
        contrast_mag: 1.0,
    };
    Ok(HitCheck {
        baseline_iterations: map.iterations,
        nonempty_cells: map.n_nonempty(),
        single_hit_rate: rate(None, seed + 1),
        binary_hit_rate: rate(Some(fig6), seed + 2),
        bin_fractions: fractions,
    })
}

/// Why the checks could not run.
#[derive(Debug, thiserror::Error)]
pub enum PaperCheckError {
    /// Physics inputs out of range (not expected with the fixed inputs).
    #[error(transparent)]
    Physics(#[from] CoreError),
    /// A kernel failed (not expected with the fixed inputs).
    #[error(transparent)]
    Kernel(#[from] KernelError),
}
