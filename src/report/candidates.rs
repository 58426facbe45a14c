//! The report's front matter and its candidate pages: a summary at the top of the report
//! (images, acceptance, each technique's best targets, the synthetic truth's rates) with a
//! table of contents, and one page per best target (`candidates/NAME.html`) with its
//! measurements at every epoch (`target_epochs`) and the stamps technique (iii) kept of its
//! images — what an observer reads before asking for telescope time.

use std::collections::{BTreeMap, BTreeSet};

use datafusion::arrow::array::RecordBatch;
use datafusion::arrow::compute::concat_batches;
use datafusion::arrow::datatypes::Schema;

use super::summary::{Candidate, CatalogSummary};
use super::table::{esc, html, rows, strs};
use super::{ReportError, STAMP_KEY, Writer, page, stamp_figures, write};

/// Stamp figures on one candidate page at most (its images of smallest p_single).
const MAX_STAMPS: usize = 8;

/// The summary's targets, each once, in the order techniques (iii), (i), (ii) list them.
pub(super) fn targets(h: &CatalogSummary) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for c in h
        .binary_fit
        .iter()
        .chain(&h.major_axis)
        .chain(&h.crosstrack)
    {
        if !out.contains(&c.target_id) {
            out.push(c.target_id.clone());
        }
    }
    out
}

/// A page's file name per target: the id with every character but ASCII letters, digits,
/// `-` and `_` as `_`, and a numeric suffix where two ids would give the same name.
fn file_names(targets: &[String]) -> BTreeMap<String, String> {
    let mut used = BTreeSet::new();
    let mut out = BTreeMap::new();
    for t in targets {
        let base: String = t
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let mut name = base.clone();
        let mut k = 2;
        while name.is_empty() || !used.insert(name.clone()) {
            name = format!("{base}_{k}");
            k += 1;
        }
        out.insert(t.clone(), format!("{name}.html"));
    }
    out
}

/// Writes one page per target; returns each target's page (file name under `candidates/`).
pub(super) async fn write_pages(
    w: &mut Writer<'_>,
    headline: &CatalogSummary,
    targets: &[String],
) -> Result<BTreeMap<String, String>, ReportError> {
    let names = file_names(targets);
    if targets.is_empty() {
        return Ok(names);
    }
    let epochs = w.query("target_epochs").await?;
    let (header, all) = rows(&epochs);
    let col = header.iter().position(|h| h == "target_id");
    // The pages' table drops the target column, which each page's title gives.
    let shown = without(&header, col);
    let stamps = stamps_of(w, targets).await?;
    for t in targets {
        let mine: Vec<Vec<String>> = all
            .iter()
            .filter(|r| col.is_some_and(|c| r[c] == *t))
            .map(|r| without(r, col))
            .collect();
        let slug = names[t].trim_end_matches(".html").to_string();
        let figs = target_stamps(w, &stamps, t, &slug)?;
        let body = format!(
            "<p><a href=\"../report.html\">← the report</a></p>{}\
             <h2 id=\"epochs\">Every epoch</h2><p>The target's images in the order they were \
             measured, with each technique's measurement where it enters the catalog (empty \
             where it does not: outside the loose field-star filter or its baseline for \
             technique (i), not measured to the end for (ii), not calibrated or its PSF model \
             not trusted for (iii)). All targets: <a href=\"../tables/target_epochs.csv\">\
             target_epochs.csv</a>.</p>{}<h2 id=\"stamps\">Technique (iii) stamps</h2>{figs}",
            standing(headline, t),
            html(&shown, &mine),
        );
        let path = w.out.join("candidates").join(&names[t]);
        write(
            &path,
            &page(&format!("binast candidate {t}"), w.session, &body),
        )?;
    }
    Ok(names)
}

/// `row` without its item `skip`.
fn without(row: &[String], skip: Option<usize>) -> Vec<String> {
    row.iter()
        .enumerate()
        .filter(|&(k, _)| Some(k) != skip)
        .map(|(_, v)| v.clone())
        .collect()
}

/// The stamps of all `targets`' images that kept them (hits), in one scan of `binary_fit`:
/// one batch, ordered by target, then p_single and image.
async fn stamps_of(w: &Writer<'_>, targets: &[String]) -> Result<RecordBatch, ReportError> {
    let list: Vec<String> = targets
        .iter()
        .map(|t| format!("'{}'", t.replace('\'', "''")))
        .collect();
    let sql = format!(
        "SELECT target_id, image_id, p_single, delta_chi2, separation_px, delta_mag, \
         stamp_x0, stamp_y0, stamp_width, stamp_data, stamp_single, stamp_binary, \
         stamp_sigma FROM binary_fit WHERE target_id IN ({}) AND stamp_data IS NOT NULL \
         ORDER BY target_id, p_single, image_id",
        list.join(", ")
    );
    let fail = |e: String| ReportError::Query {
        name: "candidate stamps".into(),
        source: crate::query::QueryError::Data {
            path: w.out.clone(),
            reason: e,
        },
    };
    let b = w
        .session
        .run(&sql)
        .await
        .map_err(|source| ReportError::Query {
            name: "candidate stamps".into(),
            source,
        })?;
    let schema = match b.first() {
        Some(x) => x.schema(),
        None => return Ok(RecordBatch::new_empty(std::sync::Arc::new(Schema::empty()))),
    };
    concat_batches(&schema, &b).map_err(|e| fail(e.to_string()))
}

/// The stamp figures of `target`'s images among `all` (from [`stamps_of`]), smallest
/// p_single first, at most [`MAX_STAMPS`].
fn target_stamps(
    w: &mut Writer<'_>,
    all: &RecordBatch,
    target: &str,
    slug: &str,
) -> Result<String, ReportError> {
    let rows: Vec<usize> = strs(std::slice::from_ref(all), "target_id")
        .iter()
        .enumerate()
        .filter(|(_, t)| t.as_str() == target)
        .map(|(k, _)| k)
        .take(MAX_STAMPS)
        .collect();
    let Some(&first) = rows.first() else {
        return Ok(
            "<p>No image of this target kept stamps (they are kept for technique \
                   (iii)'s hits only).</p>"
                .into(),
        );
    };
    // The target's rows are contiguous (ordered by target).
    let g = [all.slice(first, rows.len())];
    let images = strs(&g, "image_id");
    let figs = stamp_figures(w, &g, "candidates", slug, |k| images[k].clone())?;
    Ok(format!("<p>Per image: {STAMP_KEY}</p>{figs}"))
}

/// Where `target` stands in each technique's list of the summary.
fn standing(h: &CatalogSummary, target: &str) -> String {
    let lists: [(&str, &[Candidate], bool); 3] = [
        ("Technique (iii), empirical-PSF fit", &h.binary_fit, true),
        ("Technique (i), PSF major axis", &h.major_axis, false),
        ("Technique (ii), cross-track profile", &h.crosstrack, false),
    ];
    let items: String = lists
        .iter()
        .filter_map(|(name, list, fap)| {
            let k = list.iter().position(|c| c.target_id == target)?;
            Some(format!(
                "<li>{name}: rank {} of the summary, {}</li>",
                k + 1,
                detail(&list[k], *fap)
            ))
        })
        .collect();
    format!("<ul>{items}</ul>")
}

/// A candidate's hits and score as the summary shows them.
fn detail(c: &Candidate, fap: bool) -> String {
    if fap {
        format!("{} hits, combined FAP {:.2e}", c.hits, c.score)
    } else {
        format!("{} hits, hit ratio {:.2}", c.hits, c.score)
    }
}

/// The report's top: the folder in numbers, each technique's best targets (linked to their
/// pages), the synthetic truth's rates when present, and the table of contents.
pub(super) fn front_matter(
    w: &Writer<'_>,
    h: &CatalogSummary,
    pages: &BTreeMap<String, String>,
) -> String {
    let (total, ok) = w.images;
    let share = if total > 0 {
        100.0 * ok as f64 / total as f64
    } else {
        f64::NAN
    };
    let link = |t: &str| match pages.get(t) {
        Some(p) => format!("<a href=\"candidates/{p}\">{}</a>", esc(t)),
        None => esc(t),
    };
    let row = |name: &str, list: &[Candidate], fap: bool| {
        let cells: Vec<String> = list
            .iter()
            .map(|c| format!("{} ({})", link(&c.target_id), detail(c, fap)))
            .collect();
        let cells = if cells.is_empty() {
            "no target has a hit".to_string()
        } else {
            cells.join(", ")
        };
        format!("<tr><td class=\"l\">{name}</td><td class=\"l\">{cells}</td></tr>")
    };
    let mut s = format!(
        "<div class=\"summary\"><p><b>{total}</b> images, <b>{ok}</b> accepted ({share:.1} %).</p>\
         <table><tr><th class=\"l\">technique</th><th class=\"l\">best targets (with hits)</th></tr>{}{}{}</table>",
        row("(iii) empirical-PSF fit", &h.binary_fit, true),
        row("(i) PSF major axis", &h.major_axis, false),
        row("(ii) cross-track profile", &h.crosstrack, false),
    );
    if !h.recovery.is_empty() {
        let rows: Vec<Vec<String>> = h
            .recovery
            .iter()
            .map(|r| {
                vec![
                    r.technique.clone(),
                    r.sample.clone(),
                    format!("{:.1} % ± {:.1} %", 100.0 * r.rate, 100.0 * r.rate_err),
                    r.n_images.to_string(),
                ]
            })
            .collect();
        let header = ["technique", "sample", "flagged", "images"].map(String::from);
        s.push_str(&format!(
            "<p>Against the synthetic truth (completeness on binaries, the false-positive \
             rate on singles; binomial errors):</p>{}",
            html(&header, &rows)
        ));
    }
    s.push_str("</div><nav class=\"toc\"><b>Contents</b><ol>");
    for (id, title) in &w.toc {
        s.push_str(&format!("<li><a href=\"#{id}\">{}</a></li>", esc(title)));
    }
    s.push_str("</ol></nav>");
    s
}

#[cfg(test)]
mod tests {
    use super::file_names;

    #[test]
    fn page_names_are_safe_and_unique() {
        let t: Vec<String> = ["(87) Sylvia", "87_Sylvia", "2004 XY/1", "", "a"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let n = file_names(&t);
        assert_eq!(n["(87) Sylvia"], "_87__Sylvia.html");
        assert_eq!(n["87_Sylvia"], "87_Sylvia.html");
        assert_eq!(n["2004 XY/1"], "2004_XY_1.html");
        assert_eq!(n[""], "_2.html");
        let distinct: std::collections::BTreeSet<&String> = n.values().collect();
        assert_eq!(distinct.len(), t.len());
    }
}
