//! binast's catalog on a Ballista cluster (issue 15 item 4): one scheduler and two executors,
//! each a process of the `binast-ballista` binary on 127.0.0.1, and every question of the
//! built-in catalog asked through them over the demo's tables, held against the in-process
//! session on the same folder: the same columns, the same rows, floating-point values within
//! 10⁻⁹ relative (a distributed aggregate adds in another order). Rows are compared as
//! sorted lists, since ties of an `ORDER BY` may come back in either order.

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use ballista::prelude::{SessionConfigExt, SessionContextExt};
use binast::demo::{DemoSize, DemoSpec};
use binast::query::{QueryCatalog, Session};
use binast_ballista::remote_session;
use datafusion::arrow::array::{Array, AsArray, RecordBatch};
use datafusion::arrow::datatypes::{DataType, Float32Type, Float64Type};
use datafusion::arrow::util::display::array_value_to_string;
use datafusion::execution::SessionStateBuilder;
use datafusion::prelude::{SessionConfig, SessionContext};

#[path = "../../tests/suite/s3_server.rs"]
#[allow(dead_code)]
mod s3_server;

/// A child process killed when dropped, so a failing test leaves no cluster behind.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn spawn(args: &[&str], env: &[(&'static str, String)]) -> Proc {
    let child = Command::new(env!("CARGO_BIN_EXE_binast-ballista"))
        .args(args)
        .envs(env.iter().map(|(k, v)| (k, v)))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    Proc(child)
}

fn wait_for(port: u16, p: &mut Proc) {
    let t0 = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        if let Ok(Some(status)) = p.0.try_wait() {
            panic!("a cluster process exited ({status}) before listening on {port}");
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "nothing on {port}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("binast-ballista-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The demo's tables (tiny: 6 targets × 3 epochs), made with binast's library.
fn demo_tables(dir: &Path) -> PathBuf {
    binast::demo::run(&DemoSpec::new(dir, DemoSize::Tiny), &|_| {}).unwrap();
    dir.join("data")
}

/// One cell: a number (floating point) or its text.
#[derive(Debug, Clone, PartialEq)]
enum Cell {
    Real(Option<f64>),
    Text(String),
}

impl Cell {
    /// The sort key: text as it is, reals to 6 significant digits (far coarser than any
    /// difference of summation order, far finer than the catalog's values differ).
    fn key(&self) -> String {
        match self {
            Cell::Real(Some(v)) => format!("{v:.5e}"),
            Cell::Real(None) => "NULL".into(),
            Cell::Text(t) => t.clone(),
        }
    }

    fn close(&self, other: &Cell) -> bool {
        match (self, other) {
            (Cell::Real(Some(a)), Cell::Real(Some(b))) => {
                a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs()) || (a.is_nan() && b.is_nan())
            }
            (a, b) => a == b,
        }
    }
}

/// The rows of `batches`, sorted by their keys, and the column names and types.
fn rows(batches: &[RecordBatch]) -> (Vec<String>, Vec<Vec<Cell>>) {
    let mut names = Vec::new();
    let mut out = Vec::new();
    for b in batches {
        names = b
            .schema()
            .fields()
            .iter()
            // A cluster session reads Parquet strings as Utf8 (Ballista's configuration),
            // an in-process one as Utf8View: the same values.
            .map(|f| match f.data_type() {
                DataType::Utf8View => format!("{} {}", f.name(), DataType::Utf8),
                t => format!("{} {t}", f.name()),
            })
            .collect();
        for i in 0..b.num_rows() {
            let row = b
                .columns()
                .iter()
                .map(|c| match c.data_type() {
                    DataType::Float64 => Cell::Real(
                        (!c.is_null(i)).then(|| c.as_primitive::<Float64Type>().value(i)),
                    ),
                    DataType::Float32 => Cell::Real(
                        (!c.is_null(i)).then(|| c.as_primitive::<Float32Type>().value(i) as f64),
                    ),
                    _ => Cell::Text(array_value_to_string(c, i).unwrap()),
                })
                .collect::<Vec<_>>();
            out.push(row);
        }
    }
    out.sort_by_key(|r| r.iter().map(Cell::key).collect::<Vec<_>>());
    (names, out)
}

/// One scheduler and two executors on 127.0.0.1, stopped when dropped; `url` is the
/// scheduler's `df://` address.
struct Cluster {
    url: String,
    // Executors first, so they stop before their scheduler.
    _executors: Vec<Proc>,
    _scheduler: Proc,
}

impl Cluster {
    /// The cluster, its processes given `env` (an object store's configuration).
    fn start(dir: &Path, env: &[(&'static str, String)]) -> Cluster {
        let sp = free_port();
        let mut scheduler = spawn(&["scheduler", "--bind", &format!("127.0.0.1:{sp}")], env);
        wait_for(sp, &mut scheduler);
        let mut executors = Vec::new();
        for k in 0..2 {
            let (fp, gp) = (free_port(), free_port());
            let work = dir.join(format!("executor-{k}"));
            std::fs::create_dir_all(&work).unwrap();
            let mut e = spawn(
                &[
                    "executor",
                    "--scheduler",
                    &format!("127.0.0.1:{sp}"),
                    "--flight-port",
                    &fp.to_string(),
                    "--grpc-port",
                    &gp.to_string(),
                    "--work-dir",
                    work.to_str().unwrap(),
                ],
                env,
            );
            wait_for(gp, &mut e);
            executors.push(e);
        }
        Cluster {
            url: format!("df://127.0.0.1:{sp}"),
            _executors: executors,
            _scheduler: scheduler,
        }
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap()
}

/// A context on the cluster at `url` with Ballista's defaults and nothing of binast's (no
/// table, no function), with one partition per task or Ballista's default packing.
async fn ballista_alone(url: &str, one_per_task: bool) -> SessionContext {
    let mut config = SessionConfig::new_with_ballista();
    if one_per_task {
        config = config.set_usize("ballista.scheduler.max_partitions_per_task", 1);
    }
    let state = SessionStateBuilder::new()
        .with_config(config)
        .with_default_features()
        .build();
    SessionContext::remote_with_state(url, state).await.unwrap()
}

/// The answer to `sql`, or what went wrong: its error, or no answer within 30 s (the
/// reductions' queries answer at once when Ballista answers them at all).
async fn answer(ctx: &SessionContext, sql: &str) -> Result<Vec<RecordBatch>, String> {
    let run = async { ctx.sql(sql).await?.collect().await };
    match tokio::time::timeout(Duration::from_secs(30), run).await {
        Err(_) => Err("no answer in 30 s".into()),
        Ok(r) => r.map_err(|e| e.to_string()),
    }
}

/// Ballista alone, no binast table or function in the query: a union of n constant rows
/// keeps its n rows, for n = 2 … 7, and a union under an `ORDER BY` gives its rows in
/// order, with Ballista's default packing of partitions into tasks and with one partition
/// per task — the reductions of the wrong answers the catalog test found (decision 61).
/// Measured on Ballista 55.0.0 (one scheduler, two executors): with the default packing,
/// unions of 3 and 5 rows never answer (each query is given 30 s here) and one of 7 returns
/// 6; with one partition per task those are right. Under an `ORDER BY`,
/// `SELECT 1 AS k UNION ALL SELECT 2 AS k` never answers with either packing, and a union of
/// two `VALUES` lists of 2 and 1 rows is right with the default packing but returns
/// [3, 2, 2, 2, 1, 1, 1] with one partition per task.
#[test]
fn unions_of_constants_keep_their_rows_on_a_cluster() {
    let dir = scratch("union");
    let cluster = Cluster::start(&dir, &[]);
    let mut wrong = Vec::new();
    runtime().block_on(async {
        for one_per_task in [false, true] {
            let packing = if one_per_task {
                "one partition per task"
            } else {
                "default packing"
            };
            let ctx = ballista_alone(&cluster.url, one_per_task).await;
            for n in 2..=7 {
                let sql = (1..=n)
                    .map(|k| format!("SELECT {k} AS v"))
                    .collect::<Vec<_>>()
                    .join(" UNION ALL ");
                match answer(&ctx, &sql).await {
                    Err(e) => wrong.push(format!("{n} branches, {packing}: {e}")),
                    Ok(batches) => {
                        let (_, got) = rows(&batches);
                        let want: Vec<Vec<Cell>> =
                            (1..=n).map(|k| vec![Cell::Text(k.to_string())]).collect();
                        if got != want {
                            wrong.push(format!("{n} branches, {packing}: {} rows", got.len()));
                        }
                    }
                }
            }
            for (sql, want) in [
                (
                    "SELECT 1 AS k UNION ALL SELECT 2 AS k ORDER BY k DESC",
                    vec!["2", "1"],
                ),
                (
                    "SELECT k FROM (VALUES (1), (2)) t(k) UNION ALL \
                     SELECT k FROM (VALUES (3)) u(k) ORDER BY k DESC",
                    vec!["3", "2", "1"],
                ),
            ] {
                match answer(&ctx, sql).await {
                    Err(e) => wrong.push(format!("{sql}, {packing}: {e}")),
                    Ok(batches) => {
                        let got: Vec<String> = batches
                            .iter()
                            .flat_map(|b| {
                                (0..b.num_rows())
                                    .map(|i| array_value_to_string(b.column(0), i).unwrap())
                                    .collect::<Vec<_>>()
                            })
                            .collect();
                        if got != want {
                            wrong.push(format!("{sql}, {packing}: {got:?}"));
                        }
                    }
                }
            }
        }
    });
    assert!(wrong.is_empty(), "Ballista's unions: {wrong:?}");
}

/// Ballista alone: a window partitioned by a column over no rows answers, with no rows.
/// Measured on Ballista 55.0.0 (one scheduler, two executors, one partition per task):
/// `SELECT k, row_number() OVER (PARTITION BY k ORDER BY k) FROM (VALUES (1), (2)) t(k)
/// WHERE k > 5` never answers, while the same window over rows, an unpartitioned window or
/// a `GROUP BY` over no rows answer at once. It was why `binary_fit_gallery`, then a
/// per-target `row_number()`, never answered over tables without a hit that kept its
/// stamps, such as `simulate tables`'; it now picks each target's best hit by `DISTINCT ON`
/// (decision 61; checked in the catalog test). Fails until Ballista is fixed, as the union
/// test does.
#[test]
fn a_partitioned_window_over_no_rows_answers_on_a_cluster() {
    let dir = scratch("window");
    let cluster = Cluster::start(&dir, &[]);
    let mut wrong = Vec::new();
    runtime().block_on(async {
        // One partition per task, as binast-ballista's sessions run.
        let ctx = ballista_alone(&cluster.url, true).await;
        for (sql, want) in [
            (
                "SELECT k, row_number() OVER (PARTITION BY k ORDER BY k) AS n \
                 FROM (VALUES (1), (2)) t(k) WHERE k > 1",
                1,
            ),
            (
                "SELECT k, row_number() OVER (ORDER BY k) AS n \
                 FROM (VALUES (1), (2)) t(k) WHERE k > 5",
                0,
            ),
            (
                "SELECT k, count(*) AS n FROM (VALUES (1), (2)) t(k) WHERE k > 5 GROUP BY k",
                0,
            ),
            (
                "SELECT k, row_number() OVER (PARTITION BY k ORDER BY k) AS n \
                 FROM (VALUES (1), (2)) t(k) WHERE k > 5",
                0,
            ),
        ] {
            match answer(&ctx, sql).await {
                Err(e) => wrong.push(format!("{sql}: {e}")),
                Ok(batches) => {
                    let n: usize = batches.iter().map(|b| b.num_rows()).sum();
                    if n != want {
                        wrong.push(format!("{sql}: {n} rows"));
                    }
                }
            }
        }
    });
    assert!(wrong.is_empty(), "Ballista's windows: {wrong:?}");
}

#[test]
fn every_catalog_question_gives_the_in_process_rows_on_a_cluster() {
    let dir = scratch("cluster");
    let data = demo_tables(&dir);
    let cluster = Cluster::start(&dir, &[]);
    runtime().block_on(async {
        let d = data.to_str().unwrap();
        let local = Session::open(&data, false).await.unwrap();
        let remote = remote_session(&cluster.url, d).await.unwrap();
        // The plans leave the client: the scheduler answers with the stages it planned.
        let plan = remote
            .run("EXPLAIN SELECT COUNT(*) FROM images")
            .await
            .unwrap();
        let text = datafusion::arrow::util::pretty::pretty_format_batches(&plan)
            .unwrap()
            .to_string();
        assert!(
            text.contains("distributed_plan") && text.contains("ShuffleWriterExec"),
            "{text}"
        );

        let catalog = QueryCatalog::builtin();
        let (mut same, mut neither, mut differ) = (Vec::new(), Vec::new(), Vec::new());
        for q in &catalog.queries {
            match (local.run(&q.sql).await, remote.run(&q.sql).await) {
                (Ok(a), Ok(b)) => {
                    let (na, ra) = rows(&a);
                    let (nb, rb) = rows(&b);
                    assert_eq!(na, nb, "{}: columns differ", q.name);
                    let equal = ra.len() == rb.len()
                        && ra.iter().zip(&rb).all(|(x, y)| {
                            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.close(q))
                        });
                    if equal {
                        same.push((q.name.clone(), ra.len()));
                    } else {
                        differ.push(format!(
                            "{} ({} rows in process, {} on the cluster)",
                            q.name,
                            ra.len(),
                            rb.len()
                        ));
                    }
                }
                (Err(_), Err(_)) => neither.push(q.name.clone()),
                (a, b) => panic!(
                    "{}: in process {:?}, on the cluster {:?}",
                    q.name,
                    a.err(),
                    b.err()
                ),
            }
        }
        the_gallery_answers_over_no_hits(&catalog, &remote).await;
        eprintln!("same rows: {same:?}; neither side plans: {neither:?}; differ: {differ:?}");
        assert!(differ.is_empty(), "wrong rows on the cluster: {differ:?}");
        // Questions over tables a measurement alone does not write (truth) fail on both
        // sides; every other one must have run, with rows.
        assert!(same.len() + neither.len() == catalog.queries.len());
        for must in [
            "binary_fit_candidates",
            "crosstrack_thresholds",
            "cross_technique",
        ] {
            let n = same.iter().find(|(n, _)| n == must).map(|(_, k)| *k);
            assert!(n.is_some_and(|k| k > 0), "{must}: {n:?}");
        }
    });
}

/// `binary_fit_gallery` over no hits answers on the cluster, with no rows: its own SQL with
/// every hit ruled out (the case of `simulate tables`' tables, where no hit kept stamps),
/// which the per-target window it was written with never answered on Ballista 55
/// (`a_partitioned_window_over_no_rows_answers_on_a_cluster`).
async fn the_gallery_answers_over_no_hits(catalog: &QueryCatalog, remote: &Session) {
    let q = catalog
        .queries
        .iter()
        .find(|q| q.name == "binary_fit_gallery")
        .expect("the gallery is in the catalog");
    let hits = "WHERE a.anomalous AND f.stamp_data IS NOT NULL";
    assert!(
        q.sql.contains(hits),
        "the gallery's hits are not where the test looks"
    );
    let none = q.sql.replace(hits, &format!("{hits} AND f.p_single < 0"));
    let run = tokio::time::timeout(Duration::from_secs(60), remote.run(&none));
    match run.await {
        Err(_) => panic!("binary_fit_gallery over no hits: no answer on the cluster in 60 s"),
        Ok(r) => {
            let batches = r.expect("binary_fit_gallery over no hits");
            let n: usize = batches.iter().map(|b| b.num_rows()).sum();
            assert_eq!(n, 0, "binary_fit_gallery over no hits: {n} rows");
        }
    }
}

/// The rows of `binast-ballista sql` output (CSV with a header), sorted, as cells: ties of
/// an `ORDER BY` may come back in either order.
fn csv_rows(text: &str) -> Vec<Vec<String>> {
    let mut lines: Vec<Vec<String>> = text
        .lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    lines.sort();
    lines
}

/// Two CSV cells: the same text, or numbers within 10⁻⁹ relative.
fn same_cell(a: &str, b: &str) -> bool {
    a == b
        || matches!((a.parse::<f64>(), b.parse::<f64>()),
            (Ok(x), Ok(y)) if (x - y).abs() <= 1e-9 * x.abs().max(y.abs()))
}

/// The tables in an S3 bucket (moto's server on 127.0.0.1, as binast's store tests use):
/// the client, the scheduler and every executor open the bucket from the standard AWS
/// variables (`EnvStores`), and every catalog question gives the rows it gives over the
/// same tables in a folder (which the test above holds against the in-process session).
#[test]
fn every_catalog_question_reads_a_bucket_on_a_cluster() {
    let dir = scratch("bucket");
    let data = demo_tables(&dir);
    let s3 = s3_server::S3Server::start();
    s3.create_bucket("survey");
    assert!(s3_server::upload(&s3.store("survey"), &data, "run1/data") > 0);
    let env = s3.env();
    let cluster = Cluster::start(&dir, &env);
    let ask = |data: &str, name: &str| -> Result<String, String> {
        let out = Command::new(env!("CARGO_BIN_EXE_binast-ballista"))
            .args([
                "sql",
                "--scheduler",
                &cluster.url,
                "--data",
                data,
                "--name",
                name,
            ])
            .envs(env.iter().map(|(k, v)| (k, v)))
            .output()
            .unwrap();
        let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
        if out.status.success() {
            Ok(text(&out.stdout))
        } else {
            Err(text(&out.stderr))
        }
    };
    let folder = data.to_str().unwrap();
    let (mut same, mut neither) = (Vec::new(), Vec::new());
    for q in &QueryCatalog::builtin().queries {
        match (ask(folder, &q.name), ask("s3://survey/run1/data", &q.name)) {
            (Ok(a), Ok(b)) => {
                let (ra, rb) = (csv_rows(&a), csv_rows(&b));
                let equal = ra.len() == rb.len()
                    && ra.iter().zip(&rb).all(|(x, y)| {
                        x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same_cell(p, q))
                    });
                assert!(equal, "{}: folder\n{a}\nbucket\n{b}", q.name);
                same.push((q.name.clone(), ra.len()));
            }
            (Err(_), Err(_)) => neither.push(q.name.clone()),
            (a, b) => panic!("{}: from the folder {a:?}, from the bucket {b:?}", q.name),
        }
    }
    eprintln!("same rows: {same:?}; neither side answers: {neither:?}");
    // CSV has no list columns (the gallery's stamps), so that question fails on both sides;
    // every other one must have run, with rows.
    for must in [
        "binary_fit_candidates",
        "crosstrack_thresholds",
        "cross_technique",
    ] {
        let n = same.iter().find(|(n, _)| n == must).map(|(_, k)| *k);
        assert!(n.is_some_and(|k| k > 1), "{must}: {n:?}");
    }
}

/// A sorted answer of long strings comes back from the cluster whole. A sort's output batch
/// of string views points into every input batch's buffers, and Ballista 55's shuffle
/// writes each batch with all the buffers it points into, which is why Ballista's session
/// configuration reads Parquet strings as plain Utf8 (`schema_force_view_types = false`).
/// binast's listing tables once took the Parquet format's defaults instead (views): 250 000
/// image ids of 25 characters sorted made 279 MB of shuffle files, and `target_epochs`
/// (510 000 rows) died on the client (out of memory at 23 GB, or past the 16 MiB Flight
/// message limit). Here 600 000 ids of 30 characters (18 MB) sorted on the cluster: every
/// row back, in order (with views: "encoded message length too large: found 21963681
/// bytes").
#[test]
fn a_sorted_answer_of_long_strings_comes_back_from_a_cluster() {
    use datafusion::arrow::array::{Int64Array, StringArray};
    use datafusion::arrow::datatypes::{Field, Schema};
    use std::sync::Arc;

    let dir = scratch("long-strings");
    // Beside the demo's tables: a folder without a run record gets a default `runs` table
    // in memory, which no plan can carry to a cluster.
    let data = demo_tables(&dir);
    let table = data.join("ids");
    std::fs::create_dir_all(&table).unwrap();
    let n = 600_000i64;
    // Rows in a scrambled order (a multiplicative permutation of 0..n), so the sort moves
    // every one of them.
    let keys: Vec<i64> = (0..n).map(|i| (i * 7_919) % n).collect();
    let ids: Vec<String> = keys
        .iter()
        .map(|k| format!("warps/T{k:07}/{k:012}.fits"))
        .collect();
    let schema = Arc::new(Schema::new(vec![
        Field::new("k", DataType::Int64, false),
        Field::new("id", DataType::Utf8, false),
    ]));
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(Int64Array::from(keys)),
            Arc::new(StringArray::from(ids)),
        ],
    )
    .unwrap();
    binast::table::write_parquet_atomic(&table.join("part-0.parquet"), schema, &[batch]).unwrap();
    let cluster = Cluster::start(&dir, &[]);
    runtime().block_on(async {
        let remote = remote_session(&cluster.url, data.to_str().unwrap())
            .await
            .unwrap();
        let run = remote.run("SELECT k, id FROM ids ORDER BY id");
        let batches = tokio::time::timeout(Duration::from_secs(120), run)
            .await
            .expect("no answer in 120 s")
            .unwrap();
        let mut next = 0i64;
        for b in &batches {
            let k = b
                .column(0)
                .as_primitive::<datafusion::arrow::datatypes::Int64Type>();
            for i in 0..b.num_rows() {
                assert_eq!(k.value(i), next, "row {next} out of order");
                next += 1;
            }
        }
        assert_eq!(next, n, "{next} of {n} rows came back");
    });
}
