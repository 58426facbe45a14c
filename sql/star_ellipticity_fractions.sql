-- star_ellipticity_fractions: share of accepted images each field-star ellipticity filter keeps and removes (paper §6: 73 % and 94 % removed)
--
-- Inputs:  images (status, pass_e_loose / pass_e_strict: at least star_filter.min_stars stars
--          with e below the loose / strict limit), settings (sql/_definitions.sql).
-- Output:  one row per filter, loose first: filter (the ellipticity limit,
--          settings.star_e_loose or star_e_strict), n_images (accepted), kept, removed,
--          removed_fraction (0–1).
WITH counted AS (
    SELECT
        count(*) AS n_images,
        sum(CASE WHEN pass_e_loose THEN 1 ELSE 0 END) AS kept_loose,
        avg(CASE WHEN pass_e_loose THEN 0.0 ELSE 1.0 END) AS removed_loose,
        sum(CASE WHEN pass_e_strict THEN 1 ELSE 0 END) AS kept_strict,
        avg(CASE WHEN pass_e_strict THEN 0.0 ELSE 1.0 END) AS removed_strict
    FROM images
    WHERE status = 'ok'
)
SELECT s.star_e_loose AS filter, c.n_images, c.kept_loose AS kept,
       c.n_images - c.kept_loose AS removed, c.removed_loose AS removed_fraction
FROM counted c CROSS JOIN settings s
UNION ALL
SELECT s.star_e_strict AS filter, c.n_images, c.kept_strict AS kept,
       c.n_images - c.kept_strict AS removed, c.removed_strict AS removed_fraction
FROM counted c CROSS JOIN settings s
ORDER BY filter DESC;
