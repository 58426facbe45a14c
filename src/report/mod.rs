//! `binast report`: a self-contained HTML report (inline SVG figures) over a data folder, with
//! every table it shows also written as CSV and Markdown (design §2: report uses query).
//!
//! Sections: images and filters; technique (i) candidates (paper table 3) and a baseline
//! hex-bin map with the top candidate's measurements (fig. 11); technique (ii) candidates
//! (table 4) and the top anomalous profiles against their star models (fig. 12); technique
//! (iii) candidates and a gallery of its strongest images as stamps ([`stamps`]); selection
//! effects of both techniques by seeing, V, trail length and angle (figs. 13–16); the
//! cross-technique ranking and agreement; and, for a synthetic survey with a `truth` table,
//! injection–recovery with completeness curves. The page opens with a summary (images,
//! acceptance, each technique's best targets linked to their candidate pages, [`candidates`])
//! and a table of contents; tables sort by a click on a column; every figure's data is a CSV
//! file next to its SVG.

pub mod candidates;
pub mod plots;
pub mod stamps;
pub mod summary;
pub mod table;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use datafusion::arrow::array::RecordBatch;

use crate::kernels::baseline::BaselineMap;
use crate::query::{QueryCatalog, QueryError, Session};
use crate::table::runs::Settings;
use table::{bools, esc, f64s, html, i64s, lists, markdown, rows, strs};

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A query failed.
    #[error("query `{name}`: {source}")]
    Query {
        /// Catalog name.
        name: String,
        /// The failure.
        source: QueryError,
    },
    /// A query the report needs is not in the catalog.
    #[error("the catalog has no query `{0}`")]
    MissingQuery(String),
    /// Writing an output file failed.
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// Drawing a figure failed.
    #[error(transparent)]
    Plot(#[from] plots::PlotError),
}

/// What was written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReportSummary {
    /// The HTML file.
    pub html: PathBuf,
    /// Tables written (CSV and Markdown), by query name, with their row counts.
    pub tables: BTreeMap<String, usize>,
    /// Figures drawn.
    pub figures: usize,
    /// Candidate pages written (`candidates/*.html`).
    pub pages: usize,
}

const TEMPLATE: &str = include_str!("../../reports/template.html");

struct Writer<'a> {
    session: &'a Session,
    catalog: &'a QueryCatalog,
    out: PathBuf,
    summary: ReportSummary,
    body: String,
    settings: Settings,
    /// Sections as (anchor, title), for the table of contents.
    toc: Vec<(String, String)>,
    /// Images in the folder and accepted ones (`image_status`).
    images: (i64, i64),
    /// Every catalog answer the sections asked for, by question: the summary at the top
    /// reads them rather than asking again.
    answers: summary::Answers,
}

impl Writer<'_> {
    async fn query(&mut self, name: &str) -> Result<Vec<RecordBatch>, ReportError> {
        let purpose = match self.catalog.get(name) {
            Some(q) => q.purpose.clone(),
            None => return Err(ReportError::MissingQuery(name.into())),
        };
        let b = summary::run(self.session, self.catalog, name).await?;
        let (h, r) = rows(&b);
        let dir = self.out.join("tables");
        write(&dir.join(format!("{name}.csv")), &table::csv(&h, &r))?;
        write(
            &dir.join(format!("{name}.md")),
            &format!("<!-- {} -->\n\n{}", purpose, markdown(&h, &r)),
        )?;
        self.summary.tables.insert(name.into(), r.len());
        self.answers.insert(name.into(), b.clone());
        Ok(b)
    }

    /// Writes `figures/NAME.svg` and, next to it, the figure's data as `figures/NAME.csv`
    /// (both under `dir`, the page's folder relative to the report's); returns the inline
    /// figure with its caption and a link to the data.
    fn figure(
        &mut self,
        dir: &str,
        name: &str,
        svg: String,
        caption: &str,
        data: &str,
    ) -> Result<String, ReportError> {
        let figures = self.out.join(dir).join("figures");
        write(&figures.join(format!("{name}.svg")), &svg)?;
        write(&figures.join(format!("{name}.csv")), data)?;
        self.summary.figures += 1;
        let inline = svg.find("<svg").map_or(svg.as_str(), |i| &svg[i..]);
        Ok(format!(
            "<figure>{inline}<figcaption>{} <a href=\"figures/{name}.csv\">data (CSV)</a></figcaption></figure>",
            esc(caption)
        ))
    }

    fn section(&mut self, title: &str) {
        let id = format!("s{}", self.toc.len() + 1);
        self.body
            .push_str(&format!("<h2 id=\"{id}\">{}</h2>\n", esc(title)));
        self.toc.push((id, title.to_string()));
    }

    fn table(&mut self, b: &[RecordBatch], limit: usize) {
        let (h, r) = rows(b);
        let shown: Vec<Vec<String>> = r.iter().take(limit).cloned().collect();
        self.body.push_str(&html(&h, &shown));
        if r.len() > limit {
            self.body.push_str(&format!(
                "<p class=\"note\">{} of {} rows shown; all in tables/.</p>",
                limit,
                r.len()
            ));
        }
    }
}

fn write(path: &Path, text: &str) -> Result<(), ReportError> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| ReportError::Io(d.to_path_buf(), e))?;
    }
    crate::table::write_file_atomic(path, text.as_bytes()).map_err(|e| match e {
        crate::table::TableError::Io { path, source } => ReportError::Io(path, source),
        other => ReportError::Plot(plots::PlotError(other.to_string())),
    })
}

/// Top-`n` targets per column of a candidate list, laid out as in the paper's tables 3 and 4:
/// one column per `group` value, "target (hits, ratio)" per rank.
fn paper_layout(b: &[RecordBatch], group_cols: &[&str], n: usize) -> String {
    // Each group column read once; a row's group is its values joined.
    let columns: Vec<Vec<String>> = group_cols.iter().map(|c| strs(b, c)).collect();
    let n_rows = b.iter().map(|x| x.num_rows()).sum::<usize>();
    let groups: Vec<String> = (0..n_rows)
        .map(|i| {
            columns
                .iter()
                .map(|c| c[i].as_str())
                .collect::<Vec<_>>()
                .join(" · ")
        })
        .collect();
    let targets = strs(b, "target_id");
    let hits = i64s(b, "hits");
    let ratio = f64s(b, "hit_ratio");
    let mut cols: Vec<(String, Vec<String>)> = Vec::new();
    for i in 0..groups.len() {
        let Some(h) = hits[i].filter(|&h| h > 0) else {
            continue;
        };
        let entry = format!("{} ({h}, {:.2})", targets[i], ratio[i].unwrap_or(0.0));
        match cols.iter_mut().find(|c| c.0 == groups[i]) {
            Some(c) if c.1.len() < n => c.1.push(entry),
            Some(_) => {}
            None => cols.push((groups[i].clone(), vec![entry])),
        }
    }
    if cols.is_empty() {
        return "<p class=\"note\">No target has a hit.</p>".into();
    }
    let header: Vec<String> = std::iter::once("rank".to_string())
        .chain(cols.iter().map(|c| c.0.clone()))
        .collect();
    let depth = cols.iter().map(|c| c.1.len()).max().unwrap_or(0);
    let body: Vec<Vec<String>> = (0..depth)
        .map(|k| {
            std::iter::once((k + 1).to_string())
                .chain(cols.iter().map(|c| c.1.get(k).cloned().unwrap_or_default()))
                .collect()
        })
        .collect();
    html(&header, &body)
}

/// The thresholds of the folder, as a report error when they cannot be read.
pub(crate) async fn settings_of(session: &Session) -> Result<Settings, ReportError> {
    session
        .settings()
        .await
        .map_err(|source| ReportError::Query {
            name: "settings".into(),
            source,
        })
}

/// Best targets per technique in the summary (and so candidate pages per technique).
const SUMMARY_TOP: usize = 5;

/// Writes the report for the tables of `session` into `out`.
pub async fn build(
    session: &Session,
    catalog: &QueryCatalog,
    baselines: Option<&[BaselineMap]>,
    out: &Path,
) -> Result<ReportSummary, ReportError> {
    let settings = settings_of(session).await?;
    let mut w = Writer {
        session,
        catalog,
        out: out.to_path_buf(),
        summary: ReportSummary::default(),
        body: String::new(),
        settings,
        toc: Vec::new(),
        images: (0, 0),
        answers: summary::Answers::new(),
    };
    let has = |t: &str| session.tables.iter().any(|x| x == t);
    images_section(&mut w).await?;
    major_axis_section(&mut w, baselines).await?;
    crosstrack_section(&mut w).await?;
    if has("binary_fit") {
        binary_fit_section(&mut w).await?;
    }
    selection_section(&mut w).await?;
    together_section(&mut w, has("binary_fit")).await?;
    if has("truth") {
        injection_section(&mut w).await?;
    }
    let headline = headline(&mut w).await?;
    let pages = if has("binary_fit") {
        let targets = candidates::targets(&headline);
        candidates::write_pages(&mut w, &headline, &targets).await?
    } else {
        BTreeMap::new()
    };
    w.summary.pages = pages.len();
    let front = candidates::front_matter(&w, &headline, &pages);
    let path = out.join("report.html");
    write(
        &path,
        &page("binast report", session, &format!("{front}{}", w.body)),
    )?;
    w.summary.html = path;
    Ok(w.summary)
}

/// The summary at the top, from the sections' answers (any question they did not ask is
/// asked here, its table not written).
async fn headline(w: &mut Writer<'_>) -> Result<summary::CatalogSummary, ReportError> {
    for name in summary::CatalogSummary::questions(&w.session.tables) {
        if !w.answers.contains_key(name) {
            let b = summary::run(w.session, w.catalog, name).await?;
            w.answers.insert(name.into(), b);
        }
    }
    Ok(summary::CatalogSummary::from_answers(
        w.settings,
        &w.answers,
        SUMMARY_TOP,
    ))
}

/// A whole HTML page of the report's template.
fn page(title: &str, session: &Session, body: &str) -> String {
    TEMPLATE
        .replace("{{title}}", &esc(title))
        .replace(
            "{{generated}}",
            &esc(&format!(
                "binast {} · tables: {}",
                env!("CARGO_PKG_VERSION"),
                session.tables.join(", ")
            )),
        )
        .replace("{{body}}", body)
}

/// The cross-technique ranking and the techniques' agreement.
async fn together_section(w: &mut Writer<'_>, has_binary_fit: bool) -> Result<(), ReportError> {
    w.section("The techniques together");
    if has_binary_fit {
        let cross = w.query("cross_technique").await?;
        w.body.push_str("<p>Combined rank: Stouffer's Σz/√k over the k techniques that measured the target, each z the technique's binomial z-score against its overall hit rate.</p>");
        w.table(&cross, 15);
    } else {
        w.body.push_str("<p>No <code>binary_fit</code> table (measured before technique (iii)): no combined ranking.</p>");
    }
    let agree = w.query("technique_agreement").await?;
    w.table(&agree, 4);
    Ok(())
}

/// Image statuses and the field-star filters.
async fn images_section(w: &mut Writer<'_>) -> Result<(), ReportError> {
    w.section("Images");
    let status = w.query("image_status").await?;
    let (names, n) = (strs(&status, "status"), i64s(&status, "n_images"));
    let total = n.iter().flatten().sum();
    let ok = names
        .iter()
        .zip(&n)
        .filter(|(s, _)| s.as_str() == "ok")
        .filter_map(|(_, n)| *n)
        .sum();
    w.images = (total, ok);
    w.table(&status, 40);
    let ell = w.query("star_ellipticity_fractions").await?;
    w.body.push_str(&format!(
        "<h3>Field-star ellipticity filters</h3><p>This run's limits: e &lt; {} and e &lt; {}. \
         The paper removed 73 % (0.02) and 94 % (0.01) of PS1 images.</p>",
        w.settings.star_e_loose, w.settings.star_e_strict
    ));
    w.table(&ell, 10);
    Ok(())
}

/// Technique (i): the paper's table 3 and the top candidate on its baseline map (fig. 11).
async fn major_axis_section(
    w: &mut Writer<'_>,
    baselines: Option<&[BaselineMap]>,
) -> Result<(), ReportError> {
    w.section("Technique (i): PSF major-axis orientation");
    let ma = w.query("major_axis_candidates").await?;
    w.body
        .push_str("<h3>Candidates (paper table 3 layout: target (hits, hit ratio))</h3>");
    w.body
        .push_str(&paper_layout(&ma, &["star_filter", "bin_fraction"], 5));
    let Some(maps) = baselines.filter(|m| !m.is_empty()) else {
        return Ok(());
    };
    let Some(t) = strs(&ma, "target_id").into_iter().next() else {
        return Ok(());
    };
    let pts = w
        .session
        .run(&format!(
            "SELECT a.trail_len_px, a.residual_rad, a.baseline_amplitude_dn, a.baseline_fwhm_px, \
             a.bin_count < s.bin_fraction_loose * a.mean_bin_count AS hit \
             FROM major_axis a CROSS JOIN settings s WHERE a.target_id = '{}' AND a.bin_count IS NOT NULL",
            t.replace('\'', "''")
        ))
        .await
        .map_err(|source| ReportError::Query {
            name: "top candidate".into(),
            source,
        })?;
    let (amp, fw) = (
        f64s(&pts, "baseline_amplitude_dn"),
        f64s(&pts, "baseline_fwhm_px"),
    );
    let map = maps
        .iter()
        .find(|m| {
            Some(m.amplitude_dn) == amp.first().copied().flatten()
                && Some(m.fwhm_px) == fw.first().copied().flatten()
        })
        .unwrap_or(&maps[0]);
    let p: Vec<(f64, f64, bool)> = f64s(&pts, "trail_len_px")
        .into_iter()
        .zip(f64s(&pts, "residual_rad"))
        .zip(bools(&pts, "hit"))
        .filter_map(|((x, y), h)| Some((x?, y?, h.unwrap_or(false))))
        .collect();
    let svg = plots::hexmap(
        &format!(
            "{t} on the A = {:.0} DN, FWHM = {:.1} px baseline",
            map.amplitude_dn, map.fwhm_px
        ),
        map,
        &p,
    )?;
    let caption = format!(
        "Baseline hex-bin map of solitary asteroids (darker: more) with the measurements of {t} (red: hits below {} of the mean cell count), as the paper's fig. 11.",
        w.settings.bin_fraction_loose
    );
    let data = data_csv(
        &["trail_len_px", "residual_rad", "hit"],
        p.iter()
            .map(|&(x, y, h)| vec![num(x), num(y), h.to_string()]),
    );
    let fig = w.figure("", "hexmap_top_candidate", svg, &caption, &data)?;
    w.body.push_str(&format!("<div class=\"figs\">{fig}</div>"));
    Ok(())
}

/// Technique (ii): thresholds, the paper's table 4 and the most anomalous profiles (fig. 12).
async fn crosstrack_section(w: &mut Writer<'_>) -> Result<(), ReportError> {
    w.section("Technique (ii): cross-track profiles");
    let th = w.query("crosstrack_thresholds").await?;
    w.table(&th, 5);
    let ct = w.query("crosstrack_candidates").await?;
    w.body
        .push_str("<h3>Candidates (paper table 4 layout: target (hits, hit ratio))</h3>");
    w.body
        .push_str(&paper_layout(&ct, &["level_lo", "level_hi"], 5));
    let prof = w
        .session
        .run(
            "SELECT c.image_id, c.target_id, x.chi2, c.bin_px, c.profile, c.model, c.model_sigma \
             FROM crosstrack c JOIN crosstrack_anomalies x ON c.row = x.row \
             WHERE x.anomalous ORDER BY x.chi2 DESC, c.image_id LIMIT 3",
        )
        .await
        .map_err(|source| ReportError::Query {
            name: "top profiles".into(),
            source,
        })?;
    let (ids, tg, chi, bin) = (
        strs(&prof, "image_id"),
        strs(&prof, "target_id"),
        f64s(&prof, "chi2"),
        f64s(&prof, "bin_px"),
    );
    let (pv, mv, sv) = (
        lists(&prof, "profile"),
        lists(&prof, "model"),
        lists(&prof, "model_sigma"),
    );
    let mut figs = String::new();
    for k in 0..ids.len() {
        let svg = plots::profile(
            &format!("{} χ² = {:.2}", tg[k], chi[k].unwrap_or(f64::NAN)),
            bin[k].unwrap_or(0.2),
            &pv[k],
            &mv[k],
            &sv[k],
        )?;
        let c = 0.5 * (pv[k].len() as f64 - 1.0);
        let data = data_csv(
            &["offset_px", "target_dn", "model_dn", "model_sigma_dn"],
            (0..pv[k].len()).map(|i| {
                let at = |v: &[f64]| v.get(i).map_or(String::new(), |&x| num(x));
                vec![
                    num((i as f64 - c) * bin[k].unwrap_or(0.2)),
                    at(&pv[k]),
                    at(&mv[k]),
                    at(&sv[k]),
                ]
            }),
        );
        figs.push_str(&w.figure(
            "",
            &format!("profile_{k}"),
            svg,
            &format!(
                "{}: target profile against the field-star model (fig. 12).",
                ids[k]
            ),
            &data,
        )?);
    }
    if !figs.is_empty() {
        let (lo, _, hi) = w.settings.chi2_quantiles;
        w.body.push_str(&format!(
            "<h3>Most anomalous profiles in the {}–{} % band ({} χ²)</h3><div class=\"figs\">{figs}</div>",
            100.0 * lo,
            100.0 * hi,
            w.settings.chi2_statistic.replace('_', "-"),
        ));
    }
    Ok(())
}

/// Technique (iii): the per-target table.
async fn binary_fit_section(w: &mut Writer<'_>) -> Result<(), ReportError> {
    w.section("Technique (iii): empirical-PSF single-versus-binary fit");
    w.body.push_str(&format!(
        "<p>Each accepted image's target fitted as one and as two trailed sources with a PSF built \
         from its own field stars (no ellipticity filter). p_single is the false-alarm probability of \
         Δχ² = χ²_single − χ²_binary against singles simulated with the image's own PSF and noise; \
         a target's combined FAP is Fisher's combination of its images' p_single. \
         Separation and Δm are medians over the images with p_single &lt; {}.</p>",
        w.settings.binary_fit_p_max
    ));
    let bf = w.query("binary_fit_candidates").await?;
    w.table(&bf, 15);
    gallery(w).await
}

/// How to read a stamp figure (the gallery's and the candidate pages').
const STAMP_KEY: &str = "the target's pixels (image − background), its fitted single and \
    binary models on the same asinh stretch, and the residuals of each in units of each \
    pixel's noise (blue −5σ, white 0, red +5σ; amber: pixels no fit may use). Pixel rows run \
    upwards. A real companion leaves a dipole in data − single and nothing in data − binary.";

/// Technique (iii)'s strongest images as pictures (`binary_fit_gallery`).
async fn gallery(w: &mut Writer<'_>) -> Result<(), ReportError> {
    let g = w.query("binary_fit_gallery").await?;
    let (targets, images) = (strs(&g, "target_id"), strs(&g, "image_id"));
    if targets.is_empty() {
        w.body
            .push_str("<p>No image is a hit with stamps: no gallery.</p>");
        return Ok(());
    }
    w.body.push_str(&format!(
        "<h3>Gallery: the strongest images</h3><p>Per target its image of smallest p_single: \
         {STAMP_KEY}</p>"
    ));
    let figs = stamp_figures(w, &g, "", "gallery", |k| {
        format!("{}. {} ({})", k + 1, targets[k], images[k])
    })?;
    w.body.push_str(&figs);
    Ok(())
}

/// The five-panel stamp figure of each row of `g` (columns of `binary_fit_gallery`:
/// p_single, delta_chi2, separation_px, delta_mag, stamp_x0, stamp_y0, stamp_width,
/// stamp_data, stamp_single, stamp_binary, stamp_sigma), as `{prefix}_{k+1}` under `dir`,
/// each captioned by `label(k)` and its fit; the figures' CSV holds every pixel.
fn stamp_figures(
    w: &mut Writer<'_>,
    g: &[RecordBatch],
    dir: &str,
    prefix: &str,
    label: impl Fn(usize) -> String,
) -> Result<String, ReportError> {
    let (p, dchi2) = (f64s(g, "p_single"), f64s(g, "delta_chi2"));
    let (sep, dm) = (f64s(g, "separation_px"), f64s(g, "delta_mag"));
    let [x0, y0, width] = ["stamp_x0", "stamp_y0", "stamp_width"].map(|c| i64s(g, c));
    let [data, single, binary, sigma] =
        ["stamp_data", "stamp_single", "stamp_binary", "stamp_sigma"].map(|c| lists(g, c));
    let mut out = String::new();
    for k in 0..p.len() {
        let stamp = stamps::Stamp {
            width: width[k].unwrap_or(0).max(0) as usize,
            data: &data[k],
            single: &single[k],
            binary: &binary[k],
            sigma: &sigma[k],
        };
        let f = |v: Option<f64>, d: usize| v.map_or("—".into(), |v| format!("{v:.d$}"));
        let caption = format!(
            "{}: p_single {}, Δχ² {}, companion at {} px, Δm {} mag.",
            label(k),
            p[k].map_or("—".into(), |v| if v > 0.0 {
                format!("{v:.2e}")
            } else {
                "< 1e-300 (beyond double precision)".into()
            }),
            f(dchi2[k], 1),
            f(sep[k], 2),
            f(dm[k], 2)
        );
        let csv = stamps::pixels_csv(&stamp, x0[k].unwrap_or(0), y0[k].unwrap_or(0));
        out.push_str(&w.figure(
            dir,
            &format!("{prefix}_{}", k + 1),
            stamps::gallery_row(&stamp)?,
            &caption,
            &csv,
        )?);
    }
    Ok(out)
}

/// Selection effects of both techniques (paper figs. 13–16).
async fn selection_section(w: &mut Writer<'_>) -> Result<(), ReportError> {
    w.section("Selection effects (paper figs. 13–16)");
    let se = w.query("selection_effects").await?;
    let (var, tech) = (strs(&se, "variable"), strs(&se, "technique"));
    let (lo, hi, fa, fan) = (
        f64s(&se, "bin_lo"),
        f64s(&se, "bin_hi"),
        f64s(&se, "frac_all"),
        f64s(&se, "frac_anomalous"),
    );
    let mut figs = String::new();
    for (v, label) in [
        ("seeing_px", "seeing FWHM (px)"),
        ("vmag", "V (mag)"),
        ("trail_px", "trail length (px)"),
        ("trail_angle_deg", "trail angle (deg)"),
    ] {
        for t in ["major_axis", "crosstrack"] {
            let bins: Vec<(f64, f64, f64, f64)> = (0..var.len())
                .filter(|&i| var[i] == v && tech[i] == t)
                .filter_map(|i| Some((lo[i]?, hi[i]?, fa[i]?, fan[i].unwrap_or(0.0))))
                .collect();
            if bins.is_empty() {
                continue;
            }
            let svg = plots::histogram_pair(&format!("{t}: {label}"), label, &bins)?;
            let data = data_csv(
                &["bin_lo", "bin_hi", "frac_all", "frac_anomalous"],
                bins.iter()
                    .map(|&(a, b, c, d)| vec![num(a), num(b), num(c), num(d)]),
            );
            figs.push_str(&w.figure(
                "",
                &format!("selection_{v}_{t}"),
                svg,
                &format!("{t}: distribution of anomalous vs all measurements by {label}."),
                &data,
            )?);
        }
    }
    w.body
        .push_str(&format!("<div class=\"figs\">{figs}</div>"));

    Ok(())
}

/// Completeness and false-positive rates against the synthetic truth.
async fn injection_section(w: &mut Writer<'_>) -> Result<(), ReportError> {
    {
        w.section("Injection–recovery (synthetic truth)");
        let ir = w.query("injection_recovery").await?;
        w.table(&ir, 10);
        let irb = w.query("injection_recovery_binned").await?;
        let (var, tech) = (strs(&irb, "variable"), strs(&irb, "technique"));
        let (lo, hi) = (f64s(&irb, "bin_lo"), f64s(&irb, "bin_hi"));
        let (c, ce) = (f64s(&irb, "completeness"), f64s(&irb, "completeness_err"));
        let mut figs = String::new();
        for (v, label) in [
            ("separation_px", "separation (px)"),
            ("contrast_mag", "contrast (mag)"),
        ] {
            let series: Vec<plots::RateSeries> = ["major_axis", "crosstrack", "binary_fit"]
                .iter()
                .map(|t| {
                    let pts = (0..var.len())
                        .filter(|&i| var[i] == v && tech[i] == *t)
                        .filter_map(|i| {
                            Some((0.5 * (lo[i]? + hi[i]?), c[i]?, ce[i].unwrap_or(0.0)))
                        })
                        .collect();
                    (t.to_string(), pts)
                })
                .collect();
            let svg = plots::rates(&format!("completeness by {label}"), label, &series)?;
            let data = data_csv(
                &["technique", v, "completeness", "completeness_err"],
                series.iter().flat_map(|(t, pts)| {
                    pts.iter()
                        .map(move |&(x, c, e)| vec![t.clone(), num(x), num(c), num(e)])
                }),
            );
            figs.push_str(&w.figure(
                "",
                &format!("completeness_{v}"),
                svg,
                &format!(
                    "Completeness of each technique on injected binaries by {label}, binomial errors."
                ),
                &data,
            )?);
        }
        figs.push_str(&roc_figure(w).await?);
        w.body
            .push_str(&format!("<div class=\"figs\">{figs}</div>"));
    }
    Ok(())
}

/// The ROC curves of the three techniques (`roc_curves`), their areas in the legend.
async fn roc_figure(w: &mut Writer<'_>) -> Result<String, ReportError> {
    let roc = w.query("roc_curves").await?;
    let (tech, tpr, fpr, auc) = (
        strs(&roc, "technique"),
        f64s(&roc, "tpr"),
        f64s(&roc, "fpr"),
        f64s(&roc, "auc"),
    );
    let curves: Vec<plots::RocCurve> = ["major_axis", "crosstrack", "binary_fit"]
        .iter()
        .filter_map(|t| {
            let rows: Vec<usize> = (0..tech.len()).filter(|&i| tech[i] == *t).collect();
            let area = auc[*rows.first()?]?;
            let pts = rows
                .iter()
                .filter_map(|&i| Some((fpr[i]?, tpr[i]?)))
                .collect();
            Some((format!("{t} (AUC {area:.2})"), pts))
        })
        .collect();
    if curves.is_empty() {
        return Ok(String::new());
    }
    let svg = plots::roc("ROC: injected binaries against singles", &curves)?;
    let data = data_csv(
        &["curve", "fpr", "tpr"],
        curves.iter().flat_map(|(label, pts)| {
            pts.iter()
                .map(move |&(f, t)| vec![label.clone(), num(f), num(t)])
        }),
    );
    w.figure(
        "",
        "roc",
        svg,
        "Each technique's own statistic (bin-count ratio, χ², p_single) thresholded at every value: completeness on binary images against the false-positive rate on single ones; the area is the probability that a binary image outscores a single one.",
        &data,
    )
}

/// CSV text of a figure's data: `header`, then `rows`.
fn data_csv(header: &[&str], rows: impl Iterator<Item = Vec<String>>) -> String {
    let header: Vec<String> = header.iter().map(|h| h.to_string()).collect();
    table::csv(&header, &rows.collect::<Vec<_>>())
}

/// A number in a figure's CSV: shortest exact text, empty when not finite.
fn num(v: f64) -> String {
    if v.is_finite() {
        v.to_string()
    } else {
        String::new()
    }
}
