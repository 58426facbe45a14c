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
    /// How mask images are read.
    pub mask: MaskConfig,
    /// Background estimation and field-star selection in real images.
    pub detection: DetectionConfig,
    /// No-data fill and saturation found in the pixels (beyond the mask).
    pub defects: DefectParams,
    /// Technique (iii): empirical PSF, single-versus-binary fit and its calibration.
    pub binary_fit: BinaryFitConfig,
}

/// Image viability (paper §3.2, the three numbered requirements).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViabilityConfig {
    /// Highest aperture pixel value treated as linear, DN, when it must differ from the
    /// survey profile's `survey.linearity_dn` (PS1: the paper's 20 000, "out of an abundance
    /// of caution"; GPC1 is non-linear from 40 000). Unset: the survey's value, so an LSST
    /// run applies LSST's limit. Read it through [`Config::linearity_dn`].
    pub linearity_dn: Option<f64>,
    /// Minimum number of qualifying field stars per image (paper: 10).
    pub min_field_stars: usize,
}

impl Default for ViabilityConfig {
    fn default() -> Self {
        ViabilityConfig {
            linearity_dn: None,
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
    /// Catalogue flags (words of the `flags` column, case-insensitive) that mark a source as
    /// the target itself or a transient, never a contaminant (paper: PS1's "known solar system
    /// object" and "suspect object").
    pub ignore_flags: Vec<String>,
}

impl ContaminationConfig {
    /// The contamination rule (paper §3.2) for one static source `sep_arcsec` from the
    /// target: within `radius_arcsec`, carrying none of `ignore_flags` (case-insensitive),
    /// and brighter than the target's V + `max_delta_mag` (any brightness when the target's
    /// V is unknown). The pipeline's rejection and the simulator's truth both apply it.
    pub fn contaminates<'a>(
        &self,
        sep_arcsec: f64,
        mag: f64,
        flags: impl Iterator<Item = &'a str>,
        target_vmag: Option<f64>,
    ) -> bool {
        sep_arcsec <= self.radius_arcsec && self.could_contaminate(mag, flags, target_vmag)
    }

    /// The rule without its distance: whether a source of `mag` and `flags` would contaminate
    /// a target of V `target_vmag` if it lay within `radius_arcsec` of it. Technique (iii)'s
    /// injection sites are screened by it (`kernels::injection::SiteScreen`).
    pub fn could_contaminate<'a>(
        &self,
        mag: f64,
        mut flags: impl Iterator<Item = &'a str>,
        target_vmag: Option<f64>,
    ) -> bool {
        !flags.any(|f| self.ignore_flags.iter().any(|g| g.eq_ignore_ascii_case(f)))
            && target_vmag.is_none_or(|v| mag < v + self.max_delta_mag)
    }
}

impl Default for ContaminationConfig {
    fn default() -> Self {
        ContaminationConfig {
            radius_arcsec: 3.0,
            max_delta_mag: 5.0,
            ignore_flags: vec!["sso".into(), "suspect".into()],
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
    /// Noise realisations that measure the target profile's own photon and sky noise for
    /// the noise-aware χ² (`crosstrack.chi2_noise`; issue 12 item 9): σ per bin has relative
    /// precision ≈ 1/√(2·draws). 0 skips it (`chi2_noise` NULL). Not in the paper.
    pub noise_draws: usize,
}

impl Default for CrossTrackParams {
    fn default() -> Self {
        CrossTrackParams {
            aperture_fwhm_factor: 3.0,
            upscale: 5,
            smoothing_px: 5,
            star_clip_quantile: 0.90,
            min_model_stars: 10,
            noise_draws: 24,
        }
    }
}

/// Hit thresholds of technique (i): a measurement whose hex-bin count is below
/// `fraction × mean bin count` is a hit (paper §6: 10 % and 1 %).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MajorAxisHitConfig {
    /// Fractions of the mean hex-bin count, loose then strict (paper: 0.10, 0.01). Exactly
    /// two: the paper's table 3 has these two columns, and the SQL catalog's `settings` view
    /// carries them as `bin_fraction_loose` and `bin_fraction_strict`.
    pub bin_fractions: Vec<f64>,
}

impl MajorAxisHitConfig {
    /// The loose fraction (the anomaly rule of technique (i) in every joined question).
    pub fn loose(&self) -> f64 {
        self.bin_fractions.first().copied().unwrap_or(0.10)
    }

    /// The strict fraction.
    pub fn strict(&self) -> f64 {
        self.bin_fractions.get(1).copied().unwrap_or(0.01)
    }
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
    /// Quantiles of the χ² distribution over all images, ascending: exactly three, the low
    /// edge of the wide band, the low edge of the narrow band and the shared upper edge
    /// (paper: 0.90, 0.95, 0.99; the SQL's `chi2_quantile_lo`, `_mid`, `_hi`).
    pub chi2_quantiles: Vec<f64>,
    /// Which χ² the bands are drawn on (the SQL's `chi2_statistic`).
    pub statistic: Chi2Statistic,
}

/// The χ² of technique (ii) that the catalog's bands and hits use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Chi2Statistic {
    /// The paper's: σ from the star-to-star scatter of the model only (`crosstrack.chi2`).
    /// For single targets it falls with brightness, so its upper band favours faint
    /// targets; kept as the default because it is the paper's reference.
    #[default]
    Paper,
    /// σ² = the model's scatter² + the target profile's own photon and sky noise²
    /// (`crosstrack.chi2_noise`); independent of brightness for singles.
    NoiseAware,
}

impl Chi2Statistic {
    /// The name in the configuration and in the SQL `settings` view.
    pub fn name(self) -> &'static str {
        match self {
            Chi2Statistic::Paper => "paper",
            Chi2Statistic::NoiseAware => "noise_aware",
        }
    }
}

impl CrossTrackHitConfig {
    /// The quantile levels `(lo, mid, hi)`.
    pub fn levels(&self) -> (f64, f64, f64) {
        let q = |i: usize, d: f64| self.chi2_quantiles.get(i).copied().unwrap_or(d);
        (q(0, 0.90), q(1, 0.95), q(2, 0.99))
    }
}

impl Default for CrossTrackHitConfig {
    fn default() -> Self {
        CrossTrackHitConfig {
            chi2_quantiles: vec![0.90, 0.95, 0.99],
            statistic: Chi2Statistic::Paper,
        }
    }
}

/// Settings of the empirical-PSF builder (`kernels::epsf`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EpsfParams {
    /// Nodes per pixel along each axis (2: PS1's 4–6 px seeing is well sampled, and 10–30
    /// stars fill a finer grid too sparsely).
    pub oversampling: usize,
    /// Half-size of the model in units of the seeing FWHM (|Δx|, |Δy| ≤ radius, rounded up
    /// to whole pixels, at least 4 and at most 64 px).
    pub radius_fwhm: f64,
    /// Build iterations.
    pub iterations: usize,
    /// Star rejection: reduced χ² above median + `star_clip` × 1.4826 MAD.
    pub star_clip: f64,
    /// Sample rejection: a star's pixel further than this many σ from the stars' median
    /// residual at its node.
    pub pixel_clip: f64,
    /// Fewest stars a model may rest on.
    pub min_stars: usize,
    /// Model the PSF at the target's place under a linear variation across the field (a
    /// local-linear fit per node, see `kernels::epsf`); off (the default): the stars'
    /// weighted mean. Off because on the synthetic survey it did not lower the false-alarm
    /// rate (12 of 121 Moffat singles below p 0.01 against 7 without), while it removes most
    /// of a linear gradient's bias in the kernel test.
    pub linear_variation: bool,
}

impl Default for EpsfParams {
    fn default() -> Self {
        EpsfParams {
            oversampling: 2,
            radius_fwhm: 2.5,
            iterations: 4,
            star_clip: 5.0,
            pixel_clip: 5.0,
            min_stars: 5,
            linear_variation: false,
        }
    }
}

/// Settings of the single-versus-binary fit (`kernels::binary_fit`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitParams {
    /// Pixels within this many FWHM (plus half the trail) of the start enter the fit.
    pub fit_radius_fwhm: f64,
    /// Companions are searched within this many FWHM (plus half the trail) of the single fit.
    pub search_radius_fwhm: f64,
    /// Grid step of the companion search, px.
    pub grid_step_px: f64,
    /// Closest companion searched, px.
    pub min_separation_px: f64,
    /// Grid points refined by the local optimiser.
    pub starts: usize,
    /// Levenberg–Marquardt steps per refinement, at most (a refinement usually converges
    /// in under 20).
    pub max_iterations: u64,
    /// Steps every binary start is given before only the one of lowest χ² goes on to
    /// convergence (0: every start converges). The starts usually meet at one minimum, and
    /// the symmetric starts spend their first steps undoing the split (see
    /// `kernels::binary_fit`).
    pub race_steps: u64,
    /// The residual background fitted with the fluxes.
    pub background: FitBackground,
}

/// The residual background under the target in technique (iii)'s fit (after the image's
/// own background was subtracted).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitBackground {
    /// A constant.
    Constant,
    /// A plane (a constant and slopes in x and y): the wing of a bright neighbour or an
    /// unmodelled gradient would otherwise be explained by a companion.
    #[default]
    Plane,
}

impl FitParams {
    /// Radius of the fit box, px: `fit_radius_fwhm`·FWHM + L/2 for a trail of L px (the
    /// fit, its null draws, the injection sites and the stamps all use this box).
    pub fn box_radius(&self, fwhm_px: f64, trail_px: f64) -> f64 {
        self.fit_radius_fwhm * fwhm_px + 0.5 * trail_px
    }
}

impl Default for FitParams {
    fn default() -> Self {
        FitParams {
            fit_radius_fwhm: 2.0,
            search_radius_fwhm: 1.2,
            grid_step_px: 1.0,
            min_separation_px: 0.5,
            starts: 2,
            max_iterations: 50,
            race_steps: 4,
            background: FitBackground::Plane,
        }
    }
}

/// Technique (iii): the empirical PSF, the fit, and the per-image null distribution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BinaryFitConfig {
    /// The empirical PSF.
    pub epsf: EpsfParams,
    /// The fit.
    pub fit: FitParams,
    /// The calibration.
    pub calibration: CalibrationConfig,
    /// PSF models whose stars' median reduced χ² exceeds this are flagged `poor_psf`.
    pub max_psf_star_chi2: f64,
    /// Fits whose binary model leaves a reduced χ² above this are flagged `poor_fit`
    /// (neither one nor two sources explain the pixels: a neighbour, a cosmic ray, a
    /// galaxy).
    pub max_reduced_chi2: f64,
    /// An image is a technique (iii) hit when its calibrated `p_single` is below this (the
    /// SQL's `binary_fit_p_max`).
    pub hit_p_single: f64,
    /// A detection's light is taken to reach as far as its wing stays above this many σ of
    /// the sky noise (the image's own PSF profile, `kernels::wings`): pixels that close are
    /// left out of the fit, and injection sites keep that far away.
    pub neighbour_light_sigma: f64,
}

impl Default for BinaryFitConfig {
    fn default() -> Self {
        BinaryFitConfig {
            epsf: EpsfParams::default(),
            fit: FitParams::default(),
            calibration: CalibrationConfig::default(),
            max_psf_star_chi2: 1.5,
            max_reduced_chi2: 1.5,
            hit_p_single: 0.01,
            neighbour_light_sigma: 0.5,
        }
    }
}

/// Fewest finite null draws that define technique (iii)'s null distribution (its mean, its
/// variance and a jackknife; `kernels::tail`).
pub const MIN_NULL_DRAWS: usize = 5;

/// How `p_single` is calibrated: singles made with the image's own fitted single model,
/// fitted as the target was.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Null draws per image (0: no calibration, `p_single` is NULL).
    pub null_draws: usize,
    /// Where the null singles' noise comes from.
    pub method: NullMethod,
    /// Which PSF each injected single is drawn from (`injection` only).
    pub psf_replicate: PsfReplicate,
    /// Bootstrap replicates of the scaled-χ² fit that calibrate its tail
    /// (`kernels::tail`: the plug-in p is anti-conservative for ~24 draws); 0 keeps the
    /// plug-in p, otherwise at least 100.
    pub replicates: usize,
    /// Draws made first (0: all `null_draws` at once). Only an image whose `p_single` from
    /// these is at most `stop_above_p` gets the rest: a target that is plainly a single
    /// needs no finer tail, and every image that could be a hit is calibrated on all the
    /// draws, with the very values an unstaged run gives it (decision 62).
    pub first_draws: usize,
    /// After `first_draws`, stop when `p_single` is above this (at least `hit_p_single`).
    pub stop_above_p: f64,
    /// Draws in all for a candidate (0: none beyond `null_draws`). An image whose
    /// `p_single` from its `null_draws` is at most `candidate_below_p` goes on to this
    /// many, with the very values an unstaged run of this many gives it: where a hit is
    /// decided the scaled-χ² fit rests on more draws, and the distribution-free rank p
    /// (`p_empirical`) reaches 1/(`candidate_draws` + 1) (decision 65).
    pub candidate_draws: usize,
    /// After `null_draws`, go on to `candidate_draws` when `p_single` is at most this (at
    /// least `hit_p_single`).
    pub candidate_below_p: f64,
}

impl CalibrationConfig {
    /// Whether the calibration injects singles into the image (and so needs injection
    /// sites): draws asked for, by the injection method.
    pub fn injects(&self) -> bool {
        self.null_draws > 0 && self.method == NullMethod::Injection
    }

    /// The calibration's stages, in order: (draws in all by the stage's end, go on when
    /// its `p_single` is at most this). The last stage's threshold is never read; a stage
    /// that is off (`first_draws` or `candidate_draws` 0) is left out.
    pub fn stages(&self) -> Vec<(usize, f64)> {
        let mut out = Vec::with_capacity(3);
        if self.first_draws != 0 && self.first_draws < self.null_draws {
            out.push((self.first_draws, self.stop_above_p));
        }
        out.push((self.null_draws, self.candidate_below_p));
        if self.candidate_draws > self.null_draws {
            out.push((self.candidate_draws, 0.0));
        }
        out
    }

    /// The most draws any image can get.
    pub fn max_draws(&self) -> usize {
        self.null_draws.max(self.candidate_draws)
    }
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        CalibrationConfig {
            null_draws: 24,
            method: NullMethod::Injection,
            psf_replicate: PsfReplicate::Star,
            replicates: 400,
            first_draws: 8,
            stop_above_p: 0.2,
            candidate_draws: 96,
            candidate_below_p: 0.05,
        }
    }
}

/// The PSF an injected null single is drawn from (`kernels::epsf`); it is then fitted with
/// the image's model, as the target is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PsfReplicate {
    /// As one more star of the field would show it, carried to the target's place along
    /// the PSF's fitted smooth variation (`Epsf::star_replicate`): the model's error at the
    /// target, the variation no plane explains included.
    #[default]
    Star,
    /// A bootstrap replicate of the model (`Epsf::bootstrap`): the mean's sampling error
    /// only, as if the PSF were the same everywhere.
    Bootstrap,
}

impl PsfReplicate {
    /// The name in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            PsfReplicate::Star => "star",
            PsfReplicate::Bootstrap => "bootstrap",
        }
    }
}

/// How the target's detection is judged (the paper gives no rule).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetDetection {
    /// The PSF-matched signal-to-noise ratio within one FWHM of the ephemeris position
    /// (`kernels::detect::matched_snr`): the optimal statistic, ≈ 3.5 times the peak pixel's
    /// S/N at PS1 seeing, so faint targets that are plain to see are not lost.
    #[default]
    Matched,
    /// The brightest pixel within ½ FWHM, in background σ (the rule of earlier versions).
    Peak,
}

impl TargetDetection {
    /// The name in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            TargetDetection::Matched => "matched",
            TargetDetection::Peak => "peak",
        }
    }
}

/// The noise of technique (iii)'s null draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NullMethod {
    /// The target's fitted single model injected into the image's own background at empty
    /// places near the target, with its photon noise: the null then holds the image's real
    /// noise (correlated by warping, non-Gaussian), residual background structure and
    /// undetected faint sources.
    #[default]
    Injection,
    /// The fitted single model plus white Gaussian noise of the pixel variance (a
    /// parametric bootstrap): knows only the noise model.
    Parametric,
}

impl NullMethod {
    /// The name in the configuration and in the run record.
    pub fn name(self) -> &'static str {
        match self {
            NullMethod::Injection => "injection",
            NullMethod::Parametric => "parametric",
        }
    }
}

/// How mask images are interpreted (see `fits::mask`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaskConfig {
    /// For bit masks with `MSKNAMnn` names (PS1): the names whose bits make a pixel bad.
    /// PS1's own composite `MASK.VALUE` (DETECTOR, FLAT, DARK, BLANK, CTE, SAT, LOW, CR,
    /// CONV.BAD) by default; if no name resolves, every named bit is bad.
    pub bad_bit_names: Vec<String>,
    /// For integer-code masks (DECam DQ): codes that are *good* besides 0.
    pub good_codes: Vec<i64>,
}

impl Default for MaskConfig {
    fn default() -> Self {
        MaskConfig {
            bad_bit_names: vec!["MASK.VALUE".into()],
            good_codes: vec![],
        }
    }
}

/// Background mesh and field-star selection for real images (paper §3.2, §4–5; the paper
/// gives no numbers for these steps, so the defaults follow SExtractor's and are stated here).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectionConfig {
    /// Background mesh box side, px (SExtractor BACK_SIZE 64).
    pub back_size_px: usize,
    /// Median filter over the mesh, boxes (SExtractor BACK_FILTERSIZE 3).
    pub back_filter: usize,
    /// Clipping for background statistics, σ.
    pub clip_sigma: f64,
    /// Lowest peak of any detection (used for isolation), in background σ.
    pub detect_snr: f64,
    /// Lowest peak of a field star above the background, in background σ.
    pub star_min_snr: f64,
    /// Lowest signal-to-noise ratio of the target (by `target_detection`); fainter targets
    /// are rejected as not detected.
    pub target_min_snr: f64,
    /// Which S/N `target_min_snr` applies to: `matched` (PSF-matched, the default) or `peak`.
    pub target_detection: TargetDetection,
    /// A star is isolated if no other detection brighter than this fraction of its peak
    /// lies within `isolation_fwhm` × FWHM.
    pub isolation_peak_fraction: f64,
    /// Isolation radius, in seeing FWHM.
    pub isolation_fwhm: f64,
    /// Stars closer than this to the target (in FWHM) are not used.
    pub target_exclusion_fwhm: f64,
    /// Stars whose half-maximum FWHM differs from the image median by more than this factor
    /// (either way) are not point sources (galaxies, blends, cosmic rays).
    pub fwhm_outlier_factor: f64,
    /// At most this many qualifying stars, the nearest to the target, are measured.
    pub max_stars: usize,
    /// Largest image accepted, pixels (guards against corrupt headers).
    pub max_pixels: usize,
    /// Detections narrower than this (half-maximum FWHM, px) are cosmic rays or hot pixels,
    /// not stars: no optics delivers a PSF this sharp on a sampled detector, and a handful of
    /// them must not set the seeing.
    pub min_star_fwhm_px: f64,
    /// The sky around the target (an annulus outside its aperture, σ-clipped) may differ
    /// from the mesh background by at most this many background σ per pixel; beyond, the
    /// background failed there (no-data read as sky, a gradient the mesh cannot follow) and
    /// the image is rejected `background_failed` with the numbers.
    pub max_local_sky_sigma: f64,
    /// The seeing (the qualifying stars' median width) may differ from their stellar locus
    /// (the densest cluster of widths) by at most this fraction; beyond, most "stars" are not
    /// at the PSF's width and the image is rejected `seeing_off_locus` with the numbers.
    pub max_seeing_locus_offset: f64,
}

/// Pixels no measurement may use although no mask says so (`kernels::defects`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DefectParams {
    /// No-data fill shows as runs of at least this many identical values along a row…
    pub fill_run_px: usize,
    /// … and a value is fill when at least this many pixels lie in such runs (and the values
    /// near it hold a tenth as many: a quantised sky repeats all its values alike).
    pub fill_min_pixels: usize,
    /// Saturation (the header's `SATURATE`, else the survey's full well over its gain) also
    /// takes the connected pixels above this fraction of the level: bleed trails fading out,
    /// the star's non-linear core…
    pub bleed_fraction: f64,
    /// … and this many pixels around them (charge spilled into the neighbours).
    pub saturation_grow_px: usize,
}

impl Default for DefectParams {
    fn default() -> Self {
        DefectParams {
            fill_run_px: 8,
            fill_min_pixels: 64,
            bleed_fraction: 0.5,
            saturation_grow_px: 1,
        }
    }
}

impl Default for DetectionConfig {
    fn default() -> Self {
        DetectionConfig {
            back_size_px: 64,
            back_filter: 3,
            clip_sigma: 3.0,
            detect_snr: 5.0,
            star_min_snr: 20.0,
            target_min_snr: 5.0,
            target_detection: TargetDetection::Matched,
            isolation_peak_fraction: 0.01,
            isolation_fwhm: 3.0,
            target_exclusion_fwhm: 5.0,
            fwhm_outlier_factor: 1.5,
            max_stars: 30,
            max_pixels: 1 << 26,
            min_star_fwhm_px: 1.5,
            max_local_sky_sigma: 3.0,
            max_seeing_locus_offset: 0.2,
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

    /// The linearity limit in force, DN: `viability.linearity_dn` when set, else the
    /// survey profile's `survey.linearity_dn`.
    pub fn linearity_dn(&self) -> f64 {
        self.viability
            .linearity_dn
            .unwrap_or(self.survey.linearity_dn)
    }

    /// Checks every value against its domain; the error names the key.
    pub fn validate(&self) -> Result<(), CoreError> {
        self.validate_survey()?;
        self.validate_measurement()?;
        self.validate_hits()?;
        self.validate_detection()?;
        self.validate_binary_fit()
    }

    fn validate_survey(&self) -> Result<(), CoreError> {
        let s = &self.survey;
        pos("survey.pixel_scale_arcsec", s.pixel_scale_arcsec)?;
        pos("survey.exptime_s", s.exptime_s)?;
        pos("survey.gain_e_per_dn", s.gain_e_per_dn)?;
        pos("survey.linearity_dn", s.linearity_dn)?;
        pos("survey.seeing_fwhm_arcsec", s.seeing_fwhm_arcsec)?;
        if !(s.background_dn.is_finite() && s.background_dn >= 0.0) {
            return Err(bad("survey.background_dn", s.background_dn, "must be ≥ 0"));
        }
        if let Some(l) = self.viability.linearity_dn {
            pos("viability.linearity_dn", l)?;
        }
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
        Ok(())
    }

    fn validate_measurement(&self) -> Result<(), CoreError> {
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
        unit("crosstrack.star_clip_quantile", c.star_clip_quantile)?;
        if c.noise_draws == 1 {
            return Err(bad("crosstrack.noise_draws", 1, "must be 0 (off) or ≥ 2"));
        }
        Ok(())
    }

    fn validate_hits(&self) -> Result<(), CoreError> {
        let fr = &self.major_axis_hits.bin_fractions;
        for &f in fr {
            unit("major_axis_hits.bin_fractions", f)?;
        }
        if fr.len() != 2 || fr[0] <= fr[1] {
            return Err(bad(
                "major_axis_hits.bin_fractions",
                format!("{fr:?}"),
                "must be two fractions, loose then strict (loose > strict)",
            ));
        }
        unit("binary_fit.hit_p_single", self.binary_fit.hit_p_single)?;
        let q = &self.crosstrack_hits.chi2_quantiles;
        if q.len() != 3 {
            return Err(bad(
                "crosstrack_hits.chi2_quantiles",
                format!("{q:?}"),
                "must be three levels: lo, mid, hi",
            ));
        }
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

    fn validate_detection(&self) -> Result<(), CoreError> {
        let d = &self.detection;
        if d.back_size_px < 8 {
            return Err(bad("detection.back_size_px", d.back_size_px, "must be ≥ 8"));
        }
        if d.back_filter == 0 || d.back_filter % 2 == 0 {
            return Err(bad("detection.back_filter", d.back_filter, "must be odd"));
        }
        pos("detection.clip_sigma", d.clip_sigma)?;
        pos("detection.detect_snr", d.detect_snr)?;
        pos("detection.star_min_snr", d.star_min_snr)?;
        pos("detection.target_min_snr", d.target_min_snr)?;
        unit(
            "detection.isolation_peak_fraction",
            d.isolation_peak_fraction,
        )?;
        pos("detection.isolation_fwhm", d.isolation_fwhm)?;
        pos("detection.target_exclusion_fwhm", d.target_exclusion_fwhm)?;
        if !(d.fwhm_outlier_factor > 1.0) {
            return Err(bad(
                "detection.fwhm_outlier_factor",
                d.fwhm_outlier_factor,
                "must be > 1",
            ));
        }
        if d.max_stars < self.viability.min_field_stars {
            return Err(bad(
                "detection.max_stars",
                d.max_stars,
                "must be ≥ viability.min_field_stars",
            ));
        }
        if d.max_pixels == 0 {
            return Err(bad("detection.max_pixels", 0, "must be ≥ 1"));
        }
        pos("detection.min_star_fwhm_px", d.min_star_fwhm_px)?;
        pos("detection.max_local_sky_sigma", d.max_local_sky_sigma)?;
        unit(
            "detection.max_seeing_locus_offset",
            d.max_seeing_locus_offset,
        )?;
        let f = &self.defects;
        if f.fill_run_px < 2 {
            return Err(bad("defects.fill_run_px", f.fill_run_px, "must be ≥ 2"));
        }
        if f.fill_min_pixels < f.fill_run_px {
            return Err(bad(
                "defects.fill_min_pixels",
                f.fill_min_pixels,
                "must be ≥ defects.fill_run_px",
            ));
        }
        unit("defects.bleed_fraction", f.bleed_fraction)?;
        Ok(())
    }

    fn validate_binary_fit(&self) -> Result<(), CoreError> {
        let r = self.binary_fit.calibration.replicates;
        if r != 0 && r < 100 {
            return Err(bad(
                "binary_fit.calibration.replicates",
                r,
                "must be 0 (the plug-in p) or ≥ 100",
            ));
        }
        let c = &self.binary_fit.calibration;
        if c.first_draws != 0 && c.first_draws < MIN_NULL_DRAWS {
            return Err(bad(
                "binary_fit.calibration.first_draws",
                c.first_draws,
                "must be 0 (all draws at once) or ≥ 5, the fewest that define the null",
            ));
        }
        if !(c.stop_above_p >= self.binary_fit.hit_p_single && c.stop_above_p <= 1.0) {
            return Err(bad(
                "binary_fit.calibration.stop_above_p",
                c.stop_above_p,
                "must lie between binary_fit.hit_p_single and 1, so that every hit rests on all the draws",
            ));
        }
        if c.candidate_draws != 0 && c.candidate_draws <= c.null_draws {
            return Err(bad(
                "binary_fit.calibration.candidate_draws",
                c.candidate_draws,
                "must be 0 (no more than null_draws) or more than null_draws",
            ));
        }
        if !(c.candidate_below_p >= self.binary_fit.hit_p_single && c.candidate_below_p <= 1.0) {
            return Err(bad(
                "binary_fit.calibration.candidate_below_p",
                c.candidate_below_p,
                "must lie between binary_fit.hit_p_single and 1, so that every hit rests on the candidate draws",
            ));
        }
        let e = &self.binary_fit.epsf;
        if !(1..=8).contains(&e.oversampling) {
            return Err(bad(
                "binary_fit.epsf.oversampling",
                e.oversampling,
                "must be 1..=8",
            ));
        }
        pos("binary_fit.epsf.radius_fwhm", e.radius_fwhm)?;
        if e.iterations == 0 {
            return Err(bad("binary_fit.epsf.iterations", 0, "must be ≥ 1"));
        }
        if e.min_stars < 3 {
            return Err(bad("binary_fit.epsf.min_stars", e.min_stars, "must be ≥ 3"));
        }
        pos("binary_fit.epsf.star_clip", e.star_clip)?;
        pos("binary_fit.epsf.pixel_clip", e.pixel_clip)?;
        pos(
            "binary_fit.max_psf_star_chi2",
            self.binary_fit.max_psf_star_chi2,
        )?;
        pos(
            "binary_fit.max_reduced_chi2",
            self.binary_fit.max_reduced_chi2,
        )?;
        pos(
            "binary_fit.neighbour_light_sigma",
            self.binary_fit.neighbour_light_sigma,
        )?;
        let f = &self.binary_fit.fit;
        pos("binary_fit.fit.fit_radius_fwhm", f.fit_radius_fwhm)?;
        pos("binary_fit.fit.search_radius_fwhm", f.search_radius_fwhm)?;
        if !(f.grid_step_px.is_finite() && f.grid_step_px >= 0.1) {
            return Err(bad(
                "binary_fit.fit.grid_step_px",
                f.grid_step_px,
                "must be ≥ 0.1",
            ));
        }
        if !(f.min_separation_px.is_finite() && f.min_separation_px >= 0.0) {
            return Err(bad(
                "binary_fit.fit.min_separation_px",
                f.min_separation_px,
                "must be ≥ 0",
            ));
        }
        if f.starts == 0 || f.max_iterations == 0 {
            return Err(bad(
                "binary_fit.fit.starts",
                f.starts,
                "starts and max_iterations must be ≥ 1",
            ));
        }
        Ok(())
    }
}

/// A value outside its domain, naming the key.
fn bad(key: &'static str, value: impl ToString, reason: &'static str) -> CoreError {
    CoreError::ConfigValue {
        key,
        value: value.to_string(),
        reason,
    }
}

/// `v` must be finite and > 0.
fn pos(key: &'static str, v: f64) -> Result<(), CoreError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(key, v, "must be > 0"))
    }
}

/// `v` must lie in (0, 1].
fn unit(key: &'static str, v: f64) -> Result<(), CoreError> {
    if v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(bad(key, v, "must lie in (0, 1]"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers() {
        let c = Config::default();
        assert_eq!(c.linearity_dn(), 20_000.0);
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
    fn the_linearity_limit_follows_the_survey_unless_overridden() {
        let lsst = Config::for_survey("lsst").unwrap();
        assert_eq!(lsst.linearity_dn(), 90_000.0);
        let c = Config::from_toml_str("[viability]\nlinearity_dn = 30000\n").unwrap();
        assert_eq!(c.linearity_dn(), 30_000.0);
    }

    #[test]
    fn the_sql_settings_have_their_shapes() {
        for (text, key) in [
            (
                "[major_axis_hits]\nbin_fractions = [0.1]\n",
                "major_axis_hits.bin_fractions",
            ),
            (
                "[major_axis_hits]\nbin_fractions = [0.01, 0.1]\n",
                "major_axis_hits.bin_fractions",
            ),
            (
                "[crosstrack_hits]\nchi2_quantiles = [0.9, 0.99]\n",
                "crosstrack_hits.chi2_quantiles",
            ),
            (
                "[crosstrack_hits]\nchi2_quantiles = [0.9, 0.99, 0.95]\n",
                "crosstrack_hits.chi2_quantiles",
            ),
            (
                "[binary_fit]\nhit_p_single = 0\n",
                "binary_fit.hit_p_single",
            ),
        ] {
            let e = Config::from_toml_str(text).unwrap_err();
            assert!(e.to_string().contains(key), "{text}: {e}");
        }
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
    fn the_chi2_statistic_is_named_in_snake_case() {
        let c = Config::from_toml_str("[crosstrack_hits]\nstatistic = \"noise_aware\"\n").unwrap();
        assert_eq!(c.crosstrack_hits.statistic, Chi2Statistic::NoiseAware);
        assert_eq!(c.crosstrack_hits.statistic.name(), "noise_aware");
        assert_eq!(Config::default().crosstrack_hits.statistic.name(), "paper");
        let e = Config::from_toml_str("[crosstrack_hits]\nstatistic = \"noisy\"\n").unwrap_err();
        assert!(e.to_string().contains("noisy"), "{e}");
        let e = Config::from_toml_str("[crosstrack]\nnoise_draws = 1\n").unwrap_err();
        assert!(e.to_string().contains("crosstrack.noise_draws"), "{e}");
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

    #[test]
    fn the_calibration_stages_follow_the_settings() {
        let mut c = CalibrationConfig::default();
        assert_eq!(c.stages(), vec![(8, 0.2), (24, 0.05), (96, 0.0)]);
        assert_eq!(c.max_draws(), 96);
        c.first_draws = 0;
        assert_eq!(c.stages(), vec![(24, 0.05), (96, 0.0)]);
        c.candidate_draws = 0;
        assert_eq!(c.stages(), vec![(24, 0.05)]);
        assert_eq!(c.max_draws(), 24);
        c.first_draws = 30;
        assert_eq!(
            c.stages(),
            vec![(24, 0.05)],
            "first draws beyond the null's"
        );
    }

    #[test]
    fn staged_calibration_settings_are_checked() {
        for (text, key) in [
            ("first_draws = 3", "first_draws"),
            ("stop_above_p = 0.005", "stop_above_p"),
            ("stop_above_p = 1.5", "stop_above_p"),
            ("candidate_draws = 24", "candidate_draws"),
            ("candidate_below_p = 0.001", "candidate_below_p"),
        ] {
            let e =
                Config::from_toml_str(&format!("[binary_fit.calibration]\n{text}\n")).unwrap_err();
            let want = format!("binary_fit.calibration.{key}");
            assert!(e.to_string().contains(&want), "{text}: {e}");
        }
        for text in [
            "first_draws = 0",
            "first_draws = 5\nstop_above_p = 0.01",
            "candidate_draws = 0",
            "candidate_draws = 25\ncandidate_below_p = 1",
        ] {
            let toml = format!("[binary_fit.calibration]\n{text}\n");
            assert!(Config::from_toml_str(&toml).is_ok(), "{text}");
        }
    }
}
