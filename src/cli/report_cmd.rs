//! `binast report`: the HTML report, CSV and Markdown tables, SVG figures.

use std::path::PathBuf;

use anyhow::Context;
use binast::query::Session;
use binast::report::build;
use binast::store::Location;
use binast::table::baselines;
use clap::Args;

use super::sql_cmd::load_catalog;

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Data folder or object store prefix (`s3://bucket/prefix`): the tables of `measure`,
    /// and optionally baselines.parquet, truth.parquet.
    #[arg(long, value_name = "DIR|URL")]
    data: String,
    /// Output folder: report.html, tables/*.csv|md, figures/*.svg.
    #[arg(long)]
    out: PathBuf,
    /// Baselines table for the hex-bin figure (default: DATA/baselines.parquet if present in
    /// a local data folder).
    #[arg(long)]
    baselines: Option<PathBuf>,
    /// Catalog folder (default: the built-in catalog).
    #[arg(long)]
    catalog: Option<PathBuf>,
}

pub fn run(a: ReportArgs) -> anyhow::Result<()> {
    let catalog = load_catalog(a.catalog.as_ref())?;
    let location = Location::parse(&a.data)?;
    let local_baselines = match &location {
        Location::Local(dir) => Some(dir.join("baselines.parquet")).filter(|p| p.is_file()),
        Location::Remote(_) => None,
    };
    let bpath = a.baselines.clone().or(local_baselines);
    let maps = bpath
        .as_ref()
        .map(|p| baselines::read(p).map(|(m, _)| m))
        .transpose()?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let summary = rt.block_on(async {
        let s = Session::open_at(&location, false).await?;
        super::session_notes(&s);
        anyhow::Ok(build(&s, &catalog, maps.as_deref(), &a.out).await?)
    })?;
    println!(
        "report: {} ({} tables as CSV and Markdown, {} figures)",
        summary.html.display(),
        summary.tables.len(),
        summary.figures
    );
    Ok(())
}
