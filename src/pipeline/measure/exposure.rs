//! The first stages: read the image and its header, the exposure time, the WCS, and the
//! bad-pixel map from the image and its companions (mask, variance, weight).

use std::path::{Path, PathBuf};

use ndarray::Array2;

use super::{Context, Rejection};
use crate::fits::mask::{apply_mask, apply_variance, apply_weight, mask_kind};
use crate::fits::wcs::WcsError;
use crate::fits::{FitsError, FitsImage, HduSelector, ImageMeta, Wcs};
use crate::kernels::defects::{constant_fill, cosmic_rays, saturated};
use crate::kernels::pixel_maps::{count_marked, merge_marked};
use crate::pipeline::manifest::ManifestRow;
use crate::table::Status;
use crate::table::status::{Companion, CompanionProblem};

/// Days from the MJD epoch to the Unix epoch.
const MJD_UNIX_EPOCH: f64 = 40587.0;

/// The image read from its file, with the header values the measurement uses.
pub struct Loaded {
    /// The file read (resolved against the manifest's folder).
    pub path: PathBuf,
    /// Pixels and header.
    pub img: FitsImage,
    /// Exposure, filter, gain, saturation … from the header.
    pub meta: ImageMeta,
}

/// When and how long the exposure was.
#[derive(Debug, Clone, PartialEq)]
pub struct Exposure {
    /// Exposure time, s.
    pub exptime_s: f64,
    /// Where it came from: `manifest` or the header keyword.
    pub source: String,
    /// MJD at exposure start (manifest first, else the header).
    pub mjd: Option<f64>,
}

impl Exposure {
    /// Mid-exposure time, µs since 1970-01-01 UTC.
    pub fn obs_mid_us(&self) -> Option<i64> {
        self.mjd.map(|mjd| {
            ((mjd + self.exptime_s / 2.0 / 86400.0 - MJD_UNIX_EPOCH) * 86400e6).round() as i64
        })
    }
}

/// Which pixels no measurement may use, and the variance image when one was given.
pub struct BadPixels {
    /// `true` = bad (non-finite, masked, zero weight, non-positive variance).
    pub map: Array2<bool>,
    /// How the mask was read (`none` without a mask).
    pub mask_kind: String,
    /// The variance image (DN²), if the manifest gave one.
    pub variance: Option<Array2<f64>>,
    /// Number of bad pixels.
    pub n_bad: usize,
    /// Of those, pixels whose value is not finite (NaN, ±∞: PS1's off-chip edges).
    pub n_nonfinite: usize,
    /// Of those, finite pixels the mask, a zero weight or a non-positive variance excludes.
    pub n_masked: usize,
    /// Of those, pixels of a constant no-data fill (found in the pixels, not the mask).
    pub n_fill: usize,
    /// The fill values found.
    pub fill_values: Vec<f64>,
    /// Of those, saturated pixels and their bleed (found from the saturation level).
    pub n_saturated: usize,
    /// The saturation level used, DN, when one is known.
    pub saturate_dn: Option<f64>,
    /// Of those, cosmic rays and hot pixels found after the background (sharper than a PSF).
    pub n_cosmic: usize,
}

impl BadPixels {
    /// Stage *cosmic rays*: marks the detections sharper than any PSF, and the streaks they
    /// seed, as bad (`kernels::defects::cosmic_rays`), on the background-subtracted image.
    pub fn add_cosmic_rays(&mut self, sky: &super::Sky, cfg: &crate::core::Config) {
        let (cr, _) = cosmic_rays(
            sky.sub.view(),
            self.map.view(),
            sky.rms,
            cfg.detection.min_star_fwhm_px,
        );
        let n = merge_marked(self.map.view_mut(), cr.view());
        self.n_cosmic = n;
        self.n_bad += n;
    }

    /// Rejects an image without a single usable pixel.
    pub fn require_valid(&self, path: &Path) -> Result<(), Rejection> {
        if self.n_bad == self.map.len() {
            return Err(Rejection::at(
                Status::NoValidPixels,
                path,
                "every pixel is masked or not finite",
            ));
        }
        Ok(())
    }
}

/// The status of a FITS error on the image itself.
fn fits_status(e: &FitsError) -> Status {
    match e {
        FitsError::Missing { .. } => Status::FileMissing,
        FitsError::Unreadable { .. } => Status::FitsUnreadable,
        FitsError::BadHdu { .. } => Status::BadHdu,
        FitsError::BadShape { .. } => Status::BadShape,
        FitsError::Header { .. } => Status::BadHeader,
    }
}

/// The problem of a FITS error on a companion file.
fn companion_problem(e: &FitsError) -> CompanionProblem {
    match e {
        FitsError::Missing { .. } => CompanionProblem::FileMissing,
        FitsError::Unreadable { .. } => CompanionProblem::FitsUnreadable,
        FitsError::BadHdu { .. } => CompanionProblem::BadHdu,
        FitsError::BadShape { .. } => CompanionProblem::BadShape,
        FitsError::Header { .. } => CompanionProblem::BadHeader,
    }
}

fn wcs_status(e: &WcsError) -> Status {
    match e {
        WcsError::Missing(_) => Status::NoWcs,
        WcsError::Invalid { .. } => Status::BadWcs,
        WcsError::Unsupported(_) => Status::UnsupportedWcs,
        WcsError::Singular(_) => Status::SingularWcs,
    }
}

/// Stage *load*: resolves the path and reads the image HDU and its header.
pub fn load(m: &ManifestRow, ctx: &Context) -> Result<Loaded, Rejection> {
    let file = ctx
        .manifest
        .resolve(&m.image_path, ctx.allow_outside_paths)
        .map_err(|e| Rejection::new(Status::PathOutsideManifest, format!("image_path {e}")))?;
    let img = ctx
        .manifest
        .read_fits(&file, &m.hdu, ctx.config.detection.max_pixels)
        .map_err(|e| Rejection::new(fits_status(&e), e.to_string()))?;
    let meta = ImageMeta::from_header(&img.header);
    Ok(Loaded {
        path: file.name(),
        img,
        meta,
    })
}

/// Stage *exposure*: the exposure time (manifest over header) and start time.
pub fn exposure(m: &ManifestRow, l: &Loaded) -> Result<Exposure, Rejection> {
    let (exptime_s, source) = match (m.exptime_s, l.meta.exptime_s) {
        (Some(t), _) => (t, "manifest".to_string()),
        (None, Some((t, key))) => (t, key.to_string()),
        (None, None) => {
            let hdu = l.img.hdu_index;
            return Err(match &l.meta.exptime_invalid {
                Some((key, raw)) => Rejection::at(
                    Status::BadExptime,
                    &l.path,
                    format!(
                        "{key} = `{raw}` in HDU {hdu} is not a positive exposure time (give exptime_s in the manifest to override)"
                    ),
                ),
                None => Rejection::at(
                    Status::NoExptime,
                    &l.path,
                    format!(
                        "no positive EXPTIME/EXPOSURE in HDU {hdu} and no exptime_s in the manifest"
                    ),
                ),
            });
        }
    };
    Ok(Exposure {
        exptime_s,
        source,
        mjd: m.mjd.or(l.meta.mjd_start),
    })
}

/// Stage *wcs*: the celestial WCS of the header.
pub fn wcs(l: &Loaded) -> Result<Wcs, Rejection> {
    Wcs::from_header(&l.img.header).map_err(|e| Rejection::at(wcs_status(&e), &l.path, &e))
}

/// Reads a companion image (mask, variance, weight) of the image's shape.
fn companion(
    kind: Companion,
    p: &str,
    ctx: &Context,
    shape: (usize, usize),
) -> Result<FitsImage, Rejection> {
    let name = kind.name();
    let file = ctx
        .manifest
        .resolve(p, ctx.allow_outside_paths)
        .map_err(|e| Rejection::new(Status::PathOutsideManifest, format!("{name}_path {e}")))?;
    let max_pixels = ctx.config.detection.max_pixels;
    let img = ctx
        .manifest
        .read_fits(&file, &HduSelector::Auto, max_pixels)
        .map_err(|e| {
            Rejection::new(
                Status::Companion(kind, companion_problem(&e)),
                format!("{name}: {e}"),
            )
        })?;
    if img.data.dim() != shape {
        let ((ny, nx), (my, mx)) = (img.data.dim(), shape);
        return Err(Rejection::new(
            Status::Companion(kind, CompanionProblem::ShapeMismatch),
            format!(
                "{name} {}: {nx}×{ny} pixels, image has {mx}×{my}",
                file.name().display()
            ),
        ));
    }
    Ok(img)
}

/// Stage *bad pixels*: non-finite pixels, the mask, zero weight, non-positive variance,
/// saturation with its bleed and constant no-data fill (`kernels::defects`).
pub fn bad_pixels(m: &ManifestRow, ctx: &Context, l: &Loaded) -> Result<BadPixels, Rejection> {
    let cfg = ctx.config;
    let shape = l.img.data.dim();
    let mut map = l.img.data.mapv(|v| !v.is_finite());
    let n_nonfinite = count_marked(map.view());
    let mut label = "none".to_string();
    if let Some(p) = &m.mask_path {
        let mk = companion(Companion::Mask, p, ctx, shape)?;
        let kind = mask_kind(&mk.header, &l.img.header, &cfg.mask);
        apply_mask(&mut map, &mk.data, &kind, &cfg.mask);
        label = kind.label();
    }
    let mut variance = None;
    if let Some(p) = &m.variance_path {
        let v = companion(Companion::Variance, p, ctx, shape)?.data;
        apply_variance(&mut map, &v);
        variance = Some(v);
    }
    if let Some(p) = &m.weight_path {
        apply_weight(&mut map, &companion(Companion::Weight, p, ctx, shape)?.data);
    }
    let n_masked = count_marked(map.view()) - n_nonfinite;
    let (n_saturated, saturate_dn) = add_saturation(&mut map, l, cfg);
    let (fill, n_fill, fill_values) = constant_fill(l.img.data.view(), map.view(), &cfg.defects);
    merge_marked(map.view_mut(), fill.view());
    let n_bad = count_marked(map.view());
    Ok(BadPixels {
        map,
        mask_kind: label,
        variance,
        n_bad,
        n_nonfinite,
        n_masked,
        n_fill,
        fill_values,
        n_saturated,
        saturate_dn,
        n_cosmic: 0,
    })
}

/// Marks saturated pixels and their bleed (the header's level, else the survey's full well
/// over its gain); returns how many were not bad already, and the level.
fn add_saturation(
    map: &mut Array2<bool>,
    l: &Loaded,
    cfg: &crate::core::Config,
) -> (usize, Option<f64>) {
    let s = &cfg.survey;
    let level = l.meta.saturate_dn.or_else(|| {
        s.full_well_e
            .map(|w| w / l.meta.gain.unwrap_or(s.gain_e_per_dn))
    });
    let Some(level) = level.filter(|v| v.is_finite() && *v > 0.0) else {
        return (0, None);
    };
    let (sat, _) = saturated(l.img.data.view(), level, &cfg.defects);
    (merge_marked(map.view_mut(), sat.view()), Some(level))
}
