-- cross_technique: targets ranked by both techniques together, with each technique's hits and the agreement between them
--
-- Inputs:  major_axis and images (10 % hits under the 0.02 field-star filter), crosstrack
--          (hits in the 90–99 % χ² band), as in major_axis_candidates.sql and
--          crosstrack_candidates.sql.
-- Combination rule: each technique's hit ratio is turned into a one-sided binomial score
--          against its own overall hit rate p (the fraction of all measurements that are hits):
--          z = (hits − n·p) / √(n·p·(1 − p)); the combined score is (z_i + z_ii)/√2 (Stouffer),
--          a target measured by one technique only keeping that z. Ranked by the combined score.
-- Output:  one row per target: target_id, n_major_axis, hits_major_axis, n_crosstrack,
--          hits_crosstrack, z_major_axis, z_crosstrack, combined_z, in_both (hits in both
--          techniques), rank.
WITH q AS (
    SELECT
        quantile_cont(chi2, 0.90) AS q90,
        quantile_cont(chi2, 0.99) AS q99
    FROM crosstrack
    WHERE chi2 IS NOT NULL AND flag = 'ok'
),
-- Each technique's overall hit rate is a window over its per-target rows, so each join and
-- scan runs once (scalar subqueries over the CTEs would evaluate them again).
ma AS (
    SELECT target_id, n, hits,
           CAST(sum(hits) OVER () AS DOUBLE) / sum(n) OVER () AS p
    FROM (
        SELECT a.target_id, count(*) AS n,
               sum(CASE WHEN a.bin_count < 0.10 * a.mean_bin_count THEN 1 ELSE 0 END) AS hits
        FROM major_axis a JOIN images i ON a.row = i.row
        WHERE i.status = 'ok' AND i.pass_e_loose AND a.bin_count IS NOT NULL
        GROUP BY a.target_id
    ) per_target
),
ct AS (
    SELECT target_id, n, hits,
           CAST(sum(hits) OVER () AS DOUBLE) / sum(n) OVER () AS p
    FROM (
        SELECT c.target_id, count(*) AS n,
               sum(CASE WHEN c.chi2 >= q.q90 AND c.chi2 < q.q99 THEN 1 ELSE 0 END) AS hits
        FROM crosstrack c CROSS JOIN q
        WHERE c.chi2 IS NOT NULL AND c.flag = 'ok'
        GROUP BY c.target_id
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
