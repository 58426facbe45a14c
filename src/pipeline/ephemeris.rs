//! Building a manifest from images and JPL Horizons ephemerides (`binast manifest`): each
//! image's mid-exposure time (MJD-OBS + EXPTIME/2) is looked up in every target's ephemeris;
//! the target whose interpolated position falls inside the image (nearest its centre when
//! several do) is the image's target.

use std::path::{Path, PathBuf};

use crate::fits::image::read_header_only;
use crate::fits::{HduSelector, ImageMeta, Wcs};
use crate::orbit::horizons::Ephemeris;

/// MJD → JD.
const MJD_TO_JD: f64 = 2_400_000.5;

/// One image to place: its path on disk and as the manifest will write it.
#[derive(Debug, Clone)]
pub struct ImageEntry {
    /// Path to open.
    pub path: PathBuf,
    /// Path relative to the manifest's folder.
    pub relative: String,
    /// Companion files (relative), if found.
    pub mask: Option<String>,
    /// Variance companion.
    pub variance: Option<String>,
    /// Weight companion.
    pub weight: Option<String>,
}

/// A manifest line produced for an image.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedImage {
    /// Cells in [`COLUMNS`] order.
    pub cells: Vec<String>,
}

/// Columns written by [`place_images`].
pub const COLUMNS: &[&str] = &[
    "image_path",
    "target_id",
    "ra_deg",
    "dec_deg",
    "dra_cosdec_arcsec_per_hr",
    "ddec_arcsec_per_hr",
    "vmag",
    "mjd",
    "exptime_s",
    "filter",
    "hdu",
    "mask_path",
    "variance_path",
    "weight_path",
];

/// Why an image got no manifest line.
#[derive(Debug, Clone, PartialEq)]
pub struct Unplaced {
    /// The image.
    pub path: PathBuf,
    /// Why.
    pub reason: String,
}

/// Places each image on one of the ephemerides (see the module docs).
pub fn place_images(
    images: &[ImageEntry],
    ephemerides: &[Ephemeris],
    hdu: &HduSelector,
) -> (Vec<PlacedImage>, Vec<Unplaced>) {
    let mut placed = Vec::new();
    let mut unplaced = Vec::new();
    for im in images {
        match place_one(im, ephemerides, hdu) {
            Ok(p) => placed.push(p),
            Err(reason) => unplaced.push(Unplaced {
                path: im.path.clone(),
                reason,
            }),
        }
    }
    (placed, unplaced)
}

fn place_one(
    im: &ImageEntry,
    ephs: &[Ephemeris],
    hdu: &HduSelector,
) -> Result<PlacedImage, String> {
    let (header, shape, index) = read_header_only(&im.path, hdu).map_err(|e| e.to_string())?;
    let meta = ImageMeta::from_header(&header);
    let mjd = meta.mjd_start.ok_or("no MJD-OBS in the header")?;
    let (exptime, _) = meta.exptime_s.ok_or("no positive EXPTIME in the header")?;
    let wcs = Wcs::from_header(&header).map_err(|e| e.to_string())?;
    if shape.len() < 2 {
        return Err(format!("HDU {index} is not a 2-D image"));
    }
    let (ny, nx) = (shape[shape.len() - 2] as f64, shape[shape.len() - 1] as f64);
    let jd = mjd + exptime / 2.0 / 86400.0 + MJD_TO_JD;
    let mut best: Option<(f64, &Ephemeris, crate::orbit::horizons::EphemerisRow)> = None;
    let mut covered = 0;
    for e in ephs {
        let Ok(r) = e.at(jd) else { continue };
        covered += 1;
        let Some((x, y)) = wcs.world_to_pixel(r.ra_deg, r.dec_deg) else {
            continue;
        };
        if x < -0.5 || y < -0.5 || x > nx - 0.5 || y > ny - 0.5 {
            continue;
        }
        let d = (x - nx / 2.0).hypot(y - ny / 2.0);
        if best.as_ref().is_none_or(|b| d < b.0) {
            best = Some((d, e, r));
        }
    }
    let (_, e, r) = best.ok_or_else(|| {
        if covered == 0 {
            format!("mid-exposure JD {jd:.5} is outside every ephemeris' time span")
        } else {
            format!(
                "no target of {covered} ephemeris(es) covering JD {jd:.5} falls inside the image"
            )
        }
    })?;
    let f = |v: f64| format!("{v}");
    let hdu_cell = match hdu {
        HduSelector::Auto if index == 0 => String::new(),
        _ => index.to_string(),
    };
    Ok(PlacedImage {
        cells: vec![
            im.relative.clone(),
            e.target.clone(),
            f(r.ra_deg),
            f(r.dec_deg),
            f(r.dra_cosdec_arcsec_per_hr),
            f(r.ddec_arcsec_per_hr),
            r.vmag.map(f).unwrap_or_default(),
            f(mjd),
            f(exptime),
            meta.filter.unwrap_or_default(),
            hdu_cell,
            im.mask.clone().unwrap_or_default(),
            im.variance.clone().unwrap_or_default(),
            im.weight.clone().unwrap_or_default(),
        ],
    })
}

/// `path` relative to `dir` when it lies below it, else as given (absolute).
pub fn relative_to(path: &Path, dir: &Path) -> String {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (p, d) = (abs(path), abs(dir));
    p.strip_prefix(&d)
        .map(|r| r.to_string_lossy().into_owned())
        .unwrap_or_else(|_| p.to_string_lossy().into_owned())
}

/// Writes manifest lines as CSV atomically.
pub fn write_manifest_csv(
    path: &Path,
    lines: &[PlacedImage],
) -> Result<(), crate::table::TableError> {
    let io = |e: std::io::Error| crate::table::TableError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(COLUMNS).map_err(|e| io(e.into()))?;
    for l in lines {
        w.write_record(&l.cells).map_err(|e| io(e.into()))?;
    }
    let bytes = w.into_inner().map_err(|e| io(e.into_error()))?;
    crate::table::write_file_atomic(path, &bytes)
}
