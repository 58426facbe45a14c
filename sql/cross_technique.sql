-- cross_technique: targets ranked by all three techniques together, with each technique's hits and the agreement between them
--
-- Inputs:  major_axis_anomalies (hits at the loose bin fraction under the loose field-star
--          filter), crosstrack_anomalies (χ² in the wide band) and binary_fit_anomalies
--          (calibrated p_single below binary_fit_p_max), sql/_definitions.sql.
-- Combination rule: each technique's hit ratio is turned into a one-sided binomial score
--          against its own overall hit rate p (the fraction of all its measurements that are
--          hits): z = (hits − n·p) / √(n·p·(1 − p)); the combined score is Stouffer's
--          Σz/√k over the k techniques that measured the target (a technique whose p is 0 or
--          1 gives no z). Ranked by the combined score.
-- Output:  one row per target: target_id, n_major_axis, hits_major_axis, n_crosstrack,
--          hits_crosstrack, n_binary_fit, hits_binary_fit, z_major_axis, z_crosstrack,
--          z_binary_fit, combined_z, in_both (hits in both paper techniques), n_hit
--          (techniques with at least one hit, 0–3), rank.
-- One pass: the three anomaly views stacked, grouped per (technique, target), each
-- technique's overall hit rate a window over its rows, then pivoted to one row per target.
WITH measured AS (
    SELECT 'major_axis' AS technique, target_id, anomalous FROM major_axis_anomalies
    UNION ALL
    SELECT 'crosstrack' AS technique, target_id, anomalous FROM crosstrack_anomalies
    UNION ALL
    SELECT 'binary_fit' AS technique, target_id, anomalous FROM binary_fit_anomalies
),
per_target AS (
    SELECT technique, target_id, count(*) AS n,
           sum(CASE WHEN anomalous THEN 1 ELSE 0 END) AS hits
    FROM measured
    GROUP BY technique, target_id
),
rated AS (
    SELECT technique, target_id, n, hits,
           CAST(sum(hits) OVER (PARTITION BY technique) AS DOUBLE)
               / sum(n) OVER (PARTITION BY technique) AS p
    FROM per_target
),
scored AS (
    SELECT technique, target_id, n, hits,
           (hits - n * p) / nullif(sqrt(n * p * (1 - p)), 0) AS z
    FROM rated
),
pivoted AS (
    SELECT target_id,
        coalesce(max(CASE WHEN technique = 'major_axis' THEN n END), 0) AS n_major_axis,
        coalesce(max(CASE WHEN technique = 'major_axis' THEN hits END), 0) AS hits_major_axis,
        coalesce(max(CASE WHEN technique = 'crosstrack' THEN n END), 0) AS n_crosstrack,
        coalesce(max(CASE WHEN technique = 'crosstrack' THEN hits END), 0) AS hits_crosstrack,
        coalesce(max(CASE WHEN technique = 'binary_fit' THEN n END), 0) AS n_binary_fit,
        coalesce(max(CASE WHEN technique = 'binary_fit' THEN hits END), 0) AS hits_binary_fit,
        max(CASE WHEN technique = 'major_axis' THEN z END) AS z_major_axis,
        max(CASE WHEN technique = 'crosstrack' THEN z END) AS z_crosstrack,
        max(CASE WHEN technique = 'binary_fit' THEN z END) AS z_binary_fit,
        sum(z) / nullif(sqrt(CAST(count(z) AS DOUBLE)), 0) AS combined_z
    FROM scored
    GROUP BY target_id
)
SELECT target_id, n_major_axis, hits_major_axis, n_crosstrack, hits_crosstrack,
       n_binary_fit, hits_binary_fit, z_major_axis, z_crosstrack, z_binary_fit, combined_z,
       hits_major_axis > 0 AND hits_crosstrack > 0 AS in_both,
       (CASE WHEN hits_major_axis > 0 THEN 1 ELSE 0 END)
           + (CASE WHEN hits_crosstrack > 0 THEN 1 ELSE 0 END)
           + (CASE WHEN hits_binary_fit > 0 THEN 1 ELSE 0 END) AS n_hit,
       row_number() OVER (ORDER BY combined_z DESC NULLS LAST, target_id) AS rank
FROM pivoted
ORDER BY rank;
