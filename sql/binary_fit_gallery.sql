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
-- Written without a window partitioned by target: a target's best hit is its first row in
-- that order (DISTINCT ON, an aggregate in DataFusion), which answers the same rows, reads
-- the hits once, and, unlike a partitioned window over no rows, answers on Ballista 55 when
-- no hit kept its stamps (`simulate tables`' tables; README, "The SQL catalog on a
-- cluster"). delta_chi2 is never NULL where p_single is not (p_single calibrates it), so
-- the engines' different NULL orders do not matter.
WITH best AS (
    SELECT DISTINCT ON (f.target_id) f.*
    FROM binary_fit f JOIN binary_fit_anomalies a ON f.row = a.row
    WHERE a.anomalous AND f.stamp_data IS NOT NULL
    ORDER BY f.target_id, f.p_single, f.delta_chi2 DESC, f.image_id
)
SELECT
    row_number() OVER (ORDER BY p_single, delta_chi2 DESC, image_id) AS rank,
    target_id, image_id, p_single, delta_chi2, separation_px, delta_mag,
    stamp_x0, stamp_y0, stamp_width, stamp_data, stamp_single, stamp_binary, stamp_sigma
FROM best
ORDER BY rank
LIMIT 12;
