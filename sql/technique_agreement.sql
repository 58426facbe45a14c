-- technique_agreement: how often the two techniques flag the same image, on images both measured (2×2 table with the agreement rate)
--
-- Inputs:  as cross_technique.sql (10 % major-axis hits under the 0.02 filter; χ² in the
--          90–99 % band).
-- Output:  one row per (major_axis_anomalous, crosstrack_anomalous) combination that occurs:
--          the two flags, n_images, fraction (0–1 of the images both techniques measured).
WITH q AS (
    SELECT
        quantile_cont(chi2, 0.90) AS q90,
        quantile_cont(chi2, 0.99) AS q99
    FROM crosstrack
    WHERE chi2 IS NOT NULL AND flag = 'ok'
),
paired AS (
    SELECT
        a.bin_count < 0.10 * a.mean_bin_count AS major_axis_anomalous,
        c.chi2 >= q.q90 AND c.chi2 < q.q99 AS crosstrack_anomalous
    FROM major_axis a
    JOIN images i ON a.row = i.row
    JOIN crosstrack c ON c.row = a.row
    CROSS JOIN q
    WHERE i.status = 'ok' AND i.pass_e_loose AND a.bin_count IS NOT NULL
      AND c.chi2 IS NOT NULL AND c.flag = 'ok'
)
-- The denominator is a window over the groups, so the three-way join runs once (a scalar
-- subquery over `paired` would evaluate it again).
SELECT major_axis_anomalous, crosstrack_anomalous, count(*) AS n_images,
       CAST(count(*) AS DOUBLE) / sum(count(*)) OVER () AS fraction
FROM paired
GROUP BY major_axis_anomalous, crosstrack_anomalous
ORDER BY major_axis_anomalous, crosstrack_anomalous;
