//! The synthetic survey: deterministic for any thread count, PS1-like files, truth that matches
//! what was drawn, and a survey `measure` accounts for row by row.

use std::path::{Path, PathBuf};

use binast::core::{Config, Survey};
use binast::fits::mask::{MaskKind, mask_kind};
use binast::fits::{HduSelector, ImageMeta, read_image};
use binast::pipeline::{Manifest, RunInputs, RunOptions, StaticSources, run};
use binast::sim::survey::{SurveySpec, write_survey};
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
