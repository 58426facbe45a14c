-- cross_technique: targets ranked by both techniques together, with each technique's hits and the agreement between them
--
-- Inputs:  major_axis_anomalies (hits at the loose bin fraction under the loose field-star
--          filter) and crosstrack_anomalies (χ² in the wide band), sql/_definitions.sql.
-- Combination rule: each technique's hit ratio is turned into a one-sided binomial score
--          against its own overall hit rate p (the fraction of all measurements that are hits):
--          z = (hits − n·p) / √(n·p·(1 − p)); the combined score is (z_i + z_ii)/√2 (Stouffer),
--          a target measured by one technique only keeping that z. Ranked by the combined score.
-- Output:  one row per target: target_id, n_major_axis, hits_major_axis, n_crosstrack,
--          hits_crosstrack, z_major_axis, z_crosstrack, combined_z, in_both (hits in both
--          techniques), rank.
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
scored AS (
    SELECT
        coalesce(ma.target_id, ct.target_id) AS target_id,
        coalesce(ma.n, 0) AS n_major_axis,
        coalesce(ma.hits, 0) AS hits_major_axis,
        coalesce(ct.n, 0) AS n_crosstrack,
        coalesce(ct.hits, 0) AS hits_crosstrack,
        (ma.hits - ma.n * ma.p) / nullif(sqrt(ma.n * ma.p * (1 - ma.p)), 0) AS z_major_axis,
        (ct.hits - ct.n * ct.p) / nullif(sqrt(ct.n * ct.p * (1 - ct.p)), 0) AS z_crosstrack
    FROM ma FULL OUTER JOIN ct ON ma.target_id = ct.target_id
),
combined AS (
    SELECT *,
        CASE
            WHEN z_major_axis IS NOT NULL AND z_crosstrack IS NOT NULL
                THEN (z_major_axis + z_crosstrack) / sqrt(2.0)
            ELSE coalesce(z_major_axis, z_crosstrack)
        END AS combined_z,
        hits_major_axis > 0 AND hits_crosstrack > 0 AS in_both
    FROM scored
)
SELECT target_id, n_major_axis, hits_major_axis, n_crosstrack, hits_crosstrack,
       z_major_axis, z_crosstrack, combined_z, in_both,
       row_number() OVER (ORDER BY combined_z DESC NULLS LAST, target_id) AS rank
FROM combined
ORDER BY rank;
