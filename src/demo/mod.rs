//! The whole chain on an embedded synthetic survey (ARCHITECTURE decision 3): simulate a
//! PS1-like survey with known binaries, compute the baselines, measure every image, copy the
//! truth beside the tables, run the SQL catalog and write the report. `binast demo` is this
//! plus printing; a library user calls [`run`] and reads the typed [`DemoOutcome`].
//!
//! ```no_run
//! use binast::demo::{DemoSize, DemoSpec, run};
//! let outcome = run(&DemoSpec::new("binast-demo", DemoSize::Tiny), &|_| {})?;
//! println!("{} images, {} accepted", outcome.images, outcome.measured.status["ok"]);
//! # Ok::<(), binast::demo::DemoError>(())
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::core::{Config, Survey};
use crate::kernels::noise::PoissonMethod;
use crate::pipeline::{Manifest, RunInputs, RunOptions, RunSummary, StaticSources};
use crate::query::{QueryCatalog, Session};
use crate::report::ReportSummary;
use crate::report::summary::CatalogSummary;
use crate::sim::baseline::{BaselineSpec, run_all};
use crate::sim::survey::{PsfFamily, SurveySpec, write_survey};

/// How much to simulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DemoSize {
    /// About a minute on two cores: 100 targets × 8 epochs of 640×640 px, 100 000-iteration
    /// baselines.
    Small,
    /// PS1-sized warps: 120 targets × 8 epochs of 1400×1400 px, 200 000-iteration baselines.
    Full,
    /// Seconds, for tests: 6 targets × 3 epochs of 560×560 px, 2 000-iteration baselines.
    Tiny,
}

impl DemoSize {
    /// (targets, epochs per target, image side px, baseline iterations per configuration).
    pub fn dimensions(self) -> (usize, usize, usize, u64) {
        match self {
            DemoSize::Small => (100, 8, 640, 100_000),
            DemoSize::Full => (120, 8, 1400, 200_000),
            DemoSize::Tiny => (6, 3, 560, 2_000),
        }
    }
}

/// What to run.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct DemoSpec {
    /// Output folder: `survey/`, `data/` (tables), `report/`.
    pub out: PathBuf,
    /// How much to simulate.
    pub size: DemoSize,
    /// Run seed.
    pub seed: u64,
    /// Field stars per image (mean).
    pub stars_per_image: f64,
    /// Fraction of binary targets.
    pub binary_fraction: f64,
}

impl DemoSpec {
    /// The demo's defaults (seed 2026, 300 stars per image, 30 % binaries).
    pub fn new(out: impl Into<PathBuf>, size: DemoSize) -> Self {
        DemoSpec {
            out: out.into(),
            size,
            seed: 2026,
            stars_per_image: 300.0,
            binary_fraction: 0.3,
        }
    }

    /// Another seed.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}

/// The stages, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Simulating the survey (units: images).
    Survey,
    /// Monte Carlo baselines (units: iterations).
    Baselines,
    /// Measuring every image (units: images).
    Measure,
    /// The SQL catalog and the report.
    Catalog,
}

/// Progress of [`run`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DemoEvent {
    /// A stage starts with this much work.
    Start(Stage, u64),
    /// Work done (from worker threads).
    Advance(u64),
    /// The stage ended after this many seconds.
    Finish(Stage, f64),
}

/// What the demo produced.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoOutcome {
    /// Images simulated.
    pub images: usize,
    /// Baseline maps computed.
    pub baseline_maps: usize,
    /// What the measurement did.
    pub measured: RunSummary,
    /// The headline of the tables.
    pub summary: CatalogSummary,
    /// What the report wrote.
    pub report: ReportSummary,
    /// The survey folder.
    pub survey_dir: PathBuf,
    /// The tables.
    pub data_dir: PathBuf,
}

/// Why the demo stopped.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The output folder holds an earlier demo or cannot be created.
    #[error("{0}: {1}")]
    Output(PathBuf, String),
    /// Simulating the survey failed.
    #[error(transparent)]
    Survey(#[from] crate::sim::survey::SurveyError),
    /// The baselines failed.
    #[error(transparent)]
    Baselines(#[from] crate::kernels::KernelError),
    /// Writing the baselines failed.
    #[error(transparent)]
    Table(#[from] crate::table::TableError),
    /// Reading the survey's manifest failed.
    #[error(transparent)]
    Manifest(#[from] crate::pipeline::manifest::ManifestError),
    /// Reading the survey's static sources failed.
    #[error(transparent)]
    Sources(#[from] crate::pipeline::static_sources::StaticSourcesError),
    /// The measurement failed.
    #[error(transparent)]
    Run(#[from] crate::pipeline::run::RunError),
    /// The SQL catalog failed.
    #[error(transparent)]
    Query(#[from] crate::query::QueryError),
    /// The report failed.
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
}

/// Runs the whole chain into `spec.out`; `event` hears each stage's start, progress and end.
pub fn run(spec: &DemoSpec, event: &(dyn Fn(DemoEvent) + Sync)) -> Result<DemoOutcome, DemoError> {
    let (targets, epochs, size, iterations) = spec.size.dimensions();
    let survey_dir = spec.out.join("survey");
    let data = spec.out.join("data");
    if data.join(crate::table::runs::RUNS_DIR).exists() {
        return Err(DemoError::Output(
            spec.out.clone(),
            "holds an earlier demo; remove it or pass another --out".into(),
        ));
    }
    std::fs::create_dir_all(&data).map_err(|e| DemoError::Output(data.clone(), e.to_string()))?;
    let timed = |stage: Stage, work: u64| {
        event(DemoEvent::Start(stage, work));
        let t = Instant::now();
        move || event(DemoEvent::Finish(stage, t.elapsed().as_secs_f64()))
    };

    let finish = timed(Stage::Survey, (targets * epochs) as u64);
    let survey = SurveySpec {
        targets,
        images_per_target: epochs,
        size,
        stars_per_image: spec.stars_per_image,
        binary_fraction: spec.binary_fraction,
        survey: Survey::ps1(),
        psf: PsfFamily::default(),
        seed: spec.seed,
    };
    let images = write_survey(&survey, &survey_dir, &|| event(DemoEvent::Advance(1)))?;
    finish();

    let finish = timed(Stage::Baselines, 20 * iterations);
    let mut bspec = BaselineSpec::paper(Survey::ps1());
    bspec.iterations = iterations;
    bspec.seed = spec.seed;
    bspec.poisson = PoissonMethod::Normal { min_lambda: 1000.0 };
    let maps = run_all(&bspec, &|k| event(DemoEvent::Advance(k)))?;
    crate::table::baselines::write(&data.join("baselines.parquet"), &maps, &bspec.run_record())?;
    finish();

    let manifest = Manifest::read(&survey_dir.join("manifest.csv"))?;
    let finish = timed(Stage::Measure, manifest.rows.len() as u64);
    let sources = StaticSources::read_csv(&survey_dir.join("catalog.csv"))?;
    let inputs = RunInputs {
        catalog: Some(&sources),
        baselines: Some(&maps),
        catalog_source: Some("catalog.csv"),
        baselines_source: Some("baselines.parquet"),
    };
    let measured = crate::pipeline::run(
        &manifest,
        &Config::default(),
        &inputs,
        &RunOptions::new(&data),
        &|_| event(DemoEvent::Advance(1)),
    )?;
    for f in ["truth.parquet", "targets.csv"] {
        copy(&survey_dir.join(f), &data.join(f))?;
    }
    finish();

    let finish = timed(Stage::Catalog, 0);
    let (summary, report) = catalog_and_report(&data, &spec.out.join("report"), &maps)?;
    finish();
    Ok(DemoOutcome {
        images,
        baseline_maps: maps.len(),
        measured,
        summary,
        report,
        survey_dir,
        data_dir: data,
    })
}

fn copy(from: &Path, to: &Path) -> Result<(), DemoError> {
    std::fs::copy(from, to).map(|_| ()).map_err(|e| {
        DemoError::Output(to.to_path_buf(), format!("copying {}: {e}", from.display()))
    })
}

/// The catalog's headline and the report, on a two-thread runtime of its own.
fn catalog_and_report(
    data: &Path,
    report_dir: &Path,
    maps: &[crate::kernels::baseline::BaselineMap],
) -> Result<(CatalogSummary, ReportSummary), DemoError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| DemoError::Output(data.to_path_buf(), format!("async runtime: {e}")))?;
    let cat = QueryCatalog::builtin();
    rt.block_on(async {
        let s = Session::open(data, false).await?;
        let summary = CatalogSummary::read(&s, &cat, 3).await?;
        let report = crate::report::build(&s, &cat, Some(maps), report_dir).await?;
        Ok((summary, report))
    })
}
