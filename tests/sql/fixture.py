"""The fixture tables of the `sql/` tests and an independent computation (numpy) of what each
catalog query must return on them. `python3 tests/sql/fixture.py` prints the fixture as SQL
(`fixtures.slt`) and the expected rows of every query; the .slt files hold that output.
"""
import math
import sys

import numpy as np

ROWS = list(range(12))
TARGET = ["A", "A", "B", "B", "B", "B", "C", "C", "C", "A", "C", "C"]
CHI2 = [0.5, 8.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 6.0, 1.0, 50.0, None]
CFLAG = ["ok"] * 11 + ["non_finite_pixels"]
# The noise-aware χ² (crosstrack.chi2_noise): another order than CHI2, and one image (row 3)
# whose noise was not measured.
CHI2_NOISE = [0.6, 2.0, 1.4, None, 2.2, 2.6, 3.1, 3.3, 1.2, 1.1, 9.0, None]
BIN = [0.5, 5, 50, 2, 8, None, 0, 30, 3, 0, 60, 9]
LOOSE = [i < 8 for i in ROWS]
STRICT = [i < 4 for i in ROWS]
FWHM = [4.2, 4.7, 5.1, 5.3, 4.1, 6.0, 4.4, 4.9, 5.5, 4.6, 7.2, 5.0]
VMAG = [14.1, 14.3, 14.6, 15.0, 15.2, 15.4, 15.6, 15.9, 14.8, 15.1, 15.3, 14.9]
TRAIL = [1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 0.9, 1.1, 1.3, 1.5, 1.7, 1.9]
ANGLE = [0.1, 0.2, -0.3, 0.5, -0.6, 0.7, 1.0, -1.2, 0.3, -0.1, 0.4, 0.8]
BINARY = {"A": (2.5, 0.5), "C": (1.2, 2.0)}
P_SINGLE = [0.5, 0.004, 0.2, 0.7, 0.009, 0.03, 0.001, 0.6, 0.0002, None, 0.3, 0.05]
BFLAG = ["ok"] * 10 + ["poor_psf", "ok"]
SEP = [2.0, 3.1, 1.0, 0.8, 2.4, 1.5, 4.2, 0.9, 3.8, None, 2.2, 1.1]
DMAG = [1.5, 0.6, 2.0, 2.5, 0.9, 1.2, 0.4, 3.0, 0.7, None, 1.0, 1.8]
PA_MOTION = [0.3, -1.2, 0.5, 2.0, 1.4, -0.2, -2.8, 0.1, 1.0, None, 0.6, -0.4]
SCALE = 0.26
DCHI2 = [3.0, 40.0, 5.0, 1.0, 30.0, 12.0, 60.0, 2.0, 90.0, None, 8.0, 9.0]
# Stamps as `binast measure` keeps them: for hits (rows 1, 4, 6, 8), and row 5 (a row a
# stricter run would not call a hit; the gallery must leave it out). 2×2 px here.
STAMPED = [1, 4, 5, 6, 8]


def stamp(r):
    """(x0, y0, width, data, single, binary, sigma) of row r's stamps, or Nones."""
    if r not in STAMPED:
        return (None,) * 7
    d = [r + 0.5, r + 1.5, r + 2.5, r + 3.5]
    return (10 + r, 20 + r, 2, d, [x - 0.25 for x in d], [x - 0.125 for x in d], [0.5] * 4)
# The run record's thresholds (the `runs` table; sql/_definitions.sql reads them): the
# configuration's defaults, the paper's values.
SETTINGS = {
    "star_e_strict": 0.01, "star_e_loose": 0.02,
    "bin_fraction_loose": 0.10, "bin_fraction_strict": 0.01,
    "chi2_quantile_lo": 0.90, "chi2_quantile_mid": 0.95, "chi2_quantile_hi": 0.99,
    "chi2_statistic": "paper",
    "binary_fit_p_max": 0.01,
}
# The χ² the catalog's bands use (crosstrack_measured).
CHI = CHI2 if SETTINGS["chi2_statistic"] == "paper" else CHI2_NOISE
EXTRA = [(12, "B", "too_few_stars"), (13, "C", "file_missing"), (14, "A", "too_few_stars")]


def sql_fixture():
    v = lambda x: "NULL" if x is None else (f"'{x}'" if isinstance(x, str) else ("true" if x is True else "false" if x is False else repr(float(x))))
    img = [(r, f"i{r}", TARGET[r], "ok", STRICT[r], LOOSE[r], FWHM[r], VMAG[r], TRAIL[r], ANGLE[r]) for r in ROWS]
    img += [(r, f"i{r}", t, s, None, None, None, None, None, None) for r, t, s in EXTRA]
    out = ["statement ok", "CREATE TABLE images (row BIGINT, image_id VARCHAR, target_id VARCHAR, status VARCHAR, pass_e_strict BOOLEAN, pass_e_loose BOOLEAN, fwhm_px DOUBLE, vmag DOUBLE, trail_len_px DOUBLE, trail_angle_rad DOUBLE) AS VALUES"]
    out.append(",\n".join("(" + ", ".join(v(x) if not isinstance(x, int) or isinstance(x, bool) else str(x) for x in r) + ")" for r in img))
    out += ["", "statement ok", "CREATE TABLE major_axis (row BIGINT, target_id VARCHAR, bin_count DOUBLE, mean_bin_count DOUBLE) AS VALUES"]
    out.append(",\n".join(f"({r}, '{TARGET[r]}', {v(BIN[r])}, 100.0)" for r in ROWS))
    out += ["", "statement ok", "CREATE TABLE crosstrack (row BIGINT, target_id VARCHAR, chi2 DOUBLE, chi2_noise DOUBLE, flag VARCHAR) AS VALUES"]
    out.append(",\n".join(f"({r}, '{TARGET[r]}', {v(CHI2[r])}, {v(CHI2_NOISE[r])}, '{CFLAG[r]}')" for r in ROWS))
    out += ["", "statement ok", "CREATE TABLE binary_fit (row BIGINT, image_id VARCHAR, target_id VARCHAR, p_single DOUBLE, delta_chi2 DOUBLE, separation_px DOUBLE, separation_arcsec DOUBLE, delta_mag DOUBLE, pa_motion_rad DOUBLE, flag VARCHAR, stamp_x0 INT, stamp_y0 INT, stamp_width INT, stamp_data DOUBLE[], stamp_single DOUBLE[], stamp_binary DOUBLE[], stamp_sigma DOUBLE[]) AS VALUES"]
    arr = lambda xs: "NULL" if xs is None else "[" + ", ".join(repr(float(x)) for x in xs) + "]"
    ival = lambda x: "NULL" if x is None else str(x)
    out.append(",\n".join(
        f"({r}, 'i{r}', '{TARGET[r]}', {v(P_SINGLE[r])}, {v(DCHI2[r])}, {v(SEP[r])}, {v(None if SEP[r] is None else SEP[r] * SCALE)}, {v(DMAG[r])}, {v(PA_MOTION[r])}, '{BFLAG[r]}', "
        + ", ".join(ival(x) for x in stamp(r)[:3]) + ", " + ", ".join(arr(x) for x in stamp(r)[3:]) + ")"
        for r in ROWS))
    out += ["", "statement ok", "CREATE TABLE truth (image_id VARCHAR, binary BOOLEAN, separation_px DOUBLE, contrast_mag DOUBLE) AS VALUES"]
    out.append(",\n".join(
        f"('i{r}', {'true' if TARGET[r] in BINARY else 'false'}, {BINARY.get(TARGET[r], (0.0, None))[0]!r}, {v(BINARY.get(TARGET[r], (0.0, None))[1])})" for r in ROWS))
    out += ["", "statement ok", "CREATE OR REPLACE TABLE runs (" + ", ".join(
        f"{k} {'VARCHAR' if isinstance(x, str) else 'DOUBLE'}" for k, x in SETTINGS.items()) + ") AS VALUES"]
    out.append("(" + ", ".join(f"'{x}'" if isinstance(x, str) else repr(float(x)) for x in SETTINGS.values()) + ")")
    out += ["", "define"]
    return "\n".join(out) + "\n"


def fmt(x):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "NULL"
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        s = f"{x:.6f}".rstrip("0").rstrip(".")
        return "0" if s == "-0" else s
    return str(x)


def show(name, rows):
    print(f"# {name}")
    for r in rows:
        print(" ".join(fmt(x) for x in r))
    print()


def fisher(ps):
    """Q(n, s) for s = −Σ ln p: e^{−s} Σ_{k<n} s^k / k! (exact for integer n)."""
    n, t = len(ps), -sum(math.log(p) for p in ps)
    return math.exp(-t) * sum(t ** k / math.factorial(k) for k in range(n))


def binary_fit_candidates():
    per = {}
    for r in ROWS:
        if P_SINGLE[r] is None or BFLAG[r] != "ok":
            continue
        per.setdefault(TARGET[r], []).append(r)
    med = lambda xs: float(np.median(xs)) if xs else None
    out = []
    for t, rs in per.items():
        hits = [r for r in rs if P_SINGLE[r] < SETTINGS["binary_fit_p_max"]]
        out.append([t, len(rs), len(hits), fisher([P_SINGLE[r] for r in rs]), min(P_SINGLE[r] for r in rs),
                    med([SEP[r] for r in hits]), med([SEP[r] * SCALE for r in hits]),
                    med([DMAG[r] for r in hits]), med([abs(PA_MOTION[r]) for r in hits])])
    out.sort(key=lambda r: (r[3], -r[2], r[0]))
    return [tuple(r) + (k + 1,) for k, r in enumerate(out)]


def binary_fit_gallery():
    """Per target its hit of smallest p_single that has stamps; targets by that p, first 12."""
    best = {}
    for r in ROWS:
        p = P_SINGLE[r]
        if p is None or BFLAG[r] != "ok" or p >= SETTINGS["binary_fit_p_max"] or r not in STAMPED:
            continue
        key = (p, -DCHI2[r], f"i{r}")
        if TARGET[r] not in best or key < best[TARGET[r]][0]:
            best[TARGET[r]] = (key, r)
    ranked = sorted(best.values())[:12]
    lst = lambda xs: "[" + ", ".join(repr(float(x)) for x in xs) + "]"
    return [(k + 1, TARGET[r], f"i{r}", P_SINGLE[r], DCHI2[r], SEP[r], DMAG[r])
            + stamp(r)[:3] + tuple(lst(x) for x in stamp(r)[3:]) for k, (_, r) in enumerate(ranked)]


def binned(measured, tech, w, x_of):
    """One technique's measurements by bin: lower edge → [(row, anomalous)]; x_of(row) gives
    the binned value, None to leave the row out."""
    bins = {}
    for te, r, an in measured:
        x = x_of(r) if te == tech else None
        if x is not None:
            bins.setdefault(math.floor(x / w) * w, []).append((r, an))
    return bins


def main():
    if sys.argv[1:] == ["fixture"]:
        print(sql_fixture(), end="")
        return
    chi = np.array([c for c, f in zip(CHI, CFLAG) if c is not None and f == "ok"])
    S = SETTINGS
    levels = (S["chi2_quantile_lo"], S["chi2_quantile_mid"], S["chi2_quantile_hi"])
    q90, q95, q99 = (float(np.quantile(chi, q)) for q in levels)
    show("crosstrack_thresholds", [(len(chi), levels[0], q90, levels[1], q95, levels[2], q99)])
    status = {"ok": 12}
    for _, _, s in EXTRA:
        status[s] = status.get(s, 0) + 1
    total = sum(status.values())
    show("image_status", sorted(((s, n, n / total) for s, n in status.items()), key=lambda t: (-t[1], t[0])))
    show("star_ellipticity_fractions", [(S["star_e_loose"], 12, sum(LOOSE), 12 - sum(LOOSE), 1 - sum(LOOSE) / 12),
                                        (S["star_e_strict"], 12, sum(STRICT), 12 - sum(STRICT), 1 - sum(STRICT) / 12)])
    rows = []
    for filt, sel in ((S["star_e_strict"], STRICT), (S["star_e_loose"], LOOSE)):
        for f in (S["bin_fraction_strict"], S["bin_fraction_loose"]):
            per = {}
            for r in ROWS:
                if sel[r]:
                    n, h = per.get(TARGET[r], (0, 0))
                    per[TARGET[r]] = (n + 1, h + (BIN[r] is not None and BIN[r] < f * 100))
            ranked = sorted(per.items(), key=lambda kv: (-kv[1][1], -kv[1][1] / kv[1][0], kv[0]))
            rows += [(filt, f, t, n, h, h / n, k + 1) for k, (t, (n, h)) in enumerate(ranked)]
    show("major_axis_candidates", rows)
    rows = []
    for band, lo in (((levels[0], levels[2]), q90), ((levels[1], levels[2]), q95)):
        per = {}
        for r in ROWS:
            c = CHI[r]
            if c is None or CFLAG[r] != "ok":
                continue
            n, h, a = per.get(TARGET[r], (0, 0, 0))
            per[TARGET[r]] = (n + 1, h + (lo <= c < q99), a + (c >= q99))
        ranked = sorted(per.items(), key=lambda kv: (-kv[1][1], -kv[1][1] / kv[1][0], kv[0]))
        rows += [band + (t, n, h, a, h / n, k + 1) for k, (t, (n, h, a)) in enumerate(ranked)]
    show("crosstrack_candidates", rows)
    show("binary_fit_candidates", binary_fit_candidates())
    show("binary_fit_gallery", binary_fit_gallery())

    def ma_anom(r):
        return BIN[r] < S["bin_fraction_loose"] * 100
    ma_rows = [r for r in ROWS if LOOSE[r] and BIN[r] is not None]
    ct_rows = [r for r in ROWS if CHI[r] is not None and CFLAG[r] == "ok"]
    ct_anom = lambda r: q90 <= CHI[r] < q99
    pairs = {}
    for r in ma_rows:
        if r in ct_rows:
            key = (ma_anom(r), ct_anom(r))
            pairs[key] = pairs.get(key, 0) + 1
    n = sum(pairs.values())
    show("technique_agreement", [(a, b, k, k / n) for (a, b), k in sorted(pairs.items())])
    ma = {}
    for r in ma_rows:
        nn, h = ma.get(TARGET[r], (0, 0))
        ma[TARGET[r]] = (nn + 1, h + ma_anom(r))
    ct = {}
    for r in ct_rows:
        nn, h = ct.get(TARGET[r], (0, 0))
        ct[TARGET[r]] = (nn + 1, h + ct_anom(r))
    bf_rows_ct = [r for r in ROWS if P_SINGLE[r] is not None and BFLAG[r] == "ok"]
    bf = {}
    for r in bf_rows_ct:
        nn, h = bf.get(TARGET[r], (0, 0))
        bf[TARGET[r]] = (nn + 1, h + (P_SINGLE[r] < S["binary_fit_p_max"]))
    rate_of = lambda d: sum(h for _, h in d.values()) / sum(nn for nn, _ in d.values())
    p_ma, p_ct, p_bf = rate_of(ma), rate_of(ct), rate_of(bf)
    z = lambda h, nn, p: (h - nn * p) / math.sqrt(nn * p * (1 - p)) if 0 < p < 1 else None
    out = []
    for t in sorted(set(ma) | set(ct) | set(bf)):
        zs = [z(d[t][1], d[t][0], p) if t in d else None for d, p in ((ma, p_ma), (ct, p_ct), (bf, p_bf))]
        present = [v for v in zs if v is not None]
        comb = sum(present) / math.sqrt(len(present)) if present else None
        hits = [d.get(t, (0, 0))[1] for d in (ma, ct, bf)]
        out.append([t, ma.get(t, (0, 0))[0], hits[0], ct.get(t, (0, 0))[0], hits[1], bf.get(t, (0, 0))[0], hits[2],
                    *zs, comb, hits[0] > 0 and hits[1] > 0, sum(h > 0 for h in hits)])
    out.sort(key=lambda r: (-r[10], r[0]))
    show("cross_technique", [tuple(r) + (k + 1,) for k, r in enumerate(out)])

    measured = [("major_axis", r, ma_anom(r)) for r in ma_rows] + [("crosstrack", r, ct_anom(r)) for r in ct_rows]
    # selection effects
    widths = {"seeing_px": 0.5, "vmag": 0.25, "trail_px": 0.25, "trail_angle_deg": 15.0}
    val = {"seeing_px": FWHM, "vmag": VMAG, "trail_px": TRAIL, "trail_angle_deg": [math.degrees(a) for a in ANGLE]}
    rows = []
    for var in sorted(widths):
        for tech in sorted({"major_axis", "crosstrack"}):
            w = widths[var]
            bins = {b: (len(items), sum(an for _, an in items))
                    for b, items in binned(measured, tech, w, lambda r: val[var][r]).items()}
            tot_all = sum(a for a, _ in bins.values())
            tot_an = sum(b for _, b in bins.values())
            for b in sorted(bins):
                nall, nan_ = bins[b]
                fa = nall / tot_all
                fan = nan_ / tot_an if tot_an else None
                rows.append((var, tech, b, b + w, nall, nan_, fa, fan, None if fan is None else fan / fa))
    show("selection_effects", rows)
    truth_bin = lambda r: TARGET[r] in BINARY
    bf_rows = [r for r in ROWS if P_SINGLE[r] is not None and BFLAG[r] == "ok"]
    measured_iii = measured + [("binary_fit", r, P_SINGLE[r] < S["binary_fit_p_max"]) for r in bf_rows]
    rows = []
    for tech in sorted({"major_axis", "crosstrack", "binary_fit"}):
        samples = {"all binaries": [], "sep >= 2 px, contrast <= 1 mag": [], "singles": []}
        for te, r, an in measured_iii:
            if te != tech:
                continue
            if truth_bin(r):
                samples["all binaries"].append(an)
                s, c = BINARY[TARGET[r]]
                if s >= 2 and c <= 1:
                    samples["sep >= 2 px, contrast <= 1 mag"].append(an)
            else:
                samples["singles"].append(an)
        for s in sorted(samples):
            v = samples[s]
            if v:
                p = sum(v) / len(v)
                rows.append((tech, s, len(v), sum(v), p, math.sqrt(p * (1 - p) / len(v))))
    show("injection_recovery", rows)
    # ROC: points from sorting, area from the Mann–Whitney rank formula (independent of the
    # SQL's trapezoid sum).
    scores = {"major_axis": [(-BIN[r] / 100, truth_bin(r)) for r in ma_rows],
              "crosstrack": [(CHI[r], truth_bin(r)) for r in ct_rows],
              "binary_fit": [(-P_SINGLE[r], truth_bin(r)) for r in bf_rows]}
    rows = []
    for tech in sorted(scores):
        sc = scores[tech]
        npos, nneg = sum(p for _, p in sc), sum(not p for _, p in sc)
        if not npos or not nneg:
            continue
        pos = [v for v, p in sc if p]
        neg = [v for v, p in sc if not p]
        auc = sum((a > b) + 0.5 * (a == b) for a in pos for b in neg) / (npos * nneg)
        for v in sorted({v for v, _ in sc}, reverse=True):
            tp = sum(1 for x, p in sc if p and x >= v)
            fp = sum(1 for x, p in sc if not p and x >= v)
            rows.append((tech, v, npos, nneg, tp / npos, fp / nneg, auc))
    show("roc_curves", rows)
    widths = {"separation_px": 0.5, "contrast_mag": 0.5, "seeing_px": 0.5, "vmag": 0.25, "trail_px": 0.25}
    rows = []
    for var in sorted(widths):
        for tech in sorted({"major_axis", "crosstrack", "binary_fit"}):
            w = widths[var]
            def x_of(r):
                if var == "separation_px":
                    return BINARY[TARGET[r]][0] if truth_bin(r) else None
                if var == "contrast_mag":
                    return BINARY[TARGET[r]][1] if truth_bin(r) else None
                return {"seeing_px": FWHM, "vmag": VMAG, "trail_px": TRAIL}[var][r]
            bins = {}
            for b, items in binned(measured_iii, tech, w, x_of).items():
                binaries = [an for r, an in items if truth_bin(r)]
                singles = [an for r, an in items if not truth_bin(r)]
                bins[b] = (len(binaries), sum(binaries), len(singles), sum(singles))
            for b in sorted(bins):
                nb, kb, ns, ks = bins[b]
                c = kb / nb if nb else None
                f = ks / ns if ns else None
                rows.append((var, tech, b, b + w, nb, c, None if c is None else math.sqrt(c * (1 - c) / nb),
                             ns, f, None if f is None else math.sqrt(f * (1 - f) / ns)))
    show("injection_recovery_binned", rows)
    # target_epochs: every image (rejected ones too), each technique's columns where its
    # measurement enters the catalog.
    status_of = {r: "ok" for r in ROWS} | {r: st for r, _, st in EXTRA}
    target_of = {r: TARGET[r] for r in ROWS} | {r: t for r, t, _ in EXTRA}
    rows = []
    for r in sorted(status_of, key=lambda r: (target_of[r], r)):
        ok = r in ROWS
        ima = ok and r in ma_rows
        ict = ok and r in ct_rows
        ibf = ok and r in bf_rows
        rows.append((target_of[r], f"i{r}", r, status_of[r],
                     FWHM[r] if ok else None, VMAG[r] if ok else None, TRAIL[r] if ok else None,
                     LOOSE[r] if ok else None,
                     BIN[r] / 100 if ima else None, ma_anom(r) if ima else None,
                     CHI[r] if ict else None, ct_anom(r) if ict else None,
                     P_SINGLE[r] if ibf else None, DCHI2[r] if ibf else None,
                     SEP[r] if ibf else None, DMAG[r] if ibf else None,
                     P_SINGLE[r] < S["binary_fit_p_max"] if ibf else None))
    show("target_epochs", rows)
    # the shared views of sql/_definitions.sql
    show("_definitions: settings", [tuple(S.values())])
    show("_definitions: crosstrack_bands", [(len(chi), levels[0], levels[1], levels[2], q90, q95, q99)])
    show("_definitions: anomalies (ordered by technique)", sorted([
        ("major_axis", len(ma_rows), sum(ma_anom(r) for r in ma_rows)),
        ("crosstrack", len(ct_rows), sum(ct_anom(r) for r in ct_rows)),
        ("binary_fit", len(bf_rows), sum(P_SINGLE[r] < S["binary_fit_p_max"] for r in bf_rows)),
    ]))
    noisy = np.array([c for c, f in zip(CHI2_NOISE, CFLAG) if c is not None and f == "ok"])
    show("_definitions: crosstrack_bands on the noise-aware χ²", [
        (len(noisy), levels[0], levels[1], levels[2]) + tuple(float(np.quantile(noisy, q)) for q in levels)])
    med = float(np.quantile(chi, 0.5))
    show("_definitions: crosstrack_bands at levels 0.5, 0.73, 0.83", [
        (len(chi), 0.5, 0.73, 0.83, med, float(np.quantile(chi, 0.73)), float(np.quantile(chi, 0.83)))])


if __name__ == "__main__":
    main()
