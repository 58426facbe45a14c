#!/usr/bin/env python3
"""Regenerates the seed corpus of the fuzz targets (tests/suite/fuzz.rs) from the repository's
test data and a binast build. Not run by CI: the corpus is committed; run this only to refresh
it. Needs astropy and numpy.

    python3 tests/fuzz/make_corpus.py BINAST_BINARY
"""
import gzip
import io
import pathlib
import re
import subprocess
import sys
import tempfile

import numpy as np
from astropy.io import fits

ROOT = pathlib.Path(__file__).resolve().parents[2]
CORPUS = ROOT / "tests" / "fuzz" / "corpus"
WANTED = re.findall(r'^\s+"([A-Z0-9_.\-]+)",$',
                    (ROOT / "src/fits/header.rs").read_text().split("pub const WANTED")[1]
                    .split("];")[0], re.M)


def header_text(h):
    """KEY<TAB>raw value, one card per line, as binast's header reader sees them."""
    out = []
    for key in WANTED + [k for k in h if k.startswith(("MSKNAM", "MSKVAL"))]:
        if key in h:
            v = h[key]
            raw = f"'{v}'" if isinstance(v, str) else repr(v) if isinstance(v, float) else str(v)
            if isinstance(v, bool):
                raw = "T" if v else "F"
            out.append(f"{key}\t{raw}")
    return "\n".join(out) + "\n"


def main(binast):
    for d in ["header", "fits", "config", "manifest", "catalog"]:
        (CORPUS / d).mkdir(parents=True, exist_ok=True)
    with fits.open(ROOT / "tests/data/ps1/PS1_r.fits.gz") as f:
        (CORPUS / "header/ps1_stack.txt").write_text(header_text(f[0].header))
    with fits.open(ROOT / "tests/data/decam/c4d_170316_062107_ooi_z_ls9.N2.fits.gz") as f:
        h = f[1].header.copy()
        for k in ["EXPTIME", "MJD-OBS", "FILTER"]:
            h[k] = f[0].header.get(k, h.get(k))
        (CORPUS / "header/decam_n2_tpv.txt").write_text(header_text(h))
    with tempfile.TemporaryDirectory() as t:
        subprocess.run([binast, "simulate", "warps", "--out", t, "--images", "1", "--size", "64",
                        "--stars", "5"], check=True, stdout=subprocess.DEVNULL)
        warp = next(pathlib.Path(t).glob("**/*.fits"))
        with fits.open(warp) as f:
            (CORPUS / "header/synthetic_warp.txt").write_text(header_text(f[0].header))
            # A small complete FITS file for the file-level target: the warp's header on a
            # 24×20 cutout.
            cut = fits.PrimaryHDU(f[0].data[:20, :24].astype(np.float32), f[0].header)
            buf = io.BytesIO()
            cut.writeto(buf)
            (CORPUS / "fits/tiny_warp.fits").write_bytes(buf.getvalue())
        manifest = (pathlib.Path(t) / "manifest.csv").read_text()
        (CORPUS / "manifest/simulated_warps.csv").write_text(manifest)
    with tempfile.TemporaryDirectory() as t:
        subprocess.run([binast, "simulate", "survey", "--out", t, "--targets", "2",
                        "--images-per-target", "1", "--size", "160", "--seed", "4"], check=True,
                       stdout=subprocess.DEVNULL)
        lines = (pathlib.Path(t) / "catalog.csv").read_text().splitlines()
        (CORPUS / "catalog/simulated_survey.csv").write_text("\n".join(lines[:25]) + "\n")
    (CORPUS / "catalog/flags_and_comments.csv").write_text(
        "# static sources near two targets\nRA,Dec,Mag,Flags\n"
        "359.9999,-89.5,17.25,\n0.0001,-89.5,18.0,sso|suspect\n"
        "120.5,10.25,19.5,\"sso, suspect\"\n-0.5,0,12,\n")
    for survey in ["ps1", "lsst"]:
        toml = subprocess.run([binast, "config", "--defaults", "--survey", survey], check=True,
                              capture_output=True, text=True).stdout
        (CORPUS / f"config/defaults_{survey}.toml").write_text(toml)
    (CORPUS / "config/partial.toml").write_text(
        "[detection]\ndetect_snr = 25.0\nmax_stars = 10\n\n[viability]\nmin_field_stars = 12\n")
    (CORPUS / "manifest/every_column.csv").write_text(
        "image_id,image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,"
        "ddec_arcsec_per_hr,vmag,mjd,exptime_s,filter,hdu,mask_path,variance_path,weight_path\n"
        "a,warps/a.fits,1999 XY,150.25,-10.5,60.0,-25.0,15.2,56000.25,45,r,0,"
        "warps/a.mask.fits,warps/a.var.fits,\n"
        "b,\"warps/b, with comma.fits\",2,359.999,89.9,-1e-3,0,,,,,N2,,,warps/b.wt.fits\n"
        "# a comment line\n"
        "c,c.fits,3,-0.0,0,1.5D3,2,40,,30,g,,,,\n")


if __name__ == "__main__":
    main(sys.argv[1])
