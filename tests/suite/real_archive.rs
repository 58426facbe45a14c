//! The measurement on every real image we have, and on real images edited the way archives
//! damage them (issue: real archival images): no-data fill at an edge (float, and unsigned
//! 16-bit under BZERO), cosmic rays near the target and among the stars, a saturated star
//! with a bleed column beside the target. Each is measured within its noise as without, or
//! rejected by name.

use std::path::{Path, PathBuf};

use binast::core::Config;
use binast::fits::write::{KeyValue, PixelType, write_image};
use binast::fits::{HduSelector, Wcs, read_image};
use binast::pipeline::{Manifest, RunInputs, RunOptions, run};
use datafusion::arrow::array::RecordBatch;
use ndarray::Array2;

use crate::pipeline::{floats, ints, read_table, scratch, strings};

fn test_data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

const N2: &str = "decam/c4d_170316_062107_ooi_z_ls9.N2.fits.gz";
const N2_MASK: &str = "decam/c4d_170316_062107_ood_z_ls9.N2.fits.gz";
const N2_WEIGHT: &str = "decam/c4d_170316_062107_oow_z_ls9.N2.fits.gz";

/// One manifest row: image, target position, rates, optional mask, weight and variance.
struct Row {
    image: PathBuf,
    radec: (f64, f64),
    rates: (f64, f64),
    mask: Option<PathBuf>,
    weight: Option<PathBuf>,
    variance: Option<PathBuf>,
}

impl Row {
    /// An image alone, its target at `radec` moving 30″/h east and 10″/h north.
    fn plain(image: PathBuf, radec: (f64, f64)) -> Row {
        Row {
            image,
            radec,
            rates: (30.0, 10.0),
            mask: None,
            weight: None,
            variance: None,
        }
    }
}

/// Measures `rows` (absolute paths) with `cfg`; returns the `images` and `stars` tables.
fn measure(name: &str, rows: &[Row], cfg: &Config) -> [Vec<RecordBatch>; 3] {
    let dir = scratch(name);
    let mut text = String::from(
        "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,mask_path,weight_path,variance_path\n",
    );
    let p = |o: &Option<PathBuf>| {
        o.as_ref()
            .map_or(String::new(), |p| p.display().to_string())
    };
    for (i, r) in rows.iter().enumerate() {
        text += &format!(
            "{},T{i},{},{},{},{},{},{},{}\n",
            r.image.display(),
            r.radec.0,
            r.radec.1,
            r.rates.0,
            r.rates.1,
            p(&r.mask),
            p(&r.weight),
            p(&r.variance)
        );
    }
    std::fs::write(dir.join("m.csv"), text).unwrap();
    let m = Manifest::read(&dir.join("m.csv")).unwrap();
    let opts = RunOptions::new(dir.join("out")).allow_outside_paths(true);
    run(&m, cfg, &RunInputs::default(), &opts, &|_| {}).unwrap();
    ["images", "stars", "major_axis"].map(|t| read_table(&dir.join("out").join(t)))
}

/// The sky position of pixel (x, y) of a file's image.
fn radec_of(path: &Path, x: f64, y: f64) -> (f64, f64) {
    let img = read_image(path, &HduSelector::Auto, 1 << 24).unwrap();
    Wcs::from_header(&img.header).unwrap().pixel_to_world(x, y)
}

/// What one image must come to: the allowed statuses and the seeing it must match.
struct Expect {
    statuses: &'static [&'static str],
    /// Reference FWHM, px (header or independent), when there is one.
    fwhm: Option<f64>,
}

/// Seeing of the shared images without a FWHM keyword, from `tests/data/real_seeing.json`
/// (`make_real_seeing.py`: sep extraction, Gaussian fits to the stars' cores).
/// Only references resting on at least five stars are used (the stacks' cutouts hold two or
/// three, galaxies among them).
fn independent_fwhm(rel: &str) -> Option<f64> {
    let v: serde_json::Value =
        serde_json::from_str(include_str!("../data/real_seeing.json")).unwrap();
    let im = &v["images"][rel];
    im["fwhm_px"]
        .as_f64()
        .filter(|_| im["n_stars"].as_u64() >= Some(5))
}

/// Every real image of `tests/data` and `../shared/data/real`: each measured or rejected by
/// a named reason that is right for it; the seeing within 10 % of the header's FWHM or of an
/// independent measurement where it rests on qualifying stars (within 20 % where no star
/// qualified and the brightest detections set it; such images are never accepted; a nominal
/// seeing, where nothing had a width, is not compared); no
/// selected star narrower than `min_star_fwhm_px` or than half the seeing; the asteroid
/// 2013 RR163 found where its ephemeris puts it.
#[test]
fn every_real_image_is_measured_or_rejected_by_name() {
    let Some(real) = crate::util::shared_real_data("decam_ccd_legacypipe") else {
        println!("shared real data not present; skipped (CI fails instead)");
        return;
    };
    let real = real.parent().unwrap().to_path_buf();
    let mut cases: Vec<(String, Row, Expect)> = Vec::new();
    let mut add = |name: String, row: Row, e: Expect| cases.push((name, row, e));
    // DECam CCDs with data-quality masks and weights: blank sky as the target.
    for (img, dq, wt, fwhm, at) in [
        (
            test_data(N2),
            test_data(N2_MASK),
            test_data(N2_WEIGHT),
            3.691,
            (122.0, 125.0),
        ),
        (
            real.join("decam_ccd_legacypipe/c4d_170916_045042_ooi_r_ls9.N15.fits"),
            real.join("decam_ccd_legacypipe/c4d_170916_045042_ood_r_ls9.N15.fits"),
            real.join("decam_ccd_legacypipe/c4d_170916_045042_oow_r_ls9.N15.fits"),
            4.479,
            (20.0, 20.0),
        ),
    ] {
        let radec = radec_of(&img, at.0, at.1);
        add(
            img.file_name().unwrap().to_string_lossy().into(),
            Row {
                mask: Some(dq),
                weight: Some(wt),
                ..Row::plain(img, radec)
            },
            Expect {
                statuses: &["target_not_detected", "too_few_stars"],
                fwhm: Some(fwhm),
            },
        );
    }
    // PS1, DES and SDSS stacks around SN 2006bh: blank sky in a corner as the target.
    for f in ["PS1_g", "PS1_r", "PS1_i", "PS1_z", "DES_r", "SDSS_r"] {
        let rel = format!("ps1_stack_hostphot_SN2006bh/{f}.fits");
        let img = real.join(&rel);
        let radec = radec_of(&img, 25.0, 25.0);
        add(
            f.into(),
            Row::plain(img, radec),
            Expect {
                statuses: &["target_not_detected", "too_few_stars", "background_failed"],
                fwhm: independent_fwhm(&rel),
            },
        );
    }
    // PS1 GPC1 warp cutouts (49 × 49 px, NaN warp edges) with their variance images.
    let warps = real.join("ps1_warp_cutout_H1413_tractor");
    let mut sci: Vec<PathBuf> = std::fs::read_dir(&warps)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with("_sci.fits"))
        .collect();
    sci.sort();
    assert_eq!(sci.len(), 3);
    for img in sci {
        let radec = radec_of(&img, 24.0, 24.0);
        let variance = PathBuf::from(img.to_string_lossy().replace("_sci", "_var"));
        add(
            img.file_name().unwrap().to_string_lossy().into(),
            Row {
                variance: Some(variance),
                ..Row::plain(img, radec)
            },
            Expect {
                statuses: &[
                    "target_at_edge",
                    "too_few_stars",
                    "target_not_detected",
                    "target_masked",
                ],
                fwhm: None,
            },
        );
    }
    // SEP's ESO/EMMI frame has no celestial WCS; the CFHT MegaPrime cutout is nearly empty.
    add(
        "sep_eso_emmi".into(),
        Row::plain(real.join("sep_eso_emmi_image/image.fits"), (10.0, 10.0)),
        Expect {
            statuses: &["no_wcs"],
            fwhm: None,
        },
    );
    // The Spitzer GLIMPSE mosaic is in Galactic plate carrée (GLON-CAR), which binast does
    // not read: a named rejection, not a guess (its stars are used by `star_nulls`).
    add(
        "spitzer_glimpse".into(),
        Row::plain(test_data("spitzer/glimpse_i2_l18.fits.gz"), (275.9, -13.25)),
        Expect {
            statuses: &["unsupported_wcs"],
            fwhm: None,
        },
    );
    let cfht = real.join("astroquery_images/cfht_megaprime_SA110_g_cutout.fits");
    let radec = radec_of(&cfht, 50.0, 50.0);
    add(
        "cfht_sa110".into(),
        Row::plain(cfht, radec),
        Expect {
            statuses: &["target_not_detected"],
            fwhm: None,
        },
    );
    // DECam stamps of 2013 RR163 (g ≈ 23) at their ephemeris positions and rates.
    let rr = real.join("decam_asteroid_2013RR163_b612");
    let eph = std::fs::read_to_string(rr.join("2013_RR163.csv")).unwrap();
    let mut stamps: Vec<PathBuf> = std::fs::read_dir(&rr)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "fits"))
        .collect();
    stamps.sort();
    assert_eq!(stamps.len(), 3);
    for img in stamps {
        let name = img.file_name().unwrap().to_string_lossy().into_owned();
        let expid = name
            .split("expid_")
            .nth(1)
            .unwrap()
            .split("_h20")
            .next()
            .unwrap();
        let line = eph
            .lines()
            .find(|l| l.contains(expid))
            .expect("ephemeris row");
        let c: Vec<&str> = line.split(',').collect();
        // pred_ra_deg, pred_dec_deg, pred_vra_degpday, pred_vdec_degpday (columns 12–15).
        let num = |i: usize| c[i].parse::<f64>().unwrap();
        let header_fwhm = read_image(&img, &HduSelector::Auto, 1 << 20)
            .unwrap()
            .header
            .real("FWHM");
        assert!(header_fwhm.is_some(), "{name}: DECam stamps carry FWHM");
        add(
            name,
            Row {
                rates: (num(14) * 150.0, num(15) * 150.0),
                ..Row::plain(img, (num(12), num(13)))
            },
            Expect {
                statuses: &["too_few_stars"],
                fwhm: header_fwhm,
            },
        );
    }

    let names: Vec<String> = cases.iter().map(|c| c.0.clone()).collect();
    let (rows, expect): (Vec<Row>, Vec<Expect>) = cases.into_iter().map(|c| (c.1, c.2)).unzip();
    let cfg = Config::default();
    let [images, stars, _] = measure("real-archive", &rows, &cfg);
    let status = strings(&images, "status");
    let reason = strings(&images, "reason");
    let fwhm = floats(&images, "fwhm_px");
    let source = strings(&images, "fwhm_source");
    let snr = floats(&images, "target_snr");
    let offset = floats(&images, "target_offset_px");
    assert_eq!(status.len(), rows.len());
    for (i, e) in expect.iter().enumerate() {
        println!(
            "{:<48} {:<20} FWHM {:>5.2} ({:<7}) ref {:>5}  S/N {:>6.1}  {}",
            names[i],
            status[i],
            fwhm[i].unwrap_or(f64::NAN),
            source[i],
            e.fwhm.map_or("-".into(), |f| format!("{f:.2}")),
            snr[i].unwrap_or(f64::NAN),
            reason[i]
        );
        assert!(
            e.statuses.contains(&status[i].as_str()),
            "{}: {} ({})",
            names[i],
            status[i],
            reason[i]
        );
        assert!(
            reason[i].contains(".fit"),
            "{}: the reason names the file: {}",
            names[i],
            reason[i]
        );
        // A nominal seeing (no detection had a width) is the survey's, not a measurement.
        if let (Some(want), Some(got), false) = (e.fwhm, fwhm[i], source[i] == "nominal") {
            let tol = if source[i] == "stars" { 0.10 } else { 0.20 };
            assert!(
                (got / want - 1.0).abs() < tol,
                "{}: seeing {got:.2} px from {} vs {want:.2}",
                names[i],
                source[i]
            );
        }
    }
    for i in (0..rows.len()).filter(|&i| names[i].contains("expid_")) {
        assert!(
            snr[i].unwrap() >= 5.0 && offset[i].unwrap() <= 1.5,
            "{}: S/N {:?} at {:?} px",
            names[i],
            snr[i],
            offset[i]
        );
    }
    // Each bad pixel is counted under one kind: not finite, masked, saturated, fill, cosmic.
    let kinds = [
        "n_nonfinite_px",
        "n_masked_px",
        "n_saturated_px",
        "n_fill_px",
        "n_cosmic_px",
    ]
    .map(|c| ints(&images, c));
    let n_bad = ints(&images, "n_bad_px");
    for i in (0..rows.len()).filter(|&i| n_bad[i].is_some()) {
        let parts: Vec<i64> = kinds.iter().map(|k| k[i].unwrap_or(0)).collect();
        assert_eq!(
            parts.iter().sum::<i64>(),
            n_bad[i].unwrap(),
            "{}: {parts:?}",
            names[i]
        );
        if names[i].contains("55377.34051_z_sci") {
            assert!(parts[0] > 0, "{}: this warp has a NaN edge", names[i]);
        }
        if names[i].contains("ooi_z_ls9.N2") {
            assert!(parts[1] > 0, "{}: N2's mask flags pixels", names[i]);
        }
        println!("{:<48} bad pixels by kind {parts:?}", names[i]);
    }
    // No selected star is sharper than a PSF can be.
    let star_fwhm = floats(&stars, "fwhm_px");
    assert!(
        star_fwhm
            .iter()
            .flatten()
            .all(|&f| f >= cfg.detection.min_star_fwhm_px),
        "{star_fwhm:?}"
    );
}

/// The DECam CCD N2 with a bright star injected at a blank place as the target, written as
/// a plain float image, and edited: a constant fill over the left 20 % (0.0 in float, and raw
/// 0 under BZERO = 32768 in unsigned 16 bits, CFHT's case), cosmic rays near the target and
/// among the stars, a saturated star with a bleed column 14 px from the target, a bump of sky
/// on the target that the mesh cannot follow. Each is measured within its noise as the
/// unedited image, with the defect counted, or rejected by its name.
#[test]
fn archive_defects_are_measured_as_without_or_rejected_by_name() {
    let base = read_image(&test_data(N2), &HduSelector::Auto, 1 << 20).unwrap();
    let (ny, nx) = base.data.dim();
    let target = (122.0, 125.0);
    let fwhm = 3.69f64;
    let s2 = (fwhm / (8.0f64 * std::f64::consts::LN_2).sqrt()).powi(2);
    let mut img = base.data.clone();
    for ((i, j), v) in img.indexed_iter_mut() {
        let r2 = (j as f64 - target.0).powi(2) + (i as f64 - target.1).powi(2);
        *v += 60000.0 / (2.0 * std::f64::consts::PI * s2) * (-0.5 * r2 / s2).exp();
    }
    let keys: Vec<(String, KeyValue)> = base
        .header
        .iter()
        .filter(|(k, _)| {
            ![
                "BITPIX", "NAXIS", "NAXIS1", "NAXIS2", "NAXIS3", "BSCALE", "BZERO", "BLANK",
                "EXTNAME",
            ]
            .contains(k)
        })
        .map(|(k, v)| {
            let val = v
                .parse::<f64>()
                .map_or(KeyValue::Text(v.to_string()), KeyValue::Real);
            (k.to_string(), val)
        })
        .collect();
    let dir = scratch("archive-defects");
    let write = |name: &str, data: &Array2<f64>, pixel: PixelType| -> PathBuf {
        let path = dir.join(name);
        let k: Vec<(&str, KeyValue)> = keys.iter().map(|(a, b)| (a.as_str(), b.clone())).collect();
        write_image(&path, data, pixel, &k).unwrap();
        path
    };
    let fill_cols = nx / 5;
    let with_fill = |v: f64| {
        let mut d = img.clone();
        d.slice_mut(ndarray::s![.., ..fill_cols]).fill(v);
        d
    };
    let mut rays = img.clone();
    // (row, column): two just outside the 11 × 11 target aperture, the rest anywhere.
    let hits = [
        (133, 121),
        (124, 131),
        (40, 60),
        (200, 30),
        (90, 200),
        (230, 180),
        (15, 100),
    ];
    for (k, &(y, x)) in hits.iter().enumerate() {
        rays[[y, x]] += 8000.0 + 1000.0 * k as f64;
        if k % 2 == 0 {
            rays[[y, x + 1]] += 5000.0;
        }
    }
    // And one 4 px beside each of the image's bright stars.
    let sky_level = {
        let mut v: Vec<f64> = img.iter().copied().filter(|v| v.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let sub = img.mapv(|v| v - sky_level);
    let none = Array2::from_elem(img.dim(), false);
    let bright = binast::kernels::detect::local_maxima(sub.view(), none.view(), 1000.0, 8);
    assert!(bright.len() >= 4, "N2 has bright stars: {}", bright.len());
    // A star with a cosmic ray in its cutout is not used (its profile and moments would carry
    // it): with one beside every bright star, N2's few stars are all lost, by name.
    let mut rays_on_stars = rays.clone();
    for p in bright
        .iter()
        .filter(|p| (p.x as f64 - target.0).hypot(p.y as f64 - target.1) > 10.0)
    {
        rays_on_stars[[p.y, p.x + 4]] += 6000.0;
    }
    let sat_level = base.header.real("SATURATE").unwrap();
    let mut saturated = img.clone();
    let star = (target.0 + 14.0, target.1);
    for ((i, j), v) in saturated.indexed_iter_mut() {
        let r = (j as f64 - star.0).hypot(i as f64 - star.1);
        if r <= 2.5 || ((j as f64 - star.0).abs() < 0.5 && (i as f64 - star.1).abs() < 40.0) {
            *v = sat_level + 500.0;
        }
    }
    // A smooth bump of sky (≈ 17σ, σ = 12 px) on the target that the 64-px mesh cannot
    // follow: the target's surroundings disagree with the background, which must say so.
    let mut bump = img.clone();
    for ((i, j), v) in bump.indexed_iter_mut() {
        let r2 = (j as f64 - target.0).powi(2) + (i as f64 - target.1).powi(2);
        *v += 500.0 * (-0.5 * r2 / 144.0).exp();
    }
    let variants: Vec<(&str, PathBuf)> = vec![
        ("clean", write("clean.fits", &img, PixelType::Float32)),
        (
            "fill_float_0",
            write("fill0.fits", &with_fill(0.0), PixelType::Float32),
        ),
        (
            "fill_u16_bzero",
            write("fill16.fits", &with_fill(32768.0), PixelType::UInt16),
        ),
        ("cosmic_rays", write("rays.fits", &rays, PixelType::Float32)),
        (
            "cosmic_rays_on_stars",
            write("rays_stars.fits", &rays_on_stars, PixelType::Float32),
        ),
        (
            "saturated_bleed",
            write("sat.fits", &saturated, PixelType::Float32),
        ),
        ("sky_bump", write("bump.fits", &bump, PixelType::Float32)),
    ];
    let radec = Wcs::from_header(&base.header)
        .unwrap()
        .pixel_to_world(target.0, target.1);
    let rows: Vec<Row> = variants
        .iter()
        .map(|(_, p)| Row {
            mask: Some(test_data(N2_MASK)),
            weight: Some(test_data(N2_WEIGHT)),
            ..Row::plain(p.clone(), radec)
        })
        .collect();
    let mut cfg = Config::default();
    cfg.viability.min_field_stars = 3;
    let [images, _, major] = measure("archive-defects-run", &rows, &cfg);
    // The target's windowed moments (technique i) by image, for the accepted ones.
    let ids = strings(&major, "image_id");
    let moment = |i: usize, col: &str| {
        let name = variants[i]
            .1
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let k = ids
            .iter()
            .position(|id| id.ends_with(&name))
            .expect("a major_axis row");
        floats(&major, col)[k].unwrap()
    };
    let status = strings(&images, "status");
    let reason = strings(&images, "reason");
    let fwhm = floats(&images, "fwhm_px");
    let n_fill = ints(&images, "n_fill_px");
    let n_sat = ints(&images, "n_saturated_px");
    let peak = floats(&images, "peak_dn");
    let sky = floats(&images, "local_sky_dn");
    for (i, (name, _)) in variants.iter().enumerate() {
        println!(
            "{name:<16} {:<20} FWHM {:.3}  fill {:?}  saturated {:?}  peak {:.0}  local sky {:+.2}  {}",
            status[i],
            fwhm[i].unwrap_or(f64::NAN),
            n_fill[i],
            n_sat[i],
            peak[i].unwrap_or(f64::NAN),
            sky[i].unwrap_or(f64::NAN),
            reason[i]
        );
    }
    assert_eq!(
        status[0], "ok",
        "the clean image is accepted: {}",
        reason[0]
    );
    let (f0, p0) = (fwhm[0].unwrap(), peak[0].unwrap());
    for i in 1..variants.len() {
        let name = variants[i].0;
        if status[i] != "ok" {
            assert!(
                (status[i] == "target_masked" && name == "saturated_bleed")
                    || (status[i] == "too_few_stars" && name == "cosmic_rays_on_stars")
                    || (status[i] == "background_failed" && name == "sky_bump"),
                "{name}: {} ({})",
                status[i],
                reason[i]
            );
            continue;
        }
        assert!(
            (fwhm[i].unwrap() / f0 - 1.0).abs() < 0.03,
            "{name}: seeing {:?} vs {f0}",
            fwhm[i]
        );
        // Moments of the target within a small fraction of their noise (the fill, rays and
        // saturation lie outside the moments' window, or are masked in it).
        for (col, tol) in [("x", 0.02), ("y", 0.02), ("e", 0.003)] {
            let (a, b) = (moment(i, col), moment(0, col));
            assert!((a - b).abs() < tol, "{name}: {col} {a} vs {b}");
        }
        // The integer file rounds every pixel: ±0.5 DN on a peak of ~4 000 DN.
        assert!(
            (peak[i].unwrap() - p0).abs() < 0.01 * p0,
            "{name}: peak {:?} vs {p0}",
            peak[i]
        );
    }
    let want_fill = (fill_cols * ny) as i64;
    for i in [1, 2] {
        // The DECam mask already flags a few of those pixels.
        let got = n_fill[i].unwrap();
        assert!(
            got > want_fill * 95 / 100 && got <= want_fill,
            "{}: fill {got} of {want_fill}",
            variants[i].0
        );
    }
    assert_eq!(n_fill[0], Some(0));
    assert_eq!(
        status[4], "too_few_stars",
        "every star has a cosmic ray in its cutout"
    );
    assert_eq!(status[6], "background_failed", "{}", reason[6]);
    assert!(
        reason[6].contains("σ) from the mesh background"),
        "{}",
        reason[6]
    );
    let n_cr = ints(&images, "n_cosmic_px");
    assert!(
        n_cr[3].unwrap() >= 7 + 4 && n_cr[0] == Some(0),
        "cosmic rays {n_cr:?}"
    );
    assert!(
        n_sat[5].unwrap() >= 80 + 21,
        "the plateau, its bleed and a pixel around: {:?}",
        n_sat[5]
    );
}
