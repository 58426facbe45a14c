//! Survey profiles: the instrument and observing constants a measurement or a simulation needs.

use serde::{Deserialize, Serialize};

use super::error::CoreError;

/// Instrument and observing constants of one survey.
///
/// Built-in profiles: [`Survey::ps1`] and [`Survey::lsst`]; any field can be overridden in the
/// `[survey]` table of a configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Survey {
    /// Profile name (free text for custom profiles).
    pub name: String,
    /// Pixel scale, arcsec per pixel.
    pub pixel_scale_arcsec: f64,
    /// Typical (survey-mode) exposure time, seconds.
    pub exptime_s: f64,
    /// Detector gain, electrons per DN.
    pub gain_e_per_dn: f64,
    /// Typical sky background, DN per pixel per exposure.
    pub background_dn: f64,
    /// Highest pixel value (DN, sky included) still treated as linear.
    pub linearity_dn: f64,
    /// Typical seeing FWHM, arcsec.
    pub seeing_fwhm_arcsec: f64,
    /// Full well, electrons (where the paper states one).
    pub full_well_e: Option<f64>,
}

impl Survey {
    /// Pan-STARRS1 GPC1 warps (paper §3.2, §4.2): 0.26″/px, 45 s, gain 1.3 e⁻/DN, background
    /// 2000 DN, linearity limit 20 000 DN (the paper's cautious threshold; GPC1 is non-linear
    /// from 40 000 DN, Chambers et al. 2016). Seeing 1.2″, within the per-filter medians
    /// 1.02″–1.31″ (Magnier et al. 2013).
    pub fn ps1() -> Self {
        Survey {
            name: "ps1".into(),
            pixel_scale_arcsec: 0.26,
            exptime_s: 45.0,
            gain_e_per_dn: 1.3,
            background_dn: 2000.0,
            linearity_dn: 20_000.0,
            seeing_fwhm_arcsec: 1.2,
            full_well_e: None,
        }
    }

    /// Rubin/LSST baseline survey as simulated in paper §4.2: 0.20″/px, 15 s, 0.7″ seeing,
    /// 90 000 e⁻ well. Gain 1.0 e⁻/DN is our assumption (so DN = e⁻ and linearity = full well);
    /// the 350 DN background is r-band dark sky (21.2 mag/arcsec²) with the r zero point
    /// 28.13 mag for 1 e⁻/s (Ivezić et al. 2019, table 2) over 0.04 arcsec² and 15 s.
    pub fn lsst() -> Self {
        Survey {
            name: "lsst".into(),
            pixel_scale_arcsec: 0.20,
            exptime_s: 15.0,
            gain_e_per_dn: 1.0,
            background_dn: 350.0,
            linearity_dn: 90_000.0,
            seeing_fwhm_arcsec: 0.7,
            full_well_e: Some(90_000.0),
        }
    }

    /// Looks a built-in profile up by name (`ps1`, `lsst`; case-insensitive).
    pub fn by_name(name: &str) -> Result<Self, CoreError> {
        match name.to_ascii_lowercase().as_str() {
            "ps1" => Ok(Self::ps1()),
            "lsst" => Ok(Self::lsst()),
            _ => Err(CoreError::UnknownSurvey(name.to_string())),
        }
    }

    /// Seeing FWHM in pixels.
    pub fn seeing_fwhm_px(&self) -> f64 {
        self.seeing_fwhm_arcsec / self.pixel_scale_arcsec
    }
}

impl Default for Survey {
    fn default() -> Self {
        Self::ps1()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookup_by_name() {
        assert_eq!(Survey::by_name("PS1").unwrap(), Survey::ps1());
        assert_eq!(Survey::by_name("lsst").unwrap().pixel_scale_arcsec, 0.20);
        assert!(matches!(
            Survey::by_name("hst"),
            Err(CoreError::UnknownSurvey(_))
        ));
    }

    #[test]
    fn ps1_seeing_in_pixels_is_in_baseline_range() {
        // The paper's baselines cover FWHM 4–8 px; typical PS1 seeing must sit inside.
        let f = Survey::ps1().seeing_fwhm_px();
        assert!((4.0..=8.0).contains(&f), "{f}");
    }
}
