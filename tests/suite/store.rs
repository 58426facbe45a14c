//! The SQL catalog and the report over an object store (issue 15 item 1), against a real
//! S3-protocol server on 127.0.0.1: moto's standalone server (`pip install "moto[server]"`,
//! which `.ci/run` installs), started by the test. Every catalog question must give over
//! `s3://` exactly the bytes it gives over the same tables in a local folder.
//!
//! The server is a separate process speaking HTTP; binast talks to it through the same
//! `object_store` client it would use against Amazon S3 (no part of the client is mocked).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::Arc;

use object_store::path::Path as StorePath;
use object_store::{ObjectStore, ObjectStoreExt, PutPayload};

use super::s3_server::{S3Server, files, upload};

fn binast(args: &[&str], env: &[(&'static str, String)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_binast"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn ok(out: &Output, what: &str) -> String {
    assert!(
        out.status.success(),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The demo's tables, measured once for this test binary.
fn demo_data() -> PathBuf {
    let dir = crate::pipeline::scratch("object-store-demo");
    let out = binast(
        &[
            "demo",
            "--realisations",
            "20",
            "--size",
            "tiny",
            "--out",
            dir.to_str().unwrap(),
        ],
        &[],
    );
    ok(&out, "demo");
    dir.join("data")
}

#[test]
fn every_catalog_question_reads_the_same_rows_from_s3_as_from_a_folder() {
    let data = demo_data();
    let server = S3Server::start();
    server.create_bucket("survey");
    let n = upload(&server.store("survey"), &data, "runs/demo");
    assert!(n > 6, "the demo wrote {n} files");
    let env = server.env();
    let url = "s3://survey/runs/demo";
    let local = data.to_str().unwrap();

    let list = ok(&binast(&["sql", "--list"], &[]), "sql --list");
    let names: Vec<&str> = list
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(names.len() >= 10, "{list}");
    for q in &names {
        let want = ok(
            &binast(
                &["sql", "--data", local, "--name", q, "--format", "csv"],
                &[],
            ),
            q,
        );
        let got = ok(
            &binast(
                &["sql", "--data", url, "--name", q, "--format", "csv"],
                &env,
            ),
            q,
        );
        assert_eq!(got, want, "catalog question {q} differs over s3://");
    }
    // Partitioned tables keep their `shard` column, and metadata (units) is read from the
    // store's Parquet footers.
    let sql = "SELECT shard, count(*) AS n FROM images GROUP BY shard ORDER BY shard";
    let want = ok(&binast(&["sql", "--data", local, sql], &[]), "shards");
    assert_eq!(
        ok(&binast(&["sql", "--data", url, sql], &env), "shards"),
        want
    );
    let want = ok(
        &binast(&["sql", "--data", local, "DESCRIBE binary_fit"], &[]),
        "describe",
    );
    assert_eq!(
        ok(
            &binast(&["sql", "--data", url, "DESCRIBE binary_fit"], &env),
            "describe"
        ),
        want
    );

    // The report: the same tables, from either place.
    let scratch = crate::pipeline::scratch("object-store-report");
    let (a, b) = (scratch.join("local"), scratch.join("s3"));
    ok(
        &binast(
            &["report", "--data", local, "--out", a.to_str().unwrap()],
            &[],
        ),
        "report (local)",
    );
    ok(
        &binast(
            &["report", "--data", url, "--out", b.to_str().unwrap()],
            &env,
        ),
        "report (s3)",
    );
    let tables = files(&a.join("tables"));
    assert!(!tables.is_empty());
    assert_eq!(files(&b.join("tables")), tables);
    for t in &tables {
        let (x, y) = (
            std::fs::read(a.join("tables").join(t)).unwrap(),
            std::fs::read(b.join("tables").join(t)).unwrap(),
        );
        assert!(x == y, "report table {t} differs over s3://");
    }
}

#[test]
fn a_store_that_cannot_be_read_is_a_clear_error_not_a_panic() {
    let server = S3Server::start();
    server.create_bucket("empty");
    let env = server.env();
    // A bucket that does not exist: the store's reason, with the URL.
    let out = binast(&["sql", "--data", "s3://nosuchbucket/x", "SELECT 1"], &env);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("s3://nosuchbucket/x") && !err.contains("panicked"),
        "{err}"
    );
    // Writing through a session over a store is refused before anything is sent.
    let out = binast(
        &["sql", "--data", "s3://empty/x", "--allow-write", "SELECT 1"],
        &env,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("read-only"), "{err}");
    // An empty prefix is an empty catalog: the default thresholds, and a plain query runs.
    let out = binast(
        &["sql", "--data", "s3://empty/x", "SELECT 41 + 1 AS answer"],
        &env,
    );
    assert!(ok(&out, "empty prefix").contains("42"));
    // A scheme this build does not read names the feature.
    if cfg!(feature = "azure") {
        return;
    }
    let out = binast(&["sql", "--data", "az://container/x", "SELECT 1"], &env);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("built without"),
        "{err}"
    );
}

/// Every visible object below `prefix/` of a store: (relative path, bytes), in name order.
fn stored(store: &Arc<dyn ObjectStore>, prefix: &str) -> Vec<(PathBuf, Vec<u8>)> {
    use futures::TryStreamExt;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let p = StorePath::from(prefix);
        let metas: Vec<_> = store.list(Some(&p)).try_collect().await.unwrap();
        let mut out = Vec::new();
        for m in metas {
            let rel = m.location.as_ref()[prefix.len() + 1..].to_string();
            let bytes = store.get(&m.location).await.unwrap().bytes().await.unwrap();
            out.push((PathBuf::from(rel), bytes.to_vec()));
        }
        out.sort();
        out
    })
}

/// `crash::measure` into a store's prefix, staging in `staging`, with the client's variables.
fn measure_into(
    manifest: &Path,
    url: &str,
    staging: &Path,
    resume: bool,
    env: &[(&'static str, String)],
) -> Command {
    let mut c = crate::crash::measure(manifest, Path::new(url), resume);
    c.arg("--staging").arg(staging);
    for (k, v) in env {
        c.env(k, v);
    }
    c
}

/// A run into a store, SIGKILLed at random moments (measuring or uploading) and resumed —
/// on the same machine (its staging folder kept) or on another (a new staging folder) —
/// ends with the store holding exactly the files of an uninterrupted local run; at every
/// kill what the store shows is final; `verify` checks the store and finds a deleted part.
#[test]
fn measuring_into_s3_killed_and_resumed_equals_a_local_run() {
    use binast::kernels::noise::item_rng;
    use rand::Rng;
    let (dir, manifest, want, full) = crate::crash::reference_run("s3-measure", 60, 9);
    let server = S3Server::start();
    server.create_bucket("runs");
    let store = server.store("runs");
    let env = server.env();
    let url = "s3://runs/survey";
    let mut rng = item_rng(20261217, 0);
    let mut seen = 0;
    for attempt in 0..5 {
        // Even attempts keep one machine's staging folder, odd ones start on a new machine.
        let staging = if attempt % 2 == 0 {
            dir.join("staging-kept")
        } else {
            dir.join(format!("staging-new-{attempt}"))
        };
        let mut child = measure_into(&manifest, url, &staging, attempt > 0, &env)
            .spawn()
            .unwrap();
        std::thread::sleep(full.mul_f64(rng.random_range(0.2..1.5)));
        let _ = child.kill();
        let _ = child.wait();
        let now = stored(&store, "survey");
        for (name, bytes) in &now {
            let r = want.iter().find(|(n, _)| n == name);
            let r = r.unwrap_or_else(|| panic!("{} is not in the local run", name.display()));
            assert!(
                r.1 == *bytes,
                "{} is in the store but not final",
                name.display()
            );
        }
        seen = seen.max(now.len());
    }
    assert!(seen > 0, "no kill landed after the first upload");
    let fresh = dir.join("staging-last");
    let done = measure_into(&manifest, url, &fresh, true, &env)
        .status()
        .unwrap();
    assert!(done.success());
    let got = stored(&store, "survey");
    let names = |v: &[(PathBuf, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&got), names(&want));
    assert!(got == want, "the store differs from the local run");

    let verified = ok(&binast(&["verify", "--data", url], &env), "verify");
    assert!(verified.contains("complete"), "{verified}");
    // A part lost from the store: verify names it and fails; --resume measures it again.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let lost = StorePath::from("survey/images/shard=0/part-000003.parquet");
    rt.block_on(store.delete(&lost)).unwrap();
    let out = binast(&["verify", "--data", url], &env);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("s3://runs/survey"),
        "{err}"
    );
    let again = measure_into(&manifest, url, &dir.join("staging-repair"), true, &env)
        .status()
        .unwrap();
    assert!(again.success());
    assert!(stored(&store, "survey") == want);

    // Without --staging: a folder in the temporary directory, gone once the run is complete.
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let mut with_tmp = env.clone();
    with_tmp.push(("TMPDIR", tmp.to_string_lossy().into_owned()));
    let args = [
        "measure",
        "--manifest",
        manifest.to_str().unwrap(),
        "--out",
        url,
        "--resume",
        "--chunk-rows",
        "5",
    ];
    let printed = ok(&binast(&args, &with_tmp), "measure, default staging");
    assert!(
        printed.contains("kept from the interrupted run"),
        "{printed}"
    );
    let left: Vec<_> = std::fs::read_dir(tmp.join("binast-staging"))
        .unwrap()
        .collect();
    assert!(left.is_empty(), "staging left behind: {left:?}");
    assert!(stored(&store, "survey") == want);
}

/// An array job writing to a bucket: `deploy/slurm-array.sh` started as four concurrent
/// tasks with `OUT` an `s3://` prefix (each staging in the temporary folder). `verify` on the
/// store passes, and every table read from the store holds exactly the rows of one unsharded
/// local run.
#[test]
fn four_concurrent_shards_into_one_store_equal_one_run() {
    let (dir, manifest, _) = crate::crash::small_reference("s3-array");
    let server = S3Server::start();
    server.create_bucket("array");
    let url = "s3://array/survey";
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let env = server.env();
    let jobs: Vec<Child> = (0..4)
        .map(|i| {
            let mut c = crate::crash::slurm_task(&manifest, url.as_ref(), i, 4);
            c.env("TMPDIR", &tmp);
            for (k, v) in &env {
                c.env(k, v);
            }
            c.spawn().unwrap()
        })
        .collect();
    for j in jobs {
        assert!(j.wait_with_output().unwrap().status.success());
    }
    let m = manifest.to_str().unwrap();
    let verified = ok(
        &binast(&["verify", "--data", url, "--manifest", m], &env),
        "verify",
    );
    assert!(
        verified.contains("40 images row(s) for 40 manifest row(s)")
            && verified.contains("complete"),
        "{verified}"
    );
    for table in ["images", "stars", "major_axis", "crosstrack", "binary_fit"] {
        let q = format!("SELECT * EXCLUDE (shard) FROM {table} ORDER BY row, 2, 3");
        let local = dir.join("reference");
        let one = ok(
            &binast(
                &[
                    "sql",
                    "--data",
                    local.to_str().unwrap(),
                    "--format",
                    "csv",
                    &q,
                ],
                &[],
            ),
            table,
        );
        let four = ok(
            &binast(&["sql", "--data", url, "--format", "csv", &q], &env),
            table,
        );
        assert!(one.lines().count() > 1, "{table} is empty");
        assert!(
            one == four,
            "{table}: four shards in the store differ from one run"
        );
    }
}

/// A survey kept in a store (issue 15 item 1): its manifest and images uploaded to
/// `s3://inputs/survey/`, measured with `--manifest s3://…` (the images fetched into memory,
/// never written to disk), into a local folder and into the store. Both end byte-identical,
/// file for file, to the run over the local copy; `verify --manifest s3://…` accepts the
/// store's manifest. An image missing from the store is a `file_missing` row naming its
/// URL, and a manifest that is not in the store is a clear error.
#[test]
fn a_survey_kept_in_s3_measures_as_the_local_copy() {
    let (dir, _, want, _) = crate::crash::reference_run("s3-input", 20, 11);
    let server = S3Server::start();
    server.create_bucket("inputs");
    let store = server.store("inputs");
    let env = server.env();
    // The simulated survey, without the reference run's tables.
    let survey = dir.join("survey");
    std::fs::create_dir_all(&survey).unwrap();
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        if e.path().is_file() {
            std::fs::copy(e.path(), survey.join(e.file_name())).unwrap();
        }
    }
    assert!(upload(&store, &survey, "survey") >= 21);
    let manifest = "s3://inputs/survey/manifest.csv";

    let local = dir.join("from-s3");
    let mut c = crate::crash::measure(Path::new(manifest), &local, false);
    for (k, v) in &env {
        c.env(k, v);
    }
    assert!(c.status().unwrap().success());
    let got = crate::crash::visible(&local);
    let names = |v: &[(PathBuf, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&got), names(&want));
    assert!(got == want, "measured from the store, the tables differ");

    let out = "s3://inputs/measured";
    let staging = dir.join("staging");
    let mut c = measure_into(Path::new(manifest), out, &staging, false, &env);
    assert!(c.status().unwrap().success());
    assert!(stored(&store, "measured") == want);
    let verified = ok(
        &binast(&["verify", "--data", out, "--manifest", manifest], &env),
        "verify",
    );
    assert!(
        verified.contains("20 images row(s) for 20 manifest row(s)"),
        "{verified}"
    );

    // A row whose image the store lacks, beside one it holds.
    let text = std::fs::read_to_string(survey.join("manifest.csv")).unwrap();
    let lines: Vec<&str> = text.lines().take(2).collect();
    let missing = lines[1].replacen("warp-000000.fits", "lost/warp-000000.fits", 1);
    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    let csv = format!("{}\n{}\n{missing}\n", lines[0], lines[1]);
    std::fs::write(broken.join("broken.csv"), csv).unwrap();
    upload(&store, &broken, "survey");
    let measured = dir.join("broken-out");
    let args = [
        "measure",
        "--manifest",
        "s3://inputs/survey/broken.csv",
        "--out",
        measured.to_str().unwrap(),
    ];
    ok(&binast(&args, &env), "measure, an image missing");
    let q = "SELECT status, reason FROM images ORDER BY row";
    let data = measured.to_str().unwrap();
    let rows = ok(
        &binast(&["sql", "--data", data, "--format", "csv", q], &[]),
        "sql",
    );
    let rows: Vec<&str> = rows.lines().skip(1).collect();
    assert!(rows[0].starts_with("ok"), "{rows:?}");
    assert!(
        rows[1].starts_with("file_missing")
            && rows[1].contains("s3://inputs/survey/lost/warp-000000.fits: file not found"),
        "{rows:?}"
    );
    let none = binast(
        &[
            "measure",
            "--manifest",
            "s3://inputs/nowhere/manifest.csv",
            "--out",
            dir.join("none").to_str().unwrap(),
        ],
        &env,
    );
    let err = String::from_utf8_lossy(&none.stderr);
    assert!(
        !none.status.success()
            && err.contains("s3://inputs/nowhere/manifest.csv")
            && err.contains("no such object")
            && !err.contains("panicked"),
        "{err}"
    );
}

/// `verify` on a store downloads the run records and the `images` parts whole, and of every
/// other part its Parquet footer alone: it finds what a local verify of the same files
/// finds, the footer-only copies pass the same part check with a fraction of the bytes,
/// and an object that is not Parquet is named by its URL as damaged.
#[test]
fn verifying_a_store_reads_the_footers_of_parts_not_their_data() {
    use binast::pipeline::{verify, verify_store};
    use binast::store::{Mirror, Remote};
    let (dir, _, want, _) = crate::crash::reference_run("s3-verify", 12, 5);
    let server = S3Server::start();
    server.create_bucket("checked");
    let store = server.store("checked");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let put = |rel: &str, bytes: Vec<u8>| {
        let key = StorePath::from(format!("survey/{rel}"));
        rt.block_on(store.put(&key, PutPayload::from(bytes)))
            .unwrap();
    };
    for (name, bytes) in &want {
        put(&name.to_string_lossy(), bytes.clone());
    }
    let remote = || Remote {
        root: url::Url::parse("s3://checked").unwrap(),
        prefix: StorePath::from("survey"),
        store: store.clone(),
    };
    let local = verify(&dir.join("reference"), None).unwrap();
    assert!(local.complete(), "{local:?}");
    let v = verify_store(&Mirror::new(remote(), dir.join("mirror")).unwrap(), None).unwrap();
    assert!(v.complete(), "{v:?}");
    assert_eq!(
        (v.image_rows, &v.status, &v.shards),
        (local.image_rows, &local.status, &local.shards)
    );

    // Footers alone (asked for exactly: an 8-byte first guess), for the tables that hold
    // the bytes: every part passes the check, and only the footers came over.
    let footers = Mirror::new(remote(), dir.join("footers")).unwrap();
    let tables: Vec<String> = ["stars/", "crosstrack/", "binary_fit/", "major_axis/"]
        .map(String::from)
        .to_vec();
    let (files, fetched) = footers.pull_footers(&tables, 8).unwrap();
    let parts: Vec<&(PathBuf, Vec<u8>)> = want
        .iter()
        .filter(|(n, _)| {
            tables
                .iter()
                .any(|t| n.starts_with(t.trim_end_matches('/')))
        })
        .collect();
    let total: usize = parts.iter().map(|(_, b)| b.len()).sum();
    let footer = |b: &[u8]| {
        let n = b.len();
        u32::from_le_bytes([b[n - 8], b[n - 7], b[n - 6], b[n - 5]]) as usize + 8
    };
    // Each part's footer and its 8-byte tail (the footer's length, then `PAR1`), after the
    // 8-byte first guess that read that length.
    let want_fetched: usize = parts.iter().map(|(_, b)| 8 + footer(b)).sum();
    assert_eq!(files, parts.len());
    assert!(
        fetched as usize == want_fetched && want_fetched < total,
        "{fetched} bytes fetched, the footers are {want_fetched} of {total}"
    );
    for (name, bytes) in &parts {
        let copy = dir.join("footers").join(name);
        assert_eq!(std::fs::metadata(&copy).unwrap().len(), bytes.len() as u64);
        let schema = binast::table::read_parquet_schema(&copy).unwrap();
        let original = binast::table::read_parquet_schema(&dir.join("reference").join(name));
        assert_eq!(schema, original.unwrap(), "{}", name.display());
    }

    // An object that is not Parquet, and an empty one: damaged, each named by its URL.
    let (bad, _) = parts[0];
    let (empty, _) = parts[parts.len() - 1];
    put(&bad.to_string_lossy(), b"not a parquet file".to_vec());
    put(&empty.to_string_lossy(), Vec::new());
    let mirror = Mirror::new(remote(), dir.join("mirror-bad")).unwrap();
    let v = verify_store(&mirror, None).unwrap();
    assert!(!v.complete());
    for part in [bad, empty] {
        let named = format!("s3://checked/survey/{}", part.display());
        assert!(
            v.damaged.iter().any(|(p, _)| p.to_string_lossy() == named),
            "{named}: {:?}",
            v.damaged
        );
    }
}
