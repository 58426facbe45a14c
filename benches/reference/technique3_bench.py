#!/usr/bin/env python3
"""What technique (iii) costs per warp: `binast measure --threads 1` on the same PS1-sized
warps with technique (iii) and without it (CPU time, user + system), for one build and, side by side, a reference build
(an earlier commit), the median of --repeats interleaved runs each.

    cargo build --release
    python3 benches/reference/technique3_bench.py --binast target/release/binast \
        [--reference OLD_BINAST] [--images 10] [--size 1400] [--stars 300] [--repeats 3]

A warp of `simulate warps` holds a single, which the staged calibration (decision 62) stops
after its first draws; the last line gives the cost when every image gets all its draws, as
a candidate does. "Without" asks the empirical PSF for more stars than any field holds
(`[binary_fit.epsf] min_stars = 1000000`): the stage stops at its first check, and everything
else (sky, stars, techniques (i) and (ii), tables) runs as before. Technique (iii)'s cost is
the difference; the issue's goal is <= 10 ms per 1400 x 1400 warp per core.
"""
import argparse
import os
import pathlib
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile


def run(binast, manifest, out, config):
    shutil.rmtree(out, ignore_errors=True)
    cmd = [binast, "measure", "--manifest", manifest, "--out", out, "--threads", "1"]
    if config:
        cmd += ["--config", config]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    # CPU time of the one-thread run: the cost per core, free of the wall clock's waits.
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binast", required=True)
    ap.add_argument("--reference")
    ap.add_argument("--images", type=int, default=10)
    ap.add_argument("--size", type=int, default=1400)
    ap.add_argument("--stars", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    d = pathlib.Path(tempfile.mkdtemp(prefix="binast-t3-"))
    try:
        subprocess.run([a.binast, "simulate", "warps", "--out", d / "w", "--images", str(a.images),
                        "--size", str(a.size), "--stars", str(a.stars)], check=True,
                       stdout=subprocess.DEVNULL)
        off = d / "without.toml"
        off.write_text("[binary_fit.epsf]\nmin_stars = 1000000\n")
        every = d / "every.toml"
        every.write_text("[binary_fit.calibration]\nfirst_draws = 0\n")
        builds = [("this build", a.binast)] + ([("reference", a.reference)] if a.reference else [])
        times = {}
        for _ in range(a.repeats):
            for name, b in builds:
                modes = [("with", None), ("without", off)]
                if name == "this build":
                    modes.append(("every draw", every))
                for mode, cfg in modes:
                    t = run(b, d / "w" / "manifest.csv", d / "out", cfg)
                    times.setdefault((name, mode), []).append(t)
        # The median, not the minimum: on a machine whose runs spread by ±10 %, the minimum
        # of a few runs rewards the noisier build with its one lucky run.
        best = {k: statistics.median(v) for k, v in times.items()}
        ms = lambda t: 1e3 * t / a.images
        print(f"{a.images} warps of {a.size} x {a.size} px, {a.stars} stars, one thread, "
              f"median of {a.repeats} (ms of CPU per warp, user + system, incl. start-up and writes)")
        print(f"  {'build':12} {'whole':>9} {'without (iii)':>14} {'(iii)':>9}")
        cost = {}
        for name, _ in builds:
            w, wo = best[(name, "with")], best[(name, "without")]
            cost[name] = ms(w - wo)
            print(f"  {name:12} {ms(w):9.1f} {ms(wo):14.1f} {cost[name]:9.1f}")
        e = best[("this build", "every draw")] - best[("this build", "without")]
        print(f"  this build, every image given all its draws (first_draws = 0, as a hit is): "
              f"(iii) {ms(e):.1f}")
        if a.reference:
            r = cost["reference"] / cost["this build"] if cost["this build"] > 0 else float("nan")
            print(f"  technique (iii): the reference takes {r:.2f}x this build's time")
    finally:
        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
