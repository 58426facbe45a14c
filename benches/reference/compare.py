"""Side-by-side timing of binast's kernels against reference implementations.

Runs, on inputs of the same size and content type as `benches/kernels.rs`:
  * our windowed-moments algorithm in numpy (same iteration rule and parameters),
  * sep.winpos (SExtractor's windowed centroid; centroid only) when `sep` is installed,
  * the paper's cross-track profile with scipy (kron ×5, ndimage.rotate order 3, row median,
    5-sample moving average),
  * sep.Background (SExtractor's mesh: 64-px cells, σ-clipped mode, 3×3 median filter; its
    mode from a histogram, ours from the clipped values) on a 1400×1400 PS1-like sky,
then reads criterion's estimates for binast from the cargo target directory and prints
time per call and the ratio. Usage (after `cargo bench --bench kernels`):

    pip install numpy scipy sep
    python3 benches/reference/compare.py [--target-dir DIR]
"""
import argparse
import json
import os
import timeit

import numpy as np
from scipy import ndimage


def stamp(n, fwhm=5.0, trail=2.0, angle=0.4, amp=5000.0, seed=1):
    """Trailed Gaussian (sub-sampled) plus PS1-like photon noise, sky subtracted."""
    rng = np.random.default_rng(seed)
    sig = fwhm / 2.3548200450309493
    c = (n - 1) / 2 + np.array([0.3, -0.2])
    y, x = np.mgrid[0:n, 0:n].astype(float)
    img = np.zeros((n, n))
    for t in np.linspace(-trail / 2, trail / 2, 9):
        cx, cy = c + t * np.array([np.cos(angle), np.sin(angle)])
        img += np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * sig**2)) / 9
    img *= amp
    gain, sky = 1.3, 2000.0
    return rng.poisson((img + sky) * gain) / gain - sky


def warp_sky(size=1400, n_stars=300, seed=17):
    """A PS1-like warp's sky, as `warp_sky` in benches/kernels.rs: 2000 DN with a 2 % gradient,
    Gaussian noise of its photons (gain 1.3), Gaussian stars of FWHM 5 px and 10²–10⁵ DN peak,
    stored as float32 and read as float64."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size].astype(float)
    img = 2000.0 * (1 + 0.02 * (x + y) / (2 * size)) + rng.normal(0, np.sqrt(2000 / 1.3), (size, size))
    s2 = (5.0 / 2.3548) ** 2
    for x0, y0, u in rng.random((n_stars, 3)):
        x0, y0, peak = x0 * size, y0 * size, 10 ** (2 + 3 * u)
        xa, xb = int(max(x0 - 15, 0)), int(min(x0 + 15, size))
        ya, yb = int(max(y0 - 15, 0)), int(min(y0 + 15, size))
        yy, xx = np.mgrid[ya:yb, xa:xb]
        img[ya:yb, xa:xb] += peak * np.exp(-0.5 * ((xx - x0) ** 2 + (yy - y0) ** 2) / s2)
    return img.astype(np.float32).astype(np.float64)


def moments_numpy(img, x0, y0, fwhm, max_iter=16, tol=1e-4, extent=4.0):
    """binast's windowed moments (design §3), vectorised with numpy."""
    sig = fwhm / 2.3548200450309493
    reach = extent * sig
    ny, nx = img.shape
    xc, yc = x0, y0

    def sums(xc, yc):
        x_lo, x_hi = max(int(np.ceil(xc - reach)), 0), min(int(np.floor(xc + reach)), nx - 1)
        y_lo, y_hi = max(int(np.ceil(yc - reach)), 0), min(int(np.floor(yc + reach)), ny - 1)
        dx = np.arange(x_lo, x_hi + 1) - xc
        dy = np.arange(y_lo, y_hi + 1) - yc
        w = np.exp(-dy[:, None] ** 2 / (2 * sig**2)) * np.exp(-dx[None, :] ** 2 / (2 * sig**2))
        wi = w * img[y_lo : y_hi + 1, x_lo : x_hi + 1]
        return wi.sum(), (wi * dx).sum(), (wi * dy[:, None]).sum(), wi, dx, dy

    for _ in range(max_iter):
        s0, sx, sy, *_ = sums(xc, yc)
        step_x, step_y = 2 * sx / s0, 2 * sy / s0
        xc, yc = xc + step_x, yc + step_y
        if np.hypot(step_x, step_y) < tol:
            break
    s0, _, _, wi, dx, dy = sums(xc, yc)
    i11 = (wi * dx**2).sum() / s0
    i22 = (wi * dy[:, None] ** 2).sum() / s0
    i12 = (wi * dx * dy[:, None]).sum() / s0
    return xc, yc, i11, i22, i12


def crosstrack_scipy(img, x, y, angle, fwhm):
    """The paper's §5 recipe with scipy on a 15×15 aperture (75×75 after ×5)."""
    side = int(np.ceil(3 * fwhm)) | 1
    h = side // 2
    cx, cy = int(round(x)), int(round(y))
    ap = img[cy - h : cy + h + 1, cx - h : cx + h + 1]
    up = np.kron(ap, np.ones((5, 5)))
    rot = ndimage.rotate(up, np.degrees(angle), reshape=False, order=3)
    prof = np.median(rot, axis=1)
    return ndimage.uniform_filter1d(prof, 5)


def best_of(fn, number):
    return min(timeit.repeat(fn, number=number, repeat=5)) / number


def criterion_ns(target, name):
    path = os.path.join(target, "criterion", name, "new", "estimates.json")
    try:
        with open(path) as f:
            return json.load(f)["mean"]["point_estimate"]
    except OSError:
        return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--target-dir", default=os.environ.get("CARGO_TARGET_DIR", "target"))
    args = ap.parse_args()
    small, big = stamp(31), stamp(41, seed=2)
    rows = []
    t = best_of(lambda: moments_numpy(small, 15.0, 15.0, 5.0), 200)
    rows.append(("windowed moments 31×31", "moments_31x31", "numpy (same algorithm)", t))
    try:
        import sep

        data = np.ascontiguousarray(small, dtype=np.float64)
        xs, ys = np.array([15.0]), np.array([15.0])
        sig = np.array([5.0 / 2.3548200450309493])
        t = best_of(lambda: sep.winpos(data, xs, ys, sig), 500)
        rows.append(("windowed centroid 31×31", "moments_31x31", "sep.winpos (centroid only)", t))
        sky = warp_sky()
        t = best_of(lambda: sep.Background(sky, bw=64, bh=64, fw=3, fh=3), 3)
        rows.append(("sky background 1400×1400", "background_1400x1400", "sep.Background", t))
    except ImportError:
        pass
    t = best_of(lambda: crosstrack_scipy(big, 20.3, 19.8, 0.4, 5.0), 20)
    rows.append(("cross-track profile 75×75", "crosstrack_profile_75x75", "scipy.ndimage", t))

    print(f"{'kernel':28} {'binast':>12} {'reference':>12}  {'ratio':>7}  reference")
    for label, bench, ref_name, ref_s in rows:
        ns = criterion_ns(args.target_dir, bench)
        ours = f"{ns / 1e3:9.2f} µs" if ns else "   (no run)"
        ratio = f"{ref_s * 1e9 / ns:6.1f}×" if ns else "      -"
        print(f"{label:28} {ours:>12} {ref_s * 1e6:9.2f} µs  {ratio:>7}  {ref_name}")


if __name__ == "__main__":
    main()
