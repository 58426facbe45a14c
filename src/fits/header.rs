//! Header keyword values as written in the file (raw value text), so that parsing them into
//! numbers, WCS and metadata is plain, testable Rust that never touches cfitsio.
//!
//! cfitsio cannot list a header's cards through the safe `fitsio` API, so the reader asks for
//! every keyword binast uses ([`WANTED`], the WCS distortion and mask families); ESO `HIERARCH` keywords
//! such as PS1's `FPA.ZP` are found by cfitsio under their short name.

use std::collections::BTreeMap;

/// Keywords read from every image HDU besides the WCS and mask families.
pub const WANTED: &[&str] = &[
    "BITPIX",
    "NAXIS",
    "NAXIS1",
    "NAXIS2",
    "NAXIS3",
    "BSCALE",
    "BZERO",
    "BLANK",
    "EXTNAME",
    "OBJECT",
    "EXPTIME",
    "EXPOSURE",
    "MJD-OBS",
    "MJD-END",
    "FILTER",
    "FPA.FILTERID",
    "FPA.FILTER",
    "GAIN",
    "CELL.GAIN",
    "GAINA",
    "SATURATE",
    "CELL.SATURATION",
    "SATURATA",
    "DATAMAX",
    "FPA.ZP",
    "MAGZERO",
    "MAGZPT",
    "ZPT",
    "FWHM",
    "ELLIPTIC",
    "MSKNUM",
    "CTYPE1",
    "CTYPE2",
    "CUNIT1",
    "CUNIT2",
    "CRPIX1",
    "CRPIX2",
    "CRVAL1",
    "CRVAL2",
    "CD1_1",
    "CD1_2",
    "CD2_1",
    "CD2_2",
    "PC1_1",
    "PC1_2",
    "PC2_1",
    "PC2_2",
    "PC001001",
    "PC001002",
    "PC002001",
    "PC002002",
    "CDELT1",
    "CDELT2",
    "CROTA2",
    "LONPOLE",
    "LATPOLE",
    "RADESYS",
    "EQUINOX",
    "A_ORDER",
    "B_ORDER",
    "PV1_1",
    "PV2_1",
    "PV1_0",
    "PV2_0",
];

/// TPV coefficients per axis (`PVi_0` … `PVi_39`).
pub const TPV_TERMS: usize = 40;

/// Most mask-bit names read (`MSKNAM00`…`MSKNAM63`): PS1 uses 18.
pub const MAX_MASK_BITS: usize = 64;

/// Raw header values by keyword (upper case, without `HIERARCH `). String values are
/// unquoted and trimmed; numbers are kept as written (parsed on demand, so `'NaN'` or a
/// Fortran `1.0D3` is the parser's business, not cfitsio's).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Header {
    values: BTreeMap<String, String>,
}

/// A header value that should be a finite real number and is not (the text found).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a finite number")]
pub struct NotANumber(pub String);

impl Header {
    /// An empty header.
    pub fn new() -> Header {
        Header::default()
    }

    /// Builds a header from (keyword, raw value) pairs.
    pub fn from_pairs<'a>(pairs: impl IntoIterator<Item = (&'a str, &'a str)>) -> Header {
        let mut h = Header::new();
        for (k, v) in pairs {
            h.set(k, v);
        }
        h
    }

    /// Sets a keyword's raw value (quotes stripped, trimmed).
    pub fn set(&mut self, key: &str, raw: &str) {
        let v = raw.trim();
        let v = v
            .strip_prefix('\'')
            .and_then(|s| s.strip_suffix('\''))
            .unwrap_or(v)
            .trim()
            .replace("''", "'");
        self.values.insert(key.trim().to_ascii_uppercase(), v);
    }

    /// Whether the keyword is present.
    pub fn contains(&self, key: &str) -> bool {
        self.values.contains_key(key)
    }

    /// The raw value text, if present.
    pub fn text(&self, key: &str) -> Option<&str> {
        self.values.get(key).map(String::as_str)
    }

    /// The value as a finite real number: `None` when missing, empty, `NaN`-like or not a
    /// number. Accepts Fortran exponents (`1.5D3`).
    pub fn real(&self, key: &str) -> Option<f64> {
        parse_real(self.text(key)?)
    }

    /// Like [`Header::real`] but distinguishes "missing" (`Ok(None)`) from "present but not a
    /// finite number" (`Err` with the text).
    pub fn real_checked(&self, key: &str) -> Result<Option<f64>, NotANumber> {
        match self.text(key) {
            None => Ok(None),
            Some(t) => parse_real(t)
                .map(Some)
                .ok_or_else(|| NotANumber(t.to_string())),
        }
    }

    /// The first present, finite value among `keys`, with the keyword it came from.
    pub fn first_real<'k>(&self, keys: &[&'k str]) -> Option<(&'k str, f64)> {
        keys.iter().find_map(|k| self.real(k).map(|v| (*k, v)))
    }

    /// Copies each of `keys` that `self` lacks from `parent`.
    pub fn inherit(&mut self, parent: &Header, keys: &[&str]) {
        for k in keys {
            if !self.contains(k) {
                if let Some(v) = parent.values.get(*k) {
                    self.values.insert(k.to_string(), v.clone());
                }
            }
        }
    }

    /// All keywords and raw values, in keyword order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &str)> {
        self.values.iter().map(|(k, v)| (k.as_str(), v.as_str()))
    }
}

/// Parses a FITS real value; `None` for non-finite or malformed text.
pub fn parse_real(text: &str) -> Option<f64> {
    let t = text.trim();
    if t.is_empty() {
        return None;
    }
    let v: f64 = t.replace(['D', 'd'], "E").parse().ok()?;
    v.is_finite().then_some(v)
}

/// Reads [`WANTED`] and the mask-bit names and values of the current HDU.
pub(crate) fn read_header(f: &mut fitsio::FitsFile, hdu: &fitsio::hdu::FitsHdu) -> Header {
    let mut h = Header::new();
    let mut get = |h: &mut Header, key: &str| -> bool {
        match hdu.read_key::<String>(f, key) {
            Ok(v) => {
                h.set(key, &v);
                true
            }
            Err(_) => false,
        }
    };
    for key in WANTED {
        get(&mut h, key);
    }
    // The distortion families, only where the projection uses them (a missing keyword
    // costs cfitsio a scan of the header).
    let ctype = h.text("CTYPE1").unwrap_or("").to_ascii_uppercase();
    if ctype.ends_with("TPV") || h.contains("PV1_1") || h.contains("PV2_1") {
        for axis in 1..=2 {
            for k in 0..TPV_TERMS {
                get(&mut h, &format!("PV{axis}_{k}"));
            }
        }
    }
    for (family, order_key) in [("A", "A_ORDER"), ("B", "B_ORDER")] {
        let order = h.real(order_key).unwrap_or(0.0).clamp(0.0, 9.0) as usize;
        for p in 0..=order {
            for q in 0..=order - p {
                get(&mut h, &format!("{family}_{p}_{q}"));
            }
        }
    }
    for i in 0..MAX_MASK_BITS {
        let name = format!("MSKNAM{i:02}");
        if !get(&mut h, &name) {
            break;
        }
        get(&mut h, &format!("MSKVAL{i:02}"));
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_parse_like_fits() {
        let h = Header::from_pairs([
            ("A", " 1.5D3 "),
            ("B", "'NaN     '"),
            ("C", "'r.00000 '"),
            ("D", ""),
            ("E", "'it''s'"),
        ]);
        assert_eq!(h.real("A"), Some(1500.0));
        assert_eq!(h.real("B"), None);
        assert!(h.real_checked("B").is_err());
        assert_eq!(h.real_checked("Z"), Ok(None));
        assert_eq!(h.text("C"), Some("r.00000"));
        assert_eq!(h.real("D"), None);
        assert_eq!(h.text("E"), Some("it's"));
        assert_eq!(h.first_real(&["Z", "B", "A"]), Some(("A", 1500.0)));
    }
}
