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
-- Each technique's overall hit rate is a window over its per-target rows, so each join and
-- scan runs once (scalar subqueries over the CTEs would evaluate them again).
WITH ma AS (
    SELECT target_id, n, hits,
           CAST(sum(hits) OVER () AS DOUBLE) / sum(n) OVER () AS p
    FROM (
        SELECT target_id, count(*) AS n,
               sum(CASE WHEN anomalous THEN 1 ELSE 0 END) AS hits
        FROM major_axis_anomalies
        GROUP BY target_id
    ) per_target
),
ct AS (
    SELECT target_id, n, hits,
           CAST(sum(hits) OVER () AS DOUBLE) / sum(n) OVER () AS p
    FROM (
        SELECT target_id, count(*) AS n,
               sum(CASE WHEN anomalous THEN 1 ELSE 0 END) AS hits
        FROM crosstrack_anomalies
        GROUP BY target_id
    ) per_target
),
bf AS (
    SELECT target_id, n, hits,
           CAST(sum(hits) OVER () AS DOUBLE) / sum(n) OVER () AS p
    FROM (
        SELECT target_id, count(*) AS n,
               sum(CASE WHEN anomalous THEN 1 ELSE 0 END) AS hits
        FROM binary_fit_anomalies
        GROUP BY target_id
    ) per_target
),
paired AS (
    SELECT coalesce(ma.target_id, ct.target_id) AS target_id,
           ma.n AS ma_n, ma.hits AS ma_hits, ma.p AS ma_p,
           ct.n AS ct_n, ct.hits AS ct_hits, ct.p AS ct_p
    FROM ma FULL OUTER JOIN ct ON ma.target_id = ct.target_id
),
scored AS (
    SELECT
        coalesce(x.target_id, bf.target_id) AS target_id,
        coalesce(x.ma_n, 0) AS n_major_axis,
        coalesce(x.ma_hits, 0) AS hits_major_axis,
        coalesce(x.ct_n, 0) AS n_crosstrack,
        coalesce(x.ct_hits, 0) AS hits_crosstrack,
        coalesce(bf.n, 0) AS n_binary_fit,
        coalesce(bf.hits, 0) AS hits_binary_fit,
        (x.ma_hits - x.ma_n * x.ma_p) / nullif(sqrt(x.ma_n * x.ma_p * (1 - x.ma_p)), 0) AS z_major_axis,
        (x.ct_hits - x.ct_n * x.ct_p) / nullif(sqrt(x.ct_n * x.ct_p * (1 - x.ct_p)), 0) AS z_crosstrack,
        (bf.hits - bf.n * bf.p) / nullif(sqrt(bf.n * bf.p * (1 - bf.p)), 0) AS z_binary_fit
    FROM paired x FULL OUTER JOIN bf ON x.target_id = bf.target_id
),
combined AS (
    SELECT *,
        (coalesce(z_major_axis, 0) + coalesce(z_crosstrack, 0) + coalesce(z_binary_fit, 0))
            / nullif(sqrt(CAST(
                (CASE WHEN z_major_axis IS NULL THEN 0 ELSE 1 END)
                + (CASE WHEN z_crosstrack IS NULL THEN 0 ELSE 1 END)
                + (CASE WHEN z_binary_fit IS NULL THEN 0 ELSE 1 END) AS DOUBLE)), 0) AS combined_z,
        hits_major_axis > 0 AND hits_crosstrack > 0 AS in_both,
        (CASE WHEN hits_major_axis > 0 THEN 1 ELSE 0 END)
            + (CASE WHEN hits_crosstrack > 0 THEN 1 ELSE 0 END)
            + (CASE WHEN hits_binary_fit > 0 THEN 1 ELSE 0 END) AS n_hit
    FROM scored
)
SELECT target_id, n_major_axis, hits_major_axis, n_crosstrack, hits_crosstrack,
       n_binary_fit, hits_binary_fit, z_major_axis, z_crosstrack, z_binary_fit, combined_z,
       in_both, n_hit,
       row_number() OVER (ORDER BY combined_z DESC NULLS LAST, target_id) AS rank
FROM combined
ORDER BY rank;
