//! Crash safety of `binast measure`: a run killed with SIGKILL at random moments and resumed
//! with `--resume` ends with exactly the tables of an uninterrupted run, and at no moment is a
//! partial file visible under a final name.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use binast::kernels::noise::item_rng;
use binast::table::read_parquet;
use rand::Rng;

use crate::pipeline::{ints, read_table, scratch, walk};

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_binast"))
}

pub(crate) fn measure(manifest: &Path, out: &Path, resume: bool) -> Command {
    let mut c = exe();
    c.args(["measure", "--manifest"])
        .arg(manifest)
        .arg("--out")
        .arg(out)
        .args(["--chunk-rows", "5", "--threads", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if resume {
        c.arg("--resume");
    }
    c
}

/// Visible files (no dot-files: those are temporaries) under `d`, relative, with contents.
pub(crate) fn visible(d: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v: Vec<(PathBuf, Vec<u8>)> = walk(d)
        .into_iter()
        .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .map(|p| {
            (
                p.strip_prefix(d).unwrap().to_path_buf(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn chunks_done(out: &Path) -> usize {
    std::fs::read_dir(out.join("images/shard=0"))
        .map(|rd| {
            rd.flatten()
                .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
                .count()
        })
        .unwrap_or(0)
}

/// A child process that is SIGKILLed when dropped, so a failing test leaves no stopped
/// process behind.
struct Killed(std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Sends `SIGname` to a running process with kill(1) (no unsafe code here) and, for STOP,
/// waits until the process is stopped. False when the process has already exited.
fn signal(pid: u32, name: &str) -> bool {
    let sent = Command::new("kill")
        .args([format!("-{name}"), pid.to_string()])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !sent || name != "STOP" {
        return sent;
    }
    // /proc/PID/stat: "pid (comm) S …"; T = stopped, Z = exited.
    for _ in 0..1000 {
        match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
            Ok(s) => match s
                .rsplit(')')
                .next()
                .and_then(|r| r.trim_start().chars().next())
            {
                Some('T') | Some('t') => return true,
                Some('Z') | Some('X') | None => return false,
                _ => std::thread::sleep(Duration::from_micros(50)),
            },
            Err(_) => return false,
        }
    }
    false
}

/// Whatever is visible is final: each file is byte-identical to the uninterrupted run's file
/// of that name (so every Parquet file is complete and readable).
fn check_visible(out: &Path, want: &[(PathBuf, Vec<u8>)]) {
    for (name, bytes) in visible(out) {
        let r = want.iter().find(|(n, _)| *n == name);
        let r = r.unwrap_or_else(|| panic!("{} is not in the reference run", name.display()));
        assert!(
            r.1 == bytes,
            "{} is visible but incomplete or different",
            name.display()
        );
        if name.extension().is_some_and(|e| e == "parquet") {
            read_parquet(&out.join(&name)).unwrap();
        }
    }
}

#[test]
fn sigkill_at_random_moments_then_resume_equals_an_uninterrupted_run() {
    let (dir, manifest, want, full) = reference_run("crash", 300, 4);
    let n_chunks = 300 / 5;
    assert_eq!(chunks_done(&dir.join("reference")), n_chunks);

    let out = dir.join("crashed");
    let mut rng = item_rng(20261212, 0);
    let (mut kills, mut attempts, mut snapshots) = (0, 0, 0);
    while kills < 6 && attempts < 30 {
        attempts += 1;
        let left = 1.0 - chunks_done(&out) as f64 / n_chunks as f64;
        // The first kill lands during start-up; later ones anywhere in what is left.
        let delay = if attempts == 1 {
            Duration::from_millis(rng.random_range(0..30))
        } else {
            full.mul_f64(left * rng.random_range(0.05..0.9))
        };
        let mut child = Killed(measure(&manifest, &out, attempts > 1).spawn().unwrap());
        let child = &mut child.0;
        // Until the kill, freeze the process at random moments (SIGSTOP) and look at what a
        // kill at that instant would leave; then let it go on (SIGCONT).
        let start = Instant::now();
        while start.elapsed() < delay {
            std::thread::sleep(Duration::from_micros(rng.random_range(200..3000)));
            if signal(child.id(), "STOP") {
                snapshots += 1;
                check_visible(&out, &want);
            }
            // Even when the stop was not confirmed in time, never leave the process frozen.
            signal(child.id(), "CONT");
        }
        let finished = child.try_wait().unwrap().is_some();
        child.kill().unwrap(); // SIGKILL on Unix
        let status = child.wait().unwrap();
        if !finished {
            kills += 1;
        } else {
            assert!(status.success(), "a resumed run failed on its own");
        }
        check_visible(&out, &want);
        if finished {
            break;
        }
    }
    assert!(
        kills >= 3,
        "only {kills} of {attempts} kills interrupted a run"
    );
    assert!(measure(&manifest, &out, true).status().unwrap().success());
    let got = visible(&out);
    let names = |v: &[(PathBuf, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&got), names(&want), "the same files");
    for ((n, a), (_, b)) in got.iter().zip(&want) {
        assert!(a == b, "{} differs from the uninterrupted run", n.display());
    }
    // No temporaries are left, and the images table holds each manifest row exactly once.
    let left: Vec<PathBuf> = walk(&out)
        .into_iter()
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect();
    assert!(left.is_empty(), "temporary files left behind: {left:?}");
    let images = read_table(&out.join("images"));
    let mut rows: Vec<i64> = ints(&images, "row").into_iter().flatten().collect();
    rows.sort();
    assert_eq!(rows, (0..300).collect::<Vec<i64>>());
    eprintln!(
        "crash test: {kills} SIGKILLs in {attempts} runs, {snapshots} frozen snapshots, uninterrupted run {full:?}"
    );
}

/// `images` warps of 300 px simulated with `seed` and their uninterrupted measurement:
/// (folder, manifest, reference files, wall time of the measurement).
pub(crate) fn reference_run(
    name: &str,
    images: usize,
    seed: u64,
) -> (PathBuf, PathBuf, Vec<(PathBuf, Vec<u8>)>, Duration) {
    let dir = scratch(name);
    let simulated = exe()
        .args(["simulate", "warps", "--out"])
        .arg(&dir)
        .args([
            "--images",
            &images.to_string(),
            "--size",
            "300",
            "--stars",
            "60",
        ])
        .args(["--seed", &seed.to_string()])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(simulated.success());
    let manifest = dir.join("manifest.csv");
    let reference = dir.join("reference");
    let t0 = Instant::now();
    assert!(
        measure(&manifest, &reference, false)
            .status()
            .unwrap()
            .success()
    );
    let elapsed = t0.elapsed();
    let want = visible(&reference);
    (dir, manifest, want, elapsed)
}

/// 40 small warps and their uninterrupted measurement: (folder, manifest, reference files).
pub(crate) fn small_reference(name: &str) -> (PathBuf, PathBuf, Vec<(PathBuf, Vec<u8>)>) {
    let (dir, manifest, want, _) = reference_run(name, 40, 6);
    (dir, manifest, want)
}

/// A disk that refuses writes mid-run (RLIMIT_FSIZE with SIGXFSZ ignored, set by the shell
/// before it execs binast: each write past the limit fails with EFBIG as on a full disk). The
/// run stops with an error naming the file, nothing partial is visible, and `--resume` without
/// the limit completes to the uninterrupted run's bytes.
#[test]
fn a_failing_disk_stops_the_run_cleanly_and_resume_completes() {
    let (dir, manifest, want) = small_reference("diskfull");
    // The largest part of the first chunk sets the limit: the run record and some parts fit,
    // a later, larger part does not.
    let biggest = want
        .iter()
        .filter(|(n, _)| n.to_string_lossy().contains("part-000000"))
        .map(|(_, b)| b.len())
        .max()
        .unwrap();
    let limit_kb = (biggest / 1024).max(2);
    let out = dir.join("full");
    let script = format!(
        "ulimit -f {limit_kb}; trap '' XFSZ; exec \"$0\" measure --manifest \"$1\" --out \"$2\" --chunk-rows 5 --threads 2"
    );
    let failed = Command::new("bash")
        .args(["-c", &script, env!("CARGO_BIN_EXE_binast")])
        .arg(&manifest)
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&failed.stderr);
    assert!(!failed.status.success(), "the limit did not bite: {err}");
    assert!(
        err.contains("File too large") && err.contains(".parquet") && !err.contains("panicked"),
        "{err}"
    );
    check_visible(&out, &want);
    assert!(chunks_done(&out) < 40 / 5, "nothing was left to resume");
    assert!(measure(&manifest, &out, true).status().unwrap().success());
    let got = visible(&out);
    assert!(
        got == want,
        "resumed tables differ from the uninterrupted run"
    );
}

/// Parts damaged after they were written (truncated, overwritten, deleted) are named by
/// `binast sql`, and `--resume` measures their chunks again instead of failing or trusting
/// them, ending at the uninterrupted run's bytes.
#[test]
fn damaged_parts_are_named_and_measured_again_on_resume() {
    let (dir, manifest, want) = small_reference("damaged");
    let out = dir.join("damaged");
    for (name, bytes) in &want {
        let p = out.join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
    let part = |t: &str, c: usize| out.join(format!("{t}/shard=0/part-{c:06}.parquet"));
    let truncated = std::fs::read(part("stars", 2)).unwrap();
    std::fs::write(part("stars", 2), &truncated[..truncated.len() / 2]).unwrap();
    std::fs::write(part("images", 4), b"not parquet at all").unwrap();
    std::fs::remove_file(part("crosstrack", 6)).unwrap();

    let (ok, _, err) = crate::cli::binast(&["verify", "--data", out.to_str().unwrap()]);
    assert!(
        !ok && err.contains("damaged part")
            && err.contains("stars/shard=0/part-000002.parquet")
            && err.contains("images/shard=0/part-000004.parquet")
            && err.contains("part missing from a finished chunk")
            && err.contains("crosstrack/shard=0/part-000006.parquet")
            && err.contains("5 manifest row(s) missing")
            && err.contains("is incomplete (4 problem(s))"),
        "{err}"
    );
    let (ok, _, err) = crate::cli::binast(&[
        "sql",
        "--data",
        out.to_str().unwrap(),
        "SELECT count(*) FROM stars",
    ]);
    assert!(
        !ok && err.contains("damaged file") && err.contains("images/shard=0/part-000004.parquet"),
        "{err}"
    );

    let resumed = measure(&manifest, &out, true)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{err}");
    assert_eq!(err.matches("measured again").count(), 3, "{err}");
    assert!(
        visible(&out) == want,
        "repaired tables differ from the uninterrupted run"
    );
    let (ok, stdout, err) = crate::cli::binast(&["verify", "--data", out.to_str().unwrap()]);
    assert!(ok && stdout.contains("complete"), "{stdout} {err}");
}

/// Shards measured separately (as on different machines) and copied into one folder:
/// `verify` names the shard not yet run and the rows it lacks, then passes once it is there.
#[test]
fn verify_accounts_for_every_shard_of_a_sharded_run() {
    let (dir, manifest, _) = small_reference("shards");
    let out = dir.join("sharded");
    let shard = |s: &str| {
        let mut c = measure(&manifest, &out, false);
        c.args(["--shard", s]);
        assert!(c.status().unwrap().success());
    };
    shard("0/3");
    shard("2/3");
    let (ok, _, err) = crate::cli::binast(&["verify", "--data", out.to_str().unwrap()]);
    assert!(
        !ok && err.contains("shard(s) [1] of 3 have not been run here")
            && err.contains("13 manifest row(s) missing"),
        "{err}"
    );
    shard("1/3");
    assert_verified(&out, &manifest, 40);
}

/// `binast verify` passes on `out` against `manifest`, with `rows` rows each once.
fn assert_verified(out: &Path, manifest: &Path, rows: usize) {
    let (ok, stdout, err) = crate::cli::binast(&[
        "verify",
        "--data",
        out.to_str().unwrap(),
        "--manifest",
        manifest.to_str().unwrap(),
    ]);
    let want = format!("{rows} images row(s) for {rows} manifest row(s)");
    assert!(ok && stdout.contains(&want), "{stdout} {err}");
}

/// Task `i` of an `n`-task array running `deploy/slurm-array.sh` itself, as the scheduler
/// would start it (binast on its PATH, 5-row chunks, one CPU), writing to `out`.
pub(crate) fn slurm_task(manifest: &Path, out: &std::ffi::OsStr, i: usize, n: usize) -> Command {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm-array.sh");
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_binast")).parent().unwrap();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut c = Command::new("bash");
    c.arg(script)
        .arg(manifest)
        .arg(out)
        .args(["--chunk-rows", "5"])
        .env("PATH", path)
        .env("SLURM_ARRAY_TASK_COUNT", n.to_string())
        .env("SLURM_ARRAY_TASK_ID", i.to_string())
        .env("SLURM_CPUS_PER_TASK", "1")
        .stdout(Stdio::null());
    c
}

/// An array job on a shared file system: `deploy/slurm-array.sh` started as four concurrent
/// tasks of one array, into one folder. `verify` passes, and every table holds exactly the
/// rows of one unsharded run.
#[test]
fn four_concurrent_shards_into_one_folder_equal_one_run() {
    let (dir, manifest, _) = small_reference("array");
    let out = dir.join("array");
    let jobs: Vec<std::process::Child> = (0..4)
        .map(|i| {
            slurm_task(&manifest, out.as_os_str(), i, 4)
                .spawn()
                .unwrap()
        })
        .collect();
    for j in jobs {
        assert!(j.wait_with_output().unwrap().status.success());
    }
    assert_verified(&out, &manifest, 40);
    let rows_of = |data: &Path, table: &str| {
        let q = format!("SELECT * EXCLUDE (shard) FROM {table} ORDER BY row, 2, 3");
        let (ok, csv, err) = crate::cli::binast(&[
            "sql",
            "--data",
            data.to_str().unwrap(),
            "--format",
            "csv",
            &q,
        ]);
        assert!(ok, "{table}: {err}");
        csv
    };
    for table in ["images", "stars", "major_axis", "crosstrack", "binary_fit"] {
        let (one, four) = (rows_of(&dir.join("reference"), table), rows_of(&out, table));
        assert!(one.lines().count() > 1, "{table} is empty");
        assert!(one == four, "{table}: four shards differ from one run");
    }
}
