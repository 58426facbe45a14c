-- technique_agreement: how often the two techniques flag the same image, on images both measured (2×2 table with the agreement rate)
--
-- Inputs:  major_axis_anomalies and crosstrack_anomalies (sql/_definitions.sql), as in
--          cross_technique.sql.
-- Output:  one row per (major_axis_anomalous, crosstrack_anomalous) combination that occurs:
--          the two flags, n_images, fraction (0–1 of the images both techniques measured).
WITH paired AS (
    SELECT a.anomalous AS major_axis_anomalous, c.anomalous AS crosstrack_anomalous
    FROM major_axis_anomalies a JOIN crosstrack_anomalies c ON c.row = a.row
)
-- The denominator is a window over the groups, so the three-way join runs once (a scalar
-- subquery over `paired` would evaluate it again).
SELECT major_axis_anomalous, crosstrack_anomalous, count(*) AS n_images,
       CAST(count(*) AS DOUBLE) / sum(count(*)) OVER () AS fraction
FROM paired
GROUP BY major_axis_anomalous, crosstrack_anomalous
ORDER BY major_axis_anomalous, crosstrack_anomalous;
