//! Static-source catalogue and the contamination check (paper §6): a catalogued source within
//! `radius_arcsec` of the target that is not flagged as a solar-system or suspect detection,
//! and less than `max_delta_mag` fainter than the target, contaminates the measurement.
//!
//! CSV columns `ra`, `dec` (deg), `mag`, `flags` (free words such as `sso`, `suspect`;
//! optional). Sources are kept sorted by Dec so a query scans only a narrow band.

use std::path::Path;

use crate::core::angle::wrap_degrees;
use crate::core::config::ContaminationConfig;

/// One catalogue source.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    /// RA, deg.
    pub ra_deg: f64,
    /// Dec, deg.
    pub dec_deg: f64,
    /// Magnitude (the catalogue's band).
    pub mag: f64,
    /// Lower-case flag words.
    pub flags: Vec<String>,
}

/// A catalogue sorted by declination.
#[derive(Debug, Clone, Default)]
pub struct StaticSources {
    sources: Vec<Source>,
}

/// Why a catalogue cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct StaticSourcesError {
    /// The file.
    pub path: std::path::PathBuf,
    /// What is wrong (with the line).
    pub reason: String,
}

impl StaticSources {
    /// Builds a catalogue from sources.
    pub fn new(mut sources: Vec<Source>) -> StaticSources {
        sources.sort_by(|a, b| a.dec_deg.total_cmp(&b.dec_deg));
        StaticSources { sources }
    }

    /// Number of sources.
    pub fn len(&self) -> usize {
        self.sources.len()
    }

    /// Whether the catalogue is empty.
    pub fn is_empty(&self) -> bool {
        self.sources.is_empty()
    }

    /// The sources, sorted by declination.
    pub fn sources(&self) -> &[Source] {
        &self.sources
    }

    /// Reads a CSV catalogue; a malformed row is an error naming its line (a catalogue that
    /// is partly wrong must not silently pass contaminated images).
    pub fn read_csv(path: &Path) -> Result<StaticSources, StaticSourcesError> {
        let file = std::fs::File::open(path).map_err(|e| StaticSourcesError {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        StaticSources::from_csv(path, std::io::BufReader::new(file))
    }

    /// Parses CSV catalogue text from `data`; `path` names it in errors. RA is wrapped into
    /// [0°, 360°); a Dec outside [−90°, 90°] or a non-finite number is an error naming the
    /// line.
    pub fn from_csv(
        path: &Path,
        data: impl std::io::Read,
    ) -> Result<StaticSources, StaticSourcesError> {
        let fail = |reason: String| StaticSourcesError {
            path: path.to_path_buf(),
            reason,
        };
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(data);
        let header: Vec<String> = rdr
            .headers()
            .map_err(|e| fail(e.to_string()))?
            .iter()
            .map(|h| h.to_ascii_lowercase())
            .collect();
        let col = |name: &str| header.iter().position(|h| h == name);
        let (ra, dec, mag) = match (col("ra"), col("dec"), col("mag")) {
            (Some(a), Some(b), Some(c)) => (a, b, c),
            _ => {
                return Err(fail(format!(
                    "needs columns ra, dec, mag (has {})",
                    header.join(", ")
                )));
            }
        };
        let flags = col("flags");
        let mut sources = Vec::new();
        for rec in rdr.records() {
            let r = rec.map_err(|e| fail(e.to_string()))?;
            let line = r.position().map_or(0, |p| p.line());
            let num = |i: usize, name: &str| -> Result<f64, StaticSourcesError> {
                let t = r.get(i).unwrap_or("");
                t.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        fail(format!("line {line}, column {name}: `{t}` is not a number"))
                    })
            };
            let (ra_deg, dec_deg) = (num(ra, "ra")?, num(dec, "dec")?);
            if !(-90.0..=90.0).contains(&dec_deg) {
                return Err(fail(format!(
                    "line {line}, column dec: {dec_deg} is outside [−90, 90]"
                )));
            }
            sources.push(Source {
                ra_deg: wrap_degrees(ra_deg),
                dec_deg,
                mag: num(mag, "mag")?,
                flags: flags
                    .and_then(|i| r.get(i))
                    .unwrap_or("")
                    .split(|c: char| c == '|' || c == ';' || c.is_whitespace() || c == ',')
                    .filter(|w| !w.is_empty())
                    .map(|w| w.to_ascii_lowercase())
                    .collect(),
            });
        }
        Ok(StaticSources::new(sources))
    }

    /// Sources within `radius_arcsec` of (RA, Dec), with their separations in arcsec.
    pub fn near(&self, ra_deg: f64, dec_deg: f64, radius_arcsec: f64) -> Vec<(&Source, f64)> {
        let r = radius_arcsec / 3600.0;
        let lo = self.sources.partition_point(|s| s.dec_deg < dec_deg - r);
        self.sources[lo..]
            .iter()
            .take_while(|s| s.dec_deg <= dec_deg + r)
            .filter_map(|s| {
                let sep = separation_arcsec(ra_deg, dec_deg, s.ra_deg, s.dec_deg);
                (sep <= radius_arcsec).then_some((s, sep))
            })
            .collect()
    }

    /// The contaminants of a target at (RA, Dec) of magnitude `vmag` (any unflagged source
    /// within the radius when `vmag` is unknown).
    pub fn contaminants(
        &self,
        ra_deg: f64,
        dec_deg: f64,
        vmag: Option<f64>,
        cfg: &ContaminationConfig,
    ) -> Vec<(&Source, f64)> {
        self.near(ra_deg, dec_deg, cfg.radius_arcsec)
            .into_iter()
            .filter(|(s, sep)| {
                cfg.contaminates(*sep, s.mag, s.flags.iter().map(|f| f.as_str()), vmag)
            })
            .collect()
    }
}

pub use crate::core::angle::separation_arcsec;

/// Position angle of (ra2, dec2) seen from (ra1, dec1), degrees east of north in [0, 360).
pub fn position_angle_deg(ra1: f64, dec1: f64, ra2: f64, dec2: f64) -> f64 {
    let (d1, d2) = (dec1.to_radians(), dec2.to_radians());
    let da = (ra2 - ra1).to_radians();
    let pa = (da.sin() * d2.cos())
        .atan2(d1.cos() * d2.sin() - d1.sin() * d2.cos() * da.cos())
        .to_degrees();
    crate::core::angle::wrap_degrees(pa)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_angles_point_east_of_north() {
        let north = position_angle_deg(10.0, 20.0, 10.0, 20.001);
        let east = position_angle_deg(10.0, 20.0, 10.001, 20.0);
        let south_west = position_angle_deg(10.0, 20.0, 9.999, 19.999);
        assert!(
            north.abs() < 1e-6 || (north - 360.0).abs() < 1e-6,
            "{north}"
        );
        assert!((east - 90.0).abs() < 1e-3, "{east}");
        assert!(south_west > 180.0 && south_west < 270.0, "{south_west}");
    }

    #[test]
    fn contaminants_follow_the_papers_rule() {
        let s = |ra, dec, mag, f: &str| Source {
            ra_deg: ra,
            dec_deg: dec,
            mag,
            flags: f.split_whitespace().map(String::from).collect(),
        };
        let c = StaticSources::new(vec![
            s(10.0, 20.0 + 1.0 / 3600.0, 18.0, ""), // 1″, 3 mag fainter: contaminates
            s(10.0, 20.0 + 2.0 / 3600.0, 21.0, ""), // 6 mag fainter: harmless
            s(10.0, 20.0, 15.0, "sso"),             // the target itself
            s(10.0 + 4.0 / 3600.0, 20.0, 12.0, ""), // 3.76″ away: outside
        ]);
        let cfg = ContaminationConfig::default();
        let hits = c.contaminants(10.0, 20.0, Some(15.0), &cfg);
        assert_eq!(hits.len(), 1);
        assert!((hits[0].1 - 1.0).abs() < 1e-6);
        assert_eq!(c.contaminants(10.0, 20.0, None, &cfg).len(), 2);
        assert!((separation_arcsec(0.0, 0.0, 1.0 / 3600.0, 0.0) - 1.0).abs() < 1e-9);
    }
}
