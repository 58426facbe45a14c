//! One image, start to finish (paper §3.2, §4, §5, §6), as named stages with typed results:
//!
//! ```text
//! load ─► exposure ─► wcs ─► bad pixels ─► target placement ─► motion ─► background
//!   ─► cosmic rays ─► field stars ─► target aperture ─► viability ─► contamination
//!   ─► technique (i) ─► technique (ii) ─► rows
//! ```
//!
//! Each stage is a function of the earlier stages' results that returns its own result or a
//! [`Rejection`] (a [`Status`] and a reason naming the file); [`rows`] is the one place that
//! turns results into table rows. A rejected image keeps the columns of every stage that
//! finished before the rejection (so selection effects can be studied on all images).
//! Nothing here panics on input.

mod binary;
pub mod clock;
mod exposure;
mod field_stars;
pub mod rows;
mod sky;
pub mod star_nulls;
mod target;
mod techniques;

use std::path::Path;

use super::manifest::{Manifest, ManifestRow, RowError};
use super::static_sources::StaticSources;
use crate::core::Config;
use crate::kernels::baseline::BaselineMap;
use crate::table::Status;
use crate::table::binary_fit::BinaryFitRow;
use crate::table::measurements::{CrossTrackRow, ImageRow, MajorAxisRow, StarRow};
use clock::{Stage, StageTimes};

pub use binary::{BinaryStage, PsfSummary};
pub use exposure::{BadPixels, Exposure, Loaded};
pub use field_stars::{FieldStar, FieldStars};
pub use rows::flag_names;
pub use sky::Sky;
pub use target::{Aperture, Motion, Placement};
pub use techniques::{BaselineCell, CrossTrack, MajorAxis, StarFit};

/// A named rejection: a stable status for SQL and a reason for people.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// The status written to `images.status`.
    pub status: Status,
    /// What happened, with the file or value.
    pub reason: String,
}

impl Rejection {
    fn new(status: Status, reason: impl Into<String>) -> Rejection {
        Rejection {
            status,
            reason: reason.into(),
        }
    }

    /// A rejection whose reason starts with the file it concerns.
    fn at(status: Status, path: &Path, reason: impl std::fmt::Display) -> Rejection {
        Rejection::new(status, format!("{}: {reason}", path.display()))
    }
}

/// What the measurement needs besides the row.
pub struct Context<'a> {
    /// Thresholds.
    pub config: &'a Config,
    /// The manifest (paths are resolved against its folder).
    pub manifest: &'a Manifest,
    /// Static-source catalogue, if given.
    pub catalog: Option<&'a StaticSources>,
    /// Baseline maps for technique (i) hits, if given.
    pub baselines: Option<&'a [BaselineMap]>,
    /// Permit absolute paths and `..` in the manifest.
    pub allow_outside_paths: bool,
}

/// The rows one image contributes to the four tables.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageResult {
    /// Its `images` row (always).
    pub image: ImageRow,
    /// Its field stars.
    pub stars: Vec<StarRow>,
    /// Technique (i), for accepted images.
    pub major_axis: Option<MajorAxisRow>,
    /// Technique (ii), for accepted images.
    pub crosstrack: Option<CrossTrackRow>,
    /// Technique (iii), for accepted images.
    pub binary_fit: Option<BinaryFitRow>,
    /// Where its measurement spent its time (never written to a table).
    pub times: StageTimes,
}

/// The `images` row of a manifest row that failed validation.
pub fn rejected_row(e: &RowError) -> ImageResult {
    ImageResult {
        image: rows::row_error_image(e),
        ..ImageResult::default()
    }
}

/// The `images` row of an image whose measurement panicked (a bug, reported, not fatal).
pub fn internal_error(m: &ManifestRow, message: &str) -> ImageResult {
    let mut image = rows::image_row(m);
    image.status = Status::InternalError;
    image.reason = Some(format!("binast bug while measuring this image: {message}"));
    ImageResult {
        image,
        ..ImageResult::default()
    }
}

/// Measures one valid manifest row; always returns its `images` row.
pub fn measure_image(m: &ManifestRow, ctx: &Context) -> ImageResult {
    let mut out = ImageResult {
        image: rows::image_row(m),
        ..ImageResult::default()
    };
    let mut times = StageTimes::of_one_image();
    let done = run_stages(m, ctx, &mut out, &mut times);
    out.times = times;
    if let Err(r) = done {
        out.image.status = r.status;
        // Every reason names the image, so a log line or a CSV export stands on its own.
        out.image.reason = Some(if r.reason.contains(&m.image_path) {
            r.reason
        } else {
            format!("{}: {}", m.image_path, r.reason)
        });
        out.major_axis = None;
        out.crosstrack = None;
        out.binary_fit = None;
    }
    out
}

/// An image read and placed: what every later stage starts from.
struct Prepared {
    loaded: Loaded,
    wcs: crate::fits::Wcs,
    bad: BadPixels,
    place: Placement,
    motion: Motion,
}

/// The stages from reading the image to the target's place and motion.
fn prepare(
    m: &ManifestRow,
    ctx: &Context,
    out: &mut ImageResult,
    lap: &mut clock::Lap,
) -> Result<Prepared, Rejection> {
    let loaded = exposure::load(m, ctx)?;
    rows::record_loaded(&mut out.image, m, &loaded);
    lap.next(Stage::Exposure);
    let exp = exposure::exposure(m, &loaded)?;
    rows::record_exposure(&mut out.image, &exp);
    let wcs = exposure::wcs(&loaded)?;
    rows::record_wcs(&mut out.image, &wcs);
    let bad = exposure::bad_pixels(m, ctx, &loaded)?;
    rows::record_bad_pixels(&mut out.image, &bad);
    bad.require_valid(&loaded.path)?;

    let place = target::place(m, &wcs, loaded.img.data.dim(), &loaded.path)?;
    rows::record_placement(&mut out.image, &place);
    let motion = target::motion(m, &wcs, exp.exptime_s)?;
    rows::record_motion(&mut out.image, &motion);
    Ok(Prepared {
        loaded,
        wcs,
        bad,
        place,
        motion,
    })
}

/// The stages in order; each result is recorded on the rows as soon as it exists, and the
/// time of each group of stages in `times`.
fn run_stages(
    m: &ManifestRow,
    ctx: &Context,
    out: &mut ImageResult,
    times: &mut StageTimes,
) -> Result<(), Rejection> {
    let cfg = ctx.config;
    let mut lap = times.lap(Stage::Load);
    let Prepared {
        loaded,
        wcs,
        mut bad,
        place,
        motion,
    } = prepare(m, ctx, out, &mut lap)?;
    lap.next(Stage::Sky);
    let bg = sky::estimate(&loaded, &bad, &cfg.detection)?;
    rows::record_background(&mut out.image, &bg);
    let sky = Sky::subtract(&loaded, bg)?;
    bad.add_cosmic_rays(&sky, cfg);
    rows::record_bad_pixels(&mut out.image, &bad);

    lap.next(Stage::FieldStars);
    let stars = field_stars::select(&sky, &bad, &loaded, &wcs, &place, cfg)?;
    rows::record_field_stars(&mut out.image, &stars, &cfg.star_filter);
    out.stars = rows::star_rows(m, &stars, &[]);

    lap.next(Stage::Target);
    let aperture = target::aperture(&loaded, &sky, &bad, &place, stars.fwhm, cfg)?;
    rows::record_aperture(&mut out.image, &aperture);
    target::check_viability(&aperture, &sky, &stars, cfg)?;
    if let Some(cat) = ctx.catalog {
        let hits = cat.contaminants(m.ra_deg, m.dec_deg, m.vmag, &cfg.contamination);
        rows::record_contaminants(&mut out.image, hits.len());
        target::check_contamination(&hits, m, cfg)?;
    }
    let screen = target::site_screen(ctx.catalog, m.vmag, &wcs, loaded.img.data.dim(), cfg);

    lap.next(Stage::MajorAxis);
    let ma = techniques::major_axis(&sky, &bad, &place, &motion, &aperture, &stars, ctx)?;
    out.major_axis = Some(rows::major_axis_row(m, &ma));
    // Technique (ii) centres on the windowed centroid when technique (i) found one.
    let (px, py) = if ma.moments.flags.usable() {
        (ma.moments.x, ma.moments.y)
    } else {
        (place.x, place.y)
    };
    lap.next(Stage::CrossTrack);
    let variance = sky.variance(&bad, &loaded, cfg);
    let (at, row) = ((px, py), m.row as u64);
    let ct = techniques::crosstrack(
        &sky,
        &variance,
        at,
        motion.angle_rad,
        &stars,
        &cfg.crosstrack,
        row,
    );
    out.stars = rows::star_rows(m, &stars, &ct.star_fits);
    out.crosstrack = Some(rows::crosstrack_row(
        m,
        &ct,
        motion.angle_rad,
        &cfg.crosstrack,
    ));
    lap.next(Stage::BinaryFit);
    let b = binary::binary_fit(
        &sky,
        &bad,
        &loaded,
        &stars,
        &screen,
        (px, py),
        &motion,
        m.row as u64,
        cfg,
    );
    out.binary_fit = Some(rows::binary_fit_row(m, &b, Some(&wcs), &motion));
    // The image's arrays are dropped after this, while the lap still runs.
    lap.next(Stage::Release);
    Ok(())
}
