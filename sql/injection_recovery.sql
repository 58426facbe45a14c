-- injection_recovery: completeness on injected binaries and false-positive rate on solitary targets, per technique, overall and for the resolvable case (separation ≥ 2 px, contrast ≤ 1 mag)
--
-- Inputs:  truth (synthetic survey: binary, separation_px, contrast_mag per image), images,
--          and the anomaly views of sql/_definitions.sql: major_axis_anomalies (technique i:
--          hits at the loose bin fraction among images passing the loose filter),
--          crosstrack_anomalies (technique ii: χ² in the wide band), binary_fit_anomalies
--          (technique iii: p_single below binary_fit_p_max among calibrated fits whose PSF
--          model is trusted, with no ellipticity filter).
-- Output:  one row per (technique, sample): technique, sample ('all binaries' |
--          'sep >= 2 px, contrast <= 1 mag' for completeness; 'singles' for the false-positive
--          rate), n_images, n_flagged, rate (0–1), rate_err (binomial √(p(1−p)/n)).
WITH measured AS (
    SELECT 'major_axis' AS technique, i.image_id, a.anomalous AS flagged
    FROM major_axis_anomalies a JOIN images i ON a.row = i.row
    UNION ALL
    SELECT 'crosstrack' AS technique, i.image_id, c.anomalous AS flagged
    FROM crosstrack_anomalies c JOIN images i ON c.row = i.row
    UNION ALL
    SELECT 'binary_fit' AS technique, i.image_id, f.anomalous AS flagged
    FROM binary_fit_anomalies f JOIN images i ON f.row = i.row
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
