//! `binast demo`: the main job. Until the synthetic survey, baselines, measurement and SQL
//! stages exist it runs what exists — the paper's headline numbers recomputed from our kernels
//! — and says what is still missing.

use anyhow::Context;
use binast::sim::paper_checks;
use clap::Args;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Noise realisations per simulated configuration.
    #[arg(long, default_value_t = 400)]
    realisations: usize,
    /// Run seed.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(a: DemoArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.realisations >= 10, "--realisations must be at least 10");
    let t0 = std::time::Instant::now();
    let r = paper_checks::run(a.realisations, a.seed).context("demo checks")?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    println!(
        "binast demo — foundation and baselines (seed {}, {} realisations per case)\n",
        a.seed, r.realisations
    );
    println!("Target selection (paper §3.1)");
    for t in &r.trails {
        println!(
            "  {:4} opposition trail at a = {} au: {:.2}″ = {:.2} px",
            t.survey, t.a_au, t.trail_arcsec, t.trail_px
        );
    }
    for (t, a, h) in &r.half_hill_10km {
        println!("  0.5 r_H of a 10 km {t:?}-type at a = {a} au, at opposition: {h:.2}″");
    }
    println!(
        "\nTechnique (i): major-axis residual vs motion (PS1 noise, FWHM 5 px, 5000 DN, 2 px trail)"
    );
    for row in &r.residuals {
        println!(
            "  {:34} residual {:+.3} rad (16–84 %: {:+.3} … {:+.3}), e {:.3}",
            row.label, row.residual.median, row.residual.q16, row.residual.q84, row.e.median
        );
    }
    let h = &r.hits;
    println!(
        "  hits against a {}-iteration baseline ({} occupied cells): single {:.1} % / {:.1} %, \
         ψ = +1 rad binary {:.1} % / {:.1} % (at 10 % / 1 % of the mean count; the paper's \
         baselines use 10⁶ iterations: `binast baseline`)",
        h.baseline_iterations,
        h.nonempty_cells,
        100.0 * h.single_hit_rate[0],
        100.0 * h.single_hit_rate[1],
        100.0 * h.binary_hit_rate[0],
        100.0 * h.binary_hit_rate[1]
    );
    println!("\nTechnique (ii): cross-track χ² against a 15-star model (same stamps)");
    println!(
        "  single asteroid:                median {:.2}, 99 % quantile {:.2}",
        r.chi2_single.median, r.chi2_single_q99
    );
    println!(
        "  1-mag binary, 1 FWHM across:   median {:.1} (16–84 %: {:.1} … {:.1})",
        r.chi2_binary.median, r.chi2_binary.q16, r.chi2_binary.q84
    );
    println!(
        "\nBuilt, not yet part of the demo: `binast simulate warps` + `binast measure` (FITS → tables)."
    );
    println!("Not built yet (open issues), so the demo does not run them:");
    println!("  - synthetic PS1-like survey with binaries, and injection–recovery");
    println!("  - SQL catalog, candidate lists and the report");
    println!("\ndone in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}
