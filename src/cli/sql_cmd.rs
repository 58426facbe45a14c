//! `binast sql`: SQL over a data folder's tables, from the command line or the `sql/` catalog.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use binast::query::{QueryCatalog, Session};
use binast::store::Location;
use binast::table::write_parquet_atomic;
use clap::{Args, ValueEnum};
use datafusion::arrow::array::RecordBatch;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Format {
    /// Aligned text table.
    Table,
    /// CSV with a header line.
    Csv,
    /// One JSON object per row (JSON lines).
    Json,
    /// A Markdown (GitHub) table, for notes and issues.
    Markdown,
    /// Parquet (needs --output).
    Parquet,
}

#[derive(Debug, Args)]
#[command(group = clap::ArgGroup::new("what").args(["query", "file", "name", "list"]))]
pub struct SqlArgs {
    /// Data folder, or an object store's prefix (`s3://bucket/prefix`, read-only): every
    /// table folder (e.g. `images/`) and `NAME.parquet`/`NAME.csv` file.
    #[arg(long, value_name = "DIR|URL")]
    data: Option<String>,
    /// The SQL text (one or more statements). With none of a query, --file, --name and
    /// --list, `--data DIR` opens an interactive prompt (statements read from standard input
    /// when it is not a terminal).
    query: Option<String>,
    /// Run the statements of a file.
    #[arg(long)]
    file: Option<PathBuf>,
    /// Run a catalog query by name (see --list).
    #[arg(long)]
    name: Option<String>,
    /// List the catalog with each query's one-line purpose.
    #[arg(long)]
    list: bool,
    /// Catalog folder (default: the catalog built into binast, the repository's sql/).
    #[arg(long)]
    catalog: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value = "table")]
    format: Format,
    /// Write the result here (atomically) instead of standard output.
    #[arg(long)]
    output: Option<PathBuf>,
    /// Permit DDL and DML (CREATE, INSERT, COPY); the session is read-only otherwise.
    #[arg(long)]
    allow_write: bool,
    /// Run the statements N times in the same session and report the best time on stderr
    /// (for benchmarks; the result of the last run is printed).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
}

/// The catalog in `dir`, or the built-in one.
pub fn load_catalog(dir: Option<&PathBuf>) -> anyhow::Result<QueryCatalog> {
    match dir {
        Some(d) => QueryCatalog::read(d).map_err(anyhow::Error::from),
        None => Ok(QueryCatalog::builtin()),
    }
}

/// Renders batches in a text format.
pub fn render(batches: &[RecordBatch], format: &str) -> anyhow::Result<Vec<u8>> {
    let mut buf = Vec::new();
    match format {
        "csv" => {
            let mut w = datafusion::arrow::csv::WriterBuilder::new()
                .with_header(true)
                .build(&mut buf);
            for b in batches {
                w.write(&lists_as_text(b)?)?;
            }
        }
        "json" => {
            let mut w = datafusion::arrow::json::LineDelimitedWriter::new(&mut buf);
            let refs: Vec<&RecordBatch> = batches.iter().collect();
            w.write_batches(&refs)?;
            w.finish()?;
        }
        "markdown" => {
            let (header, rows) = binast::report::table::rows(batches);
            buf.extend_from_slice(binast::report::table::markdown(&header, &rows).as_bytes());
        }
        _ => {
            let text = datafusion::arrow::util::pretty::pretty_format_batches(batches)?;
            writeln!(buf, "{text}")?;
        }
    }
    Ok(buf)
}

/// `b` with its list columns (profiles, stamps) as their text, `[1.5, 2.0]`: CSV has no
/// nested values, and a reader splits the text as easily as JSON.
fn lists_as_text(b: &RecordBatch) -> anyhow::Result<RecordBatch> {
    use datafusion::arrow::datatypes::{DataType, Field, Schema};
    let nested = |t: &DataType| t.is_nested();
    if !b.schema().fields().iter().any(|f| nested(f.data_type())) {
        return Ok(b.clone());
    }
    let mut fields = Vec::new();
    let mut columns = Vec::new();
    for (f, c) in b.schema().fields().iter().zip(b.columns()) {
        if nested(f.data_type()) {
            columns.push(datafusion::arrow::compute::cast(c, &DataType::Utf8)?);
            fields.push(Field::new(f.name(), DataType::Utf8, true));
        } else {
            columns.push(c.clone());
            fields.push(f.as_ref().clone());
        }
    }
    Ok(RecordBatch::try_new(
        std::sync::Arc::new(Schema::new(fields)),
        columns,
    )?)
}

/// The interactive prompt over `--data` (see `sql_prompt`).
fn prompt(a: &SqlArgs) -> anyhow::Result<()> {
    let data = a
        .data
        .as_ref()
        .context("give a query, --file, --name or --list, or --data DIR alone for the prompt")?;
    let catalog = load_catalog(a.catalog.as_ref())?;
    let rt = runtime()?;
    let session = rt.block_on(Session::open_at(&Location::parse(data)?, a.allow_write))?;
    super::session_notes(&session);
    super::sql_prompt::run(&session, &catalog, &rt, format_name(a.format))
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// The name [`render`] takes for a text format.
fn format_name(f: Format) -> &'static str {
    match f {
        Format::Csv => "csv",
        Format::Json => "json",
        Format::Markdown => "markdown",
        _ => "table",
    }
}

pub fn run(a: SqlArgs) -> anyhow::Result<()> {
    if a.list {
        let cat = load_catalog(a.catalog.as_ref())?;
        for q in &cat.queries {
            println!("{:28} {}", q.name, q.purpose);
        }
        return Ok(());
    }
    let sql = match (&a.query, &a.file, &a.name) {
        (Some(q), _, _) => q.clone(),
        (_, Some(f), _) => {
            std::fs::read_to_string(f).with_context(|| format!("cannot read {}", f.display()))?
        }
        (_, _, Some(n)) => {
            let cat = load_catalog(a.catalog.as_ref())?;
            cat.get(n)
                .with_context(|| format!("no query `{n}` in the catalog (binast sql --list)"))?
                .sql
                .clone()
        }
        _ => return prompt(&a),
    };
    let data = a
        .data
        .as_ref()
        .context("--data is required to run a query")?;
    let location = Location::parse(data)?;
    let rt = runtime()?;
    let repeat = a.repeat.max(1);
    let batches = rt.block_on(async {
        let s = Session::open_at(&location, a.allow_write).await?;
        super::session_notes(&s);
        let mut best = f64::INFINITY;
        let mut out = Vec::new();
        for _ in 0..repeat {
            let t0 = std::time::Instant::now();
            out = s.run(&sql).await.map_err(|e| {
                // A question over a view left out says why the view is missing.
                let why: Vec<String> = s
                    .skipped_views
                    .iter()
                    .filter(|(v, _)| e.to_string().contains(v.as_str()))
                    .map(|(v, r)| format!("view {v} was left out: {r}"))
                    .collect();
                if why.is_empty() {
                    anyhow::Error::from(e)
                } else {
                    anyhow::anyhow!("{e}\n{}", why.join("\n"))
                }
            })?;
            best = best.min(t0.elapsed().as_secs_f64());
        }
        if repeat > 1 {
            eprintln!("binast sql: best of {repeat}: {:.1} ms", best * 1e3);
        }
        Ok::<_, anyhow::Error>(out)
    })?;
    match (a.format, &a.output) {
        (Format::Parquet, Some(p)) => {
            let schema = batches
                .first()
                .map(|b| b.schema())
                .context("the query returned no batches to write")?;
            write_parquet_atomic(p, schema, &batches)?;
        }
        (Format::Parquet, None) => anyhow::bail!("--format parquet needs --output FILE"),
        (f, out) => {
            let bytes = render(&batches, format_name(f))?;
            match out {
                Some(p) => binast::table::write_file_atomic(p, &bytes)?,
                None => std::io::stdout().write_all(&bytes)?,
            }
        }
    }
    Ok(())
}
