//! `binast demo`: the main job. Simulates a PS1-like survey with known binaries, computes
//! baselines, measures every image, runs the SQL catalog, writes the report, and prints what
//! a user needs: images in / accepted / rejected by reason, the top candidates of each
//! technique, and each technique's completeness and false-positive rate against the truth.
//! The paper's headline numbers, recomputed from the kernels, come first.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use binast::core::{Config, Survey};
use binast::kernels::noise::PoissonMethod;
use binast::pipeline::{Catalog, Manifest, RunOptions};
use binast::query::{QueryCatalog, Session};
use binast::report::table::{f64s, strs};
use binast::sim::baseline::{BaselineSpec, run_all};
use binast::sim::paper_checks;
use binast::sim::survey::{SurveySpec, write_survey};
use clap::{Args, ValueEnum};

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
    let (targets, epochs, size, iterations) = match a.size {
        Size::Small => (100, 8, 640, 100_000),
        Size::Full => (120, 8, 1400, 200_000),
        Size::Tiny => (6, 3, 560, 2_000),
    };
    let survey_dir = a.out.join("survey");
    let data = a.out.join("data");
    let report_dir = a.out.join("report");
    if data.join("_runs").exists() {
        anyhow::bail!(
            "{} holds an earlier demo; remove it or pass another --out",
            a.out.display()
        );
    }
    std::fs::create_dir_all(&data).with_context(|| format!("cannot create {}", data.display()))?;

    println!(
        "\n2. Synthetic PS1-like survey: {targets} targets × {epochs} epochs, {size}×{size} px, 30 % binaries"
    );
    let spec = SurveySpec {
        targets,
        images_per_target: epochs,
        size,
        stars_per_image: 300.0,
        binary_fraction: 0.3,
        survey: Survey::ps1(),
        seed: a.seed,
    };
    let t = Instant::now();
    let pb = bar((targets * epochs) as u64, "simulating survey");
    let n_images = write_survey(&spec, &survey_dir, &|| pb.inc(1))?;
    pb.finish_and_clear();
    println!(
        "  {n_images} images with masks and variances in {:.1} s → {}",
        t.elapsed().as_secs_f64(),
        survey_dir.display()
    );

    let mut bspec = BaselineSpec::paper(Survey::ps1());
    bspec.iterations = iterations;
    bspec.seed = a.seed;
    bspec.poisson = PoissonMethod::Normal { min_lambda: 1000.0 };
    println!(
        "\n3. Baselines: the paper's 20 (amplitude, FWHM) configurations × {iterations} iterations \
         (the paper used 10⁶; `binast baseline` runs those), normal-approximation noise"
    );
    let t = Instant::now();
    let pb = bar(20 * iterations, "baselines");
    let maps = run_all(&bspec, &|k| pb.inc(k))?;
    pb.finish_and_clear();
    binast::table::baselines::write(&data.join("baselines.parquet"), &maps, &bspec.run_record())?;
    println!(
        "  {} maps in {:.1} s",
        maps.len(),
        t.elapsed().as_secs_f64()
    );

    println!("\n4. Measuring every image (both techniques, contamination against catalog.csv)");
    let manifest = Manifest::read(&survey_dir.join("manifest.csv"))?;
    let catalog = Catalog::read_csv(&survey_dir.join("catalog.csv"))?;
    let cfg = Config::default();
    let opts = RunOptions {
        out: data.clone(),
        shard: (0, 1),
        resume: false,
        chunk_rows: 256,
        allow_outside_paths: false,
    };
    let t = Instant::now();
    let pb = bar(manifest.rows.len() as u64, "measuring");
    let summary = binast::pipeline::run(
        &manifest,
        &cfg,
        Some(&catalog),
        Some(&maps),
        "demo",
        &opts,
        &|_| pb.inc(1),
    )?;
    pb.finish_and_clear();
    let ok = summary.status.get("ok").copied().unwrap_or(0);
    println!(
        "  {} images in, {ok} accepted, {} rejected, in {:.1} s:",
        summary.rows,
        summary.rows - ok,
        t.elapsed().as_secs_f64()
    );
    let mut st: Vec<_> = summary.status.iter().filter(|(s, _)| *s != "ok").collect();
    st.sort_by(|x, y| y.1.cmp(x.1).then(x.0.cmp(y.0)));
    for (s, k) in st {
        println!("    {s:24} {k}");
    }
    for f in ["truth.parquet", "targets.csv"] {
        std::fs::copy(survey_dir.join(f), data.join(f)).with_context(|| format!("copying {f}"))?;
    }

    println!("\n5. SQL catalog and report");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let cat = QueryCatalog::builtin();
    let out = rt.block_on(async {
        let s = Session::open(&data, false).await?;
        let q = |n: &str| cat.get(n).map(|q| q.sql.clone()).unwrap_or_default();
        let ell = s.run(&q("star_ellipticity_fractions")).await?;
        let ma = s.run(&q("major_axis_candidates")).await?;
        let ct = s.run(&q("crosstrack_candidates")).await?;
        let bf = s.run(&q("binary_fit_candidates")).await?;
        let ir = s.run(&q("injection_recovery")).await?;
        let rep = binast::report::build(&s, &cat, Some(&maps), &report_dir).await?;
        anyhow::Ok((ell, ma, ct, bf, ir, rep))
    })?;
    let (ell, ma, ct, bf, ir, rep) = out;
    let (filters, removed) = (strs(&ell, "filter"), f64s(&ell, "removed_fraction"));
    for (f, r) in filters.iter().zip(&removed) {
        println!(
            "  field-star ellipticity filter {f}: removes {:.0} % of accepted images (paper: {} %)",
            100.0 * r.unwrap_or(0.0),
            if f == "0.01" { 94 } else { 73 }
        );
    }
    let top = |b: &[datafusion::arrow::array::RecordBatch], group: &str, want: &str| -> String {
        let (g, t, h, r) = (
            strs(b, group),
            strs(b, "target_id"),
            strs(b, "hits"),
            f64s(b, "hit_ratio"),
        );
        (0..g.len())
            .filter(|&i| g[i] == want && h[i] != "0")
            .take(3)
            .map(|i| format!("{} ({} hits, {:.2})", t[i], h[i], r[i].unwrap_or(0.0)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let ma_top: Vec<String> = {
        let (f, b, t, h, r) = (
            strs(&ma, "star_filter"),
            strs(&ma, "bin_fraction"),
            strs(&ma, "target_id"),
            strs(&ma, "hits"),
            f64s(&ma, "hit_ratio"),
        );
        (0..f.len())
            .filter(|&i| f[i] == "0.02" && b[i] == "0.1" && h[i] != "0")
            .take(3)
            .map(|i| format!("{} ({} hits, {:.2})", t[i], h[i], r[i].unwrap_or(0.0)))
            .collect()
    };
    println!(
        "  top technique (i) candidates (0.02 filter, 10 % bins): {}",
        if ma_top.is_empty() {
            "none".into()
        } else {
            ma_top.join(", ")
        }
    );
    let c = top(&ct, "band", "90-99");
    println!(
        "  top technique (ii) candidates (90–99 % band):          {}",
        if c.is_empty() { "none".into() } else { c }
    );
    let bf_top: Vec<String> = {
        let (t, h, fap) = (
            strs(&bf, "target_id"),
            strs(&bf, "hits"),
            f64s(&bf, "combined_fap"),
        );
        (0..t.len())
            .filter(|&i| h[i] != "0")
            .take(3)
            .map(|i| {
                format!(
                    "{} ({} hits, FAP {:.1e})",
                    t[i],
                    h[i],
                    fap[i].unwrap_or(f64::NAN)
                )
            })
            .collect()
    };
    println!(
        "  top technique (iii) candidates (combined FAP):         {}",
        if bf_top.is_empty() {
            "none".into()
        } else {
            bf_top.join(", ")
        }
    );
    println!("  injection–recovery (truth from the simulation; binomial errors):");
    let (tech, sample, n, rate, err) = (
        strs(&ir, "technique"),
        strs(&ir, "sample"),
        strs(&ir, "n_images"),
        f64s(&ir, "rate"),
        f64s(&ir, "rate_err"),
    );
    for i in 0..tech.len() {
        let what = if sample[i] == "singles" {
            "false-positive rate"
        } else {
            "completeness"
        };
        println!(
            "    {:10} {what:19} {:32} {:5.1} % ± {:.1} %  (n = {})",
            tech[i],
            sample[i],
            100.0 * rate[i].unwrap_or(f64::NAN),
            100.0 * err[i].unwrap_or(f64::NAN),
            n[i]
        );
    }
    println!(
        "\nreport: {} ({} tables, {} figures)",
        rep.html.display(),
        rep.tables.len(),
        rep.figures
    );
    println!(
        "tables: {} (e.g. binast sql --data {} --name cross_technique)",
        data.display(),
        data.display()
    );
    println!("done in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}
