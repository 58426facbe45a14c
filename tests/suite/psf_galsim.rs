//! binast's Moffat renderer against GalSim (an independent simulator, so the two do not share
//! a blind spot): round, elliptical and trailed sources integrated over pixels, from
//! `tests/data/moffat_golden.json` (made by `tests/data/make_moffat_golden.py`).

use binast::core::units::fwhm_to_sigma;
use binast::kernels::psf::{Anisotropy, Moffat, RenderParams, TrailedSource, render_moffat};
use ndarray::Array2;

#[test]
fn moffat_render_matches_galsim() {
    let g: serde_json::Value =
        serde_json::from_str(include_str!("../data/moffat_golden.json")).unwrap();
    let n = g["size"].as_u64().unwrap() as usize;
    let cases = g["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for c in cases {
        let f = |k: &str| c[k].as_f64().unwrap();
        let want: Vec<Vec<f64>> = serde_json::from_value(c["pixels"].clone()).unwrap();
        let src = TrailedSource {
            x: f("x"),
            y: f("y"),
            flux: f("flux"),
            sigma: fwhm_to_sigma(f("fwhm")),
            length: f("length"),
            angle: f("angle"),
        };
        let aniso = Anisotropy {
            eta: f("eta"),
            angle: f("phi"),
        };
        let mut img = Array2::zeros((n, n));
        let m = Moffat { beta: f("beta") };
        render_moffat(
            &mut img.view_mut(),
            &src,
            &m,
            &aniso,
            &RenderParams::default(),
            0.0,
        );
        let peak = want.iter().flatten().copied().fold(0.0, f64::max);
        let worst = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| (img[[i, j]] - want[i][j]).abs())
            .fold(0.0, f64::max);
        let (ours, theirs) = (img.sum(), want.iter().flatten().sum::<f64>());
        println!(
            "β {} η {} L {}: max |binast − GalSim| {:.1e} of the peak; flux {ours:.1} vs {theirs:.1}",
            f("beta"),
            f("eta"),
            f("length"),
            worst / peak
        );
        assert!(
            worst < 1e-3 * peak,
            "max difference {:.2e} of the peak",
            worst / peak
        );
        assert!(
            (ours - theirs).abs() < 1e-3 * theirs,
            "flux {ours} vs GalSim {theirs}"
        );
    }
}
