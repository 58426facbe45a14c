-- _definitions: the rules every catalog question shares, defined once as views over the
-- measurement tables and the thresholds of the run that made them (`runs`). binast's session
-- creates them when it opens a data folder (a view whose tables are absent is left out);
-- DuckDB users run this file once after creating views over the tables. Changing a
-- threshold in the configuration changes every answer that depends on it.
--
-- Each statement ends with a semicolon at the end of a line (split there to run them one by one).

-- settings: one row, the thresholds the catalog applies (from the run record)
--   star_e_strict, star_e_loose: field-star ellipticity filters (images.pass_e_strict / _loose)
--   bin_fraction_loose, bin_fraction_strict: technique (i) hit when the bin count is below
--     this fraction of the baseline's mean count (the loose one is the anomaly rule)
--   chi2_quantile_lo, chi2_quantile_mid, chi2_quantile_hi: technique (ii) band edges, as
--     quantile levels of the χ² distribution over all measured images
--   chi2_statistic: technique (ii)'s χ², 'paper' (crosstrack.chi2) or 'noise_aware'
--     (crosstrack.chi2_noise, σ including the target's own noise)
--   binary_fit_p_max: technique (iii) hit when the calibrated p_single is below this
CREATE OR REPLACE VIEW settings AS
SELECT DISTINCT
    star_e_strict, star_e_loose, bin_fraction_loose, bin_fraction_strict,
    chi2_quantile_lo, chi2_quantile_mid, chi2_quantile_hi, chi2_statistic, binary_fit_p_max
FROM runs;

-- crosstrack_measured: technique (ii) images with the catalog's χ² (flag 'ok'): row,
-- target_id, chi2 (reduced; the paper's crosstrack.chi2, or crosstrack.chi2_noise when
-- chi2_statistic is 'noise_aware'). Every band and hit reads χ² from here.
-- Cross joins here and in the questions put the one-row side (settings, the bands) first:
-- DataFusion's cross join holds its left input in memory and emits one batch per left row,
-- so 400 000 measured rows on the left cost one batch each (20× slower on 510 000 images,
-- benches/reference/sql_bench.py); the planner keeps the written order when it has no
-- row counts to compare.
CREATE OR REPLACE VIEW crosstrack_measured AS
SELECT row, target_id, chi2 FROM (
    SELECT c.row, c.target_id,
           CASE WHEN s.chi2_statistic = 'noise_aware' THEN c.chi2_noise ELSE c.chi2 END AS chi2
    FROM settings s CROSS JOIN crosstrack c
    WHERE c.flag = 'ok'
) m
WHERE chi2 IS NOT NULL;

-- crosstrack_bands: one row, the χ² values at the three quantile levels over the images of
-- crosstrack_measured: n_images, the levels, and q_lo, q_mid, q_hi (reduced χ²). Exact
-- linear interpolation between order statistics (numpy's default "linear", DuckDB's
-- quantile_cont): with the values sorted x_0 ≤ … ≤ x_(n−1) and h = (n − 1)·level,
-- q = x_⌊h⌋ + (h − ⌊h⌋)·(x_⌈h⌉ − x_⌊h⌋). Written with window functions, not
-- quantile_cont, because DuckDB takes only constant quantile levels.
CREATE OR REPLACE VIEW crosstrack_bands AS
WITH measured AS (
    SELECT chi2 FROM crosstrack_measured
),
counted AS (
    SELECT count(*) AS n FROM measured
),
ranked AS (
    -- Ranks as BIGINT on both sides of every comparison: row_number() − 1 alone is a
    -- Decimal in DataFusion, and its comparisons with ⌊h⌋, ⌈h⌉ as doubles missed ranks
    -- (two of three bands NULL on 407 986 images, right on the small fixture:
    -- tests/sql/_definitions.slt holds both).
    SELECT chi2, CAST(row_number() OVER (ORDER BY chi2) AS BIGINT) - 1 AS k FROM measured
),
levels AS (
    SELECT 'lo' AS level, chi2_quantile_lo AS q FROM settings
    UNION ALL SELECT 'mid' AS level, chi2_quantile_mid AS q FROM settings
    UNION ALL SELECT 'hi' AS level, chi2_quantile_hi AS q FROM settings
),
positions AS (
    SELECT level, h, CAST(floor(h) AS BIGINT) AS k0, CAST(ceil(h) AS BIGINT) AS k1
    FROM (SELECT l.level, (c.n - 1) * l.q AS h FROM levels l CROSS JOIN counted c) p
),
ends AS (
    SELECT p.level, p.h,
           max(CASE WHEN r.k = p.k0 THEN r.chi2 END) AS x0,
           max(CASE WHEN r.k = p.k1 THEN r.chi2 END) AS x1
    FROM positions p JOIN ranked r ON r.k >= p.k0 AND r.k <= p.k1
    GROUP BY p.level, p.h
),
interpolated AS (
    SELECT level, x0 + (h - floor(h)) * (x1 - x0) AS value FROM ends
)
SELECT
    c.n AS n_images,
    s.chi2_quantile_lo AS level_lo,
    s.chi2_quantile_mid AS level_mid,
    s.chi2_quantile_hi AS level_hi,
    max(CASE WHEN v.level = 'lo' THEN v.value END) AS q_lo,
    max(CASE WHEN v.level = 'mid' THEN v.value END) AS q_mid,
    max(CASE WHEN v.level = 'hi' THEN v.value END) AS q_hi
FROM settings s
CROSS JOIN counted c
LEFT JOIN interpolated v ON true
GROUP BY c.n, s.chi2_quantile_lo, s.chi2_quantile_mid, s.chi2_quantile_hi;

-- major_axis_anomalies: technique (i) measurements that enter the joined questions (accepted
-- images passing the loose field-star filter, inside a baseline): row, target_id, bin_count,
-- mean_bin_count, anomalous (bin count below bin_fraction_loose × the baseline's mean
-- count; paper §6). The counts ride along so that questions need not join major_axis again.
CREATE OR REPLACE VIEW major_axis_anomalies AS
SELECT a.row, a.target_id, a.bin_count, a.mean_bin_count,
       a.bin_count < s.bin_fraction_loose * a.mean_bin_count AS anomalous
FROM settings s CROSS JOIN major_axis a JOIN images i ON a.row = i.row
WHERE i.status = 'ok' AND i.pass_e_loose AND a.bin_count IS NOT NULL;

-- crosstrack_anomalies: the images of crosstrack_measured: row, target_id, chi2 (the
-- catalog's), anomalous (χ² in the wide band, q_lo ≤ χ² < q_hi; paper §6).
CREATE OR REPLACE VIEW crosstrack_anomalies AS
SELECT c.row, c.target_id, c.chi2,
       c.chi2 >= b.q_lo AND c.chi2 < b.q_hi AS anomalous
FROM crosstrack_bands b CROSS JOIN crosstrack_measured c;

-- binary_fit_anomalies: technique (iii) fits that are calibrated and whose PSF model is
-- trusted (accepted images, flag 'ok', p_single not NULL; no ellipticity filter): row,
-- target_id, p_single, the fitted companion (delta_chi2, separation_px, separation_arcsec,
-- delta_mag, pa_motion_rad, as in binary_fit, so that questions need not join it again),
-- anomalous (p_single < binary_fit_p_max).
CREATE OR REPLACE VIEW binary_fit_anomalies AS
SELECT f.row, f.target_id, f.p_single, f.delta_chi2, f.separation_px, f.separation_arcsec,
       f.delta_mag, f.pa_motion_rad,
       f.p_single < s.binary_fit_p_max AS anomalous
FROM settings s CROSS JOIN binary_fit f JOIN images i ON f.row = i.row
WHERE i.status = 'ok' AND f.flag = 'ok' AND f.p_single IS NOT NULL;
