//! The `baselines` table: one row per hex cell per (amplitude, FWHM) configuration, with the
//! run's parameters repeated on every row so each file is self-describing (Parquet's
//! dictionary and run-length encodings make the repetition almost free).

use std::path::Path;
use std::sync::Arc;

use datafusion::arrow::array::{
    Array, ArrayRef, Float64Array, RecordBatch, StringArray, UInt32Array, UInt64Array,
};
use datafusion::arrow::datatypes::{DataType, Schema, SchemaRef};

use super::io::{TableError, read_parquet, write_parquet_atomic};
use super::{field, schema_metadata};
use crate::core::config::MomentParams;
use crate::kernels::baseline::BaselineMap;
use crate::kernels::hexbin::HexGrid;
use crate::kernels::noise::PoissonMethod;

/// Run-level parameters stored with the maps.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineRun {
    /// Survey profile name.
    pub survey: String,
    /// Run seed.
    pub seed: u64,
    /// Gain used for the noise, e⁻/DN.
    pub gain_e_per_dn: f64,
    /// Sky used for the noise, DN.
    pub background_dn: f64,
    /// Moment parameters of the measurement.
    pub moments: MomentParams,
    /// How the Poisson noise was drawn.
    pub poisson: PoissonMethod,
}

/// The table's schema.
pub fn schema() -> SchemaRef {
    use DataType::*;
    Arc::new(Schema::new_with_metadata(
        vec![
            field(
                "survey",
                Utf8,
                false,
                "",
                "survey profile whose gain and sky made the noise",
            ),
            field(
                "amplitude_dn",
                Float64,
                false,
                "DN",
                "PSF amplitude: peak of the untrailed Gaussian holding the total flux",
            ),
            field(
                "fwhm_px",
                Float64,
                false,
                "px",
                "seeing FWHM of the simulated PSF and of the moment window",
            ),
            field(
                "cell",
                UInt32,
                false,
                "",
                "hex-cell index (matplotlib hexbin numbering, see binast::kernels::hexbin)",
            ),
            field(
                "trail_px",
                Float64,
                false,
                "px",
                "cell centre: trail length",
            ),
            field(
                "residual_rad",
                Float64,
                false,
                "rad",
                "cell centre: major-axis angle minus motion angle, in (-pi/2, pi/2]",
            ),
            field(
                "count",
                UInt64,
                false,
                "",
                "simulated single asteroids measured in this cell",
            ),
            field(
                "mean_count",
                Float64,
                false,
                "",
                "mean count over the non-empty cells of this configuration",
            ),
            field(
                "n_nonempty",
                UInt32,
                false,
                "",
                "non-empty cells of this configuration",
            ),
            field(
                "iterations",
                UInt64,
                false,
                "",
                "asteroids simulated for this configuration",
            ),
            field(
                "failed",
                UInt64,
                false,
                "",
                "of those, measurements flagged unusable (not binned)",
            ),
            field(
                "outside",
                UInt64,
                false,
                "",
                "of those, measurements outside the map extents (not binned)",
            ),
            field("seed", UInt64, false, "", "run seed"),
            field(
                "trail_min_px",
                Float64,
                false,
                "px",
                "map extent: shortest trail",
            ),
            field(
                "trail_max_px",
                Float64,
                false,
                "px",
                "map extent: longest trail",
            ),
            field(
                "residual_min_rad",
                Float64,
                false,
                "rad",
                "map extent: lowest residual",
            ),
            field(
                "residual_max_rad",
                Float64,
                false,
                "rad",
                "map extent: highest residual",
            ),
            field(
                "grid_nx",
                UInt32,
                false,
                "",
                "hexagons across the trail axis",
            ),
            field(
                "grid_ny",
                UInt32,
                false,
                "",
                "hexagons across the residual axis",
            ),
            field(
                "gain_e_per_dn",
                Float64,
                false,
                "e-/DN",
                "gain of the Poisson noise",
            ),
            field(
                "background_dn",
                Float64,
                false,
                "DN",
                "sky level of the Poisson noise",
            ),
            field(
                "poisson_method",
                Utf8,
                false,
                "",
                "how Poisson deviates were drawn: exact, or normal>=L (normal approximation for means of at least L electrons)",
            ),
            field(
                "moment_max_iterations",
                UInt32,
                false,
                "",
                "windowed centroid: iterations at most",
            ),
            field(
                "moment_tolerance_px",
                Float64,
                false,
                "px",
                "windowed centroid: convergence step",
            ),
            field(
                "moment_max_shift_fwhm",
                Float64,
                false,
                "FWHM",
                "windowed centroid: largest shift before flagging",
            ),
            field(
                "moment_extent_sigma",
                Float64,
                false,
                "sigma",
                "windowed moments: summation box half-width",
            ),
        ],
        schema_metadata(
            "baselines",
            "hex-bin counts of simulated single asteroids in (trail length, residual angle)",
        ),
    ))
}

/// One record batch holding every cell of every map.
pub fn to_batch(maps: &[BaselineMap], run: &BaselineRun) -> Result<RecordBatch, TableError> {
    let n: usize = maps.iter().map(|m| m.counts.len()).sum();
    // One value per (map, cell), in table order.
    fn per_cell<T>(maps: &[BaselineMap], f: impl Fn(&BaselineMap, usize) -> T) -> Vec<T> {
        maps.iter()
            .flat_map(|m| (0..m.counts.len()).map(move |c| (m, c)))
            .map(|(m, c)| f(m, c))
            .collect()
    }
    let f64s = |f: &dyn Fn(&BaselineMap, usize) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(per_cell(maps, f)))
    };
    let u64s = |f: &dyn Fn(&BaselineMap, usize) -> u64| -> ArrayRef {
        Arc::new(UInt64Array::from(per_cell(maps, f)))
    };
    let u32s = |f: &dyn Fn(&BaselineMap, usize) -> u32| -> ArrayRef {
        Arc::new(UInt32Array::from(per_cell(maps, f)))
    };
    let centre = |m: &BaselineMap, c: usize| m.grid.centre(c).unwrap_or((f64::NAN, f64::NAN));
    let mp = &run.moments;
    let columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(vec![run.survey.as_str(); n])),
        f64s(&|m, _| m.amplitude_dn),
        f64s(&|m, _| m.fwhm_px),
        u32s(&|_, c| c as u32),
        f64s(&|m, c| centre(m, c).0),
        f64s(&|m, c| centre(m, c).1),
        u64s(&|m, c| m.counts[c]),
        f64s(&|m, _| m.mean_count()),
        u32s(&|m, _| m.n_nonempty() as u32),
        u64s(&|m, _| m.iterations),
        u64s(&|m, _| m.failed),
        u64s(&|m, _| m.outside),
        u64s(&|_, _| run.seed),
        f64s(&|m, _| m.grid.x_min),
        f64s(&|m, _| m.grid.x_max),
        f64s(&|m, _| m.grid.y_min),
        f64s(&|m, _| m.grid.y_max),
        u32s(&|m, _| m.grid.nx as u32),
        u32s(&|m, _| m.grid.ny as u32),
        f64s(&|_, _| run.gain_e_per_dn),
        f64s(&|_, _| run.background_dn),
        Arc::new(StringArray::from(vec![run.poisson.label(); n])),
        u32s(&|_, _| mp.max_iterations as u32),
        f64s(&|_, _| mp.tolerance_px),
        f64s(&|_, _| mp.max_shift_fwhm),
        f64s(&|_, _| mp.extent_sigma),
    ];
    RecordBatch::try_new(schema(), columns).map_err(|source| TableError::Arrow {
        path: "<baselines>".into(),
        source,
    })
}

/// Writes the maps to `path` atomically.
pub fn write(path: &Path, maps: &[BaselineMap], run: &BaselineRun) -> Result<(), TableError> {
    let batch = to_batch(maps, run)?;
    write_parquet_atomic(path, schema(), &[batch])
}

fn column<'a, T: 'static>(
    b: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a T, TableError> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| TableError::Schema {
            path: path.to_path_buf(),
            reason: format!("not a baselines table: column `{name}` missing or of the wrong type"),
        })
}

/// Reads a baselines table back into maps (one per (amplitude, FWHM)), in file order.
pub fn read(path: &Path) -> Result<(Vec<BaselineMap>, BaselineRun), TableError> {
    let (_, batches) = read_parquet(path)?;
    let mut maps: Vec<BaselineMap> = Vec::new();
    let mut run: Option<BaselineRun> = None;
    let schema_err = |reason: String| TableError::Schema {
        path: path.to_path_buf(),
        reason,
    };
    for b in &batches {
        let survey = column::<StringArray>(b, "survey", path)?;
        let f = |n| column::<Float64Array>(b, n, path);
        let u = |n| column::<UInt64Array>(b, n, path);
        let u32c = |n| column::<UInt32Array>(b, n, path);
        let (amp, fwhm) = (f("amplitude_dn")?, f("fwhm_px")?);
        let (cell, count) = (u32c("cell")?, u("count")?);
        let (iters, failed, outside, seed) =
            (u("iterations")?, u("failed")?, u("outside")?, u("seed")?);
        let ext = [
            f("trail_min_px")?,
            f("trail_max_px")?,
            f("residual_min_rad")?,
            f("residual_max_rad")?,
        ];
        let (gnx, gny) = (u32c("grid_nx")?, u32c("grid_ny")?);
        let (gain, bg) = (f("gain_e_per_dn")?, f("background_dn")?);
        let poisson = column::<StringArray>(b, "poisson_method", path)?;
        let (mi, mt, ms, me) = (
            u32c("moment_max_iterations")?,
            f("moment_tolerance_px")?,
            f("moment_max_shift_fwhm")?,
            f("moment_extent_sigma")?,
        );
        for r in 0..b.num_rows() {
            if run.is_none() {
                run = Some(BaselineRun {
                    survey: survey.value(r).to_string(),
                    seed: seed.value(r),
                    gain_e_per_dn: gain.value(r),
                    background_dn: bg.value(r),
                    poisson: PoissonMethod::from_label(poisson.value(r)).ok_or_else(|| {
                        schema_err(format!(
                            "row {r}: unknown poisson_method `{}`",
                            poisson.value(r)
                        ))
                    })?,
                    moments: MomentParams {
                        max_iterations: mi.value(r) as usize,
                        tolerance_px: mt.value(r),
                        max_shift_fwhm: ms.value(r),
                        extent_sigma: me.value(r),
                    },
                });
            }
            let (a, w) = (amp.value(r), fwhm.value(r));
            let is_current = maps
                .last()
                .is_some_and(|m| m.amplitude_dn == a && m.fwhm_px == w);
            if !is_current {
                let grid = HexGrid::new(
                    (ext[0].value(r), ext[1].value(r)),
                    (ext[2].value(r), ext[3].value(r)),
                    gnx.value(r) as usize,
                    gny.value(r) as usize,
                )
                .map_err(|e| schema_err(format!("row {r}: {e}")))?;
                let mut m = BaselineMap::new(a, w, grid);
                m.iterations = iters.value(r);
                m.failed = failed.value(r);
                m.outside = outside.value(r);
                maps.push(m);
            }
            let m = maps.last_mut().ok_or_else(|| schema_err("empty".into()))?;
            let c = cell.value(r) as usize;
            if c >= m.counts.len() {
                return Err(schema_err(format!("row {r}: cell {c} outside the lattice")));
            }
            m.counts[c] = count.value(r);
        }
    }
    let run = run.ok_or_else(|| schema_err("the baselines table has no rows".into()))?;
    Ok((maps, run))
}
