//! The FITS layer and the pipeline on real images: a PS1 stack cutout (headers with HIERARCH
//! keywords, old-style PC00i00j WCS), a DECam CCD with weight and data-quality mask (TPV WCS,
//! a masked cosmic ray), and — where `../shared/data` is present — PS1 GPC1 warp cutouts with
//! variance images, MSKNAMnn mask-bit names and NaN warp edges (GPL data, not copied).

use std::path::{Path, PathBuf};

use binast::core::Config;
use binast::fits::mask::{MaskKind, apply_mask, mask_kind, named_bits};
use binast::fits::{HduSelector, ImageMeta, Wcs, read_image};
use binast::kernels::detect::{isolated, local_maxima};
use binast::kernels::moments::weighted_moments;
use binast::pipeline::{Manifest, RunInputs, RunOptions, run};
use ndarray::Array2;

use crate::pipeline::{floats, read_table, scratch, strings};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

const DECAM: &str = "decam/c4d_170316_062107_ooi_z_ls9.N2.fits.gz";
const DECAM_MASK: &str = "decam/c4d_170316_062107_ood_z_ls9.N2.fits.gz";
const DECAM_WEIGHT: &str = "decam/c4d_170316_062107_oow_z_ls9.N2.fits.gz";

#[test]
fn ps1_stack_headers_and_wcs_read_right() {
    let img = read_image(&data("ps1/PS1_r.fits.gz"), &HduSelector::Auto, 1 << 20).unwrap();
    assert_eq!(img.data.dim(), (240, 240));
    assert_eq!(img.hdu_index, 0);
    let meta = ImageMeta::from_header(&img.header);
    assert_eq!(meta.exptime_s, Some((720.0, "EXPTIME")));
    assert_eq!(meta.mjd_start, Some(56028.9480366837));
    // HIERARCH FPA.FILTERID = 'r.00000', HIERARCH CELL.GAIN, HIERARCH FPA.ZP.
    assert_eq!(meta.filter.as_deref(), Some("r"));
    assert_eq!(meta.gain, Some(1.101578));
    assert_eq!(meta.zero_point, Some(25.0));
    let wcs = Wcs::from_header(&img.header).unwrap();
    assert_eq!(wcs.form, "PC00i00j+CDELT");
    assert!(wcs.ignored.is_none());
    assert!((wcs.pixel_scale_arcsec() - 0.25).abs() < 1e-6);
    // CRPIX is far outside the cutout (−571, 25134): the reference pixel maps to CRVAL …
    let (ra, dec) = wcs.pixel_to_world(-572.0, 25133.0);
    assert!(
        (ra - 28.0).abs() < 1e-9 && (dec - 2.0).abs() < 1e-9,
        "{ra} {dec}"
    );
    // … and PC001001 = −1: RA grows to −x (east left), Dec to +y.
    let (r0, d0) = wcs.pixel_to_world(120.0, 120.0);
    let (r1, d1) = wcs.pixel_to_world(121.0, 121.0);
    assert!(r1 < r0 && d1 > d0);
    let [east, north] = wcs.jacobian(r0, d0).unwrap();
    assert!(
        (east[0] + 4.0).abs() < 1e-2 && east[1].abs() < 1e-2,
        "{east:?}"
    );
    assert!((north[1] - 4.0).abs() < 1e-2, "{north:?}");
}

#[test]
fn decam_mask_and_weight_are_honoured() {
    let img = read_image(&data(DECAM), &HduSelector::Auto, 1 << 20).unwrap();
    assert_eq!(
        img.hdu_index, 1,
        "empty primary, image in the first extension"
    );
    assert_eq!(img.data.dim(), (251, 245));
    let by_name = read_image(&data(DECAM), &HduSelector::Name("N2".into()), 1 << 20).unwrap();
    assert_eq!(by_name.data, img.data);
    let dq = read_image(&data(DECAM_MASK), &HduSelector::Auto, 1 << 20).unwrap();
    let cfg = Config::default();
    let kind = mask_kind(&dq.header, &img.header, &cfg.mask);
    assert_eq!(kind, MaskKind::Codes);
    assert!(named_bits(&dq.header).is_empty());
    let cr: Vec<(usize, usize)> = dq
        .data
        .indexed_iter()
        .filter(|(_, v)| **v == 5.0)
        .map(|(p, _)| p)
        .collect();
    assert!(
        cr.len() >= 5,
        "the cosmic-ray streak is flagged 5 ({} px)",
        cr.len()
    );
    let mut bad = Array2::from_elem(img.data.dim(), false);
    apply_mask(&mut bad, &dq.data, &kind, &cfg.mask);
    assert!(cr.iter().all(|&p| bad[p]));

    // Paste the real cosmic ray (its excess over the local median) beside a clean star: masked,
    // the star's moments do not move; unmasked, they do.
    let sky = {
        let mut v: Vec<f64> = img.data.iter().copied().filter(|v| v.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let sub = img.data.mapv(|v| v - sky);
    let (cy, cx) = cr[cr.len() / 2];
    let _ = (cy, cx);
    // The brightest clean, isolated star of moderate peak, well away from the cosmic ray.
    let peaks = local_maxima(sub.view(), bad.view(), 500.0, 20);
    let iso = isolated(&peaks, 15.0, 0.02);
    let star = peaks
        .iter()
        .zip(&iso)
        .filter(|(p, i)| {
            **i && p.value < 3e3
                && (p.y as f64 - cy as f64).hypot(p.x as f64 - cx as f64) > 30.0
                && !bad
                    .slice(ndarray::s![p.y - 10..=p.y + 10, p.x - 10..=p.x + 10])
                    .iter()
                    .any(|&b| b)
        })
        .map(|(p, _)| *p)
        .max_by(|a, b| a.value.total_cmp(&b.value))
        .expect("a clean star");
    let (sy, sx) = (star.y, star.x);
    let fwhm = 3.69;
    let p = &cfg.moments;
    let clean =
        weighted_moments(sub.view(), Some(bad.view()), sx as f64, sy as f64, fwhm, p).unwrap();
    let (mut pasted, mut pbad) = (sub.clone(), bad.clone());
    // The streak's brightest pixel lands 5 px from the star; pixels within 3.5 px of the
    // star's centre are left out, so the cosmic ray lies on the wing, as most do.
    let &(by, bx) = cr
        .iter()
        .max_by(|a, b| sub[**a].total_cmp(&sub[**b]))
        .unwrap();
    for &(y, x) in &cr {
        let ty = y as isize - by as isize + sy as isize;
        let tx = x as isize - bx as isize + sx as isize + 5;
        if ty < 0 || tx < 0 || ty >= 251 || tx >= 245 {
            continue;
        }
        let (ty, tx) = (ty as usize, tx as usize);
        if (ty as f64 - sy as f64).hypot(tx as f64 - sx as f64) < 3.5 {
            continue;
        }
        pasted[[ty, tx]] += sub[[y, x]].max(0.0);
        pbad[[ty, tx]] = true;
    }
    let masked = weighted_moments(
        pasted.view(),
        Some(pbad.view()),
        sx as f64,
        sy as f64,
        fwhm,
        p,
    )
    .unwrap();
    let unmasked = weighted_moments(
        pasted.view(),
        Some(bad.view()),
        sx as f64,
        sy as f64,
        fwhm,
        p,
    )
    .unwrap();
    let de = |m: &binast::kernels::moments::Moments| (m.shape.e - clean.shape.e).abs();
    println!(
        "DECam N2 star at ({sx}, {sy}): e clean {:.4}, with the cosmic ray masked {:.4}, unmasked {:.4}",
        clean.shape.e, masked.shape.e, unmasked.shape.e
    );
    assert!(
        de(&masked) < 0.01 && (masked.x - clean.x).abs() < 0.05,
        "masked CR moved the moments"
    );
    assert!(
        de(&unmasked) > 3.0 * de(&masked),
        "the pasted cosmic ray should matter when unmasked"
    );

    let w = read_image(&data(DECAM_WEIGHT), &HduSelector::Auto, 1 << 20).unwrap();
    assert_eq!(w.data.dim(), img.data.dim());
}

#[test]
fn decam_ccd_through_the_pipeline_gives_the_header_fwhm() {
    let dir = scratch("decam");
    for f in [DECAM, DECAM_MASK, DECAM_WEIGHT] {
        std::fs::copy(data(f), dir.join(Path::new(f).file_name().unwrap())).unwrap();
    }
    let img = read_image(&data(DECAM), &HduSelector::Auto, 1 << 20).unwrap();
    let wcs = Wcs::from_header(&img.header).unwrap();
    assert!(wcs.ignored.as_deref().unwrap_or("").contains("TPV"));
    let (ra, dec) = wcs.pixel_to_world(122.0, 125.0);
    let name = |f: &str| {
        Path::new(f)
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned()
    };
    let text = format!(
        "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,mask_path,weight_path\n\
         {},X,{ra},{dec},30,10,{},{}\n",
        name(DECAM),
        name(DECAM_MASK),
        name(DECAM_WEIGHT)
    );
    std::fs::write(dir.join("m.csv"), text).unwrap();
    let m = Manifest::read(&dir.join("m.csv")).unwrap();
    // A 245×251 sub-image: fewer than the paper's 10 stars are expected, so ask for 4.
    let mut cfg = Config::default();
    cfg.viability.min_field_stars = 4;
    let opts = RunOptions::new(dir.join("out")).chunk_rows(16);
    run(&m, &cfg, &RunInputs::default(), &opts, &|_| {}).unwrap();
    let images = read_table(&dir.join("out/images"));
    let fwhm = floats(&images, "fwhm_px")[0].unwrap();
    let head = floats(&images, "header_fwhm_px")[0].unwrap();
    let status = strings(&images, "status");
    println!("DECam N2 through measure: FWHM {fwhm:.2} px (header {head:.2}), status {status:?}");
    assert!(
        (fwhm / head - 1.0).abs() < 0.10,
        "FWHM {fwhm} vs header {head}"
    );
    assert_eq!(strings(&images, "mask_kind"), ["codes"]);
    assert!(strings(&images, "wcs_note")[0].contains("TPV"));
    // (122, 125) is blank sky: the pipeline says so by name.
    assert_eq!(status, ["target_not_detected"]);
}

#[test]
fn ps1_warps_from_shared_data_when_present() {
    let Some(dir) = crate::util::shared_real_data("ps1_warp_cutout_H1413_tractor") else {
        println!("shared PS1 warps not present; skipped (CI fails instead)");
        return;
    };
    let rd = std::fs::read_dir(&dir).expect("shared PS1 warp folder");
    let mut sci: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with("_sci.fits"))
        .collect();
    sci.sort();
    let mut nan_counts = Vec::new();
    for p in &sci {
        let img = read_image(p, &HduSelector::Auto, 1 << 20).unwrap();
        assert_eq!(img.data.dim(), (49, 49));
        let meta = ImageMeta::from_header(&img.header);
        assert!(meta.exptime_s.is_some() && meta.mjd_start.is_some() && meta.zero_point.is_some());
        assert!(["r", "z"].contains(&meta.filter.as_deref().unwrap()));
        let bits = named_bits(&img.header);
        assert_eq!(bits.len(), 18);
        assert_eq!(
            mask_kind(&img.header, &img.header, &Config::default().mask),
            MaskKind::Bits { bits: 8575 }
        );
        let wcs = Wcs::from_header(&img.header).unwrap();
        assert_eq!(wcs.form, "PC00i00j+CDELT");
        assert!((wcs.pixel_scale_arcsec() - 0.2).abs() < 1e-6);
        let var = read_image(
            &PathBuf::from(p.to_string_lossy().replace("_sci", "_var")),
            &HduSelector::Auto,
            1 << 20,
        )
        .unwrap();
        assert_eq!(var.data.dim(), img.data.dim());
        nan_counts.push(img.data.iter().filter(|v| v.is_nan()).count());
    }
    println!("PS1 warp NaN pixels per epoch: {nan_counts:?}");
    assert!(
        nan_counts.contains(&822),
        "one epoch has 822 NaN pixels at a warp edge: {nan_counts:?}"
    );
}

#[test]
fn integer_blank_pixels_read_as_nan() {
    use binast::fits::write::{KeyValue, PixelType, write_image};
    let dir = scratch("blank");
    let mut a = Array2::from_elem((6, 5), 7.0);
    a[[2, 3]] = -999.0;
    let p = dir.join("blank.fits");
    write_image(&p, &a, PixelType::Int32, &[("BLANK", KeyValue::Int(-999))]).unwrap();
    let img = read_image(&p, &HduSelector::Auto, 100).unwrap();
    assert!(img.data[[2, 3]].is_nan());
    assert_eq!(img.data.iter().filter(|v| v.is_nan()).count(), 1);
    assert_eq!(img.data[[0, 0]], 7.0);
    // The pixel limit guards against hostile NAXISn.
    let e = read_image(&p, &HduSelector::Auto, 29).unwrap_err();
    assert_eq!(e.code(), "bad_shape");
    assert!(e.to_string().contains("exceeds the limit"), "{e}");
}

/// TPV (DECam's CCD N2 and the stamps of 2013 RR163, cut ≈ 12 800 px from CRPIX) and SIP
/// against astropy's WCS (wcslib), `tests/data/wcs_golden.json` made by
/// `tests/data/make_wcs_golden.py`: every grid point within 1 mas, and sky → pixel inverts
/// pixel → sky to 10⁻⁶ px. Without the distortion the stamps' points are ~10 px off.
#[test]
fn tpv_and_sip_distortions_match_astropy() {
    let golden: serde_json::Value =
        serde_json::from_str(include_str!("../data/wcs_golden.json")).unwrap();
    let cases = golden["cases"].as_array().unwrap();
    assert!(
        cases.len() >= 2,
        "the golden file holds at least N2 and the SIP header"
    );
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let mut h = binast::fits::header::Header::new();
        for (k, v) in case["header"].as_object().unwrap() {
            let text = match v {
                serde_json::Value::String(s) => format!("'{s}'"),
                other => other.to_string(),
            };
            h.set(k, &text);
        }
        let wcs = Wcs::from_header(&h).unwrap();
        if name == "decam_N2" {
            // The header as read from the file (the distortion families included).
            let img = read_image(&data(DECAM), &HduSelector::Auto, 1 << 20).unwrap();
            assert_eq!(Wcs::from_header(&img.header).unwrap(), wcs);
        }
        let mut plain = wcs.clone();
        plain.distortion = binast::fits::wcs::Distortion::None;
        let mut worst_plain = 0.0f64;
        for p in case["points"].as_array().unwrap() {
            let v: Vec<f64> = p
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let (ra, dec) = wcs.pixel_to_world(v[0], v[1]);
            let sep = binast::core::angle::separation_arcsec(ra, dec, v[2], v[3]);
            assert!(
                sep < 1e-3,
                "{name} at ({}, {}): {sep}″ from astropy",
                v[0],
                v[1]
            );
            let (x, y) = wcs.world_to_pixel(v[2], v[3]).unwrap();
            assert!(
                (x - v[0]).abs() < 1e-6 && (y - v[1]).abs() < 1e-6,
                "{name}: ({x}, {y}) vs ({}, {})",
                v[0],
                v[1]
            );
            let (px, py) = plain.world_to_pixel(v[2], v[3]).unwrap();
            worst_plain = worst_plain.max((px - v[0]).hypot(py - v[1]));
        }
        println!("{name}: without the distortion, up to {worst_plain:.2} px off");
        if name.starts_with("rr163") {
            assert!(
                worst_plain > 5.0,
                "{name}: the stamp needs its TPV ({worst_plain} px)"
            );
        }
        assert!(wcs.ignored.as_deref().unwrap_or("").contains("applied"));
    }
}

/// Every FITS file of `tests/data` and of the shared real data (plain, gzipped, multi-extension;
/// images, masks, weights, variances) reads from memory — as an object fetched from a store
/// is read — exactly as from disk: the same pixels bit for bit (NaN where NaN), header, HDU
/// and error.
#[test]
fn every_real_fits_file_reads_from_memory_as_from_disk() {
    use binast::fits::read_image_bytes;
    let mut files: Vec<PathBuf> = ["decam", "ps1"]
        .iter()
        .flat_map(|d| {
            std::fs::read_dir(data(d))
                .unwrap()
                .flatten()
                .map(|e| e.path())
        })
        .collect();
    for name in [
        "decam_ccd_legacypipe",
        "decam_asteroid_2013RR163_b612",
        "ps1_stack_hostphot_SN2006bh",
        "ps1_warp_cutout_H1413_tractor",
        "astroquery_images",
        "sep_eso_emmi_image",
    ] {
        if let Some(dir) = crate::util::shared_real_data(name) {
            files.extend(std::fs::read_dir(dir).unwrap().flatten().map(|e| e.path()));
        }
    }
    files.retain(|p| {
        let n = p.to_string_lossy().to_ascii_lowercase();
        [".fits", ".fit", ".fits.gz", ".fit.gz", ".fits.fz"]
            .iter()
            .any(|s| n.ends_with(s))
    });
    files.sort();
    assert!(files.len() >= 4, "{files:?}");
    let mut read = 0;
    for p in &files {
        let disk = read_image(p, &HduSelector::Auto, 1 << 24);
        let mem = read_image_bytes(p, std::fs::read(p).unwrap(), &HduSelector::Auto, 1 << 24);
        match (disk, mem) {
            (Ok(d), Ok(m)) => {
                assert_eq!(d.data.dim(), m.data.dim(), "{}", p.display());
                let same = d
                    .data
                    .iter()
                    .zip(m.data.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()));
                assert!(same, "{}: pixels differ", p.display());
                let hd: Vec<_> = d.header.iter().collect();
                let hm: Vec<_> = m.header.iter().collect();
                assert_eq!(hd, hm, "{}", p.display());
                assert_eq!(d.hdu_index, m.hdu_index);
                read += 1;
            }
            (Err(d), Err(m)) => assert_eq!(d.to_string(), m.to_string(), "{}", p.display()),
            (d, m) => panic!(
                "{}: disk {:?} but memory {:?}",
                p.display(),
                d.err(),
                m.err()
            ),
        }
    }
    assert!(read >= 4, "only {read} of {} files read", files.len());
}

/// Bytes that are not a whole FITS file, read from memory, are named errors, not panics: an
/// empty object, a truncated one, text, a truncated gzip stream, and a gzip stream inflating
/// beyond the reader's limit (a "gzip bomb").
#[test]
fn bad_bytes_from_a_store_are_named_errors() {
    use binast::fits::image::inflated_limit;
    use binast::fits::{FitsError, read_image_bytes};
    use std::io::Write;
    let name = Path::new("s3://bucket/x.fits");
    let whole = std::fs::read(data("ps1/PS1_r.fits.gz")).unwrap();
    let read = |b: Vec<u8>, max: usize| read_image_bytes(name, b, &HduSelector::Auto, max);
    let unreadable = |r: Result<_, FitsError>| match r {
        Err(FitsError::Unreadable { path, reason }) => {
            assert_eq!(path, name);
            reason
        }
        other => panic!("{:?}", other.map(|i: binast::fits::FitsImage| i.data.dim())),
    };
    assert!(unreadable(read(Vec::new(), 1 << 20)).contains("empty"));
    assert!(unreadable(read(b"SIMPLE  = nonsense".repeat(200), 1 << 20)).contains("cfitsio"));
    let cut = unreadable(read(whole[..whole.len() / 2].to_vec(), 1 << 20));
    assert!(cut.contains("incomplete deflate stream"), "{cut}");
    // Plain files cut four blocks short, in the primary HDU (PS1) and in an extension
    // (DECam): from memory cfitsio would fill the rest with zeros, so the reader refuses
    // by the HDU's declared size, from memory and from disk alike.
    for (k, gz) in ["ps1/PS1_r.fits.gz", DECAM].iter().enumerate() {
        let mut plain = Vec::new();
        let whole = std::fs::read(data(gz)).unwrap();
        std::io::Read::read_to_end(
            &mut flate2::read::GzDecoder::new(whole.as_slice()),
            &mut plain,
        )
        .unwrap();
        let short = plain[..plain.len() - 2880 * 4].to_vec();
        let reason = unreadable(read(short.clone(), 1 << 24));
        assert!(reason.contains("truncated"), "{gz}: {reason}");
        let file = crate::pipeline::scratch("short-fits").join(format!("short-{k}.fits"));
        std::fs::write(&file, &short).unwrap();
        match read_image(&file, &HduSelector::Auto, 1 << 24) {
            Err(FitsError::Unreadable { reason: r, .. }) => {
                assert!(r.contains("truncated"), "{gz}: {r}")
            }
            other => panic!("{gz}: {:?}", other.map(|i| i.data.dim())),
        }
        // Whole, the same bytes read.
        assert!(read(plain, 1 << 24).is_ok(), "{gz}");
    }
    // 65 MiB of zeros inflate past the limit for a one-pixel image.
    let limit = inflated_limit(1);
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let zeros = vec![0u8; 1 << 20];
    for _ in 0..(limit >> 20) + 2 {
        gz.write_all(&zeros).unwrap();
    }
    let bomb = unreadable(read(gz.finish().unwrap(), 1));
    assert!(bomb.contains("inflates beyond"), "{bomb}");
}
