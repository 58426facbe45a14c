#!/usr/bin/env python3
"""Peak memory (maximum resident set size) of binast's two long-running commands, against the
1 GiB budget: `measure` over a set of PS1-sized synthetic warps and `baseline` at 10^6
iterations per configuration. Exits non-zero if either exceeds the budget.

    cargo build --release
    python3 benches/reference/resources.py [--binary target/release/binast] [--images 2000]
        [--size 1400] [--iterations 1000000] [--paper-grid] [--keep DIR]

The warps are simulated first (`binast simulate warps`, 7.9 MB each at 1400 px: 2 000 need
16 GB of disk) and removed afterwards unless --keep is given. `--paper-grid` runs the paper's
20 (amplitude, FWHM) configurations instead of one (about 2 min with `--poisson normal`).
Each child's peak RSS is read from wait4(2), so it is that process's own maximum.
"""
import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

BUDGET_KB = 1024 * 1024


def run(cmd):
    """Runs cmd; returns (seconds, peak RSS in KB)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(p.pid, 0)
    dt = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"failed: {' '.join(map(str, cmd))}")
    return dt, usage.ru_maxrss  # KB on Linux


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    root = pathlib.Path(__file__).resolve().parents[2]
    target = os.environ.get("CARGO_TARGET_DIR", root / "target")
    ap.add_argument("--binary", default=pathlib.Path(target) / "release" / "binast")
    ap.add_argument("--images", type=int, default=2000)
    ap.add_argument("--size", type=int, default=1400)
    ap.add_argument("--iterations", type=int, default=1_000_000)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--paper-grid", action="store_true")
    ap.add_argument("--keep")
    a = ap.parse_args()
    work = pathlib.Path(a.keep or tempfile.mkdtemp(prefix="binast-resources-"))
    threads = ["--threads", str(a.threads)]
    rows = []
    try:
        warps = work / "warps"
        if not (warps / "manifest.csv").exists():
            dt, _ = run([a.binary, "simulate", "warps", "--out", warps, "--images", str(a.images),
                         "--size", str(a.size), "--seed", "11", *threads])
            print(f"simulated {a.images} warps of {a.size} px in {dt:.1f} s", flush=True)
        out = work / "measured"
        shutil.rmtree(out, ignore_errors=True)
        dt, kb = run([a.binary, "measure", "--manifest", warps / "manifest.csv", "--out", out,
                      *threads])
        rows.append((f"measure, {a.images} warps of {a.size}×{a.size} px", dt, kb))
        grid = [] if a.paper_grid else ["--amplitudes-dn", "5000", "--fwhm-px", "5"]
        label = "20 configurations" if a.paper_grid else "1 configuration"
        poisson = ["--poisson", "normal"] if a.paper_grid else []
        dt, kb = run([a.binary, "baseline", "--out", work / "baselines.parquet", "--iterations",
                      str(a.iterations), *grid, *poisson, *threads])
        rows.append((f"baseline, {label} × {a.iterations} iterations", dt, kb))
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)
    print(f"{'command':56} {'wall s':>8} {'peak RSS MB':>12} {'of 1 GiB':>9}")
    ok = True
    for name, dt, kb in rows:
        print(f"{name:56} {dt:8.1f} {kb / 1024:12.1f} {kb / BUDGET_KB:9.1%}")
        ok &= kb <= BUDGET_KB
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
