//! The synthetic survey: deterministic for any thread count, PS1-like files, truth that matches
//! what was drawn, and a survey `measure` accounts for row by row.

use std::path::{Path, PathBuf};

use binast::core::{Config, Survey};
use binast::fits::mask::{MaskKind, mask_kind};
use binast::fits::{HduSelector, ImageMeta, read_image};
use binast::pipeline::{Manifest, RunInputs, RunOptions, StaticSources, run};
use binast::sim::survey::{PsfFamily, SurveySpec, write_survey};
use binast::table::read_parquet;

use crate::pipeline::scratch;

fn spec() -> SurveySpec {
    SurveySpec {
        targets: 4,
        images_per_target: 2,
        size: 384,
        // Dense fields, so that a small image still holds ten qualifying stars.
        stars_per_image: 2000.0,
        binary_fraction: 0.5,
        survey: Survey::ps1(),
        psf: PsfFamily::Moffat,
        seed: 11,
    }
}

fn files(d: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out: Vec<(PathBuf, Vec<u8>)> = crate::pipeline::walk(d)
        .into_iter()
        .map(|q| {
            (
                q.strip_prefix(d).unwrap().to_path_buf(),
                std::fs::read(&q).unwrap(),
            )
        })
        .collect();
    out.sort();
    out
}

#[test]
fn survey_is_deterministic_and_measurable() {
    let dir = scratch("survey");
    let write = |threads: usize, sub: &str| {
        let out = dir.join(sub);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| write_survey(&spec(), &out, &|| {}).unwrap());
        out
    };
    let (a, b) = (write(1, "a"), write(2, "b"));
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(
        fa.len(),
        8 * 3 + 4,
        "3 FITS per image + manifest, catalogue, targets, truth"
    );
    assert!(fa == fb, "1 and 2 threads wrote different surveys");

    let (_, truth) = read_parquet(&a.join("truth.parquet")).unwrap();
    assert_eq!(truth.iter().map(|b| b.num_rows()).sum::<usize>(), 8);
    let img = read_image(
        &a.join("warps/T00000_e00.fits"),
        &HduSelector::Auto,
        1 << 20,
    )
    .unwrap();
    let meta = ImageMeta::from_header(&img.header);
    assert!(meta.exptime_s.is_some() && meta.mjd_start.is_some() && meta.filter.is_some());
    assert!(meta.gain.is_some() && meta.saturate_dn.is_some() && meta.zero_point.is_some());
    let mask = read_image(
        &a.join("warps/T00000_e00.mask.fits"),
        &HduSelector::Auto,
        1 << 20,
    )
    .unwrap();
    assert_eq!(
        mask_kind(&mask.header, &img.header, &Config::default().mask),
        MaskKind::Bits { bits: 297 }
    );

    let m = Manifest::read(&a.join("manifest.csv")).unwrap();
    assert_eq!(m.rows.len(), 8);
    let cat = StaticSources::read_csv(&a.join("catalog.csv")).unwrap();
    assert!(cat.len() > 8);
    let opts = RunOptions::new(a.join("out")).chunk_rows(64);
    let inputs = RunInputs {
        catalog: Some(&cat),
        ..RunInputs::default()
    };
    let s = run(&m, &Config::default(), &inputs, &opts, &|_| {}).unwrap();
    assert_eq!(s.status.values().sum::<usize>(), 8, "{s:?}");
    assert!(s.status.get("ok").copied().unwrap_or(0) >= 4, "{s:?}");
}

/// Issue 12 item 10: the truth's `contaminant` flag is the rule `measure` applies — the
/// pipeline's own contamination search over the catalogue written, for every image —
/// including field stars that happen to fall within 3″ of the target.
#[test]
fn truth_contamination_is_the_rule_measure_applies() {
    let dir = scratch("survey-contamination");
    let spec = SurveySpec {
        targets: 30,
        images_per_target: 2,
        size: 128,
        stars_per_image: 300.0,
        seed: 5,
        ..spec()
    };
    write_survey(&spec, &dir, &|| {}).unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let cat = StaticSources::read_csv(&dir.join("catalog.csv")).unwrap();
    let (_, truth) = read_parquet(&dir.join("truth.parquet")).unwrap();
    let col = |name: &str| -> Vec<String> {
        use datafusion::arrow::array::{Array, StringArray};
        use datafusion::arrow::datatypes::DataType;
        let mut out = Vec::new();
        for b in &truth {
            let a = b.column_by_name(name).unwrap();
            let a = datafusion::arrow::compute::cast(a, &DataType::Utf8).unwrap();
            let a = a.as_any().downcast_ref::<StringArray>().unwrap();
            out.extend((0..a.len()).map(|i| a.value(i).to_string()));
        }
        out
    };
    let flagged: std::collections::HashMap<String, bool> = col("image_id")
        .into_iter()
        .zip(col("contaminant").into_iter().map(|v| v == "true"))
        .collect();
    let cfg = Config::default().contamination;
    let mut disagree = Vec::new();
    for r in m.rows.iter().map(|r| r.as_ref().unwrap()) {
        let rule = !cat
            .contaminants(r.ra_deg, r.dec_deg, r.vmag, &cfg)
            .is_empty();
        if rule != flagged[&r.image_path] {
            disagree.push(format!("{}: rule {rule}, truth {}", r.image_path, !rule));
        }
    }
    let n_flagged = flagged.values().filter(|&&f| f).count();
    assert!(disagree.is_empty(), "{disagree:?}");
    assert!(
        (3..=57).contains(&n_flagged),
        "{n_flagged} of 60 flagged: the check needs both kinds"
    );
}

/// Issue 12 item 10: companions lie in every direction relative to the motion (the line of
/// nodes is drawn at random), so |sin PA| of the companion from the (westward) motion has the
/// median of a uniform direction, sin 45° ≈ 0.71 (with the line of nodes east–west it was
/// 0.46).
#[test]
fn companions_lie_in_every_direction_relative_to_the_motion() {
    use binast::sim::survey::draw_target;
    let s = SurveySpec {
        binary_fraction: 1.0,
        ..spec()
    };
    let mut sins: Vec<f64> = (0..4000)
        .filter_map(|k| {
            let orbit = draw_target(&s, k).companion?;
            let (east, north) = orbit.offset_arcsec(56_000.0 + 0.37 * k as f64);
            // The motion is westward (−east) within ±0.3 rad; use due west.
            (east.hypot(north) > 0.0)
                .then(|| (north.atan2(east) - std::f64::consts::PI).sin().abs())
        })
        .collect();
    sins.sort_by(f64::total_cmp);
    let median = sins[sins.len() / 2];
    assert!(sins.len() == 4000, "every target a binary");
    assert!((median - 0.707).abs() < 0.03, "median |sin PA| {median:.3}");
}

/// Decisions 62 and 65: the staged calibration gives every image exactly the values of an
/// unstaged run of the draws it got (the same draws, and from `null_draws` on the same
/// replicate stream): it stops
/// after the first draws only where `p_single` is above `stop_above_p`, after `null_draws`
/// only where it is above `candidate_below_p`, and gives the rest `candidate_draws`. The
/// survey holds all three kinds, so the test sees each.
#[test]
fn staged_calibration_stops_only_where_p_is_high_and_keeps_every_value_exact() {
    use datafusion::arrow::datatypes::Int32Type;

    use crate::pipeline::{floats, read_table, values};
    let dir = scratch("survey-staged");
    let spec = SurveySpec {
        targets: 6,
        images_per_target: 2,
        seed: 23,
        ..spec()
    };
    write_survey(&spec, &dir, &|| {}).unwrap();
    let m = Manifest::read(&dir.join("manifest.csv")).unwrap();
    let measure = |cfg: &Config, sub: &str| {
        let out = dir.join(sub);
        run(
            &m,
            cfg,
            &RunInputs::default(),
            &RunOptions::new(&out),
            &|_| {},
        )
        .unwrap();
        read_table(&out.join("binary_fit"))
    };
    let staged_cfg = Config::default();
    let c = staged_cfg.binary_fit.calibration.clone();
    assert!(
        c.first_draws > 0 && c.first_draws < c.null_draws && c.candidate_draws > c.null_draws,
        "three stages are the default"
    );
    let unstaged = |n: usize| {
        let mut cfg = Config::default();
        let u = &mut cfg.binary_fit.calibration;
        (u.null_draws, u.first_draws, u.candidate_draws) = (n, 0, 0);
        cfg
    };
    let staged = measure(&staged_cfg, "staged");
    let runs: Vec<(usize, f64, Vec<_>)> = [
        (c.first_draws, c.stop_above_p),
        (c.null_draws, c.candidate_below_p),
        (c.candidate_draws, -1.0),
    ]
    .into_iter()
    .map(|(n, stop)| (n, stop, measure(&unstaged(n), &format!("all{n}"))))
    .collect();
    let draws = |b: &[_]| values::<Int32Type>(b, "null_draws");
    let same_bits = |a: Option<f64>, b: Option<f64>| a.map(f64::to_bits) == b.map(f64::to_bits);
    for col in ["delta_chi2", "chi2_single", "separation_px"] {
        let (a, b) = (floats(&staged, col), floats(&runs[2].2, col));
        assert!(
            a.iter().zip(&b).all(|(x, y)| same_bits(*x, *y)),
            "{col} changed"
        );
    }
    let n_staged = draws(&staged);
    let mut seen = [0usize; 3];
    for (k, ns) in n_staged.iter().enumerate() {
        let Some(ns) = *ns else {
            assert_eq!(
                draws(&runs[2].2)[k],
                None,
                "row {k}: calibrated in one run only"
            );
            continue;
        };
        // The stage it stopped at: the smallest whose unstaged run made as many draws.
        let stage = (0..3)
            .find(|&s| draws(&runs[s].2)[k] == Some(ns))
            .unwrap_or_else(|| panic!("row {k}: {ns} draws, as no unstaged run"));
        seen[stage] += 1;
        let (_, stop, ref run) = runs[stage];
        let more = stage < 2 && draws(&runs[stage + 1].2)[k] > Some(ns);
        // A first stage that could have gone on has a replicate stream of its own: only
        // its draws' values are an unstaged run's.
        let cols: &[&str] = if stage == 0 && more {
            &["p_empirical", "null_mean", "null_scale", "null_dof"]
        } else {
            &[
                "p_single",
                "p_single_err",
                "p_empirical",
                "null_mean",
                "null_scale",
                "null_dof",
            ]
        };
        for &col in cols {
            let (a, b) = (floats(&staged, col)[k], floats(run, col)[k]);
            assert!(same_bits(a, b), "row {k}: {col} {a:?} against {b:?}");
        }
        if more {
            let p = floats(&staged, "p_single")[k].unwrap();
            assert!(p > stop, "row {k}: stopped at p_single {p} ≤ {stop}");
        }
        if stage == 2 {
            // It went on from `null_draws`, whose fit is the unstaged run's.
            let (_, stop, ref prev) = runs[1];
            let p = floats(prev, "p_single")[k];
            assert!(
                p.is_none_or(|p| p <= stop),
                "row {k}: went on from p_single {p:?} > {stop}"
            );
        }
    }
    assert!(seen.iter().all(|&n| n > 0), "rows per stage {seen:?}");
}
