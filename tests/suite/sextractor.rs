//! Conventions against SExtractor on a real image: the ESO NTT/EMMI frame and SExtractor
//! catalogue shipped with SEP (LGPL-3, so read from `../shared/data` when it exists beside the
//! clone, as it does for developers and CI; not copied into the project).
//!
//! SExtractor's XWIN/YWIN use a Gaussian window of FWHM = 2 × FLUX_RADIUS (the half-light
//! radius), the definition our windowed centroid follows, so the centroids must agree; its
//! X2/Y2/XY are isophotal and unweighted, so only the orientation convention is compared: the
//! sign of the cross moment and the major-axis angle of clearly elongated sources.

use binast::core::angle::wrap_half_pi;
use binast::core::config::MomentParams;
use binast::kernels::moments::weighted_moments;
use binast::kernels::stats::quantile_finite;
use fitsio::FitsFile;
use ndarray::Array2;

fn sep_data() -> Option<std::path::PathBuf> {
    crate::util::shared_real_data("sep_eso_emmi_image")
}

fn read_primary(path: &std::path::Path) -> Array2<f64> {
    let mut f = FitsFile::open(path).unwrap();
    let hdu = f.primary_hdu().unwrap();
    let shape = match &hdu.info {
        fitsio::hdu::HduInfo::ImageInfo { shape, .. } => shape.clone(),
        _ => panic!("not an image"),
    };
    let v: Vec<f64> = hdu.read_image(&mut f).unwrap();
    Array2::from_shape_vec((shape[0], shape[1]), v).unwrap()
}

#[test]
fn windowed_centroids_and_orientation_follow_sextractor() {
    let Some(dir) = sep_data() else {
        println!("skipped: shared sep_eso_emmi_image not present (CI fails instead)");
        return;
    };
    let img = read_primary(&dir.join("image.fits"));
    let back = read_primary(&dir.join("back.fits"));
    let sub = &img - &back;
    let cat = std::fs::read_to_string(dir.join("image.cat")).unwrap();
    let (mut dpos, mut angle_ok, mut sign_ok, mut elongated, mut compared) =
        (Vec::new(), 0, 0, 0, 0);
    for line in cat.lines().filter(|l| !l.starts_with('#')) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        // Columns (0-based): XWIN 3, YWIN 4, X2 5, Y2 6, XY 7, FLUX_AUTO 15, FLUX_RADIUS at
        // fractions 0.1/0.5/0.6 in 17–19, FLAGS 20.
        let (xwin, ywin, x2, y2, xy, flux_auto, r_half, flags) =
            (v[3], v[4], v[5], v[6], v[7], v[15], v[18], v[20]);
        if flags != 0.0 || flux_auto < 3000.0 || r_half <= 0.5 {
            continue;
        }
        // SExtractor pixels are 1-based; ours 0-based.
        let m = weighted_moments(
            sub.view(),
            None,
            xwin - 1.0,
            ywin - 1.0,
            2.0 * r_half,
            &MomentParams::default(),
        )
        .unwrap();
        if !m.flags.usable() {
            continue;
        }
        compared += 1;
        dpos.push((m.x - (xwin - 1.0)).hypot(m.y - (ywin - 1.0)));
        let tr = x2 + y2;
        let e_sex = ((x2 - y2) / tr).hypot(2.0 * xy / tr);
        if e_sex > 0.2 {
            elongated += 1;
            let theta_sex = 0.5 * (2.0 * xy).atan2(x2 - y2);
            angle_ok += usize::from(wrap_half_pi(m.shape.theta - theta_sex).abs() < 0.3);
            sign_ok += usize::from((m.i12 > 0.0) == (xy > 0.0));
        }
    }
    let med = quantile_finite(&dpos, 0.5);
    println!(
        "SEP/SExtractor: {compared} sources, median |Δ windowed centroid| {med:.4} px; \
         {elongated} elongated: angle within 0.3 rad {angle_ok}, cross-moment sign {sign_ok}"
    );
    assert!(compared >= 10, "{compared}");
    assert!(med < 0.05, "centroids differ from XWIN/YWIN by {med} px");
    assert!(elongated >= 3, "{elongated}");
    assert!(
        sign_ok as f64 >= 0.8 * elongated as f64,
        "{sign_ok}/{elongated}"
    );
    assert!(
        angle_ok as f64 >= 0.8 * elongated as f64,
        "{angle_ok}/{elongated}"
    );
}
