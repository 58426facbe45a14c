//! The techniques as stages: (i) the PSF major axis against the motion, looked up in the
//! baseline map of solitary asteroids (paper §4), and (ii) the cross-track profile against
//! the model made from the field stars (paper §5).

use super::{Aperture, BadPixels, Context, FieldStars, Motion, Placement, Rejection, Sky};
use crate::core::angle::residual_angle;
use crate::core::config::CrossTrackParams;
use crate::kernels::baseline::choose_baseline;
use crate::kernels::crosstrack::{
    CrossTrackFit, Profile, build_star_model, crosstrack_profile, fit_target, profile_noise,
    reduced_chi2_with_noise,
};
use crate::kernels::moments::{Moments, weighted_moments};
use crate::kernels::noise::{PixelVariance, item_rng};
use crate::table::Status;

/// The baseline map a technique (i) measurement was judged against.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineCell {
    /// Amplitude of the chosen map, DN.
    pub amplitude_dn: f64,
    /// FWHM of the chosen map, px.
    pub fwhm_px: f64,
    /// Mean count of its non-empty cells.
    pub mean_count: f64,
    /// The cell (index, count) holding the measurement; `None` outside the map.
    pub cell: Option<(usize, f64)>,
}

/// Technique (i) of one image.
#[derive(Debug, Clone)]
pub struct MajorAxis {
    /// The target's windowed moments (window FWHM = the seeing).
    pub moments: Moments,
    /// θ − motion angle, rad in (−π/2, π/2].
    pub residual_rad: f64,
    /// The motion the residual is measured against.
    pub motion: Motion,
    /// Seeing used as the window, px.
    pub fwhm_px: f64,
    /// Target peak above the background, DN (chooses the baseline map).
    pub peak_dn: f64,
    /// The baseline map and cell, when maps were given and one matches.
    pub baseline: Option<BaselineCell>,
    /// `ok`, the moment flags' names, `no_baselines` or `outside_baseline`.
    pub flag: String,
}

/// Stage *technique (i)*: the target's moments and their baseline cell. A kernel error
/// (parameters out of range) rejects the image; a poor measurement is a flag.
pub fn major_axis(
    sky: &Sky,
    bad: &BadPixels,
    place: &Placement,
    motion: &Motion,
    aperture: &Aperture,
    stars: &FieldStars,
    ctx: &Context,
) -> Result<MajorAxis, Rejection> {
    let fwhm = stars.fwhm;
    let mo = weighted_moments(
        sky.sub.view(),
        Some(bad.map.view()),
        place.x,
        place.y,
        fwhm,
        &ctx.config.moments,
    )
    .map_err(|e| Rejection::new(Status::MeasurementFailed, e.to_string()))?;
    let residual = residual_angle(mo.shape.theta, motion.angle_rad);
    let peak = aperture.peak;
    let (baseline, flag) = if !mo.flags.usable() {
        (None, super::flag_names(mo.flags))
    } else {
        match ctx.baselines.map(|maps| choose_baseline(maps, peak, fwhm)) {
            None | Some(None) => (None, "no_baselines".to_string()),
            Some(Some(b)) => {
                let cell = b
                    .lookup(motion.trail_px, residual, &[])
                    .map(|l| (l.cell, l.count as f64));
                let flag = if cell.is_some() {
                    "ok"
                } else {
                    "outside_baseline"
                };
                let found = BaselineCell {
                    amplitude_dn: b.amplitude_dn,
                    fwhm_px: b.fwhm_px,
                    mean_count: b.mean_count(),
                    cell,
                };
                (Some(found), flag.to_string())
            }
        }
    };
    Ok(MajorAxis {
        moments: mo,
        residual_rad: residual,
        motion: *motion,
        fwhm_px: fwhm,
        peak_dn: peak,
        baseline,
        flag,
    })
}

/// One field star's place in the cross-track star model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StarFit {
    /// χ² of the star's profile against the model median (finite values only).
    pub chi2: Option<f64>,
    /// Whether the 90 % clip removed it from the model.
    pub clipped: bool,
}

/// Technique (ii) of one image: whatever could be computed, and the first failure as a flag.
#[derive(Debug, Clone, Default)]
pub struct CrossTrack {
    /// The target's profile.
    pub profile: Option<Vec<f64>>,
    /// Stars whose profile could be made.
    pub n_star_profiles: Option<usize>,
    /// Stars kept in the model, and the χ² clip threshold.
    pub model_stars: Option<(usize, f64)>,
    /// The model fitted to the target.
    pub fit: Option<CrossTrackFit>,
    /// Per-bin σ of the target's profile from its own photon and sky noise (issue 12 item
    /// 9), when `noise_draws` ≥ 2 and the fit exists.
    pub profile_noise: Option<Vec<f64>>,
    /// χ² with that noise added to the model's scatter (the noise-aware statistic).
    pub chi2_noise: Option<f64>,
    /// `ok` or the kernel error code that stopped it.
    pub flag: &'static str,
    /// Per field star (same order as [`FieldStars::stars`]); `None` = not in the model.
    pub star_fits: Vec<Option<StarFit>>,
}

/// Seed of the profile-noise draws; image `row` draws from stream `row`, so the noise-aware
/// χ² does not depend on threads, shards or chunks.
const PROFILE_NOISE_SEED: u64 = 0x0b1a_5717_0002;

/// Stage *technique (ii)*: the profile of the target at `at` and of the stars, all at the
/// motion angle, the star model and the χ² of the target against it — the paper's, and the
/// noise-aware one whose σ adds the target's own noise (`variance`, image `row`'s stream).
pub fn crosstrack(
    sky: &Sky,
    variance: &PixelVariance,
    at: (f64, f64),
    motion_angle: f64,
    stars: &FieldStars,
    p: &CrossTrackParams,
    row: u64,
) -> CrossTrack {
    let fwhm = stars.fwhm;
    let mut out = CrossTrack {
        flag: "ok",
        star_fits: vec![None; stars.len()],
        ..CrossTrack::default()
    };
    let profile = |x, y| crosstrack_profile(sky.sub.view(), x, y, motion_angle, fwhm, p);
    let target = match profile(at.0, at.1) {
        Ok(t) => t,
        Err(e) => {
            out.flag = e.code();
            return out;
        }
    };
    out.profile = Some(target.values.clone());
    let (idx, profiles): (Vec<usize>, Vec<Profile>) = stars
        .stars
        .iter()
        .enumerate()
        .filter(|(_, s)| s.moments.flags.usable())
        .filter_map(|(i, s)| Some((i, profile(s.moments.x, s.moments.y).ok()?)))
        .unzip();
    out.n_star_profiles = Some(profiles.len());
    let model = match build_star_model(&profiles, fwhm, p) {
        Ok(m) => m,
        Err(e) => {
            out.flag = e.code();
            return out;
        }
    };
    for (k, &i) in idx.iter().enumerate() {
        out.star_fits[i] = Some(StarFit {
            chi2: model.star_chi2.get(k).copied().filter(|c| c.is_finite()),
            clipped: model.kept.get(k).is_some_and(|&kept| !kept),
        });
    }
    out.model_stars = Some((model.n_kept(), model.clip_threshold));
    match fit_target(&target, &model) {
        Ok(fit) => {
            if p.noise_draws >= 2 {
                let mut rng = item_rng(PROFILE_NOISE_SEED, row);
                let (sub, draws) = (sky.sub.view(), p.noise_draws);
                let noise =
                    profile_noise(sub, variance, at, motion_angle, fwhm, p, draws, &mut rng);
                // The target's profile was made, so the noisy copies can be too; an error
                // here leaves only the noise-aware χ² unmeasured.
                if let Ok(noise) = noise {
                    let (chi2, n) = reduced_chi2_with_noise(
                        &target.values,
                        &fit.model,
                        &fit.model_sigma,
                        &noise,
                    );
                    out.chi2_noise = (n > 0 && chi2.is_finite()).then_some(chi2);
                    out.profile_noise = Some(noise);
                }
            }
            out.fit = Some(fit);
        }
        Err(e) => out.flag = e.code(),
    }
    out
}
