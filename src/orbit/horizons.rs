//! JPL Horizons observer-table replies (CSV mode, `CSV_FORMAT=YES`, `ANG_FORMAT=DEG`): the
//! target's sky position, its non-sidereal rate and brightness at each tabulated time, and
//! linear interpolation to an image's mid-exposure time.
//!
//! The table lies between `$$SOE` and `$$EOE`; its column names are the comma-separated line
//! just above the row of asterisks that precedes `$$SOE`. Columns are found by name
//! (`Date_________JDUT`, `R.A._(ICRF)`, `DEC_(ICRF)`, `dRA*cosD`, `d(DEC)/dt`, optional
//! `APmag`, `r`, `delta`), so any set of requested quantities works. Rates are Horizons'
//! default arcsec per hour, `dRA*cosD` already multiplied by cos δ. `n.a.` is a missing value.

use crate::core::angle::wrap_degrees;
use serde::Serialize;

/// One tabulated time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EphemerisRow {
    /// Julian date, UT.
    pub jd_ut: f64,
    /// Right ascension (ICRF, astrometric), degrees.
    pub ra_deg: f64,
    /// Declination (ICRF, astrometric), degrees.
    pub dec_deg: f64,
    /// dRA/dt · cos δ, arcsec per hour.
    pub dra_cosdec_arcsec_per_hr: f64,
    /// dδ/dt, arcsec per hour.
    pub ddec_arcsec_per_hr: f64,
    /// Apparent magnitude (APmag), when tabulated.
    pub vmag: Option<f64>,
    /// Heliocentric distance, au, when tabulated.
    pub r_au: Option<f64>,
    /// Geocentric distance, au, when tabulated.
    pub delta_au: Option<f64>,
}

/// A parsed ephemeris.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ephemeris {
    /// The "Target body name" line, e.g. `1 Ceres (A801 AA)`.
    pub target: String,
    /// Rows in time order.
    pub rows: Vec<EphemerisRow>,
}

/// Why a Horizons reply could not be used; line numbers are 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HorizonsError {
    /// No `$$SOE` table: Horizons answered with an error or an empty table.
    #[error("no ephemeris table ($$SOE) in the reply; Horizons said: {0}")]
    NoTable(String),
    /// The table has no `$$EOE` end marker (a truncated file).
    #[error("the table starting at line {0} has no $$EOE end marker (truncated reply?)")]
    Unterminated(usize),
    /// A required column is absent from the header.
    #[error("column `{0}` is missing (request it, in CSV mode with degrees: ANG_FORMAT=DEG)")]
    MissingColumn(&'static str),
    /// A value could not be read.
    #[error("line {line}: column `{column}`: cannot read `{value}` as a number")]
    BadNumber {
        /// Line of the reply.
        line: usize,
        /// Column name.
        column: &'static str,
        /// The text found.
        value: String,
    },
    /// A number outside its column's domain (RA outside [0°, 360°], Dec outside [−90°, 90°]).
    #[error("line {line}: column `{column}`: {value} is outside {domain}")]
    OutOfDomain {
        /// Line of the reply.
        line: usize,
        /// Column name.
        column: &'static str,
        /// The value found.
        value: f64,
        /// The allowed range.
        domain: &'static str,
    },
    /// Times are not strictly increasing.
    #[error("line {0}: times are not increasing")]
    NotSorted(usize),
    /// A time outside the table (or a table of one row, which cannot be interpolated).
    #[error("JD {jd} is outside the ephemeris ({first} … {last})")]
    OutOfRange {
        /// Requested JD.
        jd: f64,
        /// First tabulated JD.
        first: f64,
        /// Last tabulated JD.
        last: f64,
    },
}

fn column(header: &[String], name: &'static str) -> Option<usize> {
    header.iter().position(|h| h == name)
}

/// Parses a Horizons observer-table reply (see the module docs).
pub fn parse(text: &str) -> Result<Ephemeris, HorizonsError> {
    let lines: Vec<&str> = text.lines().collect();
    let target = lines
        .iter()
        .find_map(|l| l.strip_prefix("Target body name:"))
        .map(|rest| rest.split('{').next().unwrap_or("").trim().to_string())
        .unwrap_or_default();
    let Some(soe) = lines.iter().position(|l| l.trim() == "$$SOE") else {
        let said: Vec<&str> = lines
            .iter()
            .map(|l| l.trim())
            .filter(|l| !l.is_empty() && !l.starts_with("API ") && !l.starts_with('*'))
            .take(3)
            .collect();
        return Err(HorizonsError::NoTable(said.join(" / ")));
    };
    let eoe = lines[soe..]
        .iter()
        .position(|l| l.trim() == "$$EOE")
        .map(|k| soe + k)
        .ok_or(HorizonsError::Unterminated(soe + 1))?;
    // Header: the last non-asterisk line before $$SOE.
    let header_line = lines[..soe]
        .iter()
        .rev()
        .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with('*'))
        .copied()
        .unwrap_or("");
    let header: Vec<String> = header_line
        .split(',')
        .map(|h| h.trim().to_string())
        .collect();
    let need = |name| column(&header, name).ok_or(HorizonsError::MissingColumn(name));
    let (c_jd, c_ra, c_dec) = (
        need("Date_________JDUT")?,
        need("R.A._(ICRF)")?,
        need("DEC_(ICRF)")?,
    );
    let (c_dra, c_ddec) = (need("dRA*cosD")?, need("d(DEC)/dt")?);
    let (c_mag, c_r, c_delta) = (
        column(&header, "APmag"),
        column(&header, "r"),
        column(&header, "delta"),
    );

    let mut rows: Vec<EphemerisRow> = Vec::new();
    for (k, line) in lines.iter().enumerate().take(eoe).skip(soe + 1) {
        let fields: Vec<&str> = line.split(',').map(|f| f.trim()).collect();
        let lineno = k + 1;
        let get = |i: usize, name: &'static str| -> Result<Option<f64>, HorizonsError> {
            match fields.get(i).copied() {
                None | Some("") | Some("n.a.") => Ok(None),
                // `nan` and `inf` parse as f64 but are no ephemeris values.
                Some(v) => v
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .map(Some)
                    .ok_or_else(|| HorizonsError::BadNumber {
                        line: lineno,
                        column: name,
                        value: v.to_string(),
                    }),
            }
        };
        let req = |i: usize, name: &'static str| -> Result<f64, HorizonsError> {
            get(i, name)?.ok_or_else(|| HorizonsError::BadNumber {
                line: lineno,
                column: name,
                value: fields.get(i).unwrap_or(&"").to_string(),
            })
        };
        let row = EphemerisRow {
            jd_ut: req(c_jd, "Date_________JDUT")?,
            ra_deg: req(c_ra, "R.A._(ICRF)")?,
            dec_deg: req(c_dec, "DEC_(ICRF)")?,
            dra_cosdec_arcsec_per_hr: req(c_dra, "dRA*cosD")?,
            ddec_arcsec_per_hr: req(c_ddec, "d(DEC)/dt")?,
            vmag: c_mag.map(|i| get(i, "APmag")).transpose()?.flatten(),
            r_au: c_r.map(|i| get(i, "r")).transpose()?.flatten(),
            delta_au: c_delta.map(|i| get(i, "delta")).transpose()?.flatten(),
        };
        let domain = |column, value: f64, lo: f64, hi: f64, domain| {
            if (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(HorizonsError::OutOfDomain {
                    line: lineno,
                    column,
                    value,
                    domain,
                })
            }
        };
        domain("R.A._(ICRF)", row.ra_deg, 0.0, 360.0, "[0, 360]")?;
        domain("DEC_(ICRF)", row.dec_deg, -90.0, 90.0, "[−90, 90]")?;
        if rows.last().is_some_and(|p| row.jd_ut <= p.jd_ut) {
            return Err(HorizonsError::NotSorted(lineno));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(HorizonsError::NoTable("the table is empty".into()));
    }
    Ok(Ephemeris { target, rows })
}

impl Ephemeris {
    /// The ephemeris at `jd_ut`, linearly interpolated between the bracketing rows (RA across
    /// 0°/360° taken the short way). An exact tabulated time returns that row. Errors outside
    /// the tabulated span.
    pub fn at(&self, jd_ut: f64) -> Result<EphemerisRow, HorizonsError> {
        let (first, last) = (self.rows[0].jd_ut, self.rows[self.rows.len() - 1].jd_ut);
        let out = HorizonsError::OutOfRange {
            jd: jd_ut,
            first,
            last,
        };
        if !(jd_ut >= first && jd_ut <= last) {
            return Err(out);
        }
        let k = self.rows.partition_point(|r| r.jd_ut < jd_ut);
        let b = self.rows[k];
        if b.jd_ut == jd_ut || k == 0 {
            return Ok(EphemerisRow {
                ra_deg: wrap_degrees(b.ra_deg),
                ..b
            });
        }
        let a = self.rows[k - 1];
        let t = (jd_ut - a.jd_ut) / (b.jd_ut - a.jd_ut);
        let lerp = |x: f64, y: f64| x + t * (y - x);
        let opt = |x: Option<f64>, y: Option<f64>| x.zip(y).map(|(x, y)| lerp(x, y));
        let mut dra = b.ra_deg - a.ra_deg;
        if dra > 180.0 {
            dra -= 360.0;
        } else if dra < -180.0 {
            dra += 360.0;
        }
        Ok(EphemerisRow {
            jd_ut,
            ra_deg: wrap_degrees(a.ra_deg + t * dra),
            dec_deg: lerp(a.dec_deg, b.dec_deg),
            dra_cosdec_arcsec_per_hr: lerp(a.dra_cosdec_arcsec_per_hr, b.dra_cosdec_arcsec_per_hr),
            ddec_arcsec_per_hr: lerp(a.ddec_arcsec_per_hr, b.ddec_arcsec_per_hr),
            vmag: opt(a.vmag, b.vmag),
            r_au: opt(a.r_au, b.r_au),
            delta_au: opt(a.delta_au, b.delta_au),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE: &str = "\
Target body name: 1 Ceres (A801 AA)               {source: JPL#48}
 Date__(UT)__HR:MN, Date_________JDUT, , , R.A._(ICRF), DEC_(ICRF),  dRA*cosD, d(DEC)/dt,    APmag,  r, delta,
*******
$$SOE
 2024-Aug-16 00:00, 2460538.5, , ,   359.5,  -30.0,  -9.0,  -1.0,    8.0, 2.9, 2.1,
 2024-Aug-17 00:00, 2460539.5, , ,     0.5,  -31.0,  -8.0,  -2.0,   n.a., 3.0, 2.2,
$$EOE
";

    #[test]
    fn interpolates_across_ra_zero_and_keeps_missing_values_missing() {
        let e = parse(TABLE).unwrap();
        assert_eq!(e.target, "1 Ceres (A801 AA)");
        let m = e.at(2460539.0).unwrap();
        assert!(
            m.ra_deg.abs() < 1e-9 || (m.ra_deg - 360.0).abs() < 1e-9,
            "{}",
            m.ra_deg
        );
        assert!((m.dec_deg + 30.5).abs() < 1e-12);
        assert!((m.dra_cosdec_arcsec_per_hr + 8.5).abs() < 1e-12);
        assert_eq!(m.vmag, None);
        assert!((m.r_au.unwrap() - 2.95).abs() < 1e-12);
        assert_eq!(e.at(2460538.5).unwrap(), e.rows[0]);
        assert!(matches!(
            e.at(2460540.0),
            Err(HorizonsError::OutOfRange { .. })
        ));
    }

    #[test]
    fn bad_tables_are_named_errors() {
        let e = parse(&TABLE.replace("-8.0,", "x8.0,")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "line 6: column `dRA*cosD`: cannot read `x8.0` as a number"
        );
        let e = parse(&TABLE.replace("$$EOE\n", "")).unwrap_err();
        assert!(matches!(e, HorizonsError::Unterminated(4)), "{e}");
        let e = parse(&TABLE.replace("d(DEC)/dt", "dDEC")).unwrap_err();
        assert!(
            matches!(e, HorizonsError::MissingColumn("d(DEC)/dt")),
            "{e}"
        );
        let e = parse(&TABLE.replace("2460539.5", "2460538.0")).unwrap_err();
        assert!(matches!(e, HorizonsError::NotSorted(6)), "{e}");
    }
}
