//! Bad-pixel masks: PS1 warp bit masks named by `MSKNAMnn`/`MSKVALnn`, and integer code masks
//! such as DECam's data-quality images (0 good; 1 bad, 2 no data, 3 saturated, 4 bleed,
//! 5 cosmic ray, 6 low weight, 7 diff-detect, 8 streak). Weight images mark bad pixels with
//! weight 0, variance images with a non-positive or non-finite variance.

use ndarray::{Array2, Zip};

use super::header::{Header, MAX_MASK_BITS};
pub use crate::core::config::MaskConfig;

/// How a mask image was interpreted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MaskKind {
    /// A bit mask; pixels with any of `bits` set are bad (names resolved from the header).
    Bits {
        /// Bits treated as bad.
        bits: u64,
    },
    /// Integer codes; any value not in the configured good codes is bad.
    Codes,
}

impl MaskKind {
    /// Text for the `images.mask_kind` column.
    pub fn label(&self) -> String {
        match self {
            MaskKind::Bits { bits } => format!("bits:{bits:#x}"),
            MaskKind::Codes => "codes".into(),
        }
    }
}

/// Bit values named in `MSKNAMnn`/`MSKVALnn` (PS1 convention), by name.
pub fn named_bits(h: &Header) -> Vec<(String, u64)> {
    (0..MAX_MASK_BITS)
        .map_while(|i| {
            let name = h.text(&format!("MSKNAM{i:02}"))?;
            let val = h.real(&format!("MSKVAL{i:02}"))?;
            Some((name.to_string(), val as u64))
        })
        .collect()
}

/// Decides how to read a mask: a bit mask when either header names bits (PS1), resolving
/// `cfg.bad_bit_names` (unknown names are ignored; if none resolve, every named bit is bad);
/// otherwise integer codes.
pub fn mask_kind(mask_header: &Header, image_header: &Header, cfg: &MaskConfig) -> MaskKind {
    let mut named = named_bits(mask_header);
    if named.is_empty() {
        named = named_bits(image_header);
    }
    if named.is_empty() {
        return MaskKind::Codes;
    }
    let mut bits = named
        .iter()
        .filter(|(n, _)| cfg.bad_bit_names.iter().any(|b| b.eq_ignore_ascii_case(n)))
        .fold(0u64, |acc, (_, v)| acc | v);
    if bits == 0 {
        bits = named.iter().fold(0u64, |acc, (_, v)| acc | v);
    }
    MaskKind::Bits { bits }
}

/// Marks bad pixels of `mask` (values as read, integers exact in f64) into `bad`.
/// Non-finite mask values are bad.
pub fn apply_mask(bad: &mut Array2<bool>, mask: &Array2<f64>, kind: &MaskKind, cfg: &MaskConfig) {
    Zip::from(bad).and(mask).for_each(|b, &m| {
        let is_bad = if !m.is_finite() {
            true
        } else {
            let v = m as i64;
            match kind {
                MaskKind::Bits { bits } => (v as u64) & bits != 0,
                MaskKind::Codes => v != 0 && !cfg.good_codes.contains(&v),
            }
        };
        *b |= is_bad;
    });
}

/// Marks pixels with weight ≤ 0 or non-finite (inverse-variance weight images) as bad.
pub fn apply_weight(bad: &mut Array2<bool>, weight: &Array2<f64>) {
    Zip::from(bad)
        .and(weight)
        .for_each(|b, &w| *b |= !(w > 0.0 && w.is_finite()));
}

/// Marks pixels with variance ≤ 0 or non-finite as bad.
pub fn apply_variance(bad: &mut Array2<bool>, var: &Array2<f64>) {
    apply_weight(bad, var);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ps1_names_resolve_to_bits() {
        let h = Header::from_pairs([
            ("MSKNAM00", "'DETECTOR'"),
            ("MSKVAL00", "1"),
            ("MSKNAM01", "'CR'"),
            ("MSKVAL01", "256"),
            ("MSKNAM02", "'MASK.VALUE'"),
            ("MSKVAL02", "8575"),
        ]);
        let cfg = MaskConfig::default();
        assert_eq!(
            mask_kind(&Header::new(), &h, &cfg),
            MaskKind::Bits { bits: 8575 }
        );
        let only_cr = MaskConfig {
            bad_bit_names: vec!["CR".into()],
            ..cfg.clone()
        };
        let kind = mask_kind(&h, &Header::new(), &only_cr);
        assert_eq!(kind, MaskKind::Bits { bits: 256 });
        let mut bad = Array2::from_elem((1, 3), false);
        apply_mask(
            &mut bad,
            &Array2::from_shape_vec((1, 3), vec![0.0, 1.0, 256.0]).unwrap(),
            &kind,
            &only_cr,
        );
        assert_eq!(bad.as_slice().unwrap(), &[false, false, true]);
    }

    #[test]
    fn codes_and_weights() {
        let cfg = MaskConfig {
            good_codes: vec![7],
            ..MaskConfig::default()
        };
        let mut bad = Array2::from_elem((1, 4), false);
        let m = Array2::from_shape_vec((1, 4), vec![0.0, 5.0, 7.0, f64::NAN]).unwrap();
        apply_mask(&mut bad, &m, &MaskKind::Codes, &cfg);
        assert_eq!(bad.as_slice().unwrap(), &[false, true, false, true]);
        let mut bad = Array2::from_elem((1, 3), false);
        apply_weight(
            &mut bad,
            &Array2::from_shape_vec((1, 3), vec![1.0, 0.0, f64::INFINITY]).unwrap(),
        );
        assert_eq!(bad.as_slice().unwrap(), &[false, true, true]);
    }
}
