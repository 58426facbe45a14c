-- crosstrack_candidates: technique (ii) hits and hit ratio per target in the wide (default 90–99 %) and narrow (95–99 %) χ² bands, with images above the upper edge counted apart as likely artefacts (paper table 4)
--
-- Inputs:  crosstrack_measured (the catalog's χ², paper or noise-aware as settings say) and
--          crosstrack_bands (exact quantiles over those images at the levels of settings),
--          both of sql/_definitions.sql.
-- Output:  one row per (band, target): level_lo (the band's lower quantile level: lo for the
--          wide band, mid for the narrow one), level_hi (its upper level), target_id,
--          n_images (with a χ²), hits (q(level_lo) ≤ χ² < q(level_hi)), above_hi
--          (χ² ≥ q(level_hi)), hit_ratio (hits / n_images), rank within the band (most
--          hits, then ratio, then target_id).
WITH c AS (
    SELECT target_id, chi2 FROM crosstrack_measured
),
bands AS (
    SELECT level_lo, level_hi, q_lo AS lo, q_hi AS hi FROM crosstrack_bands
    UNION ALL
    SELECT level_mid AS level_lo, level_hi, q_mid AS lo, q_hi AS hi FROM crosstrack_bands
),
counted AS (
    SELECT
        b.level_lo,
        b.level_hi,
        c.target_id,
        count(*) AS n_images,
        sum(CASE WHEN c.chi2 >= b.lo AND c.chi2 < b.hi THEN 1 ELSE 0 END) AS hits,
        sum(CASE WHEN c.chi2 >= b.hi THEN 1 ELSE 0 END) AS above_hi
    FROM bands b CROSS JOIN c
    GROUP BY b.level_lo, b.level_hi, c.target_id
)
SELECT
    level_lo,
    level_hi,
    target_id,
    n_images,
    hits,
    above_hi,
    CAST(hits AS DOUBLE) / n_images AS hit_ratio,
    row_number() OVER (
        PARTITION BY level_lo ORDER BY hits DESC, CAST(hits AS DOUBLE) / n_images DESC, target_id
    ) AS rank
FROM counted
ORDER BY level_lo, rank;
