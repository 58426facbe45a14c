"""Regenerate moffat_golden.json: GalSim renderings of Moffat sources (round, elliptical,
trailed) integrated over pixels, the independent reference of binast's `render_moffat`
(tests/suite/psf_galsim.rs). Needs GalSim (pip install galsim); the test itself does not.

    python3 tests/data/make_moffat_golden.py > tests/data/moffat_golden.json

binast's anisotropy η is the intrinsic ellipticity (a² − b²)/(a² + b²) of the profile, i.e.
GalSim's distortion e, but binast keeps α along the geometric mean of (1 ± η) while GalSim's
shear preserves area, so binast's profile is GalSim's dilated by (1 − η²)^(1/4).
"""
import json
import math

import galsim

N = 41
FWHM = 5.0
GSP = galsim.GSParams(folding_threshold=1e-4, maxk_threshold=1e-5, kvalue_accuracy=1e-6,
                      xvalue_accuracy=1e-6, realspace_relerr=1e-6)
CASES = [
    # beta, eta, phi (rad), trail length (px), trail angle (rad), offset (dx, dy), flux
    (2.5, 0.0, 0.0, 0.0, 0.0, (0.3, -0.2), 1.0e5),
    (3.5, 0.15, 0.6, 0.0, 0.0, (-0.4, 0.1), 1.0e5),
    (3.0, 0.08, -1.1, 4.0, -0.4, (0.15, 0.35), 1.0e5),
]


def render(beta, eta, phi, length, angle, offset, flux):
    prof = galsim.Moffat(beta=beta, fwhm=FWHM, flux=flux, gsparams=GSP)
    if eta > 0:
        prof = prof.shear(e=eta, beta=phi * galsim.radians).dilate((1 - eta * eta) ** 0.25)
    if length > 0:
        line = galsim.Box(width=length, height=1e-3, gsparams=GSP).rotate(angle * galsim.radians)
        prof = galsim.Convolve(prof, line, gsparams=GSP)
    img = galsim.ImageD(N, N, scale=1.0)
    prof.drawImage(img, offset=offset, method="auto")
    return img.array


cases = []
for beta, eta, phi, length, angle, offset, flux in CASES:
    a = render(beta, eta, phi, length, angle, offset, flux)
    c = 0.5 * (N - 1)
    cases.append({
        "beta": beta, "eta": eta, "phi": phi, "length": length, "angle": angle,
        "x": c + offset[0], "y": c + offset[1], "flux": flux, "fwhm": FWHM,
        "pixels": a.tolist(),
    })
print(json.dumps({"galsim": galsim.__version__, "size": N, "cases": cases}))
