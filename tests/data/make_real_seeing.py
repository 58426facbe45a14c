"""Independent seeing of the real images that carry no FWHM keyword, for the real-image suite.

For each image: sep (SExtractor's library) background and extraction at 10σ; stars are the
isolated (no other detection within 12 px), unflagged, unsaturated sources with a peak above
20σ; each star's FWHM is that of an elliptical 2-D Gaussian fitted (scipy curve_fit) to its
pixels above 20 % of the peak, 2.3548·√(σ_a σ_b); the image's seeing is their median, with
the number of stars and the 16-84 % spread. Writes real_seeing.json.

Usage: python3 make_real_seeing.py [shared-data-real-folder]
"""
import json
import os
import sys

import numpy as np
import sep
from astropy.io import fits
from scipy.optimize import curve_fit

here = os.path.dirname(os.path.abspath(__file__))
real = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "../../../shared/data/real")
IMAGES = [
    "ps1_stack_hostphot_SN2006bh/PS1_g.fits",
    "ps1_stack_hostphot_SN2006bh/PS1_r.fits",
    "ps1_stack_hostphot_SN2006bh/PS1_i.fits",
    "ps1_stack_hostphot_SN2006bh/PS1_z.fits",
    "ps1_stack_hostphot_SN2006bh/DES_r.fits",
    "ps1_stack_hostphot_SN2006bh/SDSS_r.fits",
    "sep_eso_emmi_image/image.fits",
]


def gauss(xy, amp, x0, y0, sa, sb, th, c):
    x, y = xy
    ct, st = np.cos(th), np.sin(th)
    u = (x - x0) * ct + (y - y0) * st
    v = -(x - x0) * st + (y - y0) * ct
    return amp * np.exp(-0.5 * (u * u / sa ** 2 + v * v / sb ** 2)) + c


def seeing(path):
    hdus = fits.open(path)
    data = next(h.data for h in hdus if h.data is not None and h.data.ndim == 2)
    data = np.ascontiguousarray(data.astype(np.float64))
    good = np.isfinite(data)
    data[~good] = np.nanmedian(data)
    bkg = sep.Background(data, mask=~good)
    sub = data - bkg.back()
    rms = bkg.globalrms
    objs = sep.extract(sub, 10.0, err=rms, mask=~good)
    fw = []
    for o in objs:
        if o["flag"] != 0 or o["peak"] < 20 * rms:
            continue
        d = np.hypot(objs["x"] - o["x"], objs["y"] - o["y"])
        if np.sum(d < 12) > 1:
            continue
        x0, y0 = int(round(o["x"])), int(round(o["y"]))
        h = 8
        if x0 < h or y0 < h or x0 + h >= sub.shape[1] or y0 + h >= sub.shape[0]:
            continue
        st = sub[y0 - h:y0 + h + 1, x0 - h:x0 + h + 1]
        yy, xx = np.mgrid[-h:h + 1, -h:h + 1]
        pk = st.max()
        sel = st > 0.2 * pk
        try:
            p, _ = curve_fit(gauss, (xx[sel], yy[sel]), st[sel],
                             p0=[pk, 0, 0, 2, 2, 0, 0], maxfev=5000)
        except RuntimeError:
            continue
        f = 2.3548 * np.sqrt(abs(p[3] * p[4]))
        if np.isfinite(f) and 1.0 < f < 15:
            fw.append(f)
    fw = np.array(fw)
    if len(fw) == 0:
        return {"fwhm_px": None, "n_stars": 0, "p16": None, "p84": None}
    return {"fwhm_px": float(np.median(fw)), "n_stars": int(len(fw)),
            "p16": float(np.percentile(fw, 16)), "p84": float(np.percentile(fw, 84))}


out = {"made_by": f"make_real_seeing.py, sep {sep.__version__}", "images": {}}
for rel in IMAGES:
    out["images"][rel] = seeing(os.path.join(real, rel))
    print(rel, out["images"][rel])
with open(os.path.join(here, "real_seeing.json"), "w") as fh:
    json.dump(out, fh, indent=1)
