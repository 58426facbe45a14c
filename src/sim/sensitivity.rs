//! Binary sensitivity of technique (i): for a grid of companion contrast × separation × trail
//! length × position angle, the fraction of binary realisations whose measurement falls in a
//! hit cell of the matching baseline (completeness), beside the fraction of single asteroids
//! with the same trail that do (false-positive rate). What the paper's figs. 6–7 sample by hand.
//!
//! Each realisation draws a trail direction uniform in [0, π/2] and a sub-pixel position, as
//! the baselines do; the companion's position angle is measured from the trail direction.
//! Realisation `r` of grid point `g` uses random stream `(g + 1)·2³² + r` (singles: `g` = 0…),
//! so results do not depend on the thread count.

use std::sync::Arc;

use datafusion::arrow::array::{ArrayRef, Float64Array, RecordBatch, UInt64Array};
use datafusion::arrow::datatypes::{DataType, Schema, SchemaRef};
use datafusion::arrow::error::ArrowError;
use rayon::prelude::*;
use serde::Serialize;

use crate::core::angle::residual_angle;
use crate::core::config::MomentParams;
use crate::core::survey::Survey;
use crate::kernels::KernelError;
use crate::kernels::baseline::{BaselineMap, choose_baseline};
use crate::kernels::noise::{NoiseModel, PoissonMethod, item_rng};
use crate::kernels::psf::Companion;
use crate::table::{TableError, field, schema_metadata, write_parquet_atomic};

use super::baseline::stamp_size;
use super::stamp::{StampSpec, random_orientation_draw};

/// The grid to evaluate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensitivitySpec {
    /// Gain and sky.
    pub survey: Survey,
    /// PSF amplitudes, DN.
    pub amplitudes_dn: Vec<f64>,
    /// Seeing FWHMs, px.
    pub fwhms_px: Vec<f64>,
    /// Companion contrasts, mag.
    pub contrasts_mag: Vec<f64>,
    /// Separations, px.
    pub separations_px: Vec<f64>,
    /// Trail lengths, px.
    pub trails_px: Vec<f64>,
    /// Companion position angles from the trail, rad.
    pub position_angles_rad: Vec<f64>,
    /// Realisations per grid point.
    pub realisations: u64,
    /// Run seed.
    pub seed: u64,
    /// Hit fractions of the mean bin count (paper: 0.10, 0.01).
    pub bin_fractions: Vec<f64>,
    /// Windowed-moment parameters (should match the baselines').
    pub moments: MomentParams,
    /// How the Poisson noise is drawn (should match the baselines').
    pub poisson: PoissonMethod,
}

/// One grid point at one hit fraction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensitivityRow {
    /// PSF amplitude, DN.
    pub amplitude_dn: f64,
    /// Seeing FWHM, px.
    pub fwhm_px: f64,
    /// Baseline used: amplitude, DN.
    pub baseline_amplitude_dn: f64,
    /// Baseline used: FWHM, px.
    pub baseline_fwhm_px: f64,
    /// Companion contrast, mag.
    pub contrast_mag: f64,
    /// Separation, px.
    pub separation_px: f64,
    /// Trail length, px.
    pub trail_px: f64,
    /// Companion position angle from the trail, rad.
    pub position_angle_rad: f64,
    /// Hit fraction of the mean bin count.
    pub bin_fraction: f64,
    /// Binary realisations.
    pub realisations: u64,
    /// Fraction of binaries in hit cells.
    pub completeness: f64,
    /// Binomial standard error of `completeness`.
    pub completeness_err: f64,
    /// Fraction of single asteroids (same trail) in hit cells.
    pub false_positive_rate: f64,
    /// Binomial standard error of `false_positive_rate`.
    pub false_positive_err: f64,
    /// Median |residual| of the binaries, rad.
    pub binary_abs_residual_median: f64,
    /// Median |residual| of the singles, rad.
    pub single_abs_residual_median: f64,
}

/// Hits per fraction and |residual|s of `n` realisations.
struct Tally {
    hits: Vec<u64>,
    abs_residual: Vec<f64>,
    n: u64,
}

#[allow(clippy::too_many_arguments)]
fn tally(
    spec: &SensitivitySpec,
    map: &BaselineMap,
    amplitude: f64,
    fwhm: f64,
    trail: f64,
    companion: Option<Companion>,
    stream_base: u64,
) -> Tally {
    let noise = NoiseModel::from(&spec.survey);
    let mut img = ndarray::Array2::zeros((0, 0));
    let mut hits = vec![0u64; spec.bin_fractions.len()];
    let mut abs_residual = Vec::with_capacity(spec.realisations as usize);
    for r in 0..spec.realisations {
        let mut rng = item_rng(spec.seed, stream_base + r);
        let template = StampSpec {
            size: stamp_size(fwhm, &spec.moments)
                + 2 * companion.map_or(0, |c| c.separation.ceil() as usize),
            fwhm_px: fwhm,
            trail_px: trail,
            trail_angle: 0.0,
            amplitude_dn: amplitude,
            offset: (0.0, 0.0),
            companion,
        };
        let (stamp, m) = random_orientation_draw(
            &template,
            &noise,
            spec.poisson,
            &spec.moments,
            &mut rng,
            &mut img,
        );
        // An unusable measurement or one off the map counts as no hit (not a detection).
        let Some(m) = m else { continue };
        let angle = stamp.trail_angle;
        let res = residual_angle(m.shape.theta, angle);
        abs_residual.push(res.abs());
        if let Some(l) = map.lookup(trail, res, &spec.bin_fractions) {
            for (h, &is_hit) in hits.iter_mut().zip(&l.hits) {
                *h += u64::from(is_hit);
            }
        }
    }
    Tally {
        hits,
        abs_residual,
        n: spec.realisations,
    }
}

fn rate(k: u64, n: u64) -> (f64, f64) {
    let p = k as f64 / n as f64;
    (p, (p * (1.0 - p) / n as f64).sqrt())
}

/// Evaluates the grid against `maps` (nearest baseline per amplitude and FWHM).
pub fn run(
    spec: &SensitivitySpec,
    maps: &[BaselineMap],
) -> Result<Vec<SensitivityRow>, KernelError> {
    if spec.realisations == 0 || spec.realisations >= 1 << 32 {
        return Err(KernelError::InvalidParameter {
            name: "realisations",
            value: spec.realisations as f64,
            reason: "must be 1..2^32",
        });
    }
    let check = |name: &'static str, values: &[f64], ok: fn(f64) -> bool, reason: &'static str| {
        match values.iter().find(|v| !ok(**v)) {
            Some(&value) => Err(KernelError::InvalidParameter {
                name,
                value,
                reason,
            }),
            None => Ok(()),
        }
    };
    check(
        "amplitude_dn",
        &spec.amplitudes_dn,
        |v| v > 0.0 && v.is_finite(),
        "must be > 0",
    )?;
    check(
        "fwhm_px",
        &spec.fwhms_px,
        |v| v >= 1.0 && v.is_finite(),
        "must be ≥ 1 px",
    )?;
    check(
        "trail_px",
        &spec.trails_px,
        |v| v >= 0.0 && v.is_finite(),
        "must be ≥ 0",
    )?;
    check(
        "separation_px",
        &spec.separations_px,
        |v| v >= 0.0 && v.is_finite(),
        "must be ≥ 0",
    )?;
    check(
        "contrast_mag",
        &spec.contrasts_mag,
        f64::is_finite,
        "must be finite",
    )?;
    check(
        "position_angle_rad",
        &spec.position_angles_rad,
        f64::is_finite,
        "must be finite",
    )?;
    // Grid points in a fixed order; singles are keyed by (amplitude, FWHM, trail).
    let mut singles = Vec::new();
    let mut binaries = Vec::new();
    for &a in &spec.amplitudes_dn {
        for &f in &spec.fwhms_px {
            let map = choose_baseline(maps, a, f).ok_or(KernelError::InvalidParameter {
                name: "baselines",
                value: f64::NAN,
                reason: "no baseline map to compare with",
            })?;
            for &t in &spec.trails_px {
                singles.push((a, f, t, map));
                for &dm in &spec.contrasts_mag {
                    for &s in &spec.separations_px {
                        for &pa in &spec.position_angles_rad {
                            let c = Companion {
                                separation: s,
                                position_angle: pa,
                                contrast_mag: dm,
                            };
                            binaries.push((a, f, t, singles.len() - 1, c, map));
                        }
                    }
                }
            }
        }
    }
    let single_tallies: Vec<Tally> = singles
        .par_iter()
        .enumerate()
        .map(|(g, &(a, f, t, map))| tally(spec, map, a, f, t, None, (g as u64) << 32))
        .collect();
    let offset = singles.len() as u64;
    let binary_tallies: Vec<Tally> = binaries
        .par_iter()
        .enumerate()
        .map(|(g, &(a, f, t, _, c, map))| {
            tally(spec, map, a, f, t, Some(c), (offset + g as u64) << 32)
        })
        .collect();
    let median = |v: &[f64]| crate::kernels::stats::quantile_finite(v, 0.5);
    let mut rows = Vec::new();
    for (&(a, f, t, si, c, map), b) in binaries.iter().zip(&binary_tallies) {
        let s = &single_tallies[si];
        for (k, &frac) in spec.bin_fractions.iter().enumerate() {
            let (cp, ce) = rate(b.hits[k], b.n);
            let (fp, fe) = rate(s.hits[k], s.n);
            rows.push(SensitivityRow {
                amplitude_dn: a,
                fwhm_px: f,
                baseline_amplitude_dn: map.amplitude_dn,
                baseline_fwhm_px: map.fwhm_px,
                contrast_mag: c.contrast_mag,
                separation_px: c.separation,
                trail_px: t,
                position_angle_rad: c.position_angle,
                bin_fraction: frac,
                realisations: b.n,
                completeness: cp,
                completeness_err: ce,
                false_positive_rate: fp,
                false_positive_err: fe,
                binary_abs_residual_median: median(&b.abs_residual),
                single_abs_residual_median: median(&s.abs_residual),
            });
        }
    }
    Ok(rows)
}

/// Completeness at `bin_fraction` for one (amplitude, FWHM, contrast), averaged over the
/// position angles of the grid: `grid[i][j]` for `separations[i]` and `trails[j]` (NaN where
/// the grid has no row).
pub fn completeness_grid(
    rows: &[SensitivityRow],
    (amplitude_dn, fwhm_px, contrast_mag, bin_fraction): (f64, f64, f64, f64),
    separations: &[f64],
    trails: &[f64],
) -> Vec<Vec<f64>> {
    separations
        .iter()
        .map(|&s| {
            trails
                .iter()
                .map(|&t| {
                    let sel: Vec<f64> = rows
                        .iter()
                        .filter(|r| {
                            (r.amplitude_dn, r.fwhm_px, r.contrast_mag, r.bin_fraction)
                                == (amplitude_dn, fwhm_px, contrast_mag, bin_fraction)
                                && r.separation_px == s
                                && r.trail_px == t
                        })
                        .map(|r| r.completeness)
                        .collect();
                    if sel.is_empty() {
                        f64::NAN
                    } else {
                        sel.iter().sum::<f64>() / sel.len() as f64
                    }
                })
                .collect()
        })
        .collect()
}

/// False-positive rate at `bin_fraction` for one (amplitude, FWHM), per trail of `trails`
/// (NaN where the grid has no row).
pub fn false_positive_by_trail(
    rows: &[SensitivityRow],
    (amplitude_dn, fwhm_px, bin_fraction): (f64, f64, f64),
    trails: &[f64],
) -> Vec<f64> {
    trails
        .iter()
        .map(|&t| {
            rows.iter()
                .find(|r| {
                    (r.amplitude_dn, r.fwhm_px, r.bin_fraction)
                        == (amplitude_dn, fwhm_px, bin_fraction)
                        && r.trail_px == t
                })
                .map_or(f64::NAN, |r| r.false_positive_rate)
        })
        .collect()
}

/// The `sensitivity` table's schema (one row per grid point and hit fraction).
pub fn schema() -> SchemaRef {
    use DataType::*;
    let f = |n: &str, u: &str, d: &str| field(n, Float64, false, u, d);
    Arc::new(Schema::new_with_metadata(
        vec![
            f(
                "amplitude_dn",
                "DN",
                "PSF amplitude of the simulated system (total flux)",
            ),
            f("fwhm_px", "px", "seeing FWHM"),
            f(
                "baseline_amplitude_dn",
                "DN",
                "amplitude of the baseline map used",
            ),
            f("baseline_fwhm_px", "px", "FWHM of the baseline map used"),
            f("contrast_mag", "mag", "companion minus primary magnitude"),
            f("separation_px", "px", "primary-companion separation"),
            f("trail_px", "px", "trail length"),
            f(
                "position_angle_rad",
                "rad",
                "companion position angle from the trail direction",
            ),
            f(
                "bin_fraction",
                "",
                "hit when the cell count is below this fraction of the mean count",
            ),
            field(
                "realisations",
                UInt64,
                false,
                "",
                "binary (and single) realisations",
            ),
            f(
                "completeness",
                "",
                "fraction of binaries measured in hit cells",
            ),
            f(
                "completeness_err",
                "",
                "binomial standard error of completeness",
            ),
            f(
                "false_positive_rate",
                "",
                "fraction of singles with the same trail in hit cells",
            ),
            f(
                "false_positive_err",
                "",
                "binomial standard error of false_positive_rate",
            ),
            f(
                "binary_abs_residual_median",
                "rad",
                "median |major axis - motion| of the binaries",
            ),
            f(
                "single_abs_residual_median",
                "rad",
                "median |major axis - motion| of the singles",
            ),
        ],
        schema_metadata(
            "sensitivity",
            "technique (i) completeness and false-positive rate over a binary grid",
        ),
    ))
}

/// The rows as one record batch.
pub fn to_batch(rows: &[SensitivityRow]) -> Result<RecordBatch, ArrowError> {
    let col = |g: fn(&SensitivityRow) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(rows.iter().map(g).collect::<Vec<_>>()))
    };
    RecordBatch::try_new(
        schema(),
        vec![
            col(|r| r.amplitude_dn),
            col(|r| r.fwhm_px),
            col(|r| r.baseline_amplitude_dn),
            col(|r| r.baseline_fwhm_px),
            col(|r| r.contrast_mag),
            col(|r| r.separation_px),
            col(|r| r.trail_px),
            col(|r| r.position_angle_rad),
            col(|r| r.bin_fraction),
            Arc::new(UInt64Array::from(
                rows.iter().map(|r| r.realisations).collect::<Vec<_>>(),
            )),
            col(|r| r.completeness),
            col(|r| r.completeness_err),
            col(|r| r.false_positive_rate),
            col(|r| r.false_positive_err),
            col(|r| r.binary_abs_residual_median),
            col(|r| r.single_abs_residual_median),
        ],
    )
}

/// Writes the rows to `path` atomically.
pub fn write(path: &std::path::Path, rows: &[SensitivityRow]) -> Result<(), TableError> {
    let batch = to_batch(rows).map_err(|source| TableError::Arrow {
        path: path.to_path_buf(),
        source,
    })?;
    write_parquet_atomic(path, schema(), &[batch])
}
