-- roc_curves: how well each technique's own statistic separates injected binaries from singles, image by image (ROC curve and its area)
--
-- Inputs:  truth (synthetic survey: binary per image), images, and the views of
--          sql/_definitions.sql, whose images each technique scores: major_axis_anomalies
--          (score −bin_count/mean_bin_count, written 0 − x so that no score is −0: rarer cells score higher), crosstrack_measured
--          (score: the catalog's χ²), binary_fit_anomalies (score −p_single).
-- Rule:    per technique, the images sorted by score from the highest; at each distinct
--          score the curve passes through (fpr, tpr) = (singles, binaries) scoring at least
--          that much over all singles and binaries. The area is the trapezoid sum, which is
--          the Mann–Whitney probability that a binary outscores a single, ties counting ½.
-- Output:  one row per (technique, distinct score), ordered by technique then descending
--          score: technique, score, n_binary and n_single (images of each kind scored), tpr
--          and fpr (0–1), auc (0–1, the same on every row of a technique). A technique
--          without both kinds of images has no rows.
WITH scored AS (
    SELECT 'major_axis' AS technique, x.row, (0 - a.bin_count) / a.mean_bin_count AS score
    FROM major_axis_anomalies x JOIN major_axis a ON a.row = x.row
    UNION ALL
    SELECT 'crosstrack' AS technique, row, chi2 AS score FROM crosstrack_measured
    UNION ALL
    SELECT 'binary_fit' AS technique, row, 0 - p_single AS score FROM binary_fit_anomalies
),
labelled AS (
    SELECT s.technique, s.score, CASE WHEN t.binary THEN 1 ELSE 0 END AS pos
    FROM scored s JOIN images i ON i.row = s.row JOIN truth t ON t.image_id = i.image_id
),
per_score AS (
    SELECT technique, score, sum(pos) AS pos, sum(1 - pos) AS neg
    FROM labelled
    GROUP BY technique, score
),
cumulative AS (
    SELECT technique, score,
           sum(pos) OVER (PARTITION BY technique ORDER BY score DESC
                          ROWS BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW) AS tp,
           sum(neg) OVER (PARTITION BY technique ORDER BY score DESC
                          ROWS BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW) AS fp,
           sum(pos) OVER (PARTITION BY technique) AS n_binary,
           sum(neg) OVER (PARTITION BY technique) AS n_single
    FROM per_score
),
rates AS (
    SELECT technique, score, n_binary, n_single,
           CAST(tp AS DOUBLE) / n_binary AS tpr,
           CAST(fp AS DOUBLE) / n_single AS fpr
    FROM cumulative
    WHERE n_binary > 0 AND n_single > 0
),
stepped AS (
    SELECT *,
           coalesce(lag(tpr) OVER (PARTITION BY technique ORDER BY score DESC), 0.0) AS tpr_prev,
           coalesce(lag(fpr) OVER (PARTITION BY technique ORDER BY score DESC), 0.0) AS fpr_prev
    FROM rates
)
SELECT technique, score, n_binary, n_single, tpr, fpr,
       sum((fpr - fpr_prev) * (tpr + tpr_prev) / 2) OVER (PARTITION BY technique) AS auc
FROM stepped
ORDER BY technique, score DESC;
