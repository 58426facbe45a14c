-- star_ellipticity_fractions: share of accepted images each field-star ellipticity filter keeps and removes (paper §6: 73 % and 94 % removed)
--
-- Inputs:  images (status, pass_e_loose / pass_e_strict: at least star_filter.min_stars stars
--          with e below 0.02 / 0.01).
-- Output:  one row per filter: filter ('0.02' or '0.01'), n_images (accepted), kept, removed,
--          removed_fraction (0–1).
SELECT
    '0.02' AS filter,
    count(*) AS n_images,
    sum(CASE WHEN pass_e_loose THEN 1 ELSE 0 END) AS kept,
    sum(CASE WHEN pass_e_loose THEN 0 ELSE 1 END) AS removed,
    avg(CASE WHEN pass_e_loose THEN 0.0 ELSE 1.0 END) AS removed_fraction
FROM images
WHERE status = 'ok'
UNION ALL
SELECT
    '0.01' AS filter,
    count(*) AS n_images,
    sum(CASE WHEN pass_e_strict THEN 1 ELSE 0 END) AS kept,
    sum(CASE WHEN pass_e_strict THEN 0 ELSE 1 END) AS removed,
    avg(CASE WHEN pass_e_strict THEN 0.0 ELSE 1.0 END) AS removed_fraction
FROM images
WHERE status = 'ok'
ORDER BY filter DESC;
