-- crosstrack_thresholds: χ² quantiles (90, 95, 99 %) of technique (ii) over all measured images (paper §6)
--
-- Inputs:  crosstrack (chi2 of each accepted image's target profile against its star model).
-- Output:  one row: n_images (images with a χ²), q90, q95, q99 (reduced χ², dimensionless;
--          exact linear-interpolated quantiles, as numpy's default and DuckDB's quantile_cont).
SELECT
    count(chi2) AS n_images,
    percentile_cont(0.90) WITHIN GROUP (ORDER BY chi2) AS q90,
    percentile_cont(0.95) WITHIN GROUP (ORDER BY chi2) AS q95,
    percentile_cont(0.99) WITHIN GROUP (ORDER BY chi2) AS q99
FROM crosstrack
WHERE chi2 IS NOT NULL AND flag = 'ok';
