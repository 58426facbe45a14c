//! `binast star-nulls`: technique (iii)'s calibration on stars measured as targets. On
//! simulated warps, where every star is single and its neighbours are known, the isolated
//! stars' p_single must be uniform — and a model that cannot describe the PSF must fail the
//! same check, and the table must not depend on the thread count. On real images, what the
//! archive at hand allows (see each test).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use binast::core::Survey;
use binast::kernels::stats::ks_uniform;
use binast::sim::warp_set::{WarpSetSpec, warp_spec, write_warp_set};
use binast::table::read_parquet;
use datafusion::arrow::array::RecordBatch;

use crate::pipeline::{floats, ints, scratch, strings, values};
use datafusion::arrow::datatypes::Int32Type;

/// Runs `binast star-nulls` on `manifest` (optionally with a configuration written to a
/// file) and returns its file.
fn star_nulls_file(
    manifest: &Path,
    per_image: usize,
    config: Option<&str>,
    threads: usize,
) -> PathBuf {
    let dir = manifest.parent().unwrap();
    let out = dir.join(format!("star_nulls-{}-{threads}.parquet", config.is_some()));
    let mut c = Command::new(env!("CARGO_BIN_EXE_binast"));
    c.args(["star-nulls", "--manifest"])
        .arg(manifest)
        .arg("--out")
        .arg(&out)
        .args(["--stars-per-image", &per_image.to_string()])
        .args(["--threads", &threads.to_string()])
        .arg("--allow-outside-paths")
        .stdout(Stdio::null());
    if let Some(text) = config {
        let path = dir.join("star_nulls.toml");
        std::fs::write(&path, text).unwrap();
        c.arg("--config").arg(path);
    }
    assert!(c.status().unwrap().success());
    out
}

/// The table of `binast star-nulls` on all cores.
fn star_nulls(manifest: &Path, per_image: usize, config: Option<&str>) -> Vec<RecordBatch> {
    read_parquet(&star_nulls_file(manifest, per_image, config, 0))
        .unwrap()
        .1
}

/// (manifest row, x, y, p_single) of every star measured to a p.
fn measured(t: &[RecordBatch]) -> Vec<(usize, f64, f64, f64)> {
    let (rows, xs, ys, ps) = (
        ints(t, "row"),
        floats(t, "x"),
        floats(t, "y"),
        floats(t, "p_single"),
    );
    (0..rows.len())
        .filter_map(|i| Some((rows[i]? as usize, xs[i]?, ys[i]?, ps[i]?)))
        .collect()
}

/// The share of `ps` below `a`, and the largest count a uniform p gives there within 3σ.
fn below(ps: &[f64], a: f64) -> (usize, f64) {
    let n = ps.len() as f64;
    let k = ps.iter().filter(|&&p| p < a).count();
    (k, n * a + 3.0 * (n * a * (1.0 - a)).sqrt())
}

#[test]
fn stars_of_simulated_warps_get_a_uniform_p_single() {
    let dir = scratch("star-nulls-sim");
    let spec = WarpSetSpec {
        images: 8,
        size: 1200,
        stars: 250,
        survey: Survey::by_name("ps1").unwrap(),
        seed: 11,
    };
    write_warp_set(&spec, &dir, &|| {}).unwrap();
    let manifest = dir.join("manifest.csv");
    let all_cores = star_nulls_file(&manifest, 30, None, 0);
    let one = star_nulls_file(&manifest, 30, None, 1);
    assert_eq!(
        std::fs::read(&all_cores).unwrap(),
        std::fs::read(&one).unwrap(),
        "the table depends on the thread count"
    );
    let stars = measured(&read_parquet(&all_cores).unwrap().1);
    // Truth: a star is single and alone unless another source (a star or the trailed target)
    // lies within 3 FWHM at ≥ 1 % of its amplitude — such a pair is a real blend, and a low p
    // for it is right.
    let (mut alone, mut blended) = (Vec::new(), Vec::new());
    for &(row, x, y, p) in &stars {
        let w = warp_spec(&spec, row).unwrap();
        let mut sources: Vec<(f64, f64, f64)> = w.stars.clone();
        let t = w.target.as_ref().unwrap();
        let (tx, ty) = w
            .wcs()
            .unwrap()
            .world_to_pixel(t.ra_deg, t.dec_deg)
            .unwrap();
        sources.push((tx, ty, t.amplitude_dn));
        let dist = |s: &(f64, f64, f64)| (s.0 - x).hypot(s.1 - y);
        let me = sources
            .iter()
            .min_by(|a, b| dist(a).total_cmp(&dist(b)))
            .copied()
            .unwrap();
        assert!(dist(&me) < 1.5, "no true star at the peak ({x}, {y})");
        let crowded = sources
            .iter()
            .any(|s| s != &me && dist(s) < 3.0 * w.fwhm_px && s.2 >= 0.01 * me.2);
        if crowded { &mut blended } else { &mut alone }.push(p);
    }
    let (d, ks_p) = ks_uniform(&alone).unwrap();
    let (k01, max01) = below(&alone, 0.01);
    let (k05, max05) = below(&alone, 0.05);
    eprintln!(
        "star nulls: {} alone (KS D {d:.3}, p {ks_p:.3}; {k01} below 0.01, {k05} below 0.05), {} blended {blended:?}",
        alone.len(),
        blended.len()
    );
    assert!(alone.len() >= 150, "{} stars", alone.len());
    assert!(
        ks_p > 0.01,
        "p_single not uniform: KS D {d:.3} (p {ks_p:.4})"
    );
    assert!(k01 as f64 <= max01, "{k01} of {} below 0.01", alone.len());
    assert!(k05 as f64 <= max05, "{k05} of {} below 0.05", alone.len());
    // The check can fail: an ePSF cut at 1 FWHM misses the PSF's wings, the stars' own light
    // there is unexplained while the injected singles (made from the same cut model) have
    // none, and the stars' p piles up near zero.
    let cut = measured(&star_nulls(
        &manifest,
        30,
        Some("[binary_fit.epsf]\nradius_fwhm = 1.0\n"),
    ));
    let ps: Vec<f64> = cut.iter().map(|s| s.3).collect();
    let (k, _) = below(&ps, 0.01);
    assert!(
        k as f64 > 0.1 * ps.len() as f64,
        "a truncated PSF passed: {k} of {} below 0.01",
        ps.len()
    );
}

fn test_data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

/// A manifest naming `images` (absolute paths; the target columns are placeholders, which
/// star-nulls does not read).
fn image_manifest(dir: &Path, images: &[PathBuf]) -> PathBuf {
    let mut text = String::from(
        "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr\n",
    );
    for i in images {
        text.push_str(&format!("{},none,0,0,0,0\n", i.display()));
    }
    let path = dir.join("manifest.csv");
    std::fs::write(&path, text).unwrap();
    path
}

/// The one real wide field we hold: a Spitzer/IRAC 4.5 µm GLIMPSE mosaic of the Galactic
/// plane (`tests/data/spitzer`, README there), 1025×513 px of 1.2″ with ~900 sources above
/// 20σ. Its WCS (GLON-CAR) is one binast does not read; star-nulls does not need one. Every
/// target-quality star is measured with a PSF of ≥ 10 others. The field is confusion-limited:
/// many "isolated" stars are visibly blends in their stamps and get a low p by right, so this
/// field bounds the calibration only loosely. What it checks is that the real image goes
/// through end to end and that the p are not piled at either end (median within 0.2–0.8),
/// which a calibration broken on real pixels (a wrong noise scale, a PSF that misses the
/// real profile) does not give.
#[test]
fn stars_of_a_real_spitzer_field_measured_as_targets() {
    let dir = scratch("star-nulls-spitzer");
    let manifest = image_manifest(&dir, &[test_data("spitzer/glimpse_i2_l18.fits.gz")]);
    let t = star_nulls(&manifest, 100, None);
    let status = strings(&t, "status");
    let n_psf = values::<Int32Type>(&t, "n_psf_stars");
    let stars = measured(&t);
    eprintln!(
        "spitzer: {} rows, {} measured; statuses {:?}",
        status.len(),
        stars.len(),
        status.iter().filter(|s| *s != "ok").collect::<Vec<_>>()
    );
    assert!(stars.len() >= 60, "{} stars measured", stars.len());
    assert!(
        n_psf.iter().flatten().all(|&n| n >= 10),
        "a PSF from fewer than 10 stars: {n_psf:?}"
    );
    let ps: Vec<f64> = stars.iter().map(|s| s.3).collect();
    let (k01, _) = below(&ps, 0.01);
    let median = {
        let mut v = ps.clone();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    eprintln!(
        "spitzer: {k01} of {} below 0.01, median p {median:.2}",
        ps.len()
    );
    assert!((0.2..=0.8).contains(&median), "median p {median}");
}
