"""Regenerate spline_golden.json: scipy.ndimage cubic-spline values used as a reference by
tests/suite/crosstrack.rs. Needs numpy and scipy; the test itself needs neither.

    python3 tests/data/make_spline_golden.py > tests/data/spline_golden.json
"""
import json

import numpy as np
import scipy
from scipy import ndimage

rng = np.random.default_rng(20261212)
image = rng.normal(size=(9, 11))
# Points inside the image, on its edges and between samples (row, column order for scipy).
ys = np.concatenate([rng.uniform(0, 8, 40), [0.0, 8.0, 0.0, 3.5]])
xs = np.concatenate([rng.uniform(0, 10, 40), [0.0, 10.0, 10.0, 0.0]])
values = ndimage.map_coordinates(image, [ys, xs], order=3, mode="mirror", prefilter=True)
# The same points under mode="constant" (what ndimage.rotate uses) agree inside the image.
assert np.allclose(values, ndimage.map_coordinates(image, [ys, xs], order=3, mode="constant"))
print(json.dumps({
    "scipy": scipy.__version__,
    "image": image.tolist(),
    "x": xs.tolist(),
    "y": ys.tolist(),
    "values": values.tolist(),
}))
