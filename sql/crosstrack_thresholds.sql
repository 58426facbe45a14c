-- crosstrack_thresholds: χ² quantiles (90, 95, 99 %) of technique (ii) over all measured images (paper §6)
--
-- Inputs:  crosstrack (chi2 of each accepted image's target profile against its star model).
-- Output:  one row: n_images (images with a χ²), q90, q95, q99 (reduced χ², dimensionless;
--          exact linearly interpolated quantiles: binast's quantile_cont UDAF, numpy's default and DuckDB's quantile_cont).
SELECT
    count(chi2) AS n_images,
    quantile_cont(chi2, 0.90) AS q90,
    quantile_cont(chi2, 0.95) AS q95,
    quantile_cont(chi2, 0.99) AS q99
FROM crosstrack
WHERE chi2 IS NOT NULL AND flag = 'ok';
