-- injection_recovery: completeness on injected binaries and false-positive rate on solitary targets, per technique, overall and for the resolvable case (separation ≥ 2 px, contrast ≤ 1 mag)
--
-- Inputs:  truth (synthetic survey: binary, separation_px, contrast_mag per image), images,
--          major_axis, crosstrack, binary_fit; anomalies as in selection_effects.sql
--          (technique i: 10 % hits among images passing the 0.02 filter; technique ii: χ² in
--          the 90–99 % band); technique iii: p_single < 0.01 among calibrated fits whose PSF
--          model is trusted (flag 'ok'), with no ellipticity filter.
-- Output:  one row per (technique, sample): technique, sample ('all binaries' |
--          'sep >= 2 px, contrast <= 1 mag' for completeness; 'singles' for the false-positive
--          rate), n_images, n_flagged, rate (0–1), rate_err (binomial √(p(1−p)/n)).
WITH q AS (
    SELECT
        quantile_cont(chi2, 0.90) AS q90,
        quantile_cont(chi2, 0.99) AS q99
    FROM crosstrack
    WHERE chi2 IS NOT NULL AND flag = 'ok'
),
measured AS (
    SELECT 'major_axis' AS technique, i.image_id, a.bin_count < 0.10 * a.mean_bin_count AS flagged
    FROM major_axis a JOIN images i ON a.row = i.row
    WHERE i.status = 'ok' AND i.pass_e_loose AND a.bin_count IS NOT NULL
    UNION ALL
    SELECT 'crosstrack' AS technique, i.image_id, c.chi2 >= q.q90 AND c.chi2 < q.q99 AS flagged
    FROM crosstrack c JOIN images i ON c.row = i.row CROSS JOIN q
    WHERE c.chi2 IS NOT NULL AND c.flag = 'ok'
    UNION ALL
    SELECT 'binary_fit' AS technique, i.image_id, f.p_single < 0.01 AS flagged
    FROM binary_fit f JOIN images i ON f.row = i.row
    WHERE i.status = 'ok' AND f.flag = 'ok' AND f.p_single IS NOT NULL
),
labelled AS (
    SELECT m.technique, m.flagged, 'all binaries' AS sample
    FROM measured m JOIN truth t ON m.image_id = t.image_id WHERE t.binary
    UNION ALL
    SELECT m.technique, m.flagged, 'sep >= 2 px, contrast <= 1 mag' AS sample
    FROM measured m JOIN truth t ON m.image_id = t.image_id
    WHERE t.binary AND t.separation_px >= 2 AND t.contrast_mag <= 1
    UNION ALL
    SELECT m.technique, m.flagged, 'singles' AS sample
    FROM measured m JOIN truth t ON m.image_id = t.image_id WHERE NOT t.binary
),
counted AS (
    SELECT technique, sample, count(*) AS n_images,
           sum(CASE WHEN flagged THEN 1 ELSE 0 END) AS n_flagged
    FROM labelled
    GROUP BY technique, sample
)
SELECT technique, sample, n_images, n_flagged,
       CAST(n_flagged AS DOUBLE) / n_images AS rate,
       sqrt((CAST(n_flagged AS DOUBLE) / n_images) * (1 - CAST(n_flagged AS DOUBLE) / n_images) / n_images) AS rate_err
FROM counted
ORDER BY technique, sample;
