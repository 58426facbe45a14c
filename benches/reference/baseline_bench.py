"""Baseline engine: binast against our numpy reference of the same algorithm, side by side.

Runs `binast baseline` for one configuration and the numpy reference below (same trail range,
angle range, sub-pixel draw, trailed-PSF rendering, Poisson noise, windowed moments from the
stamp centre, residual, hex lattice), prints iterations/s of each and their ratio, and tests
whether the two hex maps are draws from the same distribution (chi-square test of homogeneity
on the 2 × cells contingency table, cells with fewer than 10 counts in total pooled into one).

    pip install numpy scipy pyarrow
    cargo build --release
    python3 benches/reference/baseline_bench.py [--iterations 20000] [--ref-iterations 20000] \
        [--poisson exact|normal]
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pyarrow.parquet as pq
from scipy import special, stats

FWHM_PER_SIGMA = 2.3548200450309493


def gauss_legendre(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


def render(size, fwhm, trail, angle, amp, offset):
    """binast's kernels::psf::render with RenderParams::monte_carlo(): GL nodes along the trail
    (4 + ceil(L/sigma)), exact pixel integrals across."""
    sig = fwhm / FWHM_PER_SIGMA
    flux = 2 * np.pi * sig * sig * amp
    c = (size - 1) / 2
    x0, y0 = c + offset[0], c + offset[1]
    n = 1 if trail == 0 else min(4 + int(np.ceil(1.0 * trail / sig)), 64)
    nodes, weights = gauss_legendre(n)
    k = 1 / (sig * np.sqrt(2))
    edges = np.arange(size + 1) - 0.5
    img = np.zeros((size, size))
    for t, w in zip(nodes, weights):
        xk = x0 + 0.5 * trail * t * np.cos(angle)
        yk = y0 + 0.5 * trail * t * np.sin(angle)
        gx = 0.5 * np.diff(special.erf((edges - xk) * k))
        gy = 0.5 * np.diff(special.erf((edges - yk) * k))
        img += flux * 0.5 * w * np.outer(gy, gx)
    return img


def moments(img, x0, y0, fwhm, max_iter=16, tol=1e-4, max_shift_fwhm=1.0, extent=4.0):
    """binast's kernels::moments::weighted_moments (returns theta or None when unusable)."""
    sig = fwhm / FWHM_PER_SIGMA
    reach = extent * sig
    ny, nx = img.shape

    def sums(xc, yc):
        xl, xh = max(int(np.ceil(xc - reach)), 0), min(int(np.floor(xc + reach)), nx - 1)
        yl, yh = max(int(np.ceil(yc - reach)), 0), min(int(np.floor(yc + reach)), ny - 1)
        dx = np.arange(xl, xh + 1) - xc
        dy = (np.arange(yl, yh + 1) - yc)[:, None]
        wi = np.exp(-dy**2 / (2 * sig**2)) * np.exp(-dx**2 / (2 * sig**2)) * img[yl : yh + 1, xl : xh + 1]
        return wi, dx, dy

    xc, yc = x0, y0
    for _ in range(max_iter):
        wi, dx, dy = sums(xc, yc)
        s0 = wi.sum()
        if not s0 > 0:
            return None
        sx, sy = 2 * (wi * dx).sum() / s0, 2 * (wi * dy).sum() / s0
        if np.hypot(xc + sx - x0, yc + sy - y0) > max_shift_fwhm * fwhm:
            return None
        xc, yc = xc + sx, yc + sy
        if np.hypot(sx, sy) < tol:
            break
    wi, dx, dy = sums(xc, yc)
    s0 = wi.sum()
    if not s0 > 0:
        return None
    i11, i22, i12 = (wi * dx**2).sum() / s0, (wi * dy**2).sum() / s0, (wi * dx * dy).sum() / s0
    tr = i11 + i22
    if not tr > 0:
        return None
    return 0.5 * np.arctan2(2 * i12 / tr, (i11 - i22) / tr)


def wrap_half_pi(a):
    r = np.mod(a, np.pi)
    return r - np.pi if r > np.pi / 2 else r


def cell_of(x, y, ext, nx, ny):
    """binast's kernels::hexbin::HexGrid::cell_of (matplotlib's hexbin lattice)."""
    sx, sy = (ext[1] - ext[0]) / nx, (ext[3] - ext[2]) / ny
    xs, ys = (x - ext[0]) / sx, (y - ext[2]) / sy
    ix1, iy1 = np.round(xs), np.round(ys)
    ix2, iy2 = np.floor(xs), np.floor(ys)
    d1 = (xs - ix1) ** 2 + 3 * (ys - iy1) ** 2
    d2 = (xs - ix2 - 0.5) ** 2 + 3 * (ys - iy2 - 0.5) ** 2
    if d1 < d2:
        return int(ix1 * (ny + 1) + iy1)
    return int((nx + 1) * (ny + 1) + min(int(ix2), nx - 1) * ny + min(int(iy2), ny - 1))


def poisson_normal(lam, rng, min_lambda=1000.0):
    """binast's PoissonMethod::Normal: round(λ + √λ·Z) for λ ≥ min_lambda, exact below."""
    out = rng.poisson(np.where(lam < min_lambda, lam, 0.0)).astype(float)
    big = lam >= min_lambda
    out[big] = np.maximum(np.floor(lam[big] + np.sqrt(lam[big]) * rng.standard_normal(big.sum()) + 0.5), 0)
    return out


def reference_map(n, amp, fwhm, trail_max, grid, gain, sky, seed, poisson="exact"):
    rng = np.random.default_rng(seed)
    nx, ny = grid
    ext = (0.0, trail_max, -np.pi / 2, np.pi / 2)
    counts = np.zeros((nx + 1) * (ny + 1) + nx * ny, dtype=np.int64)
    size = 2 * int(np.ceil(4.0 * fwhm / FWHM_PER_SIGMA + 1)) + 1
    c = (size - 1) / 2
    for _ in range(n):
        trail = trail_max * rng.random()
        angle = np.pi / 2 * rng.random()
        offset = rng.random(2) - 0.5
        img = render(size, fwhm, trail, angle, amp, offset)
        lam = gain * (img + sky)
        electrons = rng.poisson(lam) if poisson == "exact" else poisson_normal(lam, rng)
        img = electrons / gain - sky
        theta = moments(img, c, c, fwhm)
        if theta is not None:
            counts[cell_of(trail, wrap_half_pi(theta - angle), ext, nx, ny)] += 1
    return counts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=20000)
    ap.add_argument("--ref-iterations", type=int, default=None)
    ap.add_argument("--amplitude", type=float, default=5000.0)
    ap.add_argument("--fwhm", type=float, default=5.0)
    ap.add_argument("--binast", default=None, help="binast binary (default: release build)")
    ap.add_argument("--poisson", choices=["exact", "normal"], default="exact")
    args = ap.parse_args()
    target = os.environ.get("CARGO_TARGET_DIR", "target")
    exe = args.binast or os.path.join(target, "release", "binast")
    n_ref = args.ref_iterations or args.iterations
    trail_max, grid, gain, sky = 4.5, (20, 36), 1.3, 2000.0

    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "b.parquet")
        cmd = [exe, "baseline", "--out", out, "--amplitudes-dn", str(args.amplitude),
               "--fwhm-px", str(args.fwhm), "--iterations", str(args.iterations),
               "--trail-max-px", str(trail_max), "--grid", f"{grid[0]}x{grid[1]}", "--seed", "7",
               "--poisson", args.poisson]
        t = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t_rust = time.perf_counter() - t
        t_ours = pq.read_table(out, columns=["cell", "count"])
        order = np.argsort(t_ours.column("cell").to_numpy())
        ours = t_ours.column("count").to_numpy()[order]

    t = time.perf_counter()
    ref = reference_map(n_ref, args.amplitude, args.fwhm, trail_max, grid, gain, sky, 7, args.poisson)
    t_ref = time.perf_counter() - t

    r_rust, r_ref = args.iterations / t_rust, n_ref / t_ref
    print(f"configuration: A = {args.amplitude} DN, FWHM = {args.fwhm} px, trails 0–{trail_max} px, "
          f"grid {grid[0]}x{grid[1]}, PS1 gain/sky, Poisson {args.poisson}")
    print(f"binast  {args.iterations:>9} iterations  {t_rust:8.2f} s  {r_rust:12.0f} it/s (whole command)")
    print(f"numpy   {n_ref:>9} iterations  {t_ref:8.2f} s  {r_ref:12.0f} it/s")
    print(f"ratio   {r_rust / r_ref:.1f}×")
    total = ours + ref
    keep = total >= 10
    table = np.vstack([np.append(ours[keep], ours[~keep].sum()), np.append(ref[keep], ref[~keep].sum())])
    table = table[:, table.sum(axis=0) > 0]
    chi2, p, dof, _ = stats.chi2_contingency(table)
    print(f"homogeneity of the two maps: chi2 = {chi2:.1f} on {dof} dof, p = {p:.3f} "
          f"({'consistent' if p > 0.01 else 'DIFFERENT'} at the 1 % level)")
    sys.exit(0 if p > 0.001 else 1)


if __name__ == "__main__":
    main()
