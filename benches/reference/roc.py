#!/usr/bin/env python3
"""How well each technique separates binaries from singles on a synthetic survey: per-image ROC
AUC of each technique's own statistic, technique (iii)'s completeness and false-positive rate at
p_single < 0.01 with binomial errors, its completeness against separation and contrast, and the
per-target rates at a combined FAP of 10^-3, with bootstrap intervals over targets.

    cargo build --release
    python3 benches/reference/roc.py [--binary target/release/binast] [--seeds 1] [--targets 40]
        [--images-per-target 8] [--size 800] [--stars 600] [--binary-fraction 0.5] [--psf moffat]
        [--keep DIR] [--config binast.toml]

With --keep, a seed's survey and baselines are made once and kept; a seed whose `data` folder is
missing is measured again, so that `rm -r DIR/seed*/data` and a rerun with another --config
compare two settings on the same images.

Each seed simulates a survey (`binast simulate survey`), computes a small baseline grid, measures
it and reads the joined per-image table through `binast sql` (no Python packages needed). The
statistics: (i) −bin_count/mean_bin_count among images passing the 0.02 field-star filter and
|residual| among the same; (ii) the paper's χ² and the noise-aware one; (iii) Δχ² and −ln p_single among calibrated fits
with a trusted PSF (flag 'ok'). AUC = P(score of a binary image > score of a single), ties ½.
"""
import argparse
import csv
import io
import math
import pathlib
import random
import shutil
import subprocess
import sys
import tempfile

JOINED = """
SELECT i.target_id, t.binary, t.separation_px AS sep, t.contrast_mag AS dm,
       CASE WHEN i.pass_e_loose THEN -a.bin_count / a.mean_bin_count END AS s_i,
       CASE WHEN i.pass_e_loose THEN abs(a.residual_rad) END AS s_i_resid,
       c.chi2 AS s_ii, c.chi2_noise AS s_ii_noise, f.flux_dn AS flux,
       CASE WHEN f.flag = 'ok' THEN f.delta_chi2 END AS s_iii_dchi2,
       CASE WHEN f.flag = 'ok' THEN f.p_single END AS p_single
FROM images i JOIN truth t ON i.image_id = t.image_id
LEFT JOIN major_axis a ON a.row = i.row
LEFT JOIN crosstrack c ON c.row = i.row AND c.flag = 'ok'
LEFT JOIN binary_fit f ON f.row = i.row
WHERE i.status = 'ok'
"""

TARGETS = """
SELECT c.target_id, c.combined_fap, max(CASE WHEN t.binary THEN 1 ELSE 0 END) AS binary,
       max(CASE WHEN t.binary AND t.separation_px >= 2 AND t.contrast_mag <= 1 THEN 1 ELSE 0 END) AS easy
FROM ({candidates}) c JOIN truth t ON t.target_id = c.target_id
GROUP BY c.target_id, c.combined_fap
"""


def sh(cmd):
    return subprocess.run([str(c) for c in cmd], check=True, capture_output=True, text=True).stdout


def sql(binary, data, query):
    out = sh([binary, "sql", "--data", data, "--format", "csv", query])
    return list(csv.DictReader(io.StringIO(out)))


def num(x):
    return None if x in ("", None) else float(x)


def auc(pos, neg):
    """Mann–Whitney AUC with ties ½, O(n log n)."""
    if not pos or not neg:
        return float("nan")
    allv = sorted([(v, 1) for v in pos] + [(v, 0) for v in neg])
    rank_sum, i = 0.0, 0
    while i < len(allv):
        j = i
        while j < len(allv) and allv[j][0] == allv[i][0]:
            j += 1
        r = (i + 1 + j) / 2.0
        rank_sum += r * sum(1 for k in range(i, j) if allv[k][1] == 1)
        i = j
    n1, n0 = len(pos), len(neg)
    return (rank_sum - n1 * (n1 + 1) / 2) / (n1 * n0)


def rate(flags):
    n = len(flags)
    if n == 0:
        return float("nan"), float("nan"), 0
    p = sum(flags) / n
    return p, math.sqrt(p * (1 - p) / n), n


def bootstrap(rows, stat, reps=200, seed=1):
    """16th and 84th percentiles of stat over targets resampled with replacement."""
    by = {}
    for r in rows:
        by.setdefault(r["target_id"], []).append(r)
    keys = sorted(by)
    rng = random.Random(seed)
    vals = []
    for _ in range(reps):
        sample = [r for k in (rng.choice(keys) for _ in keys) for r in by[k]]
        v = stat(sample)
        if not math.isnan(v):
            vals.append(v)
    vals.sort()
    if not vals:
        return float("nan"), float("nan")
    return vals[int(0.16 * len(vals))], vals[int(0.84 * len(vals)) - 1]


def slope(pts):
    """Least-squares slope of y on x and the correlation coefficient."""
    n = len(pts)
    if n < 3:
        return float("nan"), float("nan")
    mx, my = sum(p[0] for p in pts) / n, sum(p[1] for p in pts) / n
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    syy = sum((p[1] - my) ** 2 for p in pts)
    sxy = sum((p[0] - mx) * (p[1] - my) for p in pts)
    return sxy / sxx, sxy / math.sqrt(sxx * syy)


def ks_uniform(ps):
    """Kolmogorov–Smirnov D of ps against U(0, 1) and its asymptotic p (Stephens' correction)."""
    ps = sorted(ps)
    n = len(ps)
    if n == 0:
        return float("nan"), float("nan")
    d = max(max((i + 1) / n - p, p - i / n) for i, p in enumerate(ps))
    lam = (math.sqrt(n) + 0.12 + 0.11 / math.sqrt(n)) * d
    q = 2 * sum((-1) ** (k - 1) * math.exp(-2 * k * k * lam * lam) for k in range(1, 101))
    return d, min(max(q, 0.0), 1.0)


def auc_of(rows, key):
    pos = [r[key] for r in rows if r["binary"] and r[key] is not None]
    neg = [r[key] for r in rows if not r["binary"] and r[key] is not None]
    return auc(pos, neg)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    root = pathlib.Path(__file__).resolve().parents[2]
    ap.add_argument("--binary", default=root / "target" / "release" / "binast")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--targets", type=int, default=40)
    ap.add_argument("--images-per-target", type=int, default=8)
    ap.add_argument("--size", type=int, default=800)
    ap.add_argument("--stars", type=int, default=600)
    ap.add_argument("--binary-fraction", type=float, default=0.5)
    ap.add_argument("--psf", default="moffat", choices=["moffat", "gaussian"])
    ap.add_argument("--keep")
    ap.add_argument("--config", help="a binast.toml passed to measure")
    a = ap.parse_args()
    work = pathlib.Path(a.keep) if a.keep else pathlib.Path(tempfile.mkdtemp(prefix="binast-roc-"))
    rows, targets = [], []
    cand = (root / "sql" / "binary_fit_candidates.sql").read_text()
    cand = "\n".join(l for l in cand.splitlines() if not l.startswith("--")).rstrip().rstrip(";")
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        d = work / f"seed{seed}"
        if not (d / "manifest.csv").exists():
            sh([a.binary, "simulate", "survey", "--out", d, "--targets", a.targets, "--images-per-target",
                a.images_per_target, "--size", a.size, "--stars", a.stars, "--binary-fraction", a.binary_fraction,
                "--psf", a.psf, "--seed", seed])
        if not (d / "baselines.parquet").exists():
            sh([a.binary, "baseline", "--out", d / "baselines.parquet", "--iterations", 20000, "--poisson", "normal"])
        if not (d / "data" / "images").exists():
            config = ["--config", a.config] if a.config else []
            sh([a.binary, "measure", "--manifest", d / "manifest.csv", "--out", d / "data", "--catalog",
                d / "catalog.csv", "--baselines", d / "baselines.parquet", *config])
            shutil.copy(d / "truth.parquet", d / "data" / "truth.parquet")
            if not a.keep:
                # The tables are all that is read from here on; a seed's warps take 2.3 GB.
                shutil.rmtree(d / "warps", ignore_errors=True)
        for r in sql(a.binary, d / "data", JOINED):
            r = {k: (v if k == "target_id" else (v == "true" if k == "binary" else num(v))) for k, v in r.items()}
            r["target_id"] = f"{seed}:{r['target_id']}"
            r["s_iii_p"] = None if r["p_single"] is None else -math.log(max(r["p_single"], 1e-300))
            rows.append(r)
        for t in sql(a.binary, d / "data", TARGETS.format(candidates=cand)):
            targets.append({"fap": num(t["combined_fap"]), "binary": t["binary"] == "1", "easy": t["easy"] == "1"})
    print(f"{len(rows)} accepted images ({sum(r['binary'] for r in rows)} binary) over {a.seeds} seed(s)")
    print("per-image ROC AUC (16-84 % bootstrap over targets):")
    for key, label in [("s_i", "(i) bin-count ratio, 0.02 filter"), ("s_i_resid", "(i) |residual|, 0.02 filter"),
                       ("s_ii", "(ii) chi2 (paper)"), ("s_ii_noise", "(ii) chi2 (noise-aware)"),
                       ("s_iii_dchi2", "(iii) delta chi2"), ("s_iii_p", "(iii) -ln p_single")]:
        lo, hi = bootstrap(rows, lambda s, k=key: auc_of(s, k))
        print(f"  {label:34} {auc_of(rows, key):.3f}  [{lo:.3f}, {hi:.3f}]")
    print("(ii) singles: slope of ln chi2 against ln flux (0 = independent of brightness):")
    for key, label in [("s_ii", "paper"), ("s_ii_noise", "noise-aware")]:
        pts = [(math.log(r["flux"]), math.log(r[key])) for r in rows
               if not r["binary"] and r[key] and r["flux"] and r["flux"] > 0 and r[key] > 0]
        b, corr = slope(pts)
        print(f"  {label:12} slope {b:+.2f}, correlation {corr:+.2f}  (n = {len(pts)})")
    cal = [r for r in rows if r["p_single"] is not None]
    easy = [r["p_single"] < 0.01 for r in cal if r["binary"] and r["sep"] >= 2 and r["dm"] <= 1]
    singles = [r["p_single"] < 0.01 for r in cal if not r["binary"]]
    allb = [r["p_single"] < 0.01 for r in cal if r["binary"]]
    for label, f in [("completeness, sep >= 2 px, dm <= 1", easy), ("completeness, all binaries", allb),
                     ("false-positive rate, singles", singles)]:
        p, e, n = rate(f)
        print(f"  (iii) at p_single < 0.01: {label:36} {100 * p:5.1f} % ± {100 * e:.1f} %  (n = {n})")
    easy_rows = [r for r in rows if not r["binary"] or (r["sep"] >= 2 and r["dm"] <= 1)]
    lo, hi = bootstrap(easy_rows, lambda s: auc_of(s, "s_iii_p"))
    print(f"  (iii) ROC AUC, sep >= 2 px and dm <= 1 against singles   {auc_of(easy_rows, 's_iii_p'):.3f}  [{lo:.3f}, {hi:.3f}]")
    null = [r["p_single"] for r in cal if not r["binary"]]
    d, q = ks_uniform(null)
    below = sum(p < 0.1 for p in null) / max(len(null), 1)
    med = sorted(null)[len(null) // 2] if null else float("nan")
    print(f"  (iii) singles' p_single against U(0, 1): KS D {d:.3f}, p {q:.2f}; {100 * below:.0f} % below 0.1, median {med:.2f}  (n = {len(null)})")
    print("  (iii) completeness at p_single < 0.01 by separation (px):")
    for lo in [0.5 * k for k in range(1, 12)]:
        p, e, n = rate([r["p_single"] < 0.01 for r in cal if r["binary"] and lo <= r["sep"] < lo + 0.5])
        if n:
            print(f"    [{lo:.1f}, {lo + 0.5:.1f})  {100 * p:5.1f} % ± {100 * e:4.1f} %  (n = {n})")
    print("  (iii) completeness at p_single < 0.01 by contrast (mag):")
    for lo in [0.5 * k for k in range(0, 6)]:
        p, e, n = rate([r["p_single"] < 0.01 for r in cal if r["binary"] and lo <= r["dm"] < lo + 0.5])
        if n:
            print(f"    [{lo:.1f}, {lo + 0.5:.1f})  {100 * p:5.1f} % ± {100 * e:4.1f} %  (n = {n})")
    ok = [t for t in targets if t["fap"] is not None]
    for label, sel in [("binary targets with an easy epoch", lambda t: t["easy"]),
                       ("all binary targets", lambda t: t["binary"]), ("single targets", lambda t: not t["binary"])]:
        p, e, n = rate([t["fap"] < 1e-3 for t in ok if sel(t)])
        print(f"  (iii) per target, combined FAP < 1e-3: {label:34} {100 * p:5.1f} % ± {100 * e:.1f} %  (n = {n})")
    if not a.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
