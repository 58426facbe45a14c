//! The headline of a data folder as typed values: what the field-star filters removed, the
//! top candidates of each technique under the run's own thresholds, and (for a synthetic
//! survey) each technique's completeness and false-positive rate. `binast demo` prints it;
//! a library user reads it instead of parsing query text.

use std::collections::BTreeMap;

use datafusion::arrow::array::RecordBatch;

use super::ReportError;
use super::table::{f64s, i64s, strs};
use crate::query::{QueryCatalog, Session};
use crate::table::runs::Settings;

/// Share of accepted images one field-star ellipticity filter removes.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterShare {
    /// The filter's ellipticity limit.
    pub e_max: f64,
    /// Accepted images it removes, 0–1 (NaN without accepted images).
    pub removed_fraction: f64,
}

/// One ranked target.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Target identifier.
    pub target_id: String,
    /// Images that are hits.
    pub hits: i64,
    /// Techniques (i) and (ii): the hit ratio (0–1); technique (iii): the combined
    /// false-alarm probability (0–1).
    pub score: f64,
}

/// One row of `injection_recovery`.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryRate {
    /// `major_axis`, `crosstrack` or `binary_fit`.
    pub technique: String,
    /// The sample (`singles` for the false-positive rate).
    pub sample: String,
    /// Images in the sample.
    pub n_images: i64,
    /// Flagged fraction, 0–1.
    pub rate: f64,
    /// Its binomial error.
    pub rate_err: f64,
}

/// The headline of a data folder.
#[derive(Debug, Clone, PartialEq)]
pub struct CatalogSummary {
    /// The thresholds the answers used.
    pub settings: Settings,
    /// The field-star filters, loose first.
    pub filters: Vec<FilterShare>,
    /// Technique (i) under the loose filter and loose bin fraction, best first (with hits).
    pub major_axis: Vec<Candidate>,
    /// Technique (ii) in the wide χ² band, best first (with hits).
    pub crosstrack: Vec<Candidate>,
    /// Technique (iii) by combined FAP, best first (with hits; empty without the table).
    pub binary_fit: Vec<Candidate>,
    /// Completeness and false-positive rates (empty without a `truth` table).
    pub recovery: Vec<RecoveryRate>,
}

/// Catalog answers by question name (`major_axis_candidates` → its rows).
pub type Answers = BTreeMap<String, Vec<RecordBatch>>;

impl CatalogSummary {
    /// The catalog questions the summary reads, for a folder holding `tables`.
    pub fn questions(tables: &[String]) -> Vec<&'static str> {
        let has = |t: &str| tables.iter().any(|x| x == t);
        let mut q = vec![
            "star_ellipticity_fractions",
            "major_axis_candidates",
            "crosstrack_candidates",
        ];
        if has("binary_fit") {
            q.push("binary_fit_candidates");
        }
        if has("truth") {
            q.push("injection_recovery");
        }
        q
    }

    /// Runs the catalog questions the summary needs, keeping `top` candidates per technique.
    pub async fn read(
        session: &Session,
        catalog: &QueryCatalog,
        top: usize,
    ) -> Result<CatalogSummary, ReportError> {
        let settings = super::settings_of(session).await?;
        let mut answers = Answers::new();
        for name in Self::questions(&session.tables) {
            answers.insert(name.into(), run(session, catalog, name).await?);
        }
        Ok(Self::from_answers(settings, &answers, top))
    }

    /// The summary from answers already in hand (the report's sections ran the same
    /// questions): a question missing from `answers` contributes nothing.
    pub fn from_answers(settings: Settings, answers: &Answers, top: usize) -> CatalogSummary {
        let none = Vec::new();
        let get = |name: &str| answers.get(name).unwrap_or(&none);
        let ell = get("star_ellipticity_fractions");
        let (e, r) = (f64s(ell, "filter"), f64s(ell, "removed_fraction"));
        let filters = e
            .iter()
            .zip(&r)
            .filter_map(|(e, r)| {
                Some(FilterShare {
                    e_max: (*e)?,
                    removed_fraction: r.unwrap_or(f64::NAN),
                })
            })
            .collect();
        let ma = get("major_axis_candidates");
        let (fe, fb) = (f64s(ma, "star_filter"), f64s(ma, "bin_fraction"));
        let major_axis = candidates(ma, "hit_ratio", top, |i| {
            fe[i] == Some(settings.star_e_loose) && fb[i] == Some(settings.bin_fraction_loose)
        });
        let ct = get("crosstrack_candidates");
        let lo = f64s(ct, "level_lo");
        let crosstrack = candidates(ct, "hit_ratio", top, |i| {
            lo[i] == Some(settings.chi2_quantiles.0)
        });
        let binary_fit = candidates(get("binary_fit_candidates"), "combined_fap", top, |_| true);
        let recovery = recovery(get("injection_recovery"));
        CatalogSummary {
            settings,
            filters,
            major_axis,
            crosstrack,
            binary_fit,
            recovery,
        }
    }
}

/// Runs catalog question `name` over `session`.
pub(super) async fn run(
    session: &Session,
    catalog: &QueryCatalog,
    name: &str,
) -> Result<Vec<RecordBatch>, ReportError> {
    let q = catalog
        .get(name)
        .ok_or_else(|| ReportError::MissingQuery(name.into()))?;
    session
        .run(&q.sql)
        .await
        .map_err(|source| ReportError::Query {
            name: name.into(),
            source,
        })
}

/// The first `top` rows (in the query's rank order) that `keep` accepts and have hits.
fn candidates(
    b: &[RecordBatch],
    score: &str,
    top: usize,
    keep: impl Fn(usize) -> bool,
) -> Vec<Candidate> {
    let (t, h, s) = (strs(b, "target_id"), i64s(b, "hits"), f64s(b, score));
    (0..t.len())
        .filter(|&i| keep(i) && h[i].is_some_and(|h| h > 0))
        .take(top)
        .map(|i| Candidate {
            target_id: t[i].clone(),
            hits: h[i].unwrap_or(0),
            score: s[i].unwrap_or(f64::NAN),
        })
        .collect()
}

fn recovery(b: &[RecordBatch]) -> Vec<RecoveryRate> {
    let (tech, sample) = (strs(b, "technique"), strs(b, "sample"));
    let (n, rate, err) = (i64s(b, "n_images"), f64s(b, "rate"), f64s(b, "rate_err"));
    (0..tech.len())
        .map(|i| RecoveryRate {
            technique: tech[i].clone(),
            sample: sample[i].clone(),
            n_images: n[i].unwrap_or(0),
            rate: rate[i].unwrap_or(f64::NAN),
            rate_err: err[i].unwrap_or(f64::NAN),
        })
        .collect()
}
