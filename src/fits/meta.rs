//! Observation metadata from header keywords, each with the keyword it came from, so a table
//! can say where a number was found. Manifest values take precedence (applied by the caller).

use super::header::Header;

/// Keywords searched, in order, for each quantity.
pub const EXPTIME_KEYS: &[&str] = &["EXPTIME", "EXPOSURE"];
/// Filter keywords (PS1 writes `FPA.FILTERID`, e.g. `r.00000`).
pub const FILTER_KEYS: &[&str] = &["FILTER", "FPA.FILTERID", "FPA.FILTER"];
/// Gain keywords, e⁻/DN (PS1 `CELL.GAIN`, DECam amplifier A `GAINA`).
pub const GAIN_KEYS: &[&str] = &["GAIN", "CELL.GAIN", "GAINA"];
/// Saturation keywords, DN.
pub const SATURATE_KEYS: &[&str] = &["SATURATE", "CELL.SATURATION", "SATURATA", "DATAMAX"];
/// Photometric zero-point keywords, mag.
pub const ZP_KEYS: &[&str] = &["FPA.ZP", "MAGZERO", "MAGZPT", "ZPT"];

/// Metadata of one image as found in its header.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageMeta {
    /// Exposure time, s, and its keyword.
    pub exptime_s: Option<(f64, &'static str)>,
    /// An exposure-time keyword present with a value that is no exposure time (≤ 0, not
    /// finite, not a number), with its raw text; set only when no valid one was found.
    pub exptime_invalid: Option<(&'static str, String)>,
    /// MJD at the start of the exposure (`MJD-OBS`).
    pub mjd_start: Option<f64>,
    /// Filter, reduced to its band name (`r.00000` → `r`, `g DECam SDSS …` → `g`).
    pub filter: Option<String>,
    /// Gain, e⁻/DN.
    pub gain: Option<f64>,
    /// Saturation level, DN.
    pub saturate_dn: Option<f64>,
    /// Zero point, mag.
    pub zero_point: Option<f64>,
    /// The pipeline's own seeing estimate (`FWHM`), px, where the header has one.
    pub header_fwhm_px: Option<f64>,
}

impl ImageMeta {
    /// Reads every quantity that is present and valid; absent ones are `None`. An exposure
    /// time ≤ 0 counts as absent and is reported in [`ImageMeta::exptime_invalid`].
    pub fn from_header(h: &Header) -> ImageMeta {
        let exptime_s = EXPTIME_KEYS
            .iter()
            .find_map(|k| h.real(k).filter(|v| *v > 0.0).map(|v| (v, *k)));
        let exptime_invalid = match exptime_s {
            Some(_) => None,
            None => EXPTIME_KEYS
                .iter()
                .find_map(|k| h.text(k).map(|t| (*k, t.to_string()))),
        };
        ImageMeta {
            exptime_s,
            exptime_invalid,
            mjd_start: h.real("MJD-OBS"),
            filter: FILTER_KEYS
                .iter()
                .find_map(|k| h.text(k).map(band_name))
                .filter(|f| !f.is_empty()),
            gain: h.first_real(GAIN_KEYS).map(|(_, v)| v).filter(|v| *v > 0.0),
            saturate_dn: h
                .first_real(SATURATE_KEYS)
                .map(|(_, v)| v)
                .filter(|v| *v > 0.0),
            zero_point: h.first_real(ZP_KEYS).map(|(_, v)| v),
            header_fwhm_px: h.real("FWHM").filter(|v| *v > 0.0),
        }
    }
}

/// The band name of a filter value: its first word, without PS1's `.00000` suffix.
pub fn band_name(raw: &str) -> String {
    let w = raw.split_whitespace().next().unwrap_or("");
    w.split('.').next().unwrap_or("").to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ps1_and_decam_headers() {
        let ps1 = Header::from_pairs([
            ("EXPTIME", "30."),
            ("MJD-OBS", "55377.3405080746"),
            ("FPA.FILTERID", "'z.00000 '"),
            ("CELL.GAIN", "1.040175"),
            ("CELL.SATURATION", "55250."),
            ("FPA.ZP", "24.31745"),
        ]);
        let m = ImageMeta::from_header(&ps1);
        assert_eq!(m.exptime_s, Some((30.0, "EXPTIME")));
        assert_eq!(m.filter.as_deref(), Some("z"));
        assert_eq!(m.gain, Some(1.040175));
        assert_eq!(m.saturate_dn, Some(55250.0));
        assert_eq!(m.zero_point, Some(24.31745));
        let decam = Header::from_pairs([
            ("FILTER", "'g DECam SDSS c0001 4720.0 1520.0'"),
            ("EXPTIME", "0"),
        ]);
        let m = ImageMeta::from_header(&decam);
        assert_eq!(m.filter.as_deref(), Some("g"));
        assert_eq!(m.exptime_s, None);
        assert_eq!(m.exptime_invalid, Some(("EXPTIME", "0".to_string())));
        let both = Header::from_pairs([("EXPTIME", "-1"), ("EXPOSURE", "45")]);
        let m = ImageMeta::from_header(&both);
        assert_eq!(
            (m.exptime_s, m.exptime_invalid),
            (Some((45.0, "EXPOSURE")), None)
        );
    }
}
