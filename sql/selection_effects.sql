-- selection_effects: distributions of anomalous vs all measurements of both techniques by seeing, V magnitude, trail length and trail angle, and their ratio (paper figs. 13–16)
--
-- Inputs:  images (fwhm_px, vmag, trail_len_px, trail_angle_rad, pass_e_loose), major_axis
--          (bin_count, mean_bin_count), crosstrack (the catalog's χ²).
-- Anomalous: major_axis_anomalies and crosstrack_anomalies (sql/_definitions.sql): technique
--          (i) a hit at the loose bin fraction among images passing the loose field-star
--          filter; technique (ii) χ² in the wide band of all measured images.
-- Output:  one row per (variable, technique, bin): variable ('seeing_px', 'vmag',
--          'trail_px', 'trail_angle_deg'), technique ('major_axis' | 'crosstrack'), bin_lo,
--          bin_hi (bins of 0.5 px, 0.25 mag, 0.25 px and 15°), n_all, n_anomalous,
--          frac_all and frac_anomalous (each histogram normalised to 1 within its variable and
--          technique), ratio = frac_anomalous / frac_all (> 1: anomalies over-represented).
WITH measured AS (
    SELECT 'major_axis' AS technique, row, anomalous FROM major_axis_anomalies
    UNION ALL
    SELECT 'crosstrack' AS technique, row, anomalous FROM crosstrack_anomalies
),
valued AS (
    SELECT j.technique, j.anomalous, v.variable, v.width,
           CASE v.variable
               WHEN 'seeing_px' THEN j.fwhm_px
               WHEN 'vmag' THEN j.vmag
               WHEN 'trail_px' THEN j.trail_len_px
               ELSE degrees(j.trail_angle_rad)
           END AS x
    -- The four-row list first: it is the side a cross join holds in memory (with the
    -- measured rows there, DataFusion emits one batch per row).
    FROM (
        SELECT 'seeing_px' AS variable, 0.5 AS width
        UNION ALL SELECT 'vmag', 0.25
        UNION ALL SELECT 'trail_px', 0.25
        UNION ALL SELECT 'trail_angle_deg', 15.0
    ) v
    CROSS JOIN (
        SELECT m.technique, m.anomalous, i.fwhm_px, i.vmag, i.trail_len_px, i.trail_angle_rad
        FROM measured m JOIN images i ON m.row = i.row
    ) j
),
binned AS (
    SELECT variable, technique, floor(x / width) * width AS bin_lo, width,
           count(*) AS n_all,
           sum(CASE WHEN anomalous THEN 1 ELSE 0 END) AS n_anomalous
    FROM valued
    WHERE x IS NOT NULL
    GROUP BY variable, technique, floor(x / width) * width, width
),
normalised AS (
    SELECT variable, technique, bin_lo, bin_lo + width AS bin_hi, n_all, n_anomalous,
           CAST(n_all AS DOUBLE) / sum(n_all) OVER (PARTITION BY variable, technique) AS frac_all,
           CAST(n_anomalous AS DOUBLE)
               / nullif(sum(n_anomalous) OVER (PARTITION BY variable, technique), 0) AS frac_anomalous
    FROM binned
)
SELECT variable, technique, bin_lo, bin_hi, n_all, n_anomalous, frac_all, frac_anomalous,
       frac_anomalous / frac_all AS ratio
FROM normalised
ORDER BY variable, technique, bin_lo;
