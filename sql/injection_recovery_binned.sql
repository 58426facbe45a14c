-- injection_recovery_binned: completeness and false-positive rate per technique, binned by separation, contrast, seeing, V magnitude and trail length
--
-- Inputs:  as injection_recovery.sql, plus images (fwhm_px, vmag, trail_len_px).
-- Output:  one row per (variable, technique, bin): variable ('separation_px' | 'contrast_mag'
--          | 'seeing_px' | 'vmag' | 'trail_px'), technique, bin_lo, bin_hi (bins of 0.5 px,
--          0.5 mag, 0.5 px, 0.25 mag, 0.25 px), n_binary, completeness, completeness_err,
--          n_single, false_positive_rate, false_positive_rate_err (binomial; the
--          separation and contrast rows have no singles).
WITH q AS (
    SELECT
        quantile_cont(chi2, 0.90) AS q90,
        quantile_cont(chi2, 0.99) AS q99
    FROM crosstrack
    WHERE chi2 IS NOT NULL AND flag = 'ok'
),
measured AS (
    SELECT 'major_axis' AS technique, a.row, a.bin_count < 0.10 * a.mean_bin_count AS flagged
    FROM major_axis a JOIN images i ON a.row = i.row
    WHERE i.status = 'ok' AND i.pass_e_loose AND a.bin_count IS NOT NULL
    UNION ALL
    SELECT 'crosstrack' AS technique, c.row, c.chi2 >= q.q90 AND c.chi2 < q.q99 AS flagged
    FROM crosstrack c CROSS JOIN q
    WHERE c.chi2 IS NOT NULL AND c.flag = 'ok'
    UNION ALL
    SELECT 'binary_fit' AS technique, f.row, f.p_single < 0.01 AS flagged
    FROM binary_fit f JOIN images i ON f.row = i.row
    WHERE i.status = 'ok' AND f.flag = 'ok' AND f.p_single IS NOT NULL
),
valued AS (
    SELECT m.technique, m.flagged, t.binary, v.variable, v.width,
           CASE v.variable
               WHEN 'separation_px' THEN CASE WHEN t.binary THEN t.separation_px END
               WHEN 'contrast_mag' THEN CASE WHEN t.binary THEN t.contrast_mag END
               WHEN 'seeing_px' THEN i.fwhm_px
               WHEN 'vmag' THEN i.vmag
               ELSE i.trail_len_px
           END AS x
    FROM measured m
    JOIN images i ON m.row = i.row
    JOIN truth t ON i.image_id = t.image_id
    CROSS JOIN (
        SELECT 'separation_px' AS variable, 0.5 AS width
        UNION ALL SELECT 'contrast_mag', 0.5
        UNION ALL SELECT 'seeing_px', 0.5
        UNION ALL SELECT 'vmag', 0.25
        UNION ALL SELECT 'trail_px', 0.25
    ) v
),
binned AS (
    SELECT variable, technique, floor(x / width) * width AS bin_lo, width,
           sum(CASE WHEN binary THEN 1 ELSE 0 END) AS n_binary,
           sum(CASE WHEN binary AND flagged THEN 1 ELSE 0 END) AS k_binary,
           sum(CASE WHEN binary THEN 0 ELSE 1 END) AS n_single,
           sum(CASE WHEN NOT binary AND flagged THEN 1 ELSE 0 END) AS k_single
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
