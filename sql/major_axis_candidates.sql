-- major_axis_candidates: technique (i) hits and hit ratio per target under the 0.01 and 0.02 field-star filters × 1 % and 10 % bin thresholds (paper table 3)
--
-- Inputs:  major_axis (bin_count, mean_bin_count of each accepted image's baseline cell),
--          images (pass_e_strict, pass_e_loose).
-- Rule:    a measurement is a hit when its cell holds fewer than bin_fraction × the mean count
--          of the baseline's non-empty cells (paper §6); images outside the baseline or without
--          one count as measured, not as hits.
-- Output:  one row per (star_filter, bin_fraction, target): star_filter ('0.01' | '0.02'),
--          bin_fraction (0.01 | 0.10), target_id, n_images, hits, hit_ratio (hits / n_images),
--          rank (1 = most hits, ties by higher ratio then target_id) within its column.
WITH m AS (
    SELECT a.target_id, a.bin_count, a.mean_bin_count, i.pass_e_strict, i.pass_e_loose
    FROM major_axis a JOIN images i ON a.row = i.row
    WHERE i.status = 'ok'
),
filtered AS (
    SELECT '0.01' AS star_filter, target_id, bin_count, mean_bin_count FROM m WHERE pass_e_strict
    UNION ALL
    SELECT '0.02' AS star_filter, target_id, bin_count, mean_bin_count FROM m WHERE pass_e_loose
),
thresholds AS (
    SELECT 0.01 AS bin_fraction UNION ALL SELECT 0.10 AS bin_fraction
),
counted AS (
    SELECT
        f.star_filter,
        t.bin_fraction,
        f.target_id,
        count(*) AS n_images,
        sum(CASE WHEN f.bin_count < t.bin_fraction * f.mean_bin_count THEN 1 ELSE 0 END) AS hits
    FROM filtered f CROSS JOIN thresholds t
    GROUP BY f.star_filter, t.bin_fraction, f.target_id
)
SELECT
    star_filter,
    bin_fraction,
    target_id,
    n_images,
    hits,
    CAST(hits AS DOUBLE) / n_images AS hit_ratio,
    row_number() OVER (
        PARTITION BY star_filter, bin_fraction
        ORDER BY hits DESC, CAST(hits AS DOUBLE) / n_images DESC, target_id
    ) AS rank
FROM counted
ORDER BY star_filter, bin_fraction, rank;
