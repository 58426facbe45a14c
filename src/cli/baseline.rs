//! `binast baseline`: Monte Carlo baselines of solitary asteroids → Parquet.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use binast::core::Survey;
use binast::kernels::noise::PoissonMethod;
use binast::sim::baseline::{BaselineSpec, default_max_trail_px, run_configuration};
use binast::table::baselines::write;
use clap::Args;

use super::progress::{bar, with_threads};

#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct BaselineArgs {
    /// Output Parquet file (written atomically).
    #[arg(long)]
    out: PathBuf,
    /// Survey profile for gain, sky and the default trail range (ps1 or lsst).
    #[arg(long, default_value = "ps1")]
    survey: String,
    /// PSF amplitudes, DN (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "5000,4000,3000,2000")]
    amplitudes_dn: Vec<f64>,
    /// Seeing FWHMs, px (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "4,5,6,7,8")]
    fwhm_px: Vec<f64>,
    /// Asteroids per configuration.
    #[arg(long, default_value_t = 1_000_000)]
    iterations: u64,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Shortest simulated trail, px.
    #[arg(long, default_value_t = 0.0)]
    trail_min_px: f64,
    /// Longest simulated trail, px (default: twice the a = 2 au opposition trail).
    #[arg(long)]
    trail_max_px: Option<f64>,
    /// Hexagons across trail × residual, e.g. 20x36.
    #[arg(long, default_value = "20x36", value_parser = parse_grid)]
    grid: (usize, usize),
    /// Poisson noise: `exact`, or `normal` (normal approximation for means of at least
    /// 1000 electrons, exact below; about twice as fast).
    #[arg(long, default_value = "exact", value_parser = ["exact", "normal"])]
    poisson: String,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

fn parse_grid(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s.split_once('x').ok_or("expected NXxNY, e.g. 20x36")?;
    let p = |v: &str| v.trim().parse::<usize>().map_err(|e| format!("`{v}`: {e}"));
    Ok((p(a)?, p(b)?))
}

pub fn run(a: BaselineArgs) -> anyhow::Result<()> {
    let survey = Survey::by_name(&a.survey)?;
    let max = a
        .trail_max_px
        .unwrap_or_else(|| default_max_trail_px(&survey));
    let spec = BaselineSpec {
        amplitudes_dn: a.amplitudes_dn,
        fwhms_px: a.fwhm_px,
        iterations: a.iterations,
        seed: a.seed,
        trail_range_px: (a.trail_min_px, max),
        grid_size: a.grid,
        poisson: if a.poisson == "normal" {
            PoissonMethod::Normal { min_lambda: 1000.0 }
        } else {
            PoissonMethod::Exact
        },
        ..BaselineSpec::paper(survey)
    };
    spec.validate()?;
    // Fail before hours of simulation, not after: the output folder must exist.
    let folder = a.out.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(dir) = folder {
        anyhow::ensure!(
            dir.is_dir(),
            "output folder {} does not exist",
            dir.display()
        );
    }
    let configs = spec.configurations();
    eprintln!(
        "baseline: {} configurations × {} iterations, trails {:.2}–{:.2} px, {}×{} hex grid, survey {}, \
         Poisson {}",
        configs.len(),
        spec.iterations,
        spec.trail_range_px.0,
        spec.trail_range_px.1,
        spec.grid_size.0,
        spec.grid_size.1,
        spec.survey.name,
        spec.poisson.label()
    );
    let t0 = Instant::now();
    let pb = bar(spec.iterations * configs.len() as u64, "simulating");
    let maps = with_threads(a.threads, || {
        configs
            .iter()
            .enumerate()
            .map(|(c, &(amp, fwhm))| {
                pb.set_message(format!("A={amp} DN FWHM={fwhm} px"));
                let t = Instant::now();
                let m = run_configuration(&spec, c as u64, amp, fwhm, &|n| pb.inc(n))?;
                pb.suspend(|| {
                    eprintln!(
                        "  A = {amp:>6} DN  FWHM = {fwhm:>4} px: {} non-empty cells, mean count \
                         {:.1}, failed {}, outside {}, {:.2} s",
                        m.n_nonempty(),
                        m.mean_count(),
                        m.failed,
                        m.outside,
                        t.elapsed().as_secs_f64()
                    )
                });
                Ok(m)
            })
            .collect::<Result<Vec<_>, binast::kernels::KernelError>>()
    })??;
    pb.finish_and_clear();
    let run = spec.run_record();
    write(&a.out, &maps, &run).with_context(|| format!("writing {}", a.out.display()))?;
    let total = spec.iterations * configs.len() as u64;
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "wrote {} ({} configurations, {} iterations in {:.1} s, {:.0} iterations/s)",
        a.out.display(),
        configs.len(),
        total,
        secs,
        total as f64 / secs
    );
    Ok(())
}
