-- injection_recovery_binned: completeness and false-positive rate per technique, binned by separation, contrast, seeing, V magnitude and trail length
--
-- Inputs:  as injection_recovery.sql, plus images (fwhm_px, vmag, trail_len_px).
-- Output:  one row per (variable, technique, bin): variable ('separation_px' | 'contrast_mag'
--          | 'seeing_px' | 'vmag' | 'trail_px'), technique, bin_lo, bin_hi (bins of 0.5 px,
--          0.5 mag, 0.5 px, 0.25 mag, 0.25 px), n_binary, completeness, completeness_err,
--          n_single, false_positive_rate, false_positive_rate_err (binomial; the
--          separation and contrast rows have no singles).
WITH measured AS (
    SELECT 'major_axis' AS technique, row, anomalous AS flagged FROM major_axis_anomalies
    UNION ALL
    SELECT 'crosstrack' AS technique, row, anomalous AS flagged FROM crosstrack_anomalies
    UNION ALL
    SELECT 'binary_fit' AS technique, row, anomalous AS flagged FROM binary_fit_anomalies
),
valued AS (
    SELECT j.technique, j.flagged, j.is_binary, v.variable, v.width,
           CASE v.variable
               WHEN 'separation_px' THEN CASE WHEN j.is_binary THEN j.separation_px END
               WHEN 'contrast_mag' THEN CASE WHEN j.is_binary THEN j.contrast_mag END
               WHEN 'seeing_px' THEN j.fwhm_px
               WHEN 'vmag' THEN j.vmag
               ELSE j.trail_len_px
           END AS x
    -- The five-row list first: it is the side a cross join holds in memory (with the
    -- measured rows there, DataFusion emits one batch per row).
    FROM (
        SELECT 'separation_px' AS variable, 0.5 AS width
        UNION ALL SELECT 'contrast_mag', 0.5
        UNION ALL SELECT 'seeing_px', 0.5
        UNION ALL SELECT 'vmag', 0.25
        UNION ALL SELECT 'trail_px', 0.25
    ) v
    CROSS JOIN (
        SELECT m.technique, m.flagged, t.binary AS is_binary, t.separation_px, t.contrast_mag,
               i.fwhm_px, i.vmag, i.trail_len_px
        FROM measured m
        JOIN images i ON m.row = i.row
        JOIN truth t ON i.image_id = t.image_id
    ) j
),
binned AS (
    SELECT variable, technique, floor(x / width) * width AS bin_lo, width,
           sum(CASE WHEN is_binary THEN 1 ELSE 0 END) AS n_binary,
           sum(CASE WHEN is_binary AND flagged THEN 1 ELSE 0 END) AS k_binary,
           sum(CASE WHEN is_binary THEN 0 ELSE 1 END) AS n_single,
           sum(CASE WHEN NOT is_binary AND flagged THEN 1 ELSE 0 END) AS k_single
    FROM valued
    WHERE x IS NOT NULL
    GROUP BY variable, technique, floor(x / width) * width, width
),
rated AS (
    SELECT variable, technique, bin_lo, bin_lo + width AS bin_hi, n_binary, n_single,
           CAST(k_binary AS DOUBLE) / nullif(n_binary, 0) AS completeness,
           CAST(k_single AS DOUBLE) / nullif(n_single, 0) AS false_positive_rate
    FROM binned
)
SELECT variable, technique, bin_lo, bin_hi,
       n_binary, completeness, sqrt(completeness * (1 - completeness) / n_binary) AS completeness_err,
       n_single, false_positive_rate,
       sqrt(false_positive_rate * (1 - false_positive_rate) / n_single) AS false_positive_rate_err
FROM rated
ORDER BY variable, technique, bin_lo;
