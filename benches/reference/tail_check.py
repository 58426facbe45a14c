#!/usr/bin/env python3
"""Is technique (iii)'s calibrated p_single uniform when the null *is* a scaled chi-square?
An independent, pure-Python replica of `kernels::tail` (moment fit with the scale floored,
plug-in tail, prepivot by B bootstrap replicates with the power-law tail beyond the 10th
replicate p), applied to simulated images whose n null draws and target all come from
a * chi2_k. Prints the KS distance of the p's from U(0, 1) and the fractions below 0.01,
0.1 and 0.2 (no packages needed).

    python3 benches/reference/tail_check.py --scale 1 --dof 6 --draws 8 --images 600 \
        --replicates 200 [--floor 1] [--seed 1]

With `--draws 8` it checks the staged calibration's first stage (decision 62); a floor far
below 1 (`--floor 1e-4`) shows what the scale floor costs.
"""
import argparse
import math
import random
def gammq(a, x):
    """Q(a, x), series below a + 1, Lentz's continued fraction above."""
    if x <= 0: return 1.0
    gln = math.lgamma(a)
    if x < a + 1:
        ap, s, d = a, 1.0 / a, 1.0 / a
        for _ in range(500):
            ap += 1; d *= x / ap; s += d
            if abs(d) < abs(s) * 1e-12: break
        return max(0.0, 1 - s * math.exp(-x + a * math.log(x) - gln))
    b = x + 1 - a; c = 1e300; d = 1 / b; h = d
    for i in range(1, 500):
        an = -i * (i - a); b += 2
        d = an * d + b; d = 1e-300 if abs(d) < 1e-300 else d
        c = b + an / c; c = 1e-300 if abs(c) < 1e-300 else c
        d = 1 / d; de = d * c; h *= de
        if abs(de - 1) < 1e-12: break
    return math.exp(-x + a * math.log(x) - gln) * h
def moments(d, floor):
    n = len(d); m = sum(d) / n; v = sum((x - m) ** 2 for x in d) / (n - 1)
    if not (m > 0 and v > 0): return None
    a = max(v / (2 * m), floor); return m, a, m / a
def pval(draws, obs, B, floor, rng):
    mm = moments(draws, floor)
    if mm is None: return None
    _, a, k = mm
    p0 = gammq(k / 2, max(obs, 0) / (2 * a))
    ps = []
    for _ in range(B):
        dd = [rng.gammavariate(k / 2, 2 * a) for _ in draws]
        x = rng.gammavariate(k / 2, 2 * a)
        m2 = moments(dd, floor)
        if m2: ps.append(gammq(m2[2] / 2, x / (2 * m2[1])))
    ps.sort(); M = len(ps); q, q4 = ps[9], ps[39]
    if p0 >= q: return sum(1 for p in ps if p <= p0) / M
    s = min(1, max(0.1, math.log(4) / math.log(q4 / q))) if q > 0 and q4 > q else 1
    return 10 / M * (p0 / q) ** s
ap = argparse.ArgumentParser()
ap.add_argument("--scale", type=float, default=1.0)
ap.add_argument("--dof", type=float, default=6.0)
ap.add_argument("--draws", type=int, default=8)
ap.add_argument("--images", type=int, default=600)
ap.add_argument("--replicates", type=int, default=200)
ap.add_argument("--floor", type=float, default=1.0)
ap.add_argument("--seed", type=int, default=1)
o = ap.parse_args()
a, k, n, N, B, floor = o.scale, o.dof, o.draws, o.images, o.replicates, o.floor
rng = random.Random(o.seed)
ps = []
for _ in range(int(N)):
    d = [rng.gammavariate(k / 2, 2 * a) for _ in range(int(n))]
    p = pval(d, rng.gammavariate(k / 2, 2 * a), int(B), floor, rng)
    if p is not None: ps.append(p)
ps.sort(); M = len(ps)
D = max(max(abs((i + 1) / M - p), abs(i / M - p)) for i, p in enumerate(ps))
print(f"a {a} k {k} n {n} floor {floor}: D {D:.3f}  <0.01 {sum(p<0.01 for p in ps)/M:.3f} <0.1 {sum(p<0.1 for p in ps)/M:.3f} <0.2 {sum(p<0.2 for p in ps)/M:.3f} median {ps[M//2]:.2f}")
