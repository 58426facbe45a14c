//! `binast-ballista`: a Ballista scheduler or executor that knows binast's functions, and a
//! client that asks binast's SQL catalog on the cluster (see the crate docs).

use std::time::Instant;

use anyhow::{Context, bail};
use binast::query::QueryCatalog;
use binast_ballista::{ExecutorSpec, remote_session, run_executor, run_scheduler};
use clap::{Parser, Subcommand};
use datafusion::arrow::array::RecordBatch;

#[derive(Debug, Parser)]
#[command(name = "binast-ballista", version, about)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Run a scheduler (it plans jobs with binast's functions).
    Scheduler {
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1:50050")]
        bind: String,
    },
    /// Run an executor (it runs tasks with binast's functions).
    Executor(ExecutorSpec),
    /// Ask SQL on the cluster over a data folder the executors see at the same path, or a
    /// bucket every process of the cluster opens from its environment.
    Sql {
        /// The scheduler, df://host:port.
        #[arg(long, default_value = "df://127.0.0.1:50050")]
        scheduler: String,
        /// The data folder or `s3://bucket/prefix` (as for `binast sql --data`).
        #[arg(long)]
        data: String,
        /// A question of the built-in catalog.
        #[arg(long, conflicts_with_all = ["all", "query"])]
        name: Option<String>,
        /// Every question of the built-in catalog, each under a `-- name` line.
        #[arg(long)]
        all: bool,
        /// SQL text.
        query: Option<String>,
        /// Run each question this many times and print the best time on stderr.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
    },
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    // Silent unless RUST_LOG asks: a scheduler's or an executor's warnings and task errors.
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("off")).init();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        match cli.cmd {
            Cmd::Scheduler { bind } => Ok(run_scheduler(&bind).await?),
            Cmd::Executor(spec) => Ok(run_executor(&spec).await?),
            Cmd::Sql {
                scheduler,
                data,
                name,
                all,
                query,
                repeat,
            } => sql(&scheduler, &data, name, all, query, repeat).await,
        }
    })
}

async fn sql(
    scheduler: &str,
    data: &str,
    name: Option<String>,
    all: bool,
    query: Option<String>,
    repeat: usize,
) -> anyhow::Result<()> {
    let session = remote_session(scheduler, data)
        .await
        .with_context(|| format!("connecting to {scheduler} over {data}"))?;
    let catalog = QueryCatalog::builtin();
    let questions: Vec<(String, String)> = match (name, all, query) {
        (Some(n), _, _) => {
            let q = catalog
                .get(&n)
                .with_context(|| format!("no catalog question `{n}`"))?;
            vec![(q.name.clone(), q.sql.clone())]
        }
        (None, true, _) => catalog
            .queries
            .iter()
            .map(|q| (q.name.clone(), q.sql.clone()))
            .collect(),
        (None, false, Some(text)) => vec![("query".into(), text)],
        (None, false, None) => bail!("give --name, --all or SQL text"),
    };
    let many = questions.len() > 1;
    for (name, text) in questions {
        let mut best = f64::INFINITY;
        let mut batches = Vec::new();
        for _ in 0..repeat.max(1) {
            let t0 = Instant::now();
            batches = session.run(&text).await.with_context(|| name.clone())?;
            best = best.min(t0.elapsed().as_secs_f64() * 1e3);
        }
        if many {
            println!("-- {name}");
        }
        print!("{}", csv(&batches)?);
        if repeat > 1 {
            eprintln!("{name}: best of {repeat}: {best:.1} ms");
        }
    }
    Ok(())
}

/// The batches as CSV with a header line.
fn csv(batches: &[RecordBatch]) -> anyhow::Result<String> {
    let mut out = Vec::new();
    {
        let mut w = datafusion::arrow::csv::WriterBuilder::new()
            .with_header(true)
            .build(&mut out);
        for b in batches {
            w.write(b)?;
        }
    }
    Ok(String::from_utf8(out)?)
}
