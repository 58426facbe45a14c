#!/usr/bin/env python3
"""`measure` throughput with one and with two shard processes on this machine (issue 15): the
same warps measured by one process (`--shard 0/1`) and by two concurrent processes
(`--shard 0/2`, `--shard 1/2`) into one folder, each process with --threads 1, and one process
with --threads 2 for comparison; `binast verify` on every result, and the tables of the
sharded run compared with the single run's row by row (through `binast sql`). Best of
--repeats interleaved runs, wall time.

    cargo build --release
    python3 benches/reference/shard_bench.py --binast target/release/binast \
        [--images 40] [--size 1400] [--stars 300] [--repeats 3]
"""
import argparse
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

# Every measured column of every table, ordered by the manifest row, as text: the same rows
# whatever the shards (the shard column and the run records are left out).
TABLES = ["images", "stars", "major_axis", "crosstrack", "binary_fit"]


def measure(binast, manifest, out, shards, threads):
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    procs = [subprocess.Popen([binast, "measure", "--manifest", manifest, "--out", out,
                               "--shard", f"{i}/{shards}", "--threads", str(threads)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for i in range(shards)]
    codes = [p.wait() for p in procs]
    wall = time.perf_counter() - t0
    if any(codes):
        sys.exit(f"measure failed: exit codes {codes}")
    subprocess.run([binast, "verify", "--data", out], check=True, stdout=subprocess.DEVNULL)
    return wall


def dump(binast, out, table):
    cols = subprocess.run([binast, "sql", "--data", out, "--format", "csv",
                           f"SELECT column_name FROM information_schema.columns WHERE table_name = '{table}'"],
                          check=True, capture_output=True, text=True).stdout.split()[1:]
    keep = ", ".join(c for c in cols if c != "shard")
    order = "row, star_id" if table == "stars" else "row"
    return subprocess.run([binast, "sql", "--data", out, "--format", "csv",
                           f"SELECT {keep} FROM {table} ORDER BY {order}"],
                          check=True, capture_output=True, text=True).stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binast", required=True)
    ap.add_argument("--images", type=int, default=40)
    ap.add_argument("--size", type=int, default=1400)
    ap.add_argument("--stars", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    d = pathlib.Path(tempfile.mkdtemp(prefix="binast-shards-"))
    try:
        subprocess.run([a.binast, "simulate", "warps", "--out", d / "w", "--images", str(a.images),
                        "--size", str(a.size), "--stars", str(a.stars)], check=True,
                       stdout=subprocess.DEVNULL)
        man = d / "w" / "manifest.csv"
        runs = [("1 process, 1 thread", 1, 1), ("2 shard processes, 1 thread each", 2, 1),
                ("1 process, 2 threads", 1, 2)]
        best = {}
        for _ in range(a.repeats):
            for name, shards, threads in runs:
                t = measure(a.binast, man, d / name.replace(" ", "_").replace(",", ""), shards, threads)
                best[name] = min(best.get(name, float("inf")), t)
        single = d / runs[0][0].replace(" ", "_").replace(",", "")
        for name, _, _ in runs[1:]:
            other = d / name.replace(" ", "_").replace(",", "")
            for t in TABLES:
                if dump(a.binast, single, t) != dump(a.binast, other, t):
                    sys.exit(f"{name}: table {t} differs from the single run's")
        print(f"{a.images} warps of {a.size} x {a.size} px, {a.stars} stars; best of {a.repeats}, "
              f"wall; every run verified, the tables row for row those of the single run")
        base = best[runs[0][0]]
        for name, _, _ in runs:
            t = best[name]
            print(f"  {name:34} {t:7.2f} s  {a.images / t:6.1f} images/s  {base / t:5.2f}x")
    finally:
        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
