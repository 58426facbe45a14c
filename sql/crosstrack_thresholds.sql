-- crosstrack_thresholds: χ² quantiles of technique (ii) at the configured levels (default 90, 95, 99 %) over all measured images (paper §6)
--
-- Inputs:  crosstrack_bands (sql/_definitions.sql: the χ² of each accepted image's target
--          profile against its star model; levels from settings).
-- Output:  one row: n_images (images with a χ²), then each level (0–1) and its quantile
--          (reduced χ², dimensionless; exact linear interpolation between order statistics,
--          numpy's default and DuckDB's quantile_cont): level_lo, q_lo, level_mid, q_mid,
--          level_hi, q_hi.
SELECT n_images, level_lo, q_lo, level_mid, q_mid, level_hi, q_hi
FROM crosstrack_bands;
