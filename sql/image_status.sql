-- image_status: how many images each viability rule, rejection and filter accounts for (every manifest row once)
--
-- Inputs:  images.
-- Output:  one row per status: status (`ok` or a rejection code), n_images, fraction (0–1 of
--          all manifest rows), sorted by n_images descending then status.
SELECT
    status,
    count(*) AS n_images,
    CAST(count(*) AS DOUBLE) / sum(count(*)) OVER () AS fraction
FROM images
GROUP BY status
ORDER BY n_images DESC, status;
