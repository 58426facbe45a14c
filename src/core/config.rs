//! One configuration holding every threshold of the paper under a clear name, with the paper's
//! default (design §3). Loaded from TOML; every table and key is optional, unknown keys are an
//! error. `binast config --defaults` prints the defaults.

use serde::{Deserialize, Serialize};

use super::error::CoreError;
use super::survey::Survey;

/// Every tunable number of the pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Instrument and observing constants (default: [`Survey::ps1`]).
    pub survey: Survey,
    /// Image viability rules (paper §3.2).
    pub viability: ViabilityConfig,
    /// Field-star ellipticity filters of technique (i) (paper §6).
    pub star_filter: StarFilterConfig,
    /// Static-source contamination check (paper §6).
    pub contamination: ContaminationConfig,
    /// Gaussian-weighted moments (paper §4.1, design §3).
    pub moments: MomentParams,
    /// Cross-track profile construction (paper §5).
    pub crosstrack: CrossTrackParams,
    /// Hit rule of technique (i) (paper §6).
    pub major_axis_hits: MajorAxisHitConfig,
    /// χ² quantile bands of technique (ii) (paper §6).
    pub crosstrack_hits: CrossTrackHitConfig,
}

/// Image viability (paper §3.2, the three numbered requirements).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViabilityConfig {
    /// Highest aperture pixel value treated as linear, DN (paper: 20 000, "out of an abundance
    /// of caution"; GPC1 is non-linear from 40 000).
    pub linearity_dn: f64,
    /// Minimum number of qualifying field stars per image (paper: 10).
    pub min_field_stars: usize,
}

impl Default for ViabilityConfig {
    fn default() -> Self {
        ViabilityConfig {
            linearity_dn: 20_000.0,
            min_field_stars: 10,
        }
    }
}

/// Field-star ellipticity filters: an image is used by technique (i) only if at least
/// `min_stars` of its field stars have e below the threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StarFilterConfig {
    /// Strict threshold (paper: 0.01, the median e of a 3-mag, 1.5-px binary under PS1).
    pub ellipticity_strict: f64,
    /// Loose threshold (paper: 0.02, as Deacon et al. 2017).
    pub ellipticity_loose: f64,
    /// Stars that must pass (paper: 10).
    pub min_stars: usize,
}

impl Default for StarFilterConfig {
    fn default() -> Self {
        StarFilterConfig {
            ellipticity_strict: 0.01,
            ellipticity_loose: 0.02,
            min_stars: 10,
        }
    }
}

/// Static-source contamination (paper §6): a catalogued non-solar-system source within
/// `radius_arcsec` and less than `max_delta_mag` fainter than the target rejects the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContaminationConfig {
    /// Search radius, arcsec (paper: 3, the PS1 catalogue interface's maximum).
    pub radius_arcsec: f64,
    /// Sources fainter than target + this many magnitudes are harmless (paper: 5).
    pub max_delta_mag: f64,
}

impl Default for ContaminationConfig {
    fn default() -> Self {
        ContaminationConfig {
            radius_arcsec: 3.0,
            max_delta_mag: 5.0,
        }
    }
}

/// Parameters of the SExtractor-style windowed moments (see `kernels::moments`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MomentParams {
    /// Centroid iterations at most (SExtractor: 16).
    pub max_iterations: usize,
    /// Stop when a centroid step is shorter than this, px (SExtractor: 2e-4; design: 1e-4).
    pub tolerance_px: f64,
    /// Flag `CENTROID_WANDERED` and stop when the centroid has moved farther than this from the
    /// starting position, in units of the window FWHM.
    pub max_shift_fwhm: f64,
    /// Half-width of the square summation box, in window σ (weight e^(−k²/2) at its edge:
    /// 4 σ → 3.4·10⁻⁴).
    pub extent_sigma: f64,
}

impl Default for MomentParams {
    fn default() -> Self {
        MomentParams {
            max_iterations: 16,
            tolerance_px: 1e-4,
            max_shift_fwhm: 1.0,
            extent_sigma: 4.0,
        }
    }
}

/// Cross-track profile construction (paper §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CrossTrackParams {
    /// Aperture side = this × seeing FWHM, rounded up to an odd number of pixels (paper: 3).
    pub aperture_fwhm_factor: f64,
    /// Block-replication factor before rotation (paper: 5).
    pub upscale: usize,
    /// Moving-average width of the profile, upscaled pixels (paper: 5).
    pub smoothing_px: usize,
    /// Stars whose χ² against the median star profile exceeds this quantile of all stars'
    /// χ² are clipped from the model (paper: 0.90).
    pub star_clip_quantile: f64,
    /// Minimum stars for a model (paper: 10).
    pub min_model_stars: usize,
}

impl Default for CrossTrackParams {
    fn default() -> Self {
        CrossTrackParams {
            aperture_fwhm_factor: 3.0,
            upscale: 5,
            smoothing_px: 5,
            star_clip_quantile: 0.90,
            min_model_stars: 10,
        }
    }
}

/// Hit thresholds of technique (i): a measurement whose hex-bin count is below
/// `fraction × mean bin count` is a hit (paper §6: 10 % and 1 %).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MajorAxisHitConfig {
    /// Fractions of the mean hex-bin count, loose then strict (paper: 0.10, 0.01).
    pub bin_fractions: Vec<f64>,
}

impl Default for MajorAxisHitConfig {
    fn default() -> Self {
        MajorAxisHitConfig {
            bin_fractions: vec![0.10, 0.01],
        }
    }
}

/// χ² quantiles of technique (ii) (paper §6: 90, 95, 99 %; bands 90–99 % and 95–99 %, above
/// 99 % reported separately as likely artefacts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CrossTrackHitConfig {
    /// Quantiles of the χ² distribution over all images, ascending.
    pub chi2_quantiles: Vec<f64>,
}

impl Default for CrossTrackHitConfig {
    fn default() -> Self {
        CrossTrackHitConfig {
            chi2_quantiles: vec![0.90, 0.95, 0.99],
        }
    }
}

impl Config {
    /// Defaults with the given built-in survey profile.
    pub fn for_survey(name: &str) -> Result<Self, CoreError> {
        Ok(Config {
            survey: Survey::by_name(name)?,
            ..Config::default()
        })
    }

    /// Parses TOML text (missing keys take defaults) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, CoreError> {
        let c: Config = toml::from_str(text)?;
        c.validate()?;
        Ok(c)
    }

    /// The configuration as TOML text.
    pub fn to_toml_string(&self) -> String {
        // Serialising plain structs of numbers, strings and vectors cannot fail.
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks every value against its domain.
    pub fn validate(&self) -> Result<(), CoreError> {
        fn bad(key: &'static str, value: impl ToString, reason: &'static str) -> CoreError {
            CoreError::ConfigValue {
                key,
                value: value.to_string(),
                reason,
            }
        }
        let pos = |key: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, v, "must be > 0"))
            }
        };
        let s = &self.survey;
        pos("survey.pixel_scale_arcsec", s.pixel_scale_arcsec)?;
        pos("survey.exptime_s", s.exptime_s)?;
        pos("survey.gain_e_per_dn", s.gain_e_per_dn)?;
        pos("survey.linearity_dn", s.linearity_dn)?;
        pos("survey.seeing_fwhm_arcsec", s.seeing_fwhm_arcsec)?;
        if !(s.background_dn.is_finite() && s.background_dn >= 0.0) {
            return Err(bad("survey.background_dn", s.background_dn, "must be ≥ 0"));
        }
        pos("viability.linearity_dn", self.viability.linearity_dn)?;
        pos(
            "star_filter.ellipticity_strict",
            self.star_filter.ellipticity_strict,
        )?;
        pos(
            "star_filter.ellipticity_loose",
            self.star_filter.ellipticity_loose,
        )?;
        pos(
            "contamination.radius_arcsec",
            self.contamination.radius_arcsec,
        )?;
        pos(
            "contamination.max_delta_mag",
            self.contamination.max_delta_mag,
        )?;
        let m = &self.moments;
        if m.max_iterations == 0 {
            return Err(bad("moments.max_iterations", 0, "must be ≥ 1"));
        }
        pos("moments.tolerance_px", m.tolerance_px)?;
        pos("moments.max_shift_fwhm", m.max_shift_fwhm)?;
        if !(m.extent_sigma.is_finite() && m.extent_sigma >= 2.0) {
            return Err(bad("moments.extent_sigma", m.extent_sigma, "must be ≥ 2"));
        }
        let c = &self.crosstrack;
        pos("crosstrack.aperture_fwhm_factor", c.aperture_fwhm_factor)?;
        if c.upscale == 0 || c.upscale > 32 {
            return Err(bad("crosstrack.upscale", c.upscale, "must be 1..=32"));
        }
        if c.smoothing_px == 0 {
            return Err(bad("crosstrack.smoothing_px", 0, "must be ≥ 1"));
        }
        let unit = |key: &'static str, v: f64| {
            if v > 0.0 && v <= 1.0 {
                Ok(())
            } else {
                Err(bad(key, v, "must lie in (0, 1]"))
            }
        };
        unit("crosstrack.star_clip_quantile", c.star_clip_quantile)?;
        for &f in &self.major_axis_hits.bin_fractions {
            unit("major_axis_hits.bin_fractions", f)?;
        }
        let q = &self.crosstrack_hits.chi2_quantiles;
        for &v in q {
            if !(v > 0.0 && v < 1.0) {
                return Err(bad(
                    "crosstrack_hits.chi2_quantiles",
                    v,
                    "must lie in (0, 1)",
                ));
            }
        }
        if q.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad(
                "crosstrack_hits.chi2_quantiles",
                format!("{q:?}"),
                "must be strictly ascending",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers() {
        let c = Config::default();
        assert_eq!(c.viability.linearity_dn, 20_000.0);
        assert_eq!(c.viability.min_field_stars, 10);
        assert_eq!(c.star_filter.ellipticity_strict, 0.01);
        assert_eq!(c.star_filter.ellipticity_loose, 0.02);
        assert_eq!(c.contamination.radius_arcsec, 3.0);
        assert_eq!(c.contamination.max_delta_mag, 5.0);
        assert_eq!(c.crosstrack.aperture_fwhm_factor, 3.0);
        assert_eq!(c.crosstrack.upscale, 5);
        assert_eq!(c.crosstrack.smoothing_px, 5);
        assert_eq!(c.crosstrack.star_clip_quantile, 0.90);
        assert_eq!(c.major_axis_hits.bin_fractions, vec![0.10, 0.01]);
        assert_eq!(c.crosstrack_hits.chi2_quantiles, vec![0.90, 0.95, 0.99]);
        c.validate().unwrap();
    }

    #[test]
    fn toml_roundtrip() {
        let c = Config::for_survey("lsst").unwrap();
        let text = c.to_toml_string();
        assert_eq!(Config::from_toml_str(&text).unwrap(), c);
    }

    #[test]
    fn partial_toml_takes_defaults() {
        let c = Config::from_toml_str("[crosstrack]\nupscale = 3\n").unwrap();
        assert_eq!(c.crosstrack.upscale, 3);
        assert_eq!(c.crosstrack.smoothing_px, 5);
        assert_eq!(c.survey, Survey::ps1());
    }

    #[test]
    fn unknown_key_is_an_error() {
        let e = Config::from_toml_str("[crosstrack]\nupscal = 3\n").unwrap_err();
        assert!(e.to_string().contains("upscal"), "{e}");
    }

    #[test]
    fn out_of_range_value_names_the_key() {
        let e =
            Config::from_toml_str("[crosstrack_hits]\nchi2_quantiles = [0.99, 0.9]\n").unwrap_err();
        assert!(
            e.to_string().contains("crosstrack_hits.chi2_quantiles"),
            "{e}"
        );
        let e = Config::from_toml_str("[survey]\nname='x'\npixel_scale_arcsec=-1\nexptime_s=1\ngain_e_per_dn=1\nbackground_dn=1\nlinearity_dn=1\nseeing_fwhm_arcsec=1\n").unwrap_err();
        assert!(e.to_string().contains("survey.pixel_scale_arcsec"), "{e}");
    }
}
