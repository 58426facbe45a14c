-- target_epochs: every image of every target with the three techniques' measurements side by side (the per-image view analysts start from; the report's candidate pages)
--
-- Inputs:  images, and the anomaly views of sql/_definitions.sql (major_axis_anomalies,
--          crosstrack_anomalies, binary_fit_anomalies, which carry the bin counts and the
--          fitted companion).
-- Rule:    one row per image, rejected ones included (their measurements NULL); a
--          technique's columns are NULL where its measurement does not enter the catalog
--          (technique (i): outside the loose field-star filter or its baseline; (ii): not
--          measured to the end; (iii): not calibrated or its PSF model not trusted), so a
--          hit here is a hit everywhere in the catalog.
-- Output:  target_id, image_id, row, status, fwhm_px (px), vmag (mag), trail_len_px (px),
--          pass_e_loose, bin_ratio (technique (i): bin count over the baseline's mean cell
--          count), major_axis_hit, chi2 (technique (ii), the catalog's χ²),
--          crosstrack_hit, p_single (technique (iii)), delta_chi2, separation_px (px),
--          delta_mag (mag), binary_fit_hit; ordered by target_id, then row.
SELECT
    i.target_id, i.image_id, i.row, i.status, i.fwhm_px, i.vmag, i.trail_len_px,
    i.pass_e_loose,
    ma.bin_count / nullif(ma.mean_bin_count, 0) AS bin_ratio,
    ma.anomalous AS major_axis_hit,
    ct.chi2,
    ct.anomalous AS crosstrack_hit,
    bf.p_single,
    bf.delta_chi2,
    bf.separation_px,
    bf.delta_mag,
    bf.anomalous AS binary_fit_hit
FROM images i
LEFT JOIN major_axis_anomalies ma ON ma.row = i.row
LEFT JOIN crosstrack_anomalies ct ON ct.row = i.row
LEFT JOIN binary_fit_anomalies bf ON bf.row = i.row
ORDER BY i.target_id, i.row;
