//! The measurement pipeline end to end on FITS files written by the test: rotated and flipped
//! WCSs, a trailed target whose residual angle must come out ≈ 0 and whose trail length must
//! match the ephemeris, and every kind of bad input becoming a named rejection.

use binast::table::measurements::TABLES;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use binast::core::Config;
use binast::fits::write::{KeyValue, PixelType, write_image};
use binast::kernels::noise::item_rng;
use binast::pipeline::{Manifest, RunInputs, RunOptions, run};
use binast::sim::synthetic_warp::{TargetSpec, WarpSpec, random_stars};
use binast::table::read_parquet;
use datafusion::arrow::array::{Array, PrimitiveArray, RecordBatch, StringArray};
use datafusion::arrow::datatypes::{ArrowPrimitiveType, Float64Type, Int32Type, Int64Type};
use ndarray::Array2;

/// A fresh scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("binast-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A 400×400 PS1-like warp with 40 bright isolated stars and a trailed target moving at
/// (dRA·cosδ, dδ) = (60, 25) ″/h, 45 s → 0.81″ = 3.1 px at 0.26″/px.
pub fn warp(rotation: f64, flip: bool, seed: u64) -> WarpSpec {
    let mut rng = item_rng(seed, 0);
    let stars = random_stars(&mut rng, 40, 400, 400, 25.0, 1500.0, 8000.0, 0.6).unwrap();
    WarpSpec {
        nx: 400,
        ny: 400,
        pixel_scale_arcsec: 0.26,
        rotation_rad: rotation,
        flip,
        centre_deg: (150.0, 10.0),
        fwhm_px: 4.5,
        sky_dn: 2000.0,
        gain: 1.3,
        saturate_dn: 60000.0,
        exptime_s: 45.0,
        mjd: 56000.25,
        filter: "r".into(),
        stars,
        target: Some(TargetSpec {
            ra_deg: 150.0 + 3.0 / 3600.0,
            dec_deg: 10.0 - 5.0 / 3600.0,
            dra_cosdec_arcsec_per_hr: 60.0,
            ddec_arcsec_per_hr: 25.0,
            amplitude_dn: 5000.0,
            companion: None,
        }),
    }
}

const HEADER: &str =
    "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,vmag";

fn manifest_line(path: &str, t: &TargetSpec) -> String {
    format!(
        "{path},T1,{},{},{},{},15.0",
        t.ra_deg, t.dec_deg, t.dra_cosdec_arcsec_per_hr, t.ddec_arcsec_per_hr
    )
}

/// Reads a Hive-partitioned table folder into batches.
pub fn read_table(dir: &Path) -> Vec<RecordBatch> {
    parquet_files(dir)
        .iter()
        .flat_map(|f| read_parquet(f).unwrap().1)
        .collect()
}

/// Every Parquet file under `dir`, sorted.
pub fn parquet_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = walk(dir)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "parquet"))
        .collect();
    files.sort();
    files
}

/// Every file under `d`, in directory order.
pub fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

pub fn strings(b: &[RecordBatch], col: &str) -> Vec<String> {
    b.iter()
        .flat_map(|b| {
            let a = b
                .column_by_name(col)
                .unwrap()
                .as_any()
                .downcast_ref::<StringArray>()
                .unwrap()
                .clone();
            (0..a.len()).map(move |i| {
                if a.is_null(i) {
                    String::new()
                } else {
                    a.value(i).to_string()
                }
            })
        })
        .collect()
}

/// A primitive column of every batch, nulls as `None`.
pub fn values<T: ArrowPrimitiveType>(b: &[RecordBatch], col: &str) -> Vec<Option<T::Native>> {
    b.iter()
        .flat_map(|b| {
            let a = b
                .column_by_name(col)
                .unwrap()
                .as_any()
                .downcast_ref::<PrimitiveArray<T>>()
                .unwrap()
                .clone();
            (0..a.len()).map(move |i| (!a.is_null(i)).then(|| a.value(i)))
        })
        .collect()
}

pub fn floats(b: &[RecordBatch], col: &str) -> Vec<Option<f64>> {
    values::<Float64Type>(b, col)
}

pub fn ints(b: &[RecordBatch], col: &str) -> Vec<Option<i64>> {
    values::<Int64Type>(b, col)
}

fn opts(out: &Path) -> RunOptions {
    RunOptions::new(out).chunk_rows(3)
}

#[test]
fn rotated_and_flipped_wcs_give_zero_residual_and_the_right_trail() {
    let dir = scratch("wcs");
    let cases = [(0.0, false), (0.6, false), (2.0, true), (-1.1, true)];
    let mut lines = vec![HEADER.to_string()];
    let mut truths = Vec::new();
    for (i, &(rot, flip)) in cases.iter().enumerate() {
        let w = warp(rot, flip, 10 + i as u64);
        let name = format!("w{i}.fits");
        truths.push(w.write(&dir.join(&name), 7, i as u64).unwrap());
        lines.push(manifest_line(&name, w.target.as_ref().unwrap()));
    }
    std::fs::write(dir.join("manifest.csv"), lines.join("\n") + "\n").unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let s = run(
        &m,
        &Config::default(),
        &RunInputs::default(),
        &opts(&dir.join("out")),
        &|_| {},
    )
    .unwrap();
    assert_eq!(s.status.get("ok"), Some(&4), "{s:?}");
    let images = read_table(&dir.join("out/images"));
    let major = read_table(&dir.join("out/major_axis"));
    let trail = floats(&images, "trail_len_px");
    let angle = floats(&images, "trail_angle_rad");
    let fwhm = floats(&images, "fwhm_px");
    let residual = floats(&major, "residual_rad");
    let theta = floats(&major, "theta_rad");
    for (i, t) in truths.iter().enumerate() {
        // 65 ″/h for 45 s = 0.8125″ = 3.125 px at 0.26″/px, whatever the orientation.
        assert!((trail[i].unwrap() - 60.0f64.hypot(25.0) * 45.0 / 3600.0 / 0.26).abs() < 1e-3);
        assert!((trail[i].unwrap() - t.trail_px).abs() < 1e-9);
        // Independent of the WCS code: near the tangent point (ξ, η) = (Δα cos δ, Δδ), so the
        // pixel motion is CD⁻¹ · (dα cos δ, dδ) with CD = s·R(ρ)·diag(∓1, 1).
        let (rot, flip) = cases[i];
        let fx: f64 = if flip { 1.0 } else { -1.0 };
        let (e, n) = (60.0, 25.0);
        // CD⁻¹ = diag(1/fx, 1)·R(−ρ)/s; the scale does not change the direction.
        let (sn, cs) = rot.sin_cos();
        let (u, v) = (cs * e + sn * n, -sn * e + cs * n);
        let want = (v).atan2(u / fx);
        let d = binast::core::angle::residual_angle(angle[i].unwrap(), want);
        assert!(
            d.abs() < 1e-4,
            "case {i}: motion {} vs analytic {want}",
            angle[i].unwrap()
        );
        assert!(
            (fwhm[i].unwrap() - 4.5).abs() < 0.45,
            "case {i}: FWHM {}",
            fwhm[i].unwrap()
        );
        // Bright target, 3 px trail at 4.5 px seeing: θ follows the trail closely.
        assert!(
            residual[i].unwrap().abs() < 0.08,
            "case {i}: residual {} (θ {})",
            residual[i].unwrap(),
            theta[i].unwrap()
        );
    }
    let cross = read_table(&dir.join("out/crosstrack"));
    let chi2 = floats(&cross, "chi2");
    assert_eq!(chi2.len(), 4);
    assert!(
        chi2.iter()
            .all(|c| c.is_some_and(|c| c.is_finite() && c > 0.0)),
        "{chi2:?}"
    );
    let stars = read_table(&dir.join("out/stars"));
    assert!(stars.iter().map(|b| b.num_rows()).sum::<usize>() >= 40);
}

/// Writes `spec`'s image with some header cards removed or replaced.
fn write_edited(spec: &WarpSpec, path: &Path, drop: &[&str], edit: impl Fn(&mut Array2<f64>)) {
    let (mut img, _) = spec.render_noisy(3, 0).unwrap();
    edit(&mut img);
    let keys: Vec<(&str, KeyValue)> = spec
        .header_keys()
        .into_iter()
        .filter(|(k, _)| !drop.contains(k))
        .collect();
    write_image(path, &img, PixelType::Float32, &keys).unwrap();
}

#[test]
fn bad_inputs_become_named_rejections_and_no_row_is_lost() {
    let dir = scratch("bad");
    let w = warp(0.3, false, 5);
    let t = *w.target.as_ref().unwrap();
    w.write(&dir.join("good.fits"), 1, 0).unwrap();
    let bytes = std::fs::read(dir.join("good.fits")).unwrap();
    std::fs::write(dir.join("truncated.fits"), &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(dir.join("text.fits"), "this is not a FITS file\n").unwrap();
    write_edited(&w, &dir.join("nan.fits"), &[], |a| a.fill(f64::NAN));
    write_edited(
        &w,
        &dir.join("nowcs.fits"),
        &["CTYPE1", "CTYPE2", "CD1_1", "CD1_2", "CD2_1", "CD2_2"],
        |_| {},
    );
    write_edited(&w, &dir.join("noexp.fits"), &["EXPTIME"], |_| {});
    let mut mask = Array2::zeros((10, 10));
    mask[[0, 0]] = 1.0;
    write_image(&dir.join("smallmask.fits"), &mask, PixelType::Int32, &[]).unwrap();
    let rows = [
        manifest_line("good.fits", &t),
        manifest_line("truncated.fits", &t),
        manifest_line("text.fits", &t),
        manifest_line("missing.fits", &t),
        manifest_line("nan.fits", &t),
        manifest_line("nowcs.fits", &t),
        manifest_line("noexp.fits", &t),
        "good.fits,T1,abc,10,60,25,15".to_string(),
        manifest_line("../outside.fits", &t),
        manifest_line("./good.fits", &TargetSpec { ra_deg: 151.0, ..t }),
    ];
    let mut text = format!("{HEADER},mask_path\n");
    for r in &rows {
        text.push_str(&format!("{r},\n"));
    }
    text.push_str(&format!(
        "{},smallmask.fits\n",
        manifest_line("./././good.fits", &t)
    ));
    std::fs::write(dir.join("manifest.csv"), text).unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let s = run(
        &m,
        &Config::default(),
        &RunInputs::default(),
        &opts(&dir.join("out")),
        &|_| {},
    )
    .unwrap();
    let images = read_table(&dir.join("out/images"));
    let status = strings(&images, "status");
    let reason = strings(&images, "reason");
    assert_eq!(status.len(), 11, "rows in = rows out");
    let want = [
        "ok",
        "fits_unreadable",
        "fits_unreadable",
        "file_missing",
        "no_valid_pixels",
        "no_wcs",
        "no_exptime",
        "bad_manifest_row",
        "path_outside_manifest",
        "target_off_image",
        "mask_shape_mismatch",
    ];
    assert_eq!(status, want, "{reason:#?}");
    assert!(reason[1].contains("truncated.fits"), "{}", reason[1]);
    assert!(reason[3].contains("missing.fits"));
    assert!(
        reason[7].contains("line 9") && reason[7].contains("ra_deg"),
        "{}",
        reason[7]
    );
    assert!(reason[10].contains("10×10"), "{}", reason[10]);
    let total: usize = s.status.values().sum();
    assert_eq!(total, 11);
    let counts: BTreeMap<&str, usize> = want.iter().fold(BTreeMap::new(), |mut m, s| {
        *m.entry(*s).or_default() += 1;
        m
    });
    assert_eq!(counts.len(), s.status.len());
}

#[test]
fn resume_keeps_complete_chunks_and_refuses_a_changed_manifest() {
    let dir = scratch("resume");
    let w = warp(0.0, false, 9);
    let t = *w.target.as_ref().unwrap();
    w.write(&dir.join("a.fits"), 1, 0).unwrap();
    let mut text = format!("{HEADER}\n");
    for i in 0..7 {
        text.push_str(&format!(
            "{},\n",
            manifest_line(&format!("./{}a.fits", "./".repeat(i)), &t)
        ));
    }
    let text = text.replace(",\n", "\n");
    std::fs::write(dir.join("manifest.csv"), &text).unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let out = dir.join("out");
    let cfg = Config::default();
    let first = run(&m, &cfg, &RunInputs::default(), &opts(&out), &|_| {}).unwrap();
    assert_eq!(first.measured, 7);
    // Remove the last chunk's images part: as if killed before it was written.
    std::fs::remove_file(out.join("images/shard=0/part-000002.parquet")).unwrap();
    let again = run(&m, &cfg, &RunInputs::default(), &opts(&out), &|_| {});
    assert!(again.unwrap_err().to_string().contains("--resume"));
    let resumed = run(
        &m,
        &cfg,
        &RunInputs::default(),
        &opts(&out).resume(true),
        &|_| {},
    )
    .unwrap();
    assert_eq!((resumed.resumed, resumed.measured), (6, 1));
    assert_eq!(resumed.status, first.status);
    assert_eq!(
        strings(&read_table(&out.join("images")), "image_id").len(),
        7
    );
    std::fs::write(dir.join("manifest.csv"), text.replace("15.0", "15.5")).unwrap();
    let m2 = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let e = run(
        &m2,
        &cfg,
        &RunInputs::default(),
        &opts(&out).resume(true),
        &|_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("manifest contents differ"), "{e}");
    // The original manifest with another threshold: the configuration is named.
    std::fs::write(dir.join("manifest.csv"), &text).unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let mut other = cfg.clone();
    other.binary_fit.hit_p_single = 0.05;
    let e = run(
        &m,
        &other,
        &RunInputs::default(),
        &opts(&out).resume(true),
        &|_| {},
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("configuration settings differ"),
        "{e}"
    );
}

#[test]
fn the_configuration_reaches_the_sql_settings_and_shards_must_agree() {
    use binast::query::Session;
    use binast::table::runs::Settings;
    let dir = scratch("settings");
    let w = warp(0.3, false, 77);
    w.write(&dir.join("w0.fits"), 2, 0).unwrap();
    let line = manifest_line("w0.fits", w.target.as_ref().unwrap());
    std::fs::write(
        dir.join("manifest.csv"),
        format!("{HEADER}\n{line}\n{line}\n"),
    )
    .unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let cfg = Config::from_toml_str(
        "[crosstrack_hits]\nchi2_quantiles = [0.5, 0.6, 0.7]\n[binary_fit]\nhit_p_single = 0.05\n\
         [binary_fit.calibration]\nnull_draws = 0\n",
    )
    .unwrap();
    let out = dir.join("out");
    run(
        &m,
        &cfg,
        &RunInputs::default(),
        &opts(&out).shard(0, 2),
        &|_| {},
    )
    .unwrap();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let s = rt.block_on(Session::open(&out, false)).unwrap();
    assert!(s.settings_note.is_none());
    let got = rt.block_on(s.settings()).unwrap();
    assert_eq!(got, Settings::from_config(&cfg));
    assert_eq!(got.chi2_quantiles, (0.5, 0.6, 0.7));
    // Shard 1 measured with the defaults: the folder's thresholds are ambiguous.
    run(
        &m,
        &Config::default(),
        &RunInputs::default(),
        &opts(&out).shard(1, 2),
        &|_| {},
    )
    .unwrap();
    let e = rt.block_on(Session::open(&out, false)).err().unwrap();
    assert!(
        e.to_string().contains("different sets of thresholds"),
        "{e}"
    );
    let v = binast::pipeline::verify::verify(&out, None).unwrap();
    assert!(
        v.records
            .iter()
            .any(|r| r.contains("different configurations")),
        "{v:?}"
    );
}

#[test]
fn tables_do_not_depend_on_the_thread_count() {
    let dir = scratch("threads");
    let mut text = format!("{HEADER}\n");
    for i in 0..5 {
        let w = warp(0.5 * i as f64, i % 2 == 1, 30 + i);
        let name = format!("w{i}.fits");
        w.write(&dir.join(&name), 2, i).unwrap();
        text.push_str(&manifest_line(&name, w.target.as_ref().unwrap()));
        text.push('\n');
    }
    std::fs::write(dir.join("manifest.csv"), text).unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let bytes = |threads: usize| {
        let out = dir.join(format!("out{threads}"));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            run(
                &m,
                &Config::default(),
                &RunInputs::default(),
                &opts(&out),
                &|_| {},
            )
            .unwrap()
        });
        parquet_files(&out)
            .iter()
            .map(|f| {
                (
                    f.strip_prefix(&out).unwrap().to_path_buf(),
                    std::fs::read(f).unwrap(),
                )
            })
            .collect::<Vec<_>>()
    };
    let (one, two) = (bytes(1), bytes(2));
    let parts = one.iter().filter(|(f, _)| !f.starts_with("runs")).count();
    assert_eq!(parts, TABLES.len() * 2, "every table × 2 chunks");
    assert_eq!(one.len() - parts, 1, "one run record beside the parts");
    assert!(one == two, "1 and 2 threads wrote different tables");
}

#[test]
fn parquet_manifests_read_like_csv() {
    use datafusion::arrow::array::{ArrayRef, Float64Array, StringArray};
    use datafusion::arrow::datatypes::{DataType, Field, Schema};
    use std::sync::Arc;
    let dir = scratch("pqmanifest");
    let schema = Arc::new(Schema::new(vec![
        Field::new("image_path", DataType::Utf8, false),
        Field::new("target_id", DataType::Utf8, false),
        Field::new("ra_deg", DataType::Float64, false),
        Field::new("dec_deg", DataType::Float64, false),
        Field::new("dra_cosdec_arcsec_per_hr", DataType::Float64, false),
        Field::new("ddec_arcsec_per_hr", DataType::Float64, false),
        Field::new("vmag", DataType::Float64, true),
        Field::new("hdu", DataType::Utf8, true),
    ]));
    let cols: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(vec!["a.fits", "b.fits"])),
        Arc::new(StringArray::from(vec!["T1", "T2"])),
        Arc::new(Float64Array::from(vec![10.5, 200.0])),
        Arc::new(Float64Array::from(vec![-5.0, 95.0])),
        Arc::new(Float64Array::from(vec![30.0, 1.0])),
        Arc::new(Float64Array::from(vec![-2.0, 1.0])),
        Arc::new(Float64Array::from(vec![Some(15.5), None])),
        Arc::new(StringArray::from(vec![Some("N2"), None])),
    ];
    let batch = RecordBatch::try_new(schema.clone(), cols).unwrap();
    let p = dir.join("m.parquet");
    binast::table::write_parquet_atomic(&p, schema, &[batch]).unwrap();
    let m = Manifest::read(&p).unwrap();
    let r = m.rows[0].as_ref().unwrap();
    assert_eq!(
        (
            r.image_path.as_str(),
            r.target_id.as_str(),
            r.ra_deg,
            r.vmag
        ),
        ("a.fits", "T1", 10.5, Some(15.5))
    );
    assert_eq!(r.hdu, binast::fits::HduSelector::Name("N2".into()));
    let e = m.rows[1].as_ref().unwrap_err();
    assert_eq!(
        (e.location.as_str(), e.column.as_str()),
        ("row 1", "dec_deg")
    );
}

/// The seeing (the qualifying stars' median width) is checked against the stellar locus of
/// the brightest detections: a warp passes with the default tolerance, and with a tolerance
/// half its own offset it is rejected `seeing_off_locus`, naming both widths.
/// One [`warp`] (WCS rotated by `rotation`, stars of `seed`) in a scratch folder `name`, and
/// a function that measures it with a configuration into a subfolder and reads back `table`.
fn one_warp(
    name: &str,
    rotation: f64,
    seed: u64,
    table: &'static str,
) -> impl Fn(&Config, &str) -> Vec<RecordBatch> {
    let dir = scratch(name);
    let w = warp(rotation, false, seed);
    w.write(&dir.join("w0.fits"), 2, 0).unwrap();
    let line = manifest_line("w0.fits", w.target.as_ref().unwrap());
    std::fs::write(dir.join("manifest.csv"), format!("{HEADER}\n{line}\n")).unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    move |cfg: &Config, sub: &str| {
        let out = dir.join(sub);
        run(&m, cfg, &RunInputs::default(), &opts(&out), &|_| {}).unwrap();
        read_table(&out.join(table))
    }
}

#[test]
fn a_seeing_off_the_stellar_locus_is_a_named_rejection() {
    let measure = one_warp("locus", 0.2, 5, "images");
    let images = measure(&Config::default(), "defaults");
    assert_eq!(strings(&images, "status"), ["ok"]);
    let (fwhm, locus) = (
        floats(&images, "fwhm_px")[0].unwrap(),
        floats(&images, "fwhm_locus_px")[0].unwrap(),
    );
    let offset = (fwhm / locus - 1.0).abs();
    assert!(offset > 0.0 && offset < 0.05, "{fwhm} vs {locus}");
    let mut cfg = Config::default();
    cfg.detection.max_seeing_locus_offset = offset / 2.0;
    let images = measure(&cfg, "strict");
    assert_eq!(strings(&images, "status"), ["seeing_off_locus"]);
    let reason = &strings(&images, "reason")[0];
    for part in [
        format!("seeing {fwhm:.2} px"),
        format!("locus {locus:.2} px"),
    ] {
        assert!(reason.contains(&part), "{part}: {reason}");
    }
}

#[test]
fn too_few_empty_places_fall_back_to_the_parametric_null_and_say_so() {
    let measure = one_warp("fallback", 0.1, 8, "binary_fit");
    let fits = measure(&Config::default(), "defaults");
    assert_eq!(strings(&fits, "null_method"), ["injection"]);
    let draws = |b: &[RecordBatch]| values::<Int32Type>(b, "null_draws")[0];
    assert!(draws(&fits).unwrap() >= 5);
    // An injection site's box must be as flat as a fit that explains its pixels: at a
    // reduced χ² of 10⁻⁶ none is, so no single can be injected anywhere.
    let mut cfg = Config::default();
    cfg.binary_fit.max_reduced_chi2 = 1e-6;
    // All the draws at once, so that the count says the fallback drew them all.
    cfg.binary_fit.calibration.first_draws = 0;
    let fits = measure(&cfg, "crowded");
    assert_eq!(strings(&fits, "null_method"), ["parametric"]);
    assert_eq!(draws(&fits), Some(24));
    assert!(floats(&fits, "p_single")[0].is_some());
}
