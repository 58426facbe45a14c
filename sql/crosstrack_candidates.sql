-- crosstrack_candidates: technique (ii) hits and hit ratio per target in the 90–99 % and 95–99 % χ² bands, with images above 99 % counted apart as likely artefacts (paper table 4)
--
-- Inputs:  crosstrack (chi2), thresholds as in crosstrack_thresholds.sql (exact quantiles
--          over all measured images).
-- Output:  one row per (band, target): band ('90-99' | '95-99'), target_id, n_images (with a
--          χ²), hits (images with q_low ≤ χ² < q99), above_99 (χ² ≥ q99), hit_ratio
--          (hits / n_images), rank within the band (most hits, then ratio, then target_id).
WITH q AS (
    SELECT
        quantile_cont(chi2, 0.90) AS q90,
        quantile_cont(chi2, 0.95) AS q95,
        quantile_cont(chi2, 0.99) AS q99
    FROM crosstrack
    WHERE chi2 IS NOT NULL AND flag = 'ok'
),
c AS (
    SELECT target_id, chi2 FROM crosstrack WHERE chi2 IS NOT NULL AND flag = 'ok'
),
bands AS (
    SELECT '90-99' AS band, q90 AS lo, q99 AS hi FROM q
    UNION ALL
    SELECT '95-99' AS band, q95 AS lo, q99 AS hi FROM q
),
counted AS (
    SELECT
        b.band,
        c.target_id,
        count(*) AS n_images,
        sum(CASE WHEN c.chi2 >= b.lo AND c.chi2 < b.hi THEN 1 ELSE 0 END) AS hits,
        sum(CASE WHEN c.chi2 >= b.hi THEN 1 ELSE 0 END) AS above_99
    FROM c CROSS JOIN bands b
    GROUP BY b.band, c.target_id
)
SELECT
    band,
    target_id,
    n_images,
    hits,
    above_99,
    CAST(hits AS DOUBLE) / n_images AS hit_ratio,
    row_number() OVER (
        PARTITION BY band ORDER BY hits DESC, CAST(hits AS DOUBLE) / n_images DESC, target_id
    ) AS rank
FROM counted
ORDER BY band, rank;
