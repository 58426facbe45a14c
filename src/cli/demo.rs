//! `binast demo`: the main job. Simulates a PS1-like survey with known binaries, computes
//! baselines, measures every image, runs the SQL catalog, writes the report, and prints what
//! a user needs: images in / accepted / rejected by reason, the top candidates of each
//! technique, and each technique's completeness and false-positive rate against the truth.
//! The paper's headline numbers, recomputed from the kernels, come first.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use binast::demo::{self, DemoEvent, DemoOutcome, DemoSize, DemoSpec, Stage};
use binast::report::summary::Candidate;
use binast::sim::paper_checks;
use clap::{Args, ValueEnum};
use indicatif::ProgressBar;

use super::progress::bar;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Size {
    /// About a minute on two cores: 100 targets × 8 epochs of 640×640 px, 100 000-iteration baselines.
    Small,
    /// PS1-sized warps: 120 targets × 8 epochs of 1400×1400 px, 200 000-iteration baselines.
    Full,
    /// Seconds, for tests: 6 targets × 3 epochs of 560×560 px, 2 000-iteration baselines.
    Tiny,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder: survey/, data/ (tables), report/.
    #[arg(long, default_value = "binast-demo")]
    out: PathBuf,
    /// How much to simulate.
    #[arg(long, value_enum, default_value = "small")]
    size: Size,
    /// Noise realisations per configuration of the paper checks.
    #[arg(long, default_value_t = 400)]
    realisations: usize,
    /// Run seed.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// Print only the paper checks, as one JSON object.
    #[arg(long)]
    json: bool,
}

fn paper_section(a: &DemoArgs) -> anyhow::Result<()> {
    let r = paper_checks::run(a.realisations, a.seed).context("demo checks")?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    println!("binast demo (seed {})\n", a.seed);
    println!(
        "1. The paper's numbers from our kernels ({} realisations per case)",
        r.realisations
    );
    for t in &r.trails {
        println!(
            "  {:4} opposition trail at a = {} au: {:.2}″ = {:.2} px",
            t.survey, t.a_au, t.trail_arcsec, t.trail_px
        );
    }
    for row in &r.residuals {
        println!(
            "  {:34} residual {:+.3} rad (16–84 %: {:+.3} … {:+.3})",
            row.label, row.residual.median, row.residual.q16, row.residual.q84
        );
    }
    println!(
        "  cross-track χ²: single median {:.2} (99 %: {:.2}); 1-mag binary 1 FWHM across: median {:.1}",
        r.chi2_single.median, r.chi2_single_q99, r.chi2_binary.median
    );
    Ok(())
}

pub fn run(a: DemoArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.realisations >= 10, "--realisations must be at least 10");
    let t0 = Instant::now();
    paper_section(&a)?;
    if a.json {
        return Ok(());
    }
    let size = match a.size {
        Size::Small => DemoSize::Small,
        Size::Full => DemoSize::Full,
        Size::Tiny => DemoSize::Tiny,
    };
    let spec = DemoSpec::new(&a.out, size).seed(a.seed);
    let (targets, epochs, side, iterations) = size.dimensions();
    let bar_slot: Mutex<Option<ProgressBar>> = Mutex::new(None);
    let on_event = |e: DemoEvent| match e {
        DemoEvent::Start(stage, work) => {
            let (head, label) = match stage {
                Stage::Survey => (format!(
                    "\n2. Synthetic PS1-like survey: {targets} targets × {epochs} epochs, {side}×{side} px, {:.0} % binaries",
                    100.0 * spec.binary_fraction
                ), "simulating survey"),
                Stage::Baselines => (format!(
                    "\n3. Baselines: the paper's 20 (amplitude, FWHM) configurations × {iterations} iterations \
                     (the paper used 10⁶; `binast baseline` runs those), normal-approximation noise"
                ), "baselines"),
                Stage::Measure => ("\n4. Measuring every image (all three techniques, contamination against catalog.csv)".to_string(), "measuring"),
                Stage::Catalog => ("\n5. SQL catalog and report".to_string(), ""),
            };
            println!("{head}");
            if let Ok(mut b) = bar_slot.lock() {
                *b = (work > 0).then(|| bar(work, label));
            }
        }
        DemoEvent::Advance(k) => {
            if let Ok(b) = bar_slot.lock() {
                if let Some(b) = b.as_ref() {
                    b.inc(k);
                }
            }
        }
        DemoEvent::Finish(stage, seconds) => {
            if let Ok(mut b) = bar_slot.lock() {
                if let Some(b) = b.take() {
                    b.finish_and_clear();
                }
            }
            if stage != Stage::Catalog {
                println!("  done in {seconds:.1} s");
            }
        }
    };
    let o = demo::run(&spec, &on_event)?;
    print_outcome(&o);
    println!("done in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}

fn print_outcome(o: &DemoOutcome) {
    let m = &o.measured;
    let ok = m.status.get("ok").copied().unwrap_or(0);
    println!(
        "\n{} images simulated → {}; {} baseline maps.\n{} images in, {ok} accepted, {} rejected:",
        o.images,
        o.survey_dir.display(),
        o.baseline_maps,
        m.rows,
        m.rows - ok
    );
    let mut st: Vec<_> = m.status.iter().filter(|(s, _)| *s != "ok").collect();
    st.sort_by(|x, y| y.1.cmp(x.1).then(x.0.cmp(y.0)));
    for (s, k) in st {
        println!("    {s:24} {k}");
    }
    let s = &o.summary;
    for f in &s.filters {
        let paper = if f.e_max == 0.01 {
            "94"
        } else if f.e_max == 0.02 {
            "73"
        } else {
            "—"
        };
        println!(
            "  field-star ellipticity filter {}: removes {:.0} % of accepted images (paper: {paper} %)",
            f.e_max,
            100.0 * f.removed_fraction
        );
    }
    let list = |c: &[Candidate], score: &dyn Fn(f64) -> String| -> String {
        if c.is_empty() {
            return "none".into();
        }
        c.iter()
            .map(|c| format!("{} ({} hits, {})", c.target_id, c.hits, score(c.score)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let st = &s.settings;
    println!(
        "  top technique (i) candidates ({} filter, {} % bins): {}",
        st.star_e_loose,
        100.0 * st.bin_fraction_loose,
        list(&s.major_axis, &|r| format!("{r:.2}"))
    );
    println!(
        "  top technique (ii) candidates ({}–{} % band):          {}",
        100.0 * st.chi2_quantiles.0,
        100.0 * st.chi2_quantiles.2,
        list(&s.crosstrack, &|r| format!("{r:.2}"))
    );
    println!(
        "  top technique (iii) candidates (combined FAP):         {}",
        list(&s.binary_fit, &|p| format!("FAP {p:.1e}"))
    );
    println!("  injection–recovery (truth from the simulation; binomial errors):");
    for r in &s.recovery {
        let what = if r.sample == "singles" {
            "false-positive rate"
        } else {
            "completeness"
        };
        println!(
            "    {:10} {what:19} {:32} {:5.1} % ± {:.1} %  (n = {})",
            r.technique,
            r.sample,
            100.0 * r.rate,
            100.0 * r.rate_err,
            r.n_images
        );
    }
    println!(
        "\nreport: {} ({} tables, {} figures)",
        o.report.html.display(),
        o.report.tables.len(),
        o.report.figures
    );
    println!(
        "tables: {} (e.g. binast sql --data {} --name cross_technique)",
        o.data_dir.display(),
        o.data_dir.display()
    );
}
