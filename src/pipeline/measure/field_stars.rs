//! Stage *field stars* (paper §3.2): bright, linear, isolated point sources near the target,
//! their half-maximum widths (the image's seeing is their median, paper §3.2) and their windowed moments
//! (the ellipticity filter of paper §6 and the cross-track star model of §5).

use ndarray::{Array2, s};

use super::{BadPixels, Loaded, Placement, Rejection, Sky};
use crate::core::Config;
use crate::fits::Wcs;
use crate::kernels::crosstrack::aperture_side;
use crate::kernels::detect::{Peak, isolated, local_maxima};
use crate::kernels::fwhm::{locus_width, star_fwhm};
use crate::kernels::moments::{Moments, weighted_moments};
use crate::kernels::stats::median_finite;
use crate::table::Status;

/// How many of the brightest stars give the first seeing estimate.
const FIRST_SEEING_STARS: usize = 50;

/// One field star: its peak, its own half-maximum width and its moments.
#[derive(Debug, Clone)]
pub struct FieldStar {
    /// The detection peak (pixel and background-subtracted value).
    pub peak: Peak,
    /// Half-maximum FWHM of the star itself, px.
    pub fwhm_px: f64,
    /// Distance of the peak from the target's predicted position, px.
    pub dist_target_px: f64,
    /// Windowed moments with the image's seeing as the window.
    pub moments: Moments,
}

/// The field stars of an image, nearest the target first, and the seeing they give.
#[derive(Debug, Clone)]
pub struct FieldStars {
    /// Qualifying stars, nearest the target first (at most `detection.max_stars`).
    pub stars: Vec<FieldStar>,
    /// Seeing FWHM, px: the stellar locus (`kernels::fwhm::locus_width`) of the half-maximum
    /// widths of `stars`.
    pub fwhm: f64,
    /// What the seeing rests on: `stars` (the qualifying stars), `peaks` (no star
    /// qualified: the brightest detections, galaxies and blends among them) or `nominal`
    /// (no detection had a width: the survey's seeing).
    pub fwhm_source: &'static str,
    /// The stellar locus of the brightest detections' widths (px) and how many of them lie
    /// within its tolerance: the seeing of the qualifying stars must agree with it
    /// (`check_viability`). `None` when no detection had a width.
    pub locus: Option<(f64, usize)>,
    /// Peaks above the detection threshold.
    pub n_detections: usize,
    /// Every detection (the target's and its companion's peaks among them).
    pub peaks: Vec<Peak>,
}

impl FieldStars {
    /// Number of qualifying stars.
    pub fn len(&self) -> usize {
        self.stars.len()
    }

    /// Whether no star qualified.
    pub fn is_empty(&self) -> bool {
        self.stars.is_empty()
    }

    /// The measured ellipticities (stars whose moments are usable).
    pub fn ellipticities(&self) -> Vec<f64> {
        self.stars
            .iter()
            .filter(|s| s.moments.flags.usable())
            .map(|s| s.moments.shape.e)
            .collect()
    }
}

/// Whether the `(2h+1)²` box around (cx, cy) lies inside the image with no bad pixel.
fn clean_box(bad: &Array2<bool>, cx: isize, cy: isize, h: isize) -> bool {
    let (ny, nx) = bad.dim();
    if cx - h < 0 || cy - h < 0 || cx + h >= nx as isize || cy + h >= ny as isize {
        return false;
    }
    !bad.slice(s![cy - h..=cy + h, cx - h..=cx + h])
        .iter()
        .any(|&b| b)
}

/// Half-side of the cutout a cross-track profile reads (see `kernels::crosstrack`).
fn cutout_half(fwhm: f64, factor: f64) -> isize {
    let side = aperture_side(fwhm, factor);
    (side as f64 * 0.5 * std::f64::consts::SQRT_2).ceil() as isize + 2
}

/// Relative half-width of the stellar locus in half-maximum width.
pub const LOCUS_TOLERANCE: f64 = 0.15;

/// The stellar locus of the widths (`kernels::fwhm::locus_width`), or `fallback` when there
/// are none.
fn locus_or(widths: impl Iterator<Item = f64>, fallback: f64) -> f64 {
    let w: Vec<f64> = widths.collect();
    locus_width(&w, LOCUS_TOLERANCE).unwrap_or(fallback)
}

/// The stellar locus of the widths and how many lie within its tolerance.
fn locus_count(widths: &[f64]) -> Option<(f64, usize)> {
    let w = locus_width(widths, LOCUS_TOLERANCE)?;
    let on = widths
        .iter()
        .filter(|&&f| (f / w - 1.0).abs() <= LOCUS_TOLERANCE)
        .count();
    Some((w, on))
}

/// A candidate star before its moments: peak, own FWHM, distance to the target.
type Candidate = (Peak, f64, f64);

/// Stage *field stars*: detection, the seeing, the qualifying stars and their moments.
pub fn select(
    sky: &Sky,
    bad: &BadPixels,
    l: &Loaded,
    wcs: &Wcs,
    place: &Placement,
    cfg: &Config,
) -> Result<FieldStars, Rejection> {
    let nominal = cfg.survey.seeing_fwhm_arcsec / wcs.pixel_scale_arcsec();
    Detections::find(sky, bad, l, nominal, cfg).around(sky, bad, place, cfg)
}

/// An image's detections and what of them does not depend on where the target is: the
/// bright peaks' widths, the first seeing and the isolation of each peak. One detection pass
/// serves any number of targets (`around`), as the star nulls need.
#[derive(Debug, Clone)]
pub struct Detections {
    /// Every peak above the detection threshold.
    peaks: Vec<Peak>,
    /// The bright, linear peaks with a star's width: (index into `peaks`, FWHM px).
    bright: Vec<(usize, f64)>,
    /// Whether no bright peak had a width.
    no_widths: bool,
    /// The stellar locus of the brightest peaks' widths and how many lie on it.
    locus0: Option<(f64, usize)>,
    /// The first seeing: that locus, else the nominal seeing, px.
    fwhm0: f64,
    /// Per peak, whether it is isolated at the first seeing.
    iso: Vec<bool>,
}

impl Detections {
    /// Detects the peaks of `sky` and measures what every target's field stars share.
    /// `nominal_fwhm` (px) is the seeing used when no bright peak has a width.
    pub fn find(
        sky: &Sky,
        bad: &BadPixels,
        l: &Loaded,
        nominal_fwhm: f64,
        cfg: &Config,
    ) -> Detections {
        let det = &cfg.detection;
        let peaks = local_maxima(sky.sub.view(), bad.map.view(), det.detect_snr * sky.rms, 2);
        let bright = bright_widths(sky, l, &peaks, cfg);
        let mut by_brightness: Vec<(f64, f64)> =
            bright.iter().map(|&(i, f)| (peaks[i].value, f)).collect();
        by_brightness.sort_by(|a, b| b.0.total_cmp(&a.0));
        let brightest: Vec<f64> = by_brightness
            .iter()
            .take(FIRST_SEEING_STARS)
            .map(|x| x.1)
            .collect();
        let locus0 = locus_count(&brightest);
        let fwhm0 = locus0.map_or(nominal_fwhm, |l| l.0);
        let iso = isolated(
            &peaks,
            det.isolation_fwhm * fwhm0,
            det.isolation_peak_fraction,
        );
        Detections {
            no_widths: by_brightness.is_empty(),
            peaks,
            bright,
            locus0,
            fwhm0,
            iso,
        }
    }

    /// The qualifying field stars of a target at `place` (nearest first), the seeing they
    /// give and their windowed moments.
    pub fn around(
        &self,
        sky: &Sky,
        bad: &BadPixels,
        place: &Placement,
        cfg: &Config,
    ) -> Result<FieldStars, Rejection> {
        let (cands, fwhm, fwhm_source) = self.candidates(bad, place, cfg);
        let stars = cands
            .into_iter()
            .map(|(peak, fwhm_px, dist_target_px)| {
                let moments = weighted_moments(
                    sky.sub.view(),
                    Some(bad.map.view()),
                    peak.x as f64,
                    peak.y as f64,
                    fwhm,
                    &cfg.moments,
                )
                .map_err(|e| Rejection::new(Status::MeasurementFailed, e.to_string()))?;
                Ok(FieldStar {
                    peak,
                    fwhm_px,
                    dist_target_px,
                    moments,
                })
            })
            .collect::<Result<Vec<_>, Rejection>>()?;
        Ok(FieldStars {
            stars,
            fwhm,
            fwhm_source,
            locus: self.locus0,
            n_detections: self.peaks.len(),
            peaks: self.peaks.clone(),
        })
    }
}

/// The peaks at least `star_min_snr` σ high, below the linearity limit and with a
/// measurable width no sharper than `min_star_fwhm_px`: (index into `peaks`, FWHM px). Each
/// peak's width is measured once.
fn bright_widths(sky: &Sky, l: &Loaded, peaks: &[Peak], cfg: &Config) -> Vec<(usize, f64)> {
    let det = &cfg.detection;
    let linear_limit = cfg
        .linearity_dn()
        .min(l.meta.saturate_dn.unwrap_or(f64::INFINITY));
    peaks
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            p.value >= det.star_min_snr * sky.rms
                && p.value + sky.background.level_at(p.x as f64, p.y as f64) < linear_limit
        })
        .filter_map(|(i, p)| star_fwhm(sky.sub.view(), p.y, p.x).map(|f| (i, f)))
        // Cosmic rays and hot pixels are sharper than any PSF; a handful of them must not
        // set the seeing.
        .filter(|&(_, f)| f >= det.min_star_fwhm_px)
        .collect()
}

impl Detections {
    /// Bright, linear, isolated peaks with a measurable width, away from the target, of
    /// about the seeing's width and with a clean cutout, nearest the target first; the
    /// seeing, and what it rests on.
    ///
    /// Peaks narrower than `detection.min_star_fwhm_px` (cosmic rays, hot pixels) are never
    /// stars. The seeing is found in three steps so that neither the target nor blends set
    /// it: the stellar locus (`kernels::fwhm::locus_width`, the densest cluster of widths,
    /// so a galaxy nucleus among few stars cannot move it) of the brightest
    /// [`FIRST_SEEING_STARS`] (isolation and target exclusion are scaled by it), then of
    /// the isolated ones, then the paper's median width of those within
    /// `fwhm_outlier_factor` of it that are kept.
    fn candidates(
        &self,
        bad: &BadPixels,
        place: &Placement,
        cfg: &Config,
    ) -> (Vec<Candidate>, f64, &'static str) {
        let excl = cfg.detection.target_exclusion_fwhm * self.fwhm0;
        let (mut cands, fwhm) = self.qualifying(bad, cfg, |p| {
            let d = (p.x as f64 - place.x).hypot(p.y as f64 - place.y);
            (d >= excl).then_some(d)
        });
        cands.sort_by(|a, b| {
            a.2.total_cmp(&b.2)
                .then(a.0.y.cmp(&b.0.y))
                .then(a.0.x.cmp(&b.0.x))
        });
        cands.truncate(cfg.detection.max_stars);
        let source = match (cands.is_empty(), self.no_widths) {
            (false, _) => "stars",
            (true, false) => "peaks",
            (true, true) => "nominal",
        };
        // The paper's seeing: the median width of the field stars kept.
        let mut kept: Vec<f64> = cands.iter().map(|c| c.1).collect();
        let fwhm = if kept.is_empty() {
            fwhm
        } else {
            median_finite(&mut kept)
        };
        (cands, fwhm, source)
    }

    /// The stars that could stand in for a target: every bright, linear, isolated peak of
    /// the seeing's width with a clean cutout (the field stars' rules, no target to keep
    /// away from), with its own FWHM (px), in row then column order.
    pub fn star_targets(&self, bad: &BadPixels, cfg: &Config) -> Vec<(Peak, f64)> {
        let (mut cands, _) = self.qualifying(bad, cfg, |_| Some(0.0));
        cands.sort_by(|a, b| a.0.y.cmp(&b.0.y).then(a.0.x.cmp(&b.0.x)));
        cands.into_iter().map(|(p, f, _)| (p, f)).collect()
    }

    /// The bright isolated peaks that `dist` keeps (it gives the distance to the target),
    /// within `fwhm_outlier_factor` of the stellar locus of their widths and with a clean
    /// cutout; and that locus, px.
    fn qualifying(
        &self,
        bad: &BadPixels,
        cfg: &Config,
        dist: impl Fn(&Peak) -> Option<f64>,
    ) -> (Vec<Candidate>, f64) {
        let det = &cfg.detection;
        let mut cands: Vec<Candidate> = self
            .bright
            .iter()
            .filter(|&&(i, _)| self.iso[i])
            .filter_map(|&(i, f)| {
                let p = self.peaks[i];
                dist(&p).map(|d| (p, f, d))
            })
            .collect();
        let fwhm = locus_or(cands.iter().map(|c| c.1), self.fwhm0);
        let k = det.fwhm_outlier_factor;
        let h = cutout_half(fwhm, cfg.crosstrack.aperture_fwhm_factor);
        cands.retain(|(p, f, _)| {
            *f <= fwhm * k && *f >= fwhm / k && clean_box(&bad.map, p.x as isize, p.y as isize, h)
        });
        (cands, fwhm)
    }
}
