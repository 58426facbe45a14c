"""Reference implementation of binast's per-image measurement in Python (numpy, scipy, sep,
astropy), step for step as `src/pipeline/measure.rs`, for the pipeline benchmark and as an
independent check of the Rust results.

Steps: FITS and TAN WCS with astropy (target pixel, motion through ±1″ central differences),
background with sep.Background (64-px mesh, 3×3 filter), 3×3 local maxima above 5σ, field
stars (≥ 20σ, linear, isolated within 3 FWHM from anything brighter than 1 % of their peak,
≥ 5 FWHM from the target, FWHM within ×1.5 of the median, clean cross-track cutout, the 30
nearest the target), half-maximum FWHM, windowed moments (the numpy version in compare.py),
the cross-track profile (×5 block replication, cubic-spline sampling in the rotated frame
with scipy.ndimage.map_coordinates, row medians, 5-sample moving average) and the star model
with 90 % clipping and reduced χ².

Usage: python3 benches/reference/pipeline_ref.py MANIFEST.csv OUT.csv
"""
import csv
import math
import os
import sys
import time

import warnings

import numpy as np
import sep
from astropy.io import fits
from astropy.wcs import WCS
from scipy import ndimage
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.dirname(__file__))
from compare import moments_numpy  # noqa: E402

F2S = 2.0 * math.sqrt(2.0 * math.log(2.0))



def wrap(a):
    """Into (−π/2, π/2]."""
    w = math.fmod(a + math.pi / 2, math.pi)
    if w <= 0:
        w += math.pi
    return w - math.pi / 2


def half_max_width(v, peak):
    top = v[peak]
    if not top > 0:
        return None
    half = 0.5 * top

    def cross(step):
        i = peak
        while True:
            j = i + step
            if j < 0 or j >= len(v) or not np.isfinite(v[j]):
                return None
            if v[j] < half:
                return i + step * (v[i] - half) / (v[i] - v[j])
            i = j

    a, b = cross(1), cross(-1)
    return None if a is None or b is None else a - b


def star_fwhm(sub, y, x):
    a = half_max_width(sub[y, :], x)
    b = half_max_width(sub[:, x], y)
    return None if a is None or b is None else 0.5 * (a + b)


def aperture_side(fwhm, factor=3.0):
    s = max(int(math.ceil(factor * fwhm)), 3)
    return s + 1 if s % 2 == 0 else s


def cutout_half(fwhm):
    return int(math.ceil(aperture_side(fwhm) * 0.5 * math.sqrt(2))) + 2


def moving_average(v, w=5):
    left = (w - 1) // 2
    right = w - 1 - left
    out = np.full(len(v), np.nan)
    for k in range(len(v)):
        if not np.isfinite(v[k]):
            continue
        seg = v[max(k - left, 0) : min(k + right, len(v) - 1) + 1]
        seg = seg[np.isfinite(seg)]
        out[k] = seg.mean()
    return out


def profile(sub, x, y, angle, fwhm, up=5):
    side = aperture_side(fwhm)
    h = cutout_half(fwhm)
    cx, cy = int(round(x)), int(round(y))
    ny, nx = sub.shape
    if cx - h < 0 or cy - h < 0 or cx + h >= nx or cy + h >= ny:
        return None
    cut = sub[cy - h : cy + h + 1, cx - h : cx + h + 1]
    if not np.isfinite(cut).all():
        return None
    big = np.kron(cut, np.ones((up, up)))
    n_in = big.shape[0]
    n = side * up
    c_in, c = 0.5 * (n_in - 1), 0.5 * (n - 1)
    sn, cs = math.sin(angle), math.cos(angle)
    q = np.arange(n) - c
    uu, vv = np.meshgrid(q, q)  # rows = v (across), columns = u (along)
    cols = c_in + uu * cs - vv * sn
    rows = c_in + uu * sn + vv * cs
    samp = ndimage.map_coordinates(big, [rows, cols], order=3, mode="mirror")
    return moving_average(np.median(samp, axis=1))


def centroid(v, hw):
    fin = np.where(np.isfinite(v), v, -np.inf)
    centre = float(np.argmax(fin))
    for _ in range(3):
        a = max(int(round(centre - hw)), 0)
        b = min(int(round(centre + hw)), len(v) - 1)
        seg = v[a : b + 1]
        k = np.arange(a, b + 1)
        m = np.isfinite(seg)
        s = seg[m].sum()
        if not s > 0:
            return float("nan")
        centre = (seg[m] * k[m]).sum() / s
    return centre


def shift(v, s):
    n = len(v)
    t = np.arange(n) + s
    out = np.interp(t, np.arange(n), v)
    out[(t < 0) | (t > n - 1)] = np.nan
    return out


def chi2(x, m, sg):
    ok = np.isfinite(x) & np.isfinite(m) & np.isfinite(sg) & (sg > 0)
    return ((x[ok] - m[ok]) ** 2 / sg[ok] ** 2).mean() if ok.any() else float("nan")


def model_chi2(target, stars, fwhm, up=5, clip_q=0.9):
    window = max(int(round(fwhm * up)), 1)
    prep = []
    for p in stars:
        s = np.nansum(p)
        if not s > 0:
            continue
        u = p / s
        c = centroid(u, window)
        if not np.isfinite(c):
            continue
        prep.append(shift(u, c - 0.5 * (len(u) - 1)))
    if len(prep) < 10:
        return float("nan"), len(prep)
    a = np.array(prep)
    med, sig = np.nanmedian(a, axis=0), np.nanstd(a, axis=0, ddof=1)
    sc = np.array([chi2(p, med, sig) for p in prep])
    thr = np.quantile(sc[np.isfinite(sc)], clip_q)
    keep = a[np.isfinite(sc) & (sc <= thr)]
    med, sig = np.nanmedian(keep, axis=0), np.nanstd(keep, axis=0, ddof=1)
    s = np.nansum(target)
    c = centroid(target, window)
    sh = 0.5 * (len(target) - 1) - c
    return chi2(target, shift(med, sh) * s, shift(sig, sh) * s), len(keep)


def measure(row, base):
    hdul = fits.open(os.path.join(base, row["image_path"]), memmap=False)
    hdu = next(h for h in hdul if h.data is not None and h.data.ndim == 2)
    data = hdu.data.astype(np.float64)
    head = hdu.header
    exptime = float(row.get("exptime_s") or head["EXPTIME"])
    w = WCS(head)
    ra, dec = float(row["ra_deg"]), float(row["dec_deg"])
    tx, ty = (float(v) for v in w.all_world2pix([[ra, dec]], 0)[0])
    h = 1.0 / 3600.0
    cosd = math.cos(math.radians(dec))
    p = w.all_world2pix([[ra + h / cosd, dec], [ra - h / cosd, dec], [ra, dec + h], [ra, dec - h]], 0)
    east, north = (p[0] - p[1]) / 2, (p[2] - p[3]) / 2
    dra, ddec = float(row["dra_cosdec_arcsec_per_hr"]), float(row["ddec_arcsec_per_hr"])
    v = east * dra + north * ddec
    motion = wrap(math.atan2(v[1], v[0]))
    trail = math.hypot(*v) * exptime / 3600.0

    bad = ~np.isfinite(data)
    bkg = sep.Background(np.ascontiguousarray(data), mask=bad, bw=64, bh=64, fw=3, fh=3)
    rms = bkg.globalrms
    back = bkg.back()
    sub = data - back
    sat = float(head.get("CELL.SATURATION", np.inf))
    limit = min(20000.0, sat)
    ny, nx = sub.shape
    mx = ndimage.maximum_filter(np.where(np.isfinite(sub), sub, -np.inf), size=3)
    pk = (sub == mx) & (sub > 5 * rms) & ~bad
    pk[:2, :] = pk[-2:, :] = False
    pk[:, :2] = pk[:, -2:] = False
    ys, xs = np.nonzero(pk)
    vals = sub[ys, xs]
    bright = [(y, x, val) for y, x, val in zip(ys, xs, vals) if val >= 20 * rms and val + back[y, x] < limit]
    first = [(val, star_fwhm(sub, y, x)) for y, x, val in bright]
    first = sorted([f for f in first if f[1] is not None], key=lambda t: -t[0])[:50]
    fwhm0 = float(np.median([f[1] for f in first]))
    tree = cKDTree(np.c_[xs, ys])
    iso = {}
    for k, nb in enumerate(tree.query_ball_point(np.c_[xs, ys], 3 * fwhm0)):
        iso[(ys[k], xs[k])] = not any(j != k and vals[j] > 0.01 * vals[k] for j in nb)
    cands = []
    for y, x, val in bright:
        if not iso[(y, x)]:
            continue
        d = math.hypot(x - tx, y - ty)
        if d < 5 * fwhm0:
            continue
        f = star_fwhm(sub, y, x)
        if f is not None:
            cands.append((y, x, val, f, d))
    fwhm = float(np.median([c[3] for c in cands]))
    hh = cutout_half(fwhm)

    def clean(y, x):
        return hh <= x < nx - hh and hh <= y < ny - hh and not bad[y - hh : y + hh + 1, x - hh : x + hh + 1].any()

    cands = [c for c in cands if fwhm / 1.5 <= c[3] <= fwhm * 1.5 and clean(c[0], c[1])]
    cands.sort(key=lambda c: (c[4], c[0], c[1]))
    cands = cands[:30]
    fwhm = float(np.median([c[3] for c in cands]))
    stars = []
    for y, x, val, f, d in cands:
        sxc, syc, i11, i22, i12 = moments_numpy(sub, float(x), float(y), fwhm)
        stars.append((sxc, syc, math.hypot((i11 - i22) / (i11 + i22), 2 * i12 / (i11 + i22))))
    xc, yc, i11, i22, i12 = moments_numpy(sub, tx, ty, fwhm)
    theta = 0.5 * math.atan2(2 * i12, i11 - i22)
    residual = wrap(theta - motion)
    target = profile(sub, xc, yc, motion, fwhm)
    sprofs = [pr for pr in (profile(sub, sx_, sy_, motion, fwhm) for sx_, sy_, _ in stars) if pr is not None]
    c2, nkept = model_chi2(target, sprofs, fwhm)
    return dict(row=row["_row"], fwhm_px=fwhm, n_stars=len(cands), trail_len_px=trail, trail_angle_rad=motion,
                theta_rad=theta, residual_rad=residual, chi2=c2, n_model_stars=nkept,
                star_e_median=float(np.median([s[2] for s in stars])))


def main():
    warnings.simplefilter("ignore")
    manifest, out = sys.argv[1], sys.argv[2]
    base = os.path.dirname(os.path.abspath(manifest))
    with open(manifest) as f:
        rows = list(csv.DictReader(f))
    results = []
    t0 = time.perf_counter()
    for i, r in enumerate(rows):
        r["_row"] = i
        results.append(measure(r, base))
    dt = time.perf_counter() - t0
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(results[0]))
        w.writeheader()
        w.writerows(results)
    print(f"reference: {len(rows)} image(s) in {dt:.2f} s ({1e3 * dt / len(rows):.1f} ms per image, one core)")


if __name__ == "__main__":
    main()
