#!/usr/bin/env python3
"""What technique (iii) costs per warp: `binast measure --threads 1` on the same PS1-sized
warps, for one build and, side by side, a reference build (an earlier commit).

    cargo build --release
    python3 benches/reference/technique3_bench.py --binast target/release/binast \
        [--reference OLD_BINAST] [--images 10] [--size 1400] [--stars 300] [--repeats 5]

Technique (iii)'s cost is the median over --repeats of the stage timer (`measure
--stage-times`): the wall-clock time spent inside technique (iii) per image, with one
thread. It sees only (iii), so the machine's run-to-run spread (±10 % of a whole run, as
large as (iii) itself) does not enter it. For a reference build without the timer (before
it existed) the bench falls back to the paired difference of whole runs with and without
(iii) (CPU time, back to back, their order alternating between repeats; "without" asks the
empirical PSF for more stars than any field holds, `[binary_fit.epsf] min_stars = 1000000`).
That is the difference of two noisy numbers: on this machine it gave 2–14 ms for builds
whose timers say 21–32 ms, so treat it as a rough guide only.

A warp of `simulate warps` holds a single, which the staged calibration (decision 62) stops
after its first draws; the last line gives the cost when every image gets all its draws, as
a candidate does. The issue's goal is <= 10 ms per 1400 x 1400 warp per core.
"""
import argparse
import pathlib
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile

STAGE = re.compile(r"^\s+technique \(iii\)\s+[0-9.]+ s\s+([0-9.]+) ms")


def has_stage_times(binast):
    h = subprocess.run([binast, "measure", "--help"], capture_output=True, text=True).stdout
    return "--stage-times" in h


def run(binast, manifest, out, config, stage_times):
    """(CPU seconds of the run, technique (iii)'s ms per image by the stage timer or None)."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [binast, "measure", "--manifest", manifest, "--out", out, "--threads", "1"]
    if config:
        cmd += ["--config", config]
    if stage_times:
        cmd += ["--stage-times"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run(cmd, check=True, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    stage = None
    for line in p.stdout.splitlines():
        m = STAGE.match(line)
        if m:
            stage = float(m.group(1))
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, stage


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binast", required=True)
    ap.add_argument("--reference")
    ap.add_argument("--images", type=int, default=10)
    ap.add_argument("--size", type=int, default=1400)
    ap.add_argument("--stars", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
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
        timed = {name: has_stage_times(b) for name, b in builds}
        runs = {}
        for k in range(a.repeats):
            order = builds if k % 2 == 0 else builds[::-1]
            for name, b in order:
                modes = [("with", None)] + ([] if timed[name] else [("without", off)])
                if name == "this build":
                    modes.append(("every draw", every))
                if k % 2:
                    modes = modes[::-1]
                t = {mode: run(b, d / "w" / "manifest.csv", d / "out", cfg, timed[name])
                     for mode, cfg in modes}
                runs.setdefault(name, []).append(t)
        ms = lambda t: 1e3 * t / a.images
        med = lambda name, f: statistics.median(f(t) for t in runs[name])
        print(f"{a.images} warps of {a.size} x {a.size} px, {a.stars} stars, one thread, "
              f"median of {a.repeats} repeats (ms per warp)")
        print(f"  {'build':12} {'whole (CPU)':>12} {'(iii)':>9}  how")
        cost = {}
        for name, _ in builds:
            whole = ms(med(name, lambda t: t["with"][0]))
            if timed[name]:
                cost[name], how = med(name, lambda t: t["with"][1]), "stage timer"
            else:
                cost[name] = ms(med(name, lambda t: t["with"][0] - t["without"][0]))
                how = "paired difference (no timer in this build; rough)"
            print(f"  {name:12} {whole:12.1f} {cost[name]:9.1f}  {how}")
        if timed["this build"]:
            e = med("this build", lambda t: t["every draw"][1])
            print(f"  this build, every image given all its draws (first_draws = 0, as a hit "
                  f"is): (iii) {e:.1f} by the stage timer")
        if a.reference:
            r = cost["reference"] / cost["this build"] if cost["this build"] > 0 else float("nan")
            print(f"  technique (iii): the reference takes {r:.2f}x this build's time")
    finally:
        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
