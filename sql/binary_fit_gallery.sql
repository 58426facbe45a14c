-- binary_fit_gallery: technique (iii)'s strongest images as pictures: per target its hit of smallest p_single, with the stamps of the data and both fitted models (the report's gallery)
--
-- Inputs:  binary_fit (the stamp_* columns, which `binast measure` keeps for hits only)
--          through binary_fit_anomalies (sql/_definitions.sql).
-- Rule:    a target's image is its hit (anomalous: flag 'ok', p_single below
--          settings.binary_fit_p_max) of smallest p_single that has stamps (ties: larger
--          delta_chi2, then image_id); targets in the order of those images, the first 12.
-- Output:  rank (1 = strongest), target_id, image_id, p_single, delta_chi2, separation_px
--          (px), delta_mag (mag), stamp_x0, stamp_y0 (the stamps' first column and row, px),
--          stamp_width (px), stamp_data, stamp_single, stamp_binary (image minus background
--          and the two fitted models, DN) and stamp_sigma (each pixel's noise as the fit
--          weighed it, DN): row-major lists of stamp_width² values, null where no fit may
--          use the pixel.
-- Written without a window partitioned by target: the best hit of a target is the one no
-- other hit of it beats (an anti join), which answers the same rows and, unlike a
-- partitioned window over no rows, answers on Ballista 55 when no hit kept its stamps
-- (`simulate tables`' tables; README, "The SQL catalog on a cluster"). delta_chi2 is never
-- NULL where p_single is not (p_single calibrates it).
WITH hits AS (
    SELECT f.*
    FROM binary_fit f JOIN binary_fit_anomalies a ON f.row = a.row
    WHERE a.anomalous AND f.stamp_data IS NOT NULL
),
best AS (
    SELECT h.* FROM hits h
    WHERE NOT EXISTS (
        SELECT 1 FROM hits g
        WHERE g.target_id = h.target_id
          AND (g.p_single < h.p_single
               OR (g.p_single = h.p_single AND g.delta_chi2 > h.delta_chi2)
               OR (g.p_single = h.p_single AND g.delta_chi2 = h.delta_chi2
                   AND g.image_id < h.image_id))
    )
)
SELECT
    row_number() OVER (ORDER BY p_single, delta_chi2 DESC, image_id) AS rank,
    target_id, image_id, p_single, delta_chi2, separation_px, delta_mag,
    stamp_x0, stamp_y0, stamp_width, stamp_data, stamp_single, stamp_binary, stamp_sigma
FROM best
ORDER BY rank
LIMIT 12;
