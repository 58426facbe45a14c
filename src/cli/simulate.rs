//! `binast simulate stamp|sensitivity`.

use std::path::PathBuf;

use anyhow::Context;
use binast::core::config::MomentParams;
use binast::core::{Config, Survey};
use binast::kernels::noise::NoiseModel;
use binast::kernels::psf::Companion;
use binast::sim::sensitivity::{
    SensitivitySpec, completeness_grid, false_positive_by_trail, run as run_sensitivity, write,
};
use binast::sim::stamp::{StampSpec, summarise};
use binast::table::baselines;
use clap::{Args, Subcommand, ValueEnum};
use serde::Serialize;

use super::progress::with_threads;

#[derive(Debug, Subcommand)]
pub enum SimulateCommand {
    /// Simulate one stamp configuration, measure its realisations, print the spreads.
    Stamp(StampArgs),
    /// Completeness and false-positive rate of technique (i) over a binary grid.
    Sensitivity(SensitivityArgs),
    /// A folder of synthetic PS1-like warps (FITS) with a manifest, for `measure`.
    Warps(WarpsArgs),
    /// The synthetic PS1-like survey: targets, epochs, binaries, defects, contaminants, truth.
    Survey(SurveyArgs),
    /// Large synthetic measurement tables (the paper's scale) for benchmarking the SQL catalog.
    Tables(TablesArgs),
}

#[derive(Debug, Args)]
pub struct TablesArgs {
    /// Output data folder (images/, stars/, major_axis/, crosstrack/).
    #[arg(long)]
    out: PathBuf,
    /// Images (the paper: 510 000 warps).
    #[arg(long, default_value_t = 510_000)]
    images: usize,
    /// Stars per accepted image.
    #[arg(long, default_value_t = 12)]
    stars_per_image: usize,
    /// Targets (the paper: 1 929).
    #[arg(long, default_value_t = 1929)]
    targets: usize,
    /// Images per Parquet part.
    #[arg(long, default_value_t = 65_536)]
    rows_per_part: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

#[derive(Debug, Args)]
pub struct SurveyArgs {
    /// Output folder (created): warps/, manifest.csv, catalog.csv, targets.csv, truth.parquet.
    #[arg(long)]
    out: PathBuf,
    /// Number of targets.
    #[arg(long, default_value_t = 40)]
    targets: usize,
    /// Epochs (images) per target.
    #[arg(long, default_value_t = 6)]
    images_per_target: usize,
    /// Image side, px (PS1 warps: 1400; stars scale with the area).
    #[arg(long, default_value_t = 600)]
    size: usize,
    /// Field stars per 1400×1400 px (scaled to --size).
    #[arg(long, default_value_t = 300.0)]
    stars: f64,
    /// Fraction of targets with a companion.
    #[arg(long, default_value_t = 0.3)]
    binary_fraction: f64,
    /// Survey profile (ps1 or lsst).
    #[arg(long, default_value = "ps1")]
    survey: String,
    /// Seeing profile: Moffat with β drawn per image in 2.5–4.5, or Gaussian.
    #[arg(long, value_enum, default_value_t = PsfArg::Moffat)]
    psf: PsfArg,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// `--psf` of `simulate survey`.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum PsfArg {
    Moffat,
    Gaussian,
}

#[derive(Debug, Args)]
pub struct WarpsArgs {
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Number of images.
    #[arg(long, default_value_t = 20)]
    images: usize,
    /// Image side, px (PS1 warps: 1400).
    #[arg(long, default_value_t = 1400)]
    size: usize,
    /// Field stars per image.
    #[arg(long, default_value_t = 300)]
    stars: usize,
    /// Survey profile (ps1 or lsst).
    #[arg(long, default_value = "ps1")]
    survey: String,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum NoiseKind {
    /// Noise-free image.
    None,
    /// Poisson noise in electrons on source + sky (survey gain and sky).
    Poisson,
}

#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct StampArgs {
    /// Seeing FWHM, px.
    #[arg(long, default_value_t = 5.0)]
    fwhm_px: f64,
    /// Trail length, px.
    #[arg(long, default_value_t = 2.0)]
    trail_px: f64,
    /// Trail direction from +x, rad.
    #[arg(long, default_value_t = 0.0)]
    trail_angle_rad: f64,
    /// PSF amplitude (untrailed peak of the total flux), DN.
    #[arg(long, default_value_t = 5000.0)]
    peak_dn: f64,
    /// Companion separation, px (omit for a single asteroid).
    #[arg(long, requires_all = ["companion_angle_rad", "contrast_mag"])]
    companion_sep_px: Option<f64>,
    /// Companion position angle from the trail direction, rad.
    #[arg(long)]
    companion_angle_rad: Option<f64>,
    /// Companion contrast, mag.
    #[arg(long)]
    contrast_mag: Option<f64>,
    /// Noise model.
    #[arg(long, value_enum, default_value = "poisson")]
    noise: NoiseKind,
    /// Noise realisations.
    #[arg(long, default_value_t = 200)]
    realisations: usize,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Survey profile for gain and sky.
    #[arg(long, default_value = "ps1")]
    survey: String,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct SensitivityArgs {
    /// Baselines table (from `binast baseline`).
    #[arg(long)]
    baselines: PathBuf,
    /// Output Parquet file.
    #[arg(long)]
    out: PathBuf,
    /// Survey profile for gain and sky (default: the gain and sky the baselines were made with).
    #[arg(long)]
    survey: Option<String>,
    /// PSF amplitudes, DN.
    #[arg(long, value_delimiter = ',', default_value = "5000")]
    amplitudes_dn: Vec<f64>,
    /// Seeing FWHMs, px.
    #[arg(long, value_delimiter = ',', default_value = "5")]
    fwhm_px: Vec<f64>,
    /// Companion contrasts, mag.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2,3")]
    contrast_mag: Vec<f64>,
    /// Separations, px.
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,1.5,2,2.5,3")]
    separation_px: Vec<f64>,
    /// Trail lengths, px.
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,1.5,2,2.5,3")]
    trail_px: Vec<f64>,
    /// Companion position angles from the trail, rad.
    #[arg(long, value_delimiter = ',', default_value = "0.7854,1.5708")]
    position_angle_rad: Vec<f64>,
    /// Realisations per grid point.
    #[arg(long, default_value_t = 400)]
    realisations: u64,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Configuration file (hit fractions; defaults: the paper's 10 % and 1 %).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

pub fn run(c: SimulateCommand) -> anyhow::Result<()> {
    match c {
        SimulateCommand::Stamp(a) => stamp(a),
        SimulateCommand::Sensitivity(a) => sensitivity(a),
        SimulateCommand::Warps(a) => warps(a),
        SimulateCommand::Survey(a) => survey(a),
        SimulateCommand::Tables(a) => tables(a),
    }
}

fn stamp(a: StampArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.fwhm_px >= 1.0 && a.fwhm_px.is_finite(),
        "--fwhm-px must be at least 1"
    );
    anyhow::ensure!(a.realisations >= 1, "--realisations must be at least 1");
    anyhow::ensure!(
        a.trail_px >= 0.0 && a.trail_px.is_finite(),
        "--trail-px must be ≥ 0"
    );
    anyhow::ensure!(
        a.trail_angle_rad.is_finite(),
        "--trail-angle-rad must be finite"
    );
    anyhow::ensure!(
        a.peak_dn > 0.0 && a.peak_dn.is_finite(),
        "--peak-dn must be > 0"
    );
    if let Some(sep) = a.companion_sep_px {
        anyhow::ensure!(
            sep >= 0.0 && sep.is_finite(),
            "--companion-sep-px must be ≥ 0"
        );
        let finite = a.companion_angle_rad.is_some_and(f64::is_finite)
            && a.contrast_mag.is_some_and(f64::is_finite);
        anyhow::ensure!(
            finite,
            "--companion-angle-rad and --contrast-mag must be finite"
        );
    }
    let survey = Survey::by_name(&a.survey)?;
    let companion = a.companion_sep_px.map(|s| Companion {
        separation: s,
        position_angle: a.companion_angle_rad.unwrap_or(0.0),
        contrast_mag: a.contrast_mag.unwrap_or(0.0),
    });
    let moments = MomentParams::default();
    let size = binast::sim::baseline::stamp_size(a.fwhm_px, &moments)
        + 2 * (a.trail_px / 2.0 + a.companion_sep_px.unwrap_or(0.0)).ceil() as usize;
    let spec = StampSpec {
        size,
        fwhm_px: a.fwhm_px,
        trail_px: a.trail_px,
        trail_angle: a.trail_angle_rad,
        amplitude_dn: a.peak_dn,
        offset: (0.0, 0.0),
        companion,
    };
    let noise = NoiseModel::from(&survey);
    let noise = match a.noise {
        NoiseKind::None => None,
        NoiseKind::Poisson => Some(&noise),
    };
    let summary = summarise(&spec, noise, &moments, a.realisations, a.seed);
    #[derive(Serialize)]
    struct Out<'a> {
        stamp: &'a StampSpec,
        survey: &'a str,
        noise: &'a str,
        #[serde(flatten)]
        summary: &'a binast::sim::stamp::StampSummary,
    }
    let out = Out {
        stamp: &spec,
        survey: &survey.name,
        noise: if noise.is_some() { "poisson" } else { "none" },
        summary: &summary,
    };
    if a.json {
        println!("{}", serde_json::to_string(&out)?);
        return Ok(());
    }
    println!(
        "{} realisations ({} usable), FWHM {} px, trail {} px at {} rad, amplitude {} DN{}",
        summary.realisations,
        summary.usable,
        a.fwhm_px,
        a.trail_px,
        a.trail_angle_rad,
        a.peak_dn,
        companion.map_or(String::new(), |c| format!(
            ", companion {} px at {} rad from the trail, Δm = {}",
            c.separation, c.position_angle, c.contrast_mag
        ))
    );
    for (name, s) in [
        ("e1", &summary.e1),
        ("e2", &summary.e2),
        ("e", &summary.e),
        ("theta (rad, from +x)", &summary.theta_rad),
        ("residual (rad)", &summary.residual_rad),
    ] {
        println!(
            "  {name:22} median {:+.4}  16–84 %: {:+.4} … {:+.4}",
            s.median, s.q16, s.q84
        );
    }
    Ok(())
}

fn sensitivity(a: SensitivityArgs) -> anyhow::Result<()> {
    let config = match &a.config {
        Some(p) => Config::from_toml_str(
            &std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
        )
        .with_context(|| format!("in {}", p.display()))?,
        None => Config::default(),
    };
    let (maps, run) = baselines::read(&a.baselines)?;
    let spec = SensitivitySpec {
        survey: match &a.survey {
            Some(name) => Survey::by_name(name)?,
            // The baselines' own noise: their gain and sky, whatever the profile's name.
            None => Survey {
                gain_e_per_dn: run.gain_e_per_dn,
                background_dn: run.background_dn,
                ..Survey::by_name(&run.survey).unwrap_or_default()
            },
        },
        amplitudes_dn: a.amplitudes_dn,
        fwhms_px: a.fwhm_px,
        contrasts_mag: a.contrast_mag,
        separations_px: a.separation_px,
        trails_px: a.trail_px,
        position_angles_rad: a.position_angle_rad,
        realisations: a.realisations,
        seed: a.seed,
        bin_fractions: config.major_axis_hits.bin_fractions.clone(),
        moments: run.moments.clone(),
        poisson: run.poisson,
    };
    let rows = with_threads(a.threads, || run_sensitivity(&spec, &maps))??;
    write(&a.out, &rows).with_context(|| format!("writing {}", a.out.display()))?;
    // Completeness at the loosest fraction, averaged over position angles: contrast × sep × trail.
    let f0 = spec.bin_fractions.first().copied().unwrap_or(0.1);
    for &amp in &spec.amplitudes_dn {
        for &fwhm in &spec.fwhms_px {
            for &dm in &spec.contrasts_mag {
                println!(
                    "\ncompleteness at {:.0} % of the mean count, Δm = {dm}, A = {amp} DN, FWHM = {fwhm} px \
                     (rows: separation px; columns: trail px; mean over position angles)",
                    100.0 * f0
                );
                print!("{:>8}", "sep\\trail");
                for t in &spec.trails_px {
                    print!("{t:>7}");
                }
                println!();
                let grid = completeness_grid(
                    &rows,
                    (amp, fwhm, dm, f0),
                    &spec.separations_px,
                    &spec.trails_px,
                );
                for (s, row) in spec.separations_px.iter().zip(grid) {
                    print!("{s:>8}");
                    for c in row {
                        print!("{c:>7.2}");
                    }
                    println!();
                }
            }
            print!("{:>8}", "FPR");
            for fp in false_positive_by_trail(&rows, (amp, fwhm, f0), &spec.trails_px) {
                print!("{fp:>7.3}");
            }
            println!("   (false-positive rate of single asteroids)");
        }
    }
    println!("\nwrote {} ({} rows)", a.out.display(), rows.len());
    Ok(())
}

fn warps(a: WarpsArgs) -> anyhow::Result<()> {
    use binast::sim::warp_set::{WarpSetSpec, write_warp_set};
    anyhow::ensure!(a.images > 0, "--images must be at least 1");
    anyhow::ensure!(a.size >= 64, "--size must be at least 64 px");
    let spec = WarpSetSpec {
        images: a.images,
        size: a.size,
        stars: a.stars,
        survey: binast::core::Survey::by_name(&a.survey)?,
        seed: a.seed,
    };
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let pb = super::progress::bar(a.images as u64, "writing warps");
    let t0 = std::time::Instant::now();
    super::progress::with_threads(a.threads, || write_warp_set(&spec, &a.out, &|| pb.inc(1)))??;
    pb.finish_and_clear();
    println!(
        "{} warp(s) of {}×{} px with {} stars each in {:.1} s → {}",
        a.images,
        a.size,
        a.size,
        a.stars,
        t0.elapsed().as_secs_f64(),
        a.out.join("manifest.csv").display()
    );
    Ok(())
}

fn survey(a: SurveyArgs) -> anyhow::Result<()> {
    use binast::sim::survey::{PsfFamily, SurveySpec, write_survey};
    anyhow::ensure!(
        a.targets > 0 && a.images_per_target > 0,
        "--targets and --images-per-target must be at least 1"
    );
    anyhow::ensure!(a.size >= 128, "--size must be at least 128 px");
    anyhow::ensure!(
        (0.0..=1.0).contains(&a.binary_fraction),
        "--binary-fraction must lie in [0, 1]"
    );
    anyhow::ensure!(a.stars >= 0.0 && a.stars.is_finite(), "--stars must be ≥ 0");
    let spec = SurveySpec {
        targets: a.targets,
        images_per_target: a.images_per_target,
        size: a.size,
        stars_per_image: a.stars,
        binary_fraction: a.binary_fraction,
        survey: binast::core::Survey::by_name(&a.survey)?,
        psf: match a.psf {
            PsfArg::Moffat => PsfFamily::Moffat,
            PsfArg::Gaussian => PsfFamily::Gaussian,
        },
        seed: a.seed,
    };
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let total = (a.targets * a.images_per_target) as u64;
    let pb = super::progress::bar(total, "simulating survey");
    let t0 = std::time::Instant::now();
    let n =
        super::progress::with_threads(a.threads, || write_survey(&spec, &a.out, &|| pb.inc(1)))??;
    pb.finish_and_clear();
    println!(
        "{n} image(s) of {} targets ({} px, {} survey) in {:.1} s → {}",
        a.targets,
        a.size,
        a.survey,
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}

fn tables(a: TablesArgs) -> anyhow::Result<()> {
    use binast::sim::bench_tables::{TablesSpec, write_tables};
    anyhow::ensure!(
        a.images > 0 && a.targets > 0,
        "--images and --targets must be at least 1"
    );
    let spec = TablesSpec {
        images: a.images,
        stars_per_image: a.stars_per_image,
        targets: a.targets,
        rows_per_part: a.rows_per_part,
        seed: a.seed,
    };
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let pb = super::progress::bar(a.images as u64, "writing tables");
    let t0 = std::time::Instant::now();
    write_tables(&spec, &a.out, &|done| pb.set_position(done as u64))?;
    pb.finish_and_clear();
    println!(
        "{} images, about {} stars, in {:.1} s → {}",
        a.images,
        a.images * 4 / 5 * a.stars_per_image,
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
