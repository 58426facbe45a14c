-- major_axis_candidates: technique (i) hits and hit ratio per target under the strict and loose field-star filters × the loose and strict bin thresholds (default 0.01/0.02 and 10 %/1 %; paper table 3)
--
-- Inputs:  major_axis (bin_count, mean_bin_count of each accepted image's baseline cell),
--          images (pass_e_strict, pass_e_loose), settings (sql/_definitions.sql).
-- Rule:    a measurement is a hit when its cell holds fewer than bin_fraction × the mean count
--          of the baseline's non-empty cells (paper §6); images outside the baseline or without
--          one count as measured, not as hits.
-- Output:  one row per (star_filter, bin_fraction, target): star_filter (the filter's
--          ellipticity limit: settings.star_e_strict or star_e_loose), bin_fraction
--          (settings.bin_fraction_loose or _strict), target_id, n_images, hits, hit_ratio
--          (hits / n_images), rank (1 = most hits, ties by higher ratio then target_id)
--          within its column.
WITH m AS (
    SELECT a.target_id, a.bin_count, a.mean_bin_count, i.pass_e_strict, i.pass_e_loose
    FROM major_axis a JOIN images i ON a.row = i.row
    WHERE i.status = 'ok'
),
filtered AS (
    SELECT s.star_e_strict AS star_filter, m.target_id, m.bin_count, m.mean_bin_count
    FROM settings s CROSS JOIN m WHERE m.pass_e_strict
    UNION ALL
    SELECT s.star_e_loose AS star_filter, m.target_id, m.bin_count, m.mean_bin_count
    FROM settings s CROSS JOIN m WHERE m.pass_e_loose
),
thresholds AS (
    SELECT bin_fraction_strict AS bin_fraction FROM settings
    UNION ALL SELECT bin_fraction_loose AS bin_fraction FROM settings
),
counted AS (
    SELECT
        f.star_filter,
        t.bin_fraction,
        f.target_id,
        count(*) AS n_images,
        sum(CASE WHEN f.bin_count < t.bin_fraction * f.mean_bin_count THEN 1 ELSE 0 END) AS hits
    FROM thresholds t CROSS JOIN filtered f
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
