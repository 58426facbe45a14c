//! Stage *technique (iii)*: the image's empirical PSF from its field stars, the target fitted
//! as one and as two trailed sources, and the per-image null distribution of the statistic.

use super::{BadPixels, FieldStars, Loaded, Motion, Sky};
use crate::core::Config;
use crate::core::config::NullMethod;
use crate::kernels::binary_fit::{
    BinaryFit, Frame, Stamps, TrailedPsf, fit_single_and_binary, null_delta_chi2, stamps,
};
use crate::kernels::epsf::{Epsf, build_epsf};
use crate::kernels::injection::{SiteScreen, injected_null, injection_sites};
use crate::kernels::noise::item_rng;
use crate::kernels::psf_moments::{MomentExcess, moment_excess};
use crate::kernels::stats::median_finite;
use crate::kernels::tail::{MIN_DRAWS, NullFit, scaled_chi2_fit};
use crate::kernels::wings::{Wing, masked_core_radius};

/// Seed of the calibration draws; image `row` draws from stream `row`, so the null
/// distribution of an image does not depend on threads, shards or chunks.
const CALIBRATION_SEED: u64 = 0x0b1a_5717_0003;

/// Seed of the replicates that calibrate the fitted null's tail (`kernels::tail`), one
/// stream per image as for the draws.
const PREPIVOT_SEED: u64 = 0x0b1a_5717_0004;

/// Seed of the replicates that calibrate the first draws' tail when the calibration is
/// staged; a stream of its own, so that an image that goes on to all the draws is calibrated
/// with [`PREPIVOT_SEED`]'s stream, as unstaged.
const FIRST_DRAWS_PREPIVOT_SEED: u64 = 0x0b1a_5717_0005;

/// The empirical PSF's summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PsfSummary {
    /// Stars in the final model.
    pub n_stars: usize,
    /// Median reduced χ² of those stars against it (≈ 1 for a good model).
    pub star_chi2_median: f64,
}

/// Technique (iii) of one image: whatever could be computed, and the first failure as a flag.
#[derive(Debug, Clone, Default)]
pub struct BinaryStage {
    /// The PSF model, when one could be built.
    pub psf: Option<PsfSummary>,
    /// The fits.
    pub fit: Option<BinaryFit>,
    /// The null distribution of Δχ² and the target's false-alarm probability.
    pub null: Option<NullFit>,
    /// How the null singles were made (the configured method, or the parametric fallback
    /// where the image has too few empty places to inject into).
    pub null_method: Option<NullMethod>,
    /// The target's second moments in excess of its single model's (Henry 1998).
    pub excess: Option<MomentExcess>,
    /// Pictures of the fit, kept for hits (p_single < `hit_p_single`) only: the report's
    /// gallery, and a look for anyone who doubts a candidate.
    pub stamps: Option<Stamps>,
    /// `ok`, a kernel error code, `poor_psf` (the model does not fit its own stars) or
    /// `poor_fit` (neither model explains the target's pixels).
    pub flag: &'static str,
}

/// Stage *technique (iii)*: from the field stars' ePSF, the fits at `start` along `motion`.
#[allow(clippy::too_many_arguments)]
pub fn binary_fit(
    sky: &Sky,
    bad: &BadPixels,
    l: &Loaded,
    stars: &FieldStars,
    screen: &SiteScreen,
    start: (f64, f64),
    motion: &Motion,
    row: u64,
    cfg: &Config,
) -> BinaryStage {
    let bc = &cfg.binary_fit;
    let frame = Frame {
        image: sky.sub.view(),
        variance: sky.variance(bad, l, cfg),
        bad: bad.map.view(),
    };
    let mut out = BinaryStage {
        flag: "ok",
        ..BinaryStage::default()
    };
    let centres: Vec<(f64, f64)> = stars
        .stars
        .iter()
        .filter(|s| s.moments.flags.usable())
        .map(|s| (s.moments.x, s.moments.y))
        .collect();
    let epsf = match build_epsf(
        frame.image,
        &frame.variance,
        frame.bad,
        &centres,
        stars.fwhm,
        Some(start),
        &bc.epsf,
    ) {
        Ok(e) => e,
        Err(e) => {
            out.flag = e.code();
            return out;
        }
    };
    let summary = summarise_psf(&epsf);
    out.psf = Some(summary);
    let model = TrailedPsf::new(&epsf, motion.trail_px, motion.angle_rad);
    let reach = light_reach(&Wing::of(&epsf), bad, stars, sky.rms, cfg);
    let exclude = neighbours(stars, &reach, start, motion.trail_px, &bc.fit);
    let fit = match fit_single_and_binary(&frame, &model, start, &exclude, stars.fwhm, &bc.fit) {
        Ok(f) => f,
        Err(e) => {
            out.flag = e.code();
            return out;
        }
    };
    out.excess = psf_corrected_moments(&frame, &model, &fit, stars.fwhm, cfg);
    if bc.calibration.null_draws > 0 {
        let mut nulls = NullDraws::plan(
            &frame, &epsf, &model, &fit, &exclude, stars, &reach, screen, l, cfg,
        );
        let (null, method) = nulls.calibrate(row);
        (out.null, out.null_method) = (null, Some(method));
    }
    if out
        .null
        .as_ref()
        .is_some_and(|n| n.p_single < bc.hit_p_single)
    {
        out.stamps = Some(stamps(&frame, &model, &fit, stars.fwhm, &bc.fit));
    }
    if !(summary.star_chi2_median <= bc.max_psf_star_chi2) {
        out.flag = "poor_psf";
    } else if !(fit.chi2_binary / fit.n_pixels as f64 <= bc.max_reduced_chi2) {
        out.flag = "poor_fit";
    }
    out.fit = Some(fit);
    out
}

/// Where image `row`'s null singles come from, by the configured [`NullMethod`]: injection
/// falls back to the parametric null when fewer than [`MIN_DRAWS`] empty places near the
/// target can take a single (a crowded field, a small cutout) — a null from the noise model
/// is better than none, and the row says which it is.
struct NullDraws<'a> {
    frame: &'a Frame<'a>,
    epsf: &'a Epsf,
    model: &'a TrailedPsf,
    fit: &'a BinaryFit,
    exclude: &'a [(f64, f64, f64)],
    fwhm: f64,
    /// The image's gain, e⁻/DN (its header's, else the survey's): the injected photon noise.
    gain: f64,
    cfg: &'a Config,
    method: NullMethod,
    /// The injection sites, nearest the target first (empty for the parametric null).
    sites: Vec<(f64, f64)>,
    /// Where more sites come from when a candidate asks for them.
    more: SiteSearch<'a>,
}

/// What [`injection_sites`] needs to find more of an image's sites; the search is greedy,
/// nearest first, so asking for more keeps the sites already found, in order.
struct SiteSearch<'a> {
    sources: Vec<(f64, f64, f64)>,
    screen: &'a SiteScreen,
    radius: f64,
    /// The image has no more sites than [`NullDraws::sites`] holds.
    exhausted: bool,
}

impl<'a> NullDraws<'a> {
    #[allow(clippy::too_many_arguments)]
    fn plan(
        frame: &'a Frame<'a>,
        epsf: &'a Epsf,
        model: &'a TrailedPsf,
        fit: &'a BinaryFit,
        exclude: &'a [(f64, f64, f64)],
        stars: &FieldStars,
        reach: &[f64],
        screen: &'a SiteScreen,
        l: &Loaded,
        cfg: &'a Config,
    ) -> NullDraws<'a> {
        let bc = &cfg.binary_fit;
        let n = bc.calibration.null_draws;
        let mut plan = NullDraws {
            frame,
            epsf,
            model,
            fit,
            exclude,
            fwhm: stars.fwhm,
            gain: l.meta.gain.unwrap_or(cfg.survey.gain_e_per_dn),
            cfg,
            method: bc.calibration.method,
            sites: Vec::new(),
            more: SiteSearch {
                sources: Vec::new(),
                screen,
                radius: 0.0,
                exhausted: true,
            },
        };
        if plan.method == NullMethod::Injection {
            let radius = bc.fit.box_radius(stars.fwhm, model.trail_px);
            let sources: Vec<(f64, f64, f64)> = stars
                .peaks
                .iter()
                .zip(reach)
                .map(|(pk, &r)| (pk.x as f64, pk.y as f64, r))
                .collect();
            plan.more = SiteSearch {
                sources,
                screen,
                radius,
                exhausted: false,
            };
            plan.find_sites(n);
            if plan.sites.len() < MIN_DRAWS.min(n) {
                plan.method = NullMethod::Parametric;
            }
        }
        plan
    }

    /// Up to `n` injection sites in [`NullDraws::sites`] (sites already found are kept).
    fn find_sites(&mut self, n: usize) {
        let m = &mut self.more;
        if self.sites.len() >= n || m.exhausted {
            return;
        }
        let target = (self.fit.single.x, self.fit.single.y);
        let max_chi2 = self.cfg.binary_fit.max_reduced_chi2;
        let (frame, r) = (self.frame, m.radius);
        self.sites = injection_sites(frame, &m.sources, m.screen, target, r, max_chi2, n);
        m.exhausted = self.sites.len() < n;
    }

    /// How many draws this plan can make when `n` are asked for, looking for more sites
    /// when the injection null needs them.
    fn available(&mut self, n: usize) -> usize {
        match self.method {
            NullMethod::Parametric => n,
            NullMethod::Injection => {
                self.find_sites(n);
                n.min(self.sites.len())
            }
        }
    }

    /// Δχ² of draws `k` (indices into the image's one sequence of draws), taken from `rng`
    /// in order: drawing 0..a, then a..b, from one stream gives the draws of 0..b.
    fn draw<R: rand::Rng>(&self, k: std::ops::Range<usize>, rng: &mut R) -> Vec<f64> {
        let bc = &self.cfg.binary_fit;
        let (frame, model, fit) = (self.frame, self.model, self.fit);
        match self.method {
            NullMethod::Parametric => {
                let ex = self.exclude;
                null_delta_chi2(frame, model, fit, ex, self.fwhm, &bc.fit, k.len(), rng)
            }
            NullMethod::Injection => injected_null(
                frame,
                self.epsf,
                model,
                fit,
                &self.sites[k],
                self.gain,
                self.fwhm,
                &bc.fit,
                bc.calibration.psf_replicate,
                rng,
            ),
        }
    }

    /// The null distribution and `p_single`, staged (decisions 62 and 65): the draws of
    /// each of [`CalibrationConfig::stages`] in turn, going on only while the fit's
    /// `p_single` is at most the stage's threshold (or the fit failed), and every fit on
    /// `null_draws` or more with the replicate stream an unstaged run uses — so an image
    /// that stops at a stage gets exactly the values of an unstaged run of that many draws.
    /// A stage the image's sites cannot add a draw to is passed over.
    ///
    /// [`CalibrationConfig::stages`]: crate::core::config::CalibrationConfig::stages
    fn calibrate(&mut self, row: u64) -> (Option<NullFit>, NullMethod) {
        let c = &self.cfg.binary_fit.calibration;
        let observed = self.fit.delta_chi2;
        let early = self.available(c.null_draws);
        let mut rng = item_rng(CALIBRATION_SEED, row);
        let mut draws = Vec::new();
        let mut null = None;
        for (n, go_on) in c.stages() {
            let n = self.available(n);
            if n <= draws.len() {
                continue;
            }
            draws.extend(self.draw(draws.len()..n, &mut rng));
            let seed = if n < early {
                FIRST_DRAWS_PREPIVOT_SEED
            } else {
                PREPIVOT_SEED
            };
            let mut prepivot = item_rng(seed, row);
            null = scaled_chi2_fit(&draws, observed, c.replicates, &mut prepivot);
            if null.as_ref().is_some_and(|e| e.p_single > go_on) {
                break;
            }
        }
        (null, self.method)
    }
}

/// How far each detection's light reaches, px: where its wing, scaled from the image's own
/// PSF profile ([`Wing`]), falls to `neighbour_light_sigma` σ of the sky noise `rms`. A peak
/// on the rim of a masked core (a saturated star) is scaled up to the star's height by the
/// profile at the core's radius.
fn light_reach(
    wing: &Wing,
    bad: &BadPixels,
    stars: &FieldStars,
    rms: f64,
    cfg: &Config,
) -> Vec<f64> {
    let half = (2.0 * stars.fwhm).ceil() as usize;
    stars
        .peaks
        .iter()
        .map(|pk| {
            let core = masked_core_radius(bad.map.view(), pk.x, pk.y, half);
            let height = pk.value / wing.fraction_at(core).max(f64::MIN_POSITIVE);
            wing.radius_at(cfg.binary_fit.neighbour_light_sigma * rms / height)
        })
        .collect()
}

/// The target's moments in excess of its single model's (Henry 1998), with the paper's
/// seeing window; `None` when they cannot be measured.
fn psf_corrected_moments(
    frame: &Frame,
    model: &TrailedPsf,
    fit: &BinaryFit,
    fwhm: f64,
    cfg: &Config,
) -> Option<MomentExcess> {
    let s = &fit.single;
    moment_excess(
        frame.image,
        Some(frame.bad),
        model,
        (s.x, s.y, s.flux),
        fwhm,
        &cfg.moments,
    )
    .ok()
}

/// Detections outside the companion search region whose light reaches the fit box, each as
/// an exclusion circle (x, y, r) of their [`light_reach`] `reach`.
fn neighbours(
    stars: &FieldStars,
    reach: &[f64],
    start: (f64, f64),
    trail_px: f64,
    p: &crate::kernels::binary_fit::FitParams,
) -> Vec<(f64, f64, f64)> {
    let fwhm = stars.fwhm;
    let search = p.search_radius_fwhm * fwhm + 0.5 * trail_px;
    let fit_r = p.box_radius(fwhm, trail_px);
    stars
        .peaks
        .iter()
        .zip(reach)
        .filter_map(|(pk, &r)| {
            let (x, y) = (pk.x as f64, pk.y as f64);
            let d = (x - start.0).hypot(y - start.1);
            (d > search + 1.0 && d < fit_r + r).then_some((x, y, r))
        })
        .collect()
}

fn summarise_psf(e: &Epsf) -> PsfSummary {
    let mut c: Vec<f64> = e
        .stars
        .iter()
        .filter(|s| s.kept)
        .map(|s| s.chi2_red)
        .collect();
    PsfSummary {
        n_stars: c.len(),
        star_chi2_median: if c.is_empty() {
            f64::NAN
        } else {
            median_finite(&mut c)
        },
    }
}
