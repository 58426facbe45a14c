//! Kernels on a real image: the DECam z-band CCD N2 sub-image of legacypipe's test data
//! (`tests/data/decam/`, BSD-3), whose header gives the pipeline's median FWHM (3.69 px) and
//! ELLIPTIC (0.076) of its stars. We find isolated, unmasked stars, measure the paper's
//! half-maximum FWHM and the windowed moments, and compare.

use binast::core::config::MomentParams;
use binast::core::units::fwhm_to_sigma;
use binast::kernels::fwhm::star_fwhm;
use binast::kernels::moments::weighted_moments;
use binast::kernels::stats::quantile_finite;
use fitsio::FitsFile;
use ndarray::Array2;

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/decam")
        .join(name)
}

/// Reads HDU 1 (EXTNAME N2) of a gzipped FITS file (cfitsio decompresses transparently).
fn read_hdu1(name: &str) -> (Array2<f64>, FitsFile) {
    let mut f = FitsFile::open(data(name)).expect("open test FITS");
    let hdu = f.hdu(1).expect("HDU 1");
    let shape = match &hdu.info {
        fitsio::hdu::HduInfo::ImageInfo { shape, .. } => shape.clone(),
        _ => panic!("HDU 1 is not an image"),
    };
    let v: Vec<f64> = hdu.read_image(&mut f).expect("pixels");
    (Array2::from_shape_vec((shape[0], shape[1]), v).unwrap(), f)
}

#[test]
fn decam_stars_match_the_pipeline_fwhm_and_ellipticity() {
    let (img, mut f) = read_hdu1("c4d_170316_062107_ooi_z_ls9.N2.fits.gz");
    let (dq, _) = read_hdu1("c4d_170316_062107_ood_z_ls9.N2.fits.gz");
    let hdu = f.hdu(1).unwrap();
    let header_fwhm: f64 = hdu.read_key(&mut f, "FWHM").unwrap();
    let header_ell: f64 = hdu.read_key(&mut f, "ELLIPTIC").unwrap();
    assert!((header_fwhm - 3.691442).abs() < 1e-6);

    // Sky level and noise from the unmasked pixels (median and MAD).
    let good: Vec<f64> = img
        .iter()
        .zip(dq.iter())
        .filter(|(v, q)| **q == 0.0 && v.is_finite())
        .map(|(v, _)| *v)
        .collect();
    let sky = quantile_finite(&good, 0.5);
    let dev: Vec<f64> = good.iter().map(|v| (v - sky).abs()).collect();
    let noise = 1.4826 * quantile_finite(&dev, 0.5);
    let sub = img.mapv(|v| v - sky);
    let (ny, nx) = sub.dim();

    // Isolated, unmasked local maxima well above the noise and away from the edges.
    let mut peaks = Vec::new();
    for i in 12..ny - 12 {
        for j in 12..nx - 12 {
            let v = sub[[i, j]];
            if v < 15.0 * noise {
                continue;
            }
            let mut is_max = true;
            let mut clean = true;
            for di in -7i64..=7 {
                for dj in -7i64..=7 {
                    let (a, b) = ((i as i64 + di) as usize, (j as i64 + dj) as usize);
                    if di.abs() <= 2 && dj.abs() <= 2 && (di, dj) != (0, 0) && sub[[a, b]] >= v {
                        is_max = false;
                    }
                    clean &= dq[[a, b]] == 0.0;
                }
            }
            if is_max && clean {
                peaks.push((i, j, v));
            }
        }
    }
    let isolated: Vec<_> = peaks
        .iter()
        .filter(|&&(i, j, v)| {
            !peaks.iter().any(|&(a, b, w)| {
                (a, b) != (i, j)
                    && w > 0.1 * v
                    && (a as f64 - i as f64).hypot(b as f64 - j as f64) < 10.0
            })
        })
        .collect();

    let sw = fwhm_to_sigma(header_fwhm);
    let (mut fwhms, mut ells) = (Vec::new(), Vec::new());
    for &&(i, j, _) in &isolated {
        let Some(w) = star_fwhm(sub.view(), i, j) else {
            continue;
        };
        if w < 2.0 {
            continue; // a cosmic ray or hot pixel the mask missed
        }
        fwhms.push(w);
        let m = weighted_moments(
            sub.view(),
            None,
            j as f64,
            i as f64,
            header_fwhm,
            &MomentParams::default(),
        )
        .unwrap();
        if !m.flags.usable() {
            continue;
        }
        // Undo the circular window per principal axis: λ = λ_w σ_w² / (σ_w² − λ_w).
        let tr = m.i11 + m.i22;
        let d = (0.25 * (m.i11 - m.i22).powi(2) + m.i12 * m.i12).sqrt();
        let (l1, l2) = (0.5 * tr + d, 0.5 * tr - d);
        if l1 < sw * sw {
            let un = |l: f64| l * sw * sw / (sw * sw - l);
            ells.push(1.0 - (un(l2) / un(l1)).sqrt());
        }
    }
    let med_fwhm = quantile_finite(&fwhms, 0.5);
    let med_ell = quantile_finite(&ells, 0.5);
    println!(
        "DECam N2: {} stars; median half-max FWHM {med_fwhm:.2} px (header {header_fwhm:.2}); \
         median 1 − b/a {med_ell:.3} (header ELLIPTIC {header_ell:.3})",
        fwhms.len()
    );
    // The 245×251 sub-image holds only a handful of isolated, unmasked stars.
    assert!(fwhms.len() >= 4, "only {} stars", fwhms.len());
    assert!(
        (med_fwhm / header_fwhm - 1.0).abs() < 0.10,
        "FWHM {med_fwhm} vs {header_fwhm}"
    );
    assert!(
        (med_ell - header_ell).abs() < 0.03,
        "ellipticity {med_ell} vs {header_ell}"
    );
}
