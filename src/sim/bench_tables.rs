//! Large synthetic measurement tables shaped like `measure`'s output (same schemas, same
//! partition layout), for benchmarking the SQL catalog at the paper's scale (510 000 images,
//! millions of stars) without measuring that many images.
//!
//! Per image: status `ok` for 80 % (rejections spread over the usual codes), seeing
//! log-normal around 4.6 px, V uniform 14–16, trail 0.5–3 px, angle uniform; the 0.02 / 0.01
//! filters pass 27 % / 6 % of accepted images (the paper's fractions); bin counts from a
//! baseline-like distribution (mean 30, a few % of cells below 10 %); χ² log-normal (median 1,
//! σ_ln 0.6); ten stars per image; technique (iii)'s p_single uniform for 95 % of accepted
//! images and below 10⁻³ for 5 %; targets of ~264 images each (510 000 / 1 929, the paper's
//! target count). Rows come from the stream (seed, image), so any subset is reproducible.

use std::path::Path;

use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::kernels::noise::item_rng;
use crate::table::binary_fit::BinaryFitRow;
use crate::table::measurements::{
    CrossTrackRow, ImageRow, MajorAxisRow, MeasurementParts, StarRow, TABLES,
};
use crate::table::{Status, TableError};

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct TablesSpec {
    /// Images (manifest rows).
    pub images: usize,
    /// Stars per accepted image.
    pub stars_per_image: usize,
    /// Targets.
    pub targets: usize,
    /// Images per Parquet part.
    pub rows_per_part: usize,
    /// Seed.
    pub seed: u64,
}

const REJECTIONS: &[Status] = &[
    Status::TooFewStars,
    Status::TargetMasked,
    Status::Contaminated,
    Status::TargetNonlinear,
    Status::FitsUnreadable,
];

fn image(
    s: &TablesSpec,
    i: usize,
) -> (
    ImageRow,
    Vec<StarRow>,
    Option<MajorAxisRow>,
    Option<CrossTrackRow>,
    Option<BinaryFitRow>,
) {
    let mut rng = item_rng(s.seed, i as u64);
    let target = format!("T{:05}", rng.random_range(0..s.targets.max(1)));
    let n = |rng: &mut rand_chacha::ChaCha8Rng| -> f64 {
        Normal::new(0.0, 1.0).map(|d| d.sample(rng)).unwrap_or(0.0)
    };
    let fwhm = 4.6 * (0.25 * n(&mut rng)).exp();
    let vmag = rng.random_range(14.0..16.0);
    let trail = rng.random_range(0.5..3.0);
    let angle = rng.random_range(-std::f64::consts::FRAC_PI_2..std::f64::consts::FRAC_PI_2);
    let ok = rng.random_bool(0.8);
    let loose = ok && rng.random_bool(0.27);
    let strict = loose && rng.random_bool(0.06 / 0.27);
    let id = format!("warps/{target}/{i:07}.fits");
    let img = ImageRow {
        row: i as i64,
        image_id: id.clone(),
        target_id: Some(target.clone()),
        path: Some(id.clone()),
        filter: Some(["g", "r", "i", "z", "y", "w"][i % 6].into()),
        mjd: Some(55000.0 + i as f64 * 0.01),
        obs_mid_us: Some(((55000.0 + i as f64 * 0.01 - 40587.0) * 86400e6) as i64),
        exptime_s: Some(45.0),
        vmag: Some(vmag),
        trail_len_px: Some(trail),
        trail_angle_rad: Some(angle),
        fwhm_px: Some(fwhm),
        n_stars: Some(if ok { s.stars_per_image as i32 } else { 3 }),
        pass_e_loose: Some(loose),
        pass_e_strict: Some(strict),
        status: if ok {
            Status::Ok
        } else {
            REJECTIONS[rng.random_range(0..REJECTIONS.len())]
        },
        ..ImageRow::default()
    };
    if !ok {
        return (img, Vec::new(), None, None, None);
    }
    let stars = (0..s.stars_per_image)
        .map(|k| StarRow {
            row: i as i64,
            image_id: id.clone(),
            star_id: k as i32,
            x: rng.random_range(0.0..1400.0),
            y: rng.random_range(0.0..1400.0),
            dist_target_px: rng.random_range(20.0..700.0),
            peak_dn: rng.random_range(600.0..20000.0),
            flux_w_dn: rng.random_range(1e4..4e5),
            fwhm_px: Some(fwhm * (1.0 + 0.03 * n(&mut rng))),
            e: Some((0.02 * n(&mut rng)).abs()),
            chi2: Some((0.5 * n(&mut rng)).exp()),
            clipped: Some(rng.random_bool(0.1)),
            ..StarRow::default()
        })
        .collect();
    let mean = 30.0;
    let count = if rng.random_bool(0.04) {
        rng.random_range(0.0..3.0f64).floor()
    } else {
        (mean * (0.5 * n(&mut rng)).exp()).round()
    };
    let ma = MajorAxisRow {
        row: i as i64,
        image_id: id.clone(),
        target_id: target.clone(),
        residual_rad: 0.3 * n(&mut rng),
        trail_len_px: trail,
        fwhm_px: fwhm,
        peak_dn: rng.random_range(1000.0..6000.0),
        bin_count: Some(count),
        mean_bin_count: Some(mean),
        baseline_amplitude_dn: Some(3000.0),
        baseline_fwhm_px: Some(5.0),
        flag: "ok".into(),
        ..MajorAxisRow::default()
    };
    let chi2 = (0.6 * n(&mut rng)).exp();
    let ct = CrossTrackRow {
        row: i as i64,
        image_id: id,
        target_id: target,
        chi2: Some(chi2),
        // The target's own noise enlarges σ: a smaller χ², as on measured images.
        chi2_noise: Some(0.8 * chi2),
        n_bins: Some(75),
        n_model_stars: Some(9),
        bin_px: 0.2,
        angle_rad: angle,
        flag: "ok".into(),
        ..CrossTrackRow::default()
    };
    // Technique (iii), drawn last so the other tables' values do not depend on it.
    let bf = binary_fit_row(&mut rng, &ct);
    (img, stars, Some(ma), Some(ct), Some(bf))
}

/// Technique (iii)'s row of an accepted image: p_single uniform for 95 % of images, below 10⁻³
/// for the rest; a 1–3 px companion 0–3 mag fainter.
fn binary_fit_row<R: Rng>(rng: &mut R, ct: &CrossTrackRow) -> BinaryFitRow {
    let hit = rng.random_bool(0.05);
    let p_single: f64 = if hit {
        rng.random_range(0.0..1e-3)
    } else {
        rng.random_range(0.0..1.0)
    };
    let sep = rng.random_range(1.0..3.0);
    BinaryFitRow {
        row: ct.row,
        image_id: ct.image_id.clone(),
        target_id: ct.target_id.clone(),
        n_psf_stars: Some(9),
        delta_chi2: Some(-2.0 * p_single.max(1e-300).ln()),
        separation_px: Some(sep),
        separation_arcsec: Some(0.258 * sep),
        pa_motion_rad: Some(rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)),
        delta_mag: Some(rng.random_range(0.0..3.0)),
        p_single: Some(p_single),
        flag: "ok".into(),
        ..BinaryFitRow::default()
    }
}

/// Writes `images/`, `stars/`, `major_axis/`, `crosstrack/`, `binary_fit/` under `dir` (one shard, parts of
/// `rows_per_part` images); `progress(images_done)`.
pub fn write_tables(
    s: &TablesSpec,
    dir: &Path,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(), TableError> {
    use rayon::prelude::*;
    let per = s.rows_per_part.max(1);
    // The run record: these tables answer the catalog under the default thresholds.
    crate::table::runs::RunRecord {
        binast_version: env!("CARGO_PKG_VERSION").to_string(),
        manifest_fnv1a: format!("synthetic tables, seed {}", s.seed),
        manifest_rows: s.images,
        shard: 0,
        shards: 1,
        chunk_rows: per,
        catalog: None,
        baselines: None,
        config: crate::core::Config::default(),
    }
    .write_atomic(dir)?;
    for (part, start) in (0..s.images).step_by(per).enumerate() {
        let rows: Vec<_> = (start..(start + per).min(s.images))
            .into_par_iter()
            .map(|i| image(s, i))
            .collect();
        let mut parts = MeasurementParts::default();
        for (a, b, c, d, e) in rows {
            parts.images.push(a);
            parts.stars.extend(b);
            parts.major_axis.extend(c);
            parts.crosstrack.extend(d);
            parts.binary_fit.extend(e);
        }
        for t in TABLES {
            let d = dir.join(t).join("shard=0");
            std::fs::create_dir_all(&d).map_err(|source| TableError::Io {
                path: d.clone(),
                source,
            })?;
        }
        parts.write_atomic(|t| {
            dir.join(t)
                .join("shard=0")
                .join(format!("part-{part:06}.parquet"))
        })?;
        progress((start + per).min(s.images));
    }
    Ok(())
}
