//! The `sql/` catalog: one question per file, each starting with a header comment whose first
//! line is `-- <name>: <one-line purpose>`, followed by inputs, output columns and units.

use std::path::{Path, PathBuf};

/// Why a catalog folder cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum CatalogError {
    /// The folder or a file in it cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// The failure.
        source: std::io::Error,
    },
    /// A query file lacks its header line.
    #[error("{path}: first line must be `-- {name}: <purpose>`")]
    Header {
        /// The file.
        path: PathBuf,
        /// The name its header must give.
        name: String,
    },
}

/// One named query.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedQuery {
    /// File stem, e.g. `crosstrack_thresholds`.
    pub name: String,
    /// The header's one-line purpose.
    pub purpose: String,
    /// The whole file (header included).
    pub sql: String,
    /// Where it came from.
    pub path: PathBuf,
}

/// The queries of a `sql/` folder, sorted by name.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct QueryCatalog {
    /// The queries.
    pub queries: Vec<NamedQuery>,
}

/// The catalog compiled into binast (the repository's `sql/` folder), so installed binaries
/// carry it; `binast sql --catalog DIR` reads another.
const BUILTIN: &[(&str, &str)] = &[
    (
        "binary_fit_candidates",
        include_str!("../../sql/binary_fit_candidates.sql"),
    ),
    (
        "binary_fit_gallery",
        include_str!("../../sql/binary_fit_gallery.sql"),
    ),
    (
        "cross_technique",
        include_str!("../../sql/cross_technique.sql"),
    ),
    (
        "crosstrack_candidates",
        include_str!("../../sql/crosstrack_candidates.sql"),
    ),
    (
        "crosstrack_thresholds",
        include_str!("../../sql/crosstrack_thresholds.sql"),
    ),
    ("image_status", include_str!("../../sql/image_status.sql")),
    (
        "injection_recovery",
        include_str!("../../sql/injection_recovery.sql"),
    ),
    (
        "injection_recovery_binned",
        include_str!("../../sql/injection_recovery_binned.sql"),
    ),
    (
        "major_axis_candidates",
        include_str!("../../sql/major_axis_candidates.sql"),
    ),
    ("roc_curves", include_str!("../../sql/roc_curves.sql")),
    (
        "selection_effects",
        include_str!("../../sql/selection_effects.sql"),
    ),
    (
        "star_ellipticity_fractions",
        include_str!("../../sql/star_ellipticity_fractions.sql"),
    ),
    ("target_epochs", include_str!("../../sql/target_epochs.sql")),
    (
        "technique_agreement",
        include_str!("../../sql/technique_agreement.sql"),
    ),
];

impl QueryCatalog {
    /// The built-in catalog.
    pub fn builtin() -> QueryCatalog {
        let queries = BUILTIN
            .iter()
            .map(|(name, sql)| NamedQuery {
                name: name.to_string(),
                purpose: header_purpose(sql, name).unwrap_or_default(),
                sql: sql.to_string(),
                path: PathBuf::from(format!("sql/{name}.sql")),
            })
            .collect();
        QueryCatalog { queries }
    }

    /// Reads every `*.sql` file of `dir` except those starting with `_` (the shared
    /// definitions, which the session creates itself). A file without the header line is an
    /// error naming it.
    pub fn read(dir: &Path) -> Result<QueryCatalog, CatalogError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| CatalogError::Io { path, source }
        };
        let rd = std::fs::read_dir(dir).map_err(io(dir))?;
        let mut queries = Vec::new();
        for e in rd.flatten() {
            let p = e.path();
            let hidden = e.file_name().to_string_lossy().starts_with('_');
            if hidden || p.extension().is_none_or(|x| x != "sql") {
                continue;
            }
            let sql = std::fs::read_to_string(&p).map_err(io(&p))?;
            let name = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let Some(purpose) = header_purpose(&sql, &name) else {
                return Err(CatalogError::Header { path: p, name });
            };
            queries.push(NamedQuery {
                name,
                purpose,
                sql,
                path: p,
            });
        }
        queries.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(QueryCatalog { queries })
    }

    /// The query called `name`.
    pub fn get(&self, name: &str) -> Option<&NamedQuery> {
        self.queries.iter().find(|q| q.name == name)
    }
}

/// The purpose from a first line `-- name: purpose`.
pub fn header_purpose(sql: &str, name: &str) -> Option<String> {
    let first = sql.lines().next()?.trim();
    let rest = first.strip_prefix("--")?.trim();
    let (n, purpose) = rest.split_once(':')?;
    (n.trim() == name && !purpose.trim().is_empty()).then(|| purpose.trim().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_catalog_is_the_sql_folder() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sql");
        assert_eq!(
            QueryCatalog::read(&dir)
                .unwrap()
                .queries
                .iter()
                .map(|q| (&q.name, &q.sql))
                .collect::<Vec<_>>(),
            QueryCatalog::builtin()
                .queries
                .iter()
                .map(|q| (&q.name, &q.sql))
                .collect::<Vec<_>>()
        );
        assert!(
            QueryCatalog::builtin()
                .queries
                .iter()
                .all(|q| !q.purpose.is_empty())
        );
    }

    #[test]
    fn header_names_the_query() {
        assert_eq!(
            header_purpose("-- q: what it does\nselect 1", "q").as_deref(),
            Some("what it does")
        );
        assert_eq!(header_purpose("-- other: x\n", "q"), None);
        assert_eq!(header_purpose("select 1", "q"), None);
    }
}
