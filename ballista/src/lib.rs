//! binast's SQL catalog on Apache DataFusion Ballista 55 (issue 15 item 4).
//!
//! A Ballista cluster is a scheduler, which plans a query into stages, and executors, which
//! run the stages' tasks and exchange their partitions. binast adds two things every part of
//! the cluster must know: its aggregate functions (`quantile_cont`, `fisher_p`; see
//! `binast::query::udf`), which the scheduler needs to plan a question and the executors to
//! run it, and its tables and views, which the client registers exactly as the in-process
//! session does (`binast::query::Session::open_on`) before the plans leave it. Tables are
//! read where the executors run: a data folder must be at the same path on every executor
//! (one machine, or a shared file system), and a bucket (`s3://…`) is opened by every
//! process of the cluster from its own environment ([`EnvStores`]).
//!
//! The binary `binast-ballista` runs a scheduler, an executor, or the catalog's questions
//! as a client; the test `tests/cluster.rs` starts one scheduler and two executors on
//! localhost and holds every catalog question against the in-process session.

use std::net::SocketAddr;
use std::sync::Arc;

use ballista::prelude::{SessionConfigExt, SessionContextExt};
use ballista_core::registry::BallistaFunctionRegistry;
use ballista_executor::executor_process::{ExecutorProcessConfig, start_executor_process};
use ballista_scheduler::cluster::BallistaCluster;
use ballista_scheduler::config::SchedulerConfig;
use ballista_scheduler::scheduler_process::start_server;
use binast::query::Session;
use binast::store::Location;
use datafusion::execution::SessionStateBuilder;
use datafusion::execution::object_store::{DefaultObjectStoreRegistry, ObjectStoreRegistry};
use datafusion::execution::registry::FunctionRegistry;
use datafusion::execution::runtime_env::{RuntimeEnv, RuntimeEnvBuilder};
use datafusion::object_store::ObjectStore;
use datafusion::prelude::{SessionConfig, SessionContext};
use url::Url;

/// Why a cluster process or a remote session could not start.
#[derive(Debug, thiserror::Error)]
pub enum ClusterError {
    /// Ballista refused its configuration or failed.
    #[error("ballista: {0}")]
    Ballista(#[from] ballista_core::error::BallistaError),
    /// DataFusion failed (connecting, planning).
    #[error(transparent)]
    DataFusion(#[from] datafusion::error::DataFusionError),
    /// binast's session over the data failed.
    #[error(transparent)]
    Query(#[from] binast::query::QueryError),
    /// The data location is not one binast can open.
    #[error(transparent)]
    Store(#[from] binast::store::StoreError),
    /// A bad address.
    #[error("{0}: not a host:port address")]
    Address(String),
}

/// The object stores of a cluster process: local files, and any `s3://`, `gs://` or `az://`
/// bucket a plan names, opened on first use from the process's environment exactly as
/// `binast` opens one (`binast::store::Remote::open`: the standard `AWS_*`, `GOOGLE_*` and
/// `AZURE_*` variables). The client registers its store in its own session only; the
/// scheduler lists a table's files and the executors read them, so each needs the store
/// too, and none can be told in advance which buckets the questions will name.
#[derive(Debug, Default)]
pub struct EnvStores {
    known: DefaultObjectStoreRegistry,
}

impl ObjectStoreRegistry for EnvStores {
    fn register_store(
        &self,
        url: &Url,
        store: Arc<dyn ObjectStore>,
    ) -> Option<Arc<dyn ObjectStore>> {
        self.known.register_store(url, store)
    }

    fn get_store(&self, url: &Url) -> datafusion::common::Result<Arc<dyn ObjectStore>> {
        if let Ok(store) = self.known.get_store(url) {
            return Ok(store);
        }
        let bucket = &url[..url::Position::BeforePath];
        let remote = binast::store::Remote::open(bucket)
            .map_err(|e| datafusion::error::DataFusionError::External(Box::new(e)))?;
        self.known
            .register_store(&remote.root, remote.store.clone());
        Ok(remote.store)
    }
}

/// A runtime whose object stores are [`EnvStores`] (otherwise DataFusion's defaults).
pub fn runtime_with_stores() -> datafusion::common::Result<Arc<RuntimeEnv>> {
    RuntimeEnvBuilder::new()
        .with_object_store_registry(Arc::new(EnvStores::default()))
        .build_arc()
}

/// The session state the scheduler plans each job with: Ballista's default (its optimizer
/// rules and DataFusion's functions) plus binast's functions, on a runtime that opens the
/// buckets the plans name ([`EnvStores`]).
pub fn scheduler_session(
    config: SessionConfig,
) -> datafusion::common::Result<datafusion::execution::SessionState> {
    let state = ballista_core::utils::default_session_builder(config)?;
    let mut state = SessionStateBuilder::new_from_existing(state)
        .with_runtime_env(runtime_with_stores()?)
        .build();
    for f in binast::query::udf::functions() {
        state.register_udaf(Arc::new(f))?;
    }
    Ok(state)
}

/// The functions an executor resolves plans' function names against: Ballista's defaults
/// plus binast's.
pub fn executor_functions() -> BallistaFunctionRegistry {
    let mut registry = BallistaFunctionRegistry::default();
    for f in binast::query::udf::functions() {
        registry
            .aggregate_functions
            .insert(f.name().to_string(), Arc::new(f));
    }
    registry
}

/// Runs a scheduler listening on `bind` (`host:port`) until the process ends.
pub async fn run_scheduler(bind: &str) -> Result<(), ClusterError> {
    let addr: SocketAddr = bind
        .parse()
        .map_err(|_| ClusterError::Address(bind.to_string()))?;
    let config = SchedulerConfig {
        bind_host: addr.ip().to_string(),
        bind_port: addr.port(),
        external_host: addr.ip().to_string(),
        override_session_builder: Some(Arc::new(scheduler_session)),
        ..Default::default()
    };
    let cluster = BallistaCluster::new_from_config(&config).await?;
    start_server(cluster, addr, Arc::new(config)).await?;
    Ok(())
}

/// Where an executor listens and whom it serves (also `binast-ballista executor`'s
/// arguments).
#[derive(Debug, Clone, clap::Args)]
pub struct ExecutorSpec {
    /// The scheduler, host:port.
    #[arg(long, default_value = "127.0.0.1:50050")]
    pub scheduler: String,
    /// Host to bind and advertise.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Arrow Flight port (other executors fetch partitions from it).
    #[arg(long, default_value_t = 50051)]
    pub flight_port: u16,
    /// gRPC port (the scheduler launches tasks on it).
    #[arg(long, default_value_t = 50052)]
    pub grpc_port: u16,
    /// Folder for the shuffle files of its tasks (default: a temporary folder).
    #[arg(long)]
    pub work_dir: Option<String>,
    /// Tasks it runs at once.
    #[arg(long, default_value_t = 2)]
    pub concurrent_tasks: usize,
}

/// Runs an executor until the process ends or the scheduler stops it.
pub async fn run_executor(spec: &ExecutorSpec) -> Result<(), ClusterError> {
    let (shost, sport) = spec
        .scheduler
        .rsplit_once(':')
        .and_then(|(h, p)| Some((h.to_string(), p.parse::<u16>().ok()?)))
        .ok_or_else(|| ClusterError::Address(spec.scheduler.clone()))?;
    let config = ExecutorProcessConfig {
        bind_host: spec.host.clone(),
        external_host: Some(spec.host.clone()),
        port: spec.flight_port,
        grpc_port: spec.grpc_port,
        scheduler_host: shost,
        scheduler_port: sport,
        work_dir: spec.work_dir.clone(),
        vcores: spec.concurrent_tasks.max(1),
        print_thread_info: false,
        override_function_registry: Some(Arc::new(executor_functions())),
        override_runtime_producer: Some(Arc::new(|_: &SessionConfig| runtime_with_stores())),
        ..Default::default()
    };
    start_executor_process(Arc::new(config)).await?;
    Ok(())
}

/// Partitions a task may run, at most. Ballista 55's default packs several into one task,
/// and then a union of 3 or 5 constant rows never answers and one of 7 loses a row
/// (`tests/cluster.rs::unions_of_constants_keep_their_rows_on_a_cluster`); one per task
/// answers them right.
const MAX_PARTITIONS_PER_TASK: usize = 1;

/// binast's session over `data` (a folder the executors see at the same path) whose plans
/// run on the cluster of the scheduler at `url` (`df://host:port`): the same tables, views
/// and functions as `binast sql`, registered on a Ballista context, one partition per task
/// ([`MAX_PARTITIONS_PER_TASK`]).
pub async fn remote_session(url: &str, data: &str) -> Result<Session, ClusterError> {
    let config = Session::config(SessionConfig::new_with_ballista()).set_usize(
        "ballista.scheduler.max_partitions_per_task",
        MAX_PARTITIONS_PER_TASK,
    );
    let state = SessionStateBuilder::new()
        .with_config(config)
        .with_default_features()
        .build();
    let ctx = SessionContext::remote_with_state(url, state).await?;
    let location = Location::parse(data)?;
    Ok(Session::open_on(ctx, &location, false).await?)
}
