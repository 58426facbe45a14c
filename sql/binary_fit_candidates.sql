-- binary_fit_candidates: technique (iii) per target: images, hits at p_single below binary_fit_p_max (default 0.01), the combined false-alarm probability (Fisher's method) and the median fitted companion
--
-- Inputs:  binary_fit (p_single, separation, contrast, flag per image measured to the end;
--          no field-star ellipticity filter) through binary_fit_anomalies
--          (sql/_definitions.sql).
-- Rule:    an image counts when its fit is calibrated (p_single not NULL) and its PSF model
--          fits its own stars (flag = 'ok'; 'poor_psf' images are left out, not trusted); a
--          hit is p_single < settings.binary_fit_p_max. The target's combined FAP is fisher_p(p_single) =
--          Q(n, −Σ ln p): the probability that n solitary images give evidence this strong.
-- Output:  one row per target with a calibrated image: target_id, n_images, hits,
--          combined_fap (0–1), min_p (smallest p_single), separation_px and
--          separation_arcsec (median over the hits; NULL without hits), delta_mag (median
--          over the hits, mag), pa_motion_rad (median |angle from the trail axis| over the
--          hits, rad in [0, π]), rank (1 = smallest combined FAP, ties by more hits then
--          target_id).
-- Medians with median(), the same value as quantile_cont(x, 0.5) in DataFusion and DuckDB
-- and, measured in DataFusion 55 on 510 000 images, half the time of the query with it.
WITH b AS (
    SELECT * FROM binary_fit_anomalies
),
per_target AS (
    SELECT
        target_id,
        count(*) AS n_images,
        sum(CASE WHEN anomalous THEN 1 ELSE 0 END) AS hits,
        fisher_p(p_single) AS combined_fap,
        min(p_single) AS min_p,
        median(CASE WHEN anomalous THEN separation_px END) AS separation_px,
        median(CASE WHEN anomalous THEN separation_arcsec END) AS separation_arcsec,
        median(CASE WHEN anomalous THEN delta_mag END) AS delta_mag,
        median(CASE WHEN anomalous THEN abs(pa_motion_rad) END) AS pa_motion_rad
    FROM b
    GROUP BY target_id
)
SELECT
    target_id, n_images, hits, combined_fap, min_p, separation_px, separation_arcsec,
    delta_mag, pa_motion_rad,
    row_number() OVER (ORDER BY combined_fap, hits DESC, target_id) AS rank
FROM per_target
ORDER BY rank;
