"""Pipeline benchmark: binast `measure` against the Python reference (pipeline_ref.py) on the
same synthetic PS1-like warps, one core each; prints ms per image for both, the ratio, and
how closely the two agree on each image's θ, residual angle, FWHM and cross-track χ².

    pip install numpy scipy sep astropy pyarrow
    cargo build --release
    python3 benches/reference/pipeline_bench.py [--images 20] [--size 1400] [--stars 300]
"""
import argparse
import csv
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pyarrow.dataset as ds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=20)
    ap.add_argument("--size", type=int, default=1400)
    ap.add_argument("--stars", type=int, default=300)
    ap.add_argument("--binast", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release", "binast"))
    ap.add_argument("--dir", default=None, help="reuse/keep this folder")
    a = ap.parse_args()
    d = a.dir or tempfile.mkdtemp(prefix="binast-bench-")
    man = os.path.join(d, "manifest.csv")
    if not os.path.exists(man):
        subprocess.run([a.binast, "simulate", "warps", "--out", d, "--images", str(a.images),
                        "--size", str(a.size), "--stars", str(a.stars)], check=True)
    out = os.path.join(d, f"out-{time.time_ns()}")
    t0 = time.perf_counter()
    subprocess.run([a.binast, "measure", "--manifest", man, "--out", out, "--threads", "1"],
                   check=True, stdout=subprocess.DEVNULL)
    t_rust = time.perf_counter() - t0
    ref_csv = os.path.join(d, "reference.csv")
    t0 = time.perf_counter()
    ref_out = subprocess.run([sys.executable, os.path.join(os.path.dirname(__file__), "pipeline_ref.py"), man, ref_csv],
                             check=True, capture_output=True, text=True).stdout.strip()
    t_py = time.perf_counter() - t0
    n = sum(1 for _ in open(man)) - 1

    def table(name):
        return ds.dataset(os.path.join(out, name), format="parquet", partitioning="hive").to_table().to_pydict()

    im, ma, ct = table("images"), table("major_axis"), table("crosstrack")
    ours = {r: dict(fwhm=f) for r, f in zip(im["row"], im["fwhm_px"])}
    for r, th, res in zip(ma["row"], ma["theta_rad"], ma["residual_rad"]):
        ours[r].update(theta=th, residual=res)
    for r, c in zip(ct["row"], ct["chi2"]):
        ours[r]["chi2"] = c
    ref = {int(r["row"]): r for r in csv.DictReader(open(ref_csv))}
    dth, dfw, rchi = [], [], []
    for r, o in ours.items():
        p = ref[r]
        d_th = (o["theta"] - float(p["theta_rad"]) + math.pi / 2) % math.pi - math.pi / 2
        dth.append(abs(d_th))
        dfw.append(abs(o["fwhm"] / float(p["fwhm_px"]) - 1))
        rchi.append(abs(o["chi2"] / float(p["chi2"]) - 1))
    print(f"{n} warps of {a.size}×{a.size} px, {a.stars} stars each (one core each, wall time incl. start-up)")
    print(f"  binast measure   {1e3 * t_rust / n:8.1f} ms per image")
    print(f"  python reference {1e3 * t_py / n:8.1f} ms per image (numpy, scipy, sep, astropy)")
    print(f"  ratio            {t_py / t_rust:8.2f}×")
    print(f"  ({ref_out}, without interpreter start-up and imports)")
    print(f"agreement over {len(dth)} images (median / max):")
    print(f"  |Δθ|             {np.median(dth):.2e} / {np.max(dth):.2e} rad")
    print(f"  |ΔFWHM|/FWHM     {np.median(dfw):.2e} / {np.max(dfw):.2e}")
    print(f"  |Δχ²|/χ²         {np.median(rchi):.2e} / {np.max(rchi):.2e}")


if __name__ == "__main__":
    main()
