//! `binast star-nulls`: technique (iii)'s calibration checked on the images' own stars →
//! a `star_nulls` Parquet table and a summary of how uniform the stars' p_single are.

use std::collections::BTreeMap;
use std::path::PathBuf;

use binast::kernels::stats::{ks_uniform, median_finite};
use binast::pipeline::star_nulls::{images, star_null_rows};
use binast::pipeline::{Manifest, StaticSources};
use binast::table::star_nulls::{StarNullRow, star_nulls};
use clap::Args;

use super::measure::load_config;
use super::progress::{bar, with_threads};

/// Isolated stars of each image measured as targets with no motion (technique (iii), the
/// same rules as a target): single sources, so their p_single should be uniform.
#[derive(Debug, Args)]
pub struct StarNullsArgs {
    /// Manifest naming the images (each image once; the target columns are not used).
    #[arg(long, value_name = "FILE|URL")]
    manifest: String,
    /// Output Parquet file (written atomically).
    #[arg(long)]
    out: PathBuf,
    /// Stars per image measured as targets, spread over the image.
    #[arg(long, default_value_t = 20)]
    stars_per_image: usize,
    /// Static-source catalogue (CSV): keeps injection sites where a target would pass the
    /// contamination check, as `measure --catalog` does.
    #[arg(long)]
    catalog: Option<PathBuf>,
    /// Configuration (TOML); defaults otherwise.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Worker threads (0 = all cores); the table does not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Permit absolute paths and `..` in the manifest.
    #[arg(long)]
    allow_outside_paths: bool,
}

pub fn run(a: StarNullsArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.stars_per_image > 0,
        "--stars-per-image must be at least 1"
    );
    let cfg = load_config(a.config.as_ref())?;
    let manifest = Manifest::open(&a.manifest)?;
    let catalog = a
        .catalog
        .as_ref()
        .map(|p| StaticSources::read_csv(p))
        .transpose()?;
    let pb = bar(images(&manifest).len() as u64, "stars as targets");
    let rows = with_threads(a.threads, || {
        star_null_rows(
            &manifest,
            &cfg,
            catalog.as_ref(),
            a.stars_per_image,
            a.allow_outside_paths,
            &|| pb.inc(1),
        )
    })?;
    pb.finish_and_clear();
    star_nulls().write_atomic(&a.out, &rows)?;
    print_summary(&rows);
    println!("star_nulls table: {}", a.out.display());
    Ok(())
}

/// Rejections by status, then how uniform the measured stars' p_single are: overall and by
/// thirds of peak S/N (a PSF model's error shows first on the brightest stars).
fn print_summary(rows: &[StarNullRow]) {
    let mut stopped: BTreeMap<&str, usize> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.status != "ok") {
        *stopped.entry(r.status.as_str()).or_default() += 1;
    }
    for (status, n) in &stopped {
        println!("not measured: {n} × {status}");
    }
    let mut measured: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| Some((r.peak_snr?, r.fit.p_single?)))
        .collect();
    println!("stars measured as targets: {}", measured.len());
    if measured.is_empty() {
        return;
    }
    measured.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("{}", uniformity("all", &measured));
    let n = measured.len();
    if n >= 30 {
        for (k, third) in ["faint third", "middle third", "bright third"]
            .iter()
            .enumerate()
        {
            let part = &measured[k * n / 3..(k + 1) * n / 3];
            println!("{}", uniformity(third, part));
        }
    }
}

/// One line about `part` (sorted by S/N): the share of p below 0.01, 0.05 and 0.1 beside what a uniform p gives (the
/// threshold, with its binomial σ at this n), the median, and the Kolmogorov–Smirnov distance from U(0, 1).
fn uniformity(what: &str, part: &[(f64, f64)]) -> String {
    let ps: Vec<f64> = part.iter().map(|x| x.1).collect();
    let n = ps.len() as f64;
    let share = |a: f64| {
        let k = ps.iter().filter(|&&p| p < a).count() as f64;
        format!(
            "p<{a}: {:.1} % (uniform: {:.0} ± {:.1} %)",
            100.0 * k / n,
            100.0 * a,
            100.0 * (a * (1.0 - a) / n).sqrt()
        )
    };
    let (lo, hi) = (
        part.first().map_or(f64::NAN, |x| x.0),
        part.last().map_or(f64::NAN, |x| x.0),
    );
    let (d, p) = ks_uniform(&ps).unwrap_or((f64::NAN, f64::NAN));
    format!(
        "  {what} (n {}, S/N {lo:.0}–{hi:.0}): {}, {}, {}; median p {:.2}; KS D {d:.3} (p {p:.3})",
        ps.len(),
        share(0.01),
        share(0.05),
        share(0.1),
        median_finite(&mut ps.clone()),
    )
}
