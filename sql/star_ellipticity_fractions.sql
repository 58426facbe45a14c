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
-- The two rows come from a two-row VALUES list, not a UNION ALL of two SELECTs: Ballista 55
-- repeats a branch of a union under ORDER BY (ARCHITECTURE decision 61), and one statement
-- answers the same on both engines.
SELECT CASE f.k WHEN 0 THEN s.star_e_loose ELSE s.star_e_strict END AS filter,
       c.n_images,
       CASE f.k WHEN 0 THEN c.kept_loose ELSE c.kept_strict END AS kept,
       c.n_images - CASE f.k WHEN 0 THEN c.kept_loose ELSE c.kept_strict END AS removed,
       CASE f.k WHEN 0 THEN c.removed_loose ELSE c.removed_strict END AS removed_fraction
FROM counted c CROSS JOIN settings s CROSS JOIN (VALUES (0), (1)) AS f(k)
ORDER BY filter DESC;
