"""Golden values for binast's TPV and SIP distortions, from astropy's WCS (wcslib).

Writes wcs_golden.json: for each header, pixel (0-based x, y) -> (RA, Dec) in degrees from
astropy's all_pix2world, on a grid over the image and beyond. Headers: the DECam CCD N2 of
tests/data (TPV), the DECam stamps of 2013 RR163 (TPV, CRPIX far outside the stamp; read from
../shared/data/real when present) and a constructed TAN-SIP header.

Usage: python3 make_wcs_golden.py [shared-data-real-folder]
"""
import glob
import json
import os
import sys

from astropy.io import fits
from astropy.wcs import WCS

here = os.path.dirname(os.path.abspath(__file__))
real = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "../../../shared/data/real")


def keep(h):
    """The WCS cards only, as (key, value) text pairs binast's Header can hold."""
    out = {}
    for k in h:
        if k.startswith(("CTYPE", "CRPIX", "CRVAL", "CD1_", "CD2_", "CUNIT", "PV1_", "PV2_",
                         "A_", "B_", "LONPOLE")) or k in ("A_ORDER", "B_ORDER"):
            out[k] = h[k]
    return out


def grid(h, nx, ny):
    w = WCS(h)
    pts = []
    for fx in (-0.5, 0.0, 0.37, 0.5, 1.0, 1.5):
        for fy in (-0.5, 0.0, 0.61, 1.0, 1.5):
            x, y = fx * (nx - 1), fy * (ny - 1)
            ra, dec = w.all_pix2world(x, y, 0)
            pts.append([x, y, float(ra), float(dec)])
    return pts


cases = []
n2 = fits.open(os.path.join(here, "decam/c4d_170316_062107_ooi_z_ls9.N2.fits.gz"))[1].header
cases.append({"name": "decam_N2", "header": keep(n2), "points": grid(n2, n2["NAXIS1"], n2["NAXIS2"])})
for f in sorted(glob.glob(os.path.join(real, "decam_asteroid_2013RR163_b612", "*.fits"))):
    h = fits.open(f)[0].header
    name = "rr163_" + f.split("expid_")[1].split("_h20")[0]
    cases.append({"name": name, "header": keep(h), "points": grid(h, h["NAXIS1"], h["NAXIS2"])})
sip = fits.Header()
for k, v in [("CTYPE1", "RA---TAN-SIP"), ("CTYPE2", "DEC--TAN-SIP"), ("CRPIX1", 1024.5),
             ("CRPIX2", 980.25), ("CRVAL1", 150.1), ("CRVAL2", 2.2), ("CD1_1", -2.8e-4),
             ("CD1_2", 1.1e-6), ("CD2_1", -0.9e-6), ("CD2_2", 2.8e-4), ("A_ORDER", 3),
             ("B_ORDER", 3), ("A_2_0", 2.1e-6), ("A_1_1", -1.3e-6), ("A_0_2", 4.0e-7),
             ("A_3_0", 1.5e-10), ("A_1_2", -2.2e-10), ("B_2_0", -6.0e-7), ("B_1_1", 1.9e-6),
             ("B_0_2", -1.1e-6), ("B_0_3", 3.1e-10), ("B_2_1", 1.2e-10)]:
    sip[k] = v
cases.append({"name": "sip_constructed", "header": keep(sip), "points": grid(sip, 2048, 2048)})
with open(os.path.join(here, "wcs_golden.json"), "w") as fh:
    json.dump({"made_by": "make_wcs_golden.py, astropy " + __import__("astropy").__version__,
               "cases": cases}, fh, indent=1)
print(len(cases), "cases")
