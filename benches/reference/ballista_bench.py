"""The SQL catalog on Ballista against the in-process session (issue 15): every built-in
question over the same tables, in one `binast sql` session and through a Ballista cluster of
one scheduler and two executors on 127.0.0.1, best of N runs each (table registration
excluded for both), side by side with the ratio and the whole catalog's total.

    cargo build --release && cargo build --release --manifest-path ballista/Cargo.toml
    binast simulate tables --out /tmp/big            # 510 000 images, ~5 M stars
    python3 benches/reference/ballista_bench.py /tmp/big [--repeat 3] [--binast BIN]
        [--ballista BIN] [--timeout SECONDS] [--only NAME,NAME]

A question that has not answered within `--timeout` seconds (600 by default, all its
repeats together) is stopped and reported as such, and the bench goes on with the next. Its
job may go on running in the cluster and slow the questions after it, so measure those
again without it (`--only`) for figures to quote.

Each executor runs two tasks at once, so the cluster has four task slots on this machine's
two cores: the ratio is the cost of distribution (planning stages, shuffles written to the
executors' work folders and fetched over Arrow Flight) on one machine, not a speed-up.
"""
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(port, proc):
    t0 = time.time()
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return
        except OSError:
            if proc.poll() is not None or time.time() - t0 > 60:
                sys.exit(f"a cluster process did not start on port {port}")
            time.sleep(0.1)


def best_ms(cmd, timeout):
    """The best of the command's repeats, ms; None if it failed, "timeout" if it ran out."""
    try:
        r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout"
    if r.returncode != 0:
        return None
    m = re.search(r"best of \d+: ([\d.]+) ms", r.stderr)
    return float(m.group(1)) if m else None


def arg(name, default):
    return sys.argv[sys.argv.index(name) + 1] if name in sys.argv else default


def main():
    data = sys.argv[1]
    repeat = int(arg("--repeat", "3"))
    target = os.environ.get("CARGO_TARGET_DIR", "target")
    binast = arg("--binast", os.path.join(target, "release", "binast"))
    ballista = arg("--ballista", os.path.join(target, "release", "binast-ballista"))
    work = tempfile.mkdtemp(prefix="binast-ballista-bench-")
    procs = []
    try:
        sp = free_port()
        s = subprocess.Popen([ballista, "scheduler", "--bind", f"127.0.0.1:{sp}"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(s)
        wait_for(sp, s)
        for k in range(2):
            fp, gp = free_port(), free_port()
            wd = os.path.join(work, f"executor-{k}")
            os.makedirs(wd)
            e = subprocess.Popen([ballista, "executor", "--scheduler", f"127.0.0.1:{sp}",
                                  "--flight-port", str(fp), "--grpc-port", str(gp),
                                  "--work-dir", wd], stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
            procs.append(e)
            wait_for(gp, e)
        time.sleep(2)  # the executors' first heartbeats
        names = subprocess.run([binast, "sql", "--list"], check=True, capture_output=True,
                               text=True).stdout.split("\n")
        names = [n.split()[0] for n in names if n.strip()]
        print(f"{'question':28} {'in-process':>10} {'Ballista':>10} {'ratio':>7}   (ms, best of {repeat})")
        tot_l = tot_b = 0.0
        only = arg("--only", None)
        if only:
            names = [n for n in names if n in only.split(",")]
        timeout = float(arg("--timeout", "600"))
        for q in names:
            local = best_ms([binast, "sql", "--data", data, "--name", q, "--format", "csv",
                             "--repeat", str(repeat)], timeout)
            dist = best_ms([ballista, "sql", "--scheduler", f"df://127.0.0.1:{sp}", "--data",
                            data, "--name", q, "--repeat", str(repeat)], timeout)
            if "timeout" in (local, dist):
                side = "in process" if local == "timeout" else "on Ballista"
                print(f"  {q:28} (no answer {side} within {timeout:.0f} s)")
                continue
            if local is None or dist is None:
                print(f"  {q:28} (fails on {'both' if local is None and dist is None else 'one side'}: a table these folders lack)")
                continue
            tot_l += local
            tot_b += dist
            print(f"{q:28} {local:10.1f} {dist:10.1f} {dist / local:7.2f}")
        print(f"{'all':28} {tot_l:10.1f} {tot_b:10.1f} {tot_b / tot_l:7.2f}")
    finally:
        for p in procs:
            p.terminate()
            p.wait()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
