//! Injection–recovery pinned on clear cases, end to end through FITS and `measure`: a bright
//! binary resolvable by both techniques (3 px across the motion, 0.5 mag) is flagged by both;
//! a bright solitary target of the same images is flagged by neither.

use binast::core::{Config, Survey};
use binast::kernels::noise::PoissonMethod;
use binast::kernels::psf::Companion;
use binast::pipeline::{Manifest, RunInputs, RunOptions, run};
use binast::sim::baseline::{BaselineSpec, run_configuration};

use crate::pipeline::{floats, read_table, scratch, strings, warp};

#[test]
fn a_resolvable_binary_is_recovered_and_a_bright_single_is_not_flagged() {
    let dir = scratch("recovery");
    let mut text = String::from(
        "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,vmag\n",
    );
    for i in 0..12u64 {
        let binary = i % 2 == 1;
        let mut w = warp(0.3 * i as f64, i % 3 == 0, 100 + i);
        let t = w.target.as_mut().unwrap();
        if binary {
            t.companion = Some(Companion {
                separation: 3.0,
                position_angle: std::f64::consts::FRAC_PI_2,
                contrast_mag: 0.5,
            });
        }
        let t = *t;
        w.write(&dir.join(format!("w{i}.fits")), 9, i).unwrap();
        text.push_str(&format!(
            "w{i}.fits,{},{},{},{},{},14.5\n",
            if binary { "BIN" } else { "SINGLE" },
            t.ra_deg,
            t.dec_deg,
            t.dra_cosdec_arcsec_per_hr,
            t.ddec_arcsec_per_hr
        ));
    }
    std::fs::write(dir.join("m.csv"), text).unwrap();
    let mut spec = BaselineSpec::paper(Survey::ps1());
    spec.iterations = 20_000;
    spec.poisson = PoissonMethod::Normal { min_lambda: 1000.0 };
    let maps = vec![run_configuration(&spec, 0, 5000.0, 4.5, &|_| {}).unwrap()];
    let m = Manifest::read(&dir.join("m.csv")).unwrap();
    let opts = RunOptions::new(dir.join("out")).chunk_rows(64);
    let s = run(
        &m,
        &Config::default(),
        &RunInputs {
            baselines: Some(&maps),
            ..RunInputs::default()
        },
        &opts,
        &|_| {},
    )
    .unwrap();
    assert_eq!(s.status.get("ok"), Some(&12), "{s:?}");

    let major = read_table(&dir.join("out/major_axis"));
    let (tid, count, mean, res) = (
        strings(&major, "target_id"),
        floats(&major, "bin_count"),
        floats(&major, "mean_bin_count"),
        floats(&major, "residual_rad"),
    );
    let cross = read_table(&dir.join("out/crosstrack"));
    let (ctid, chi2) = (strings(&cross, "target_id"), floats(&cross, "chi2"));
    let hit = |k: usize| count[k].is_some_and(|c| c < 0.10 * mean[k].unwrap());
    let (mut bin_hits, mut single_hits) = (0, 0);
    for k in 0..tid.len() {
        if tid[k] == "BIN" {
            bin_hits += hit(k) as usize;
        } else {
            single_hits += hit(k) as usize;
            // Photon noise alone: σ ≈ 0.06 rad for these stamps (paper checks), so 0.3 is 5σ.
            assert!(res[k].unwrap().abs() < 0.3, "single residual {:?}", res[k]);
        }
    }
    let single_max = (0..ctid.len())
        .filter(|&k| ctid[k] == "SINGLE")
        .map(|k| chi2[k].unwrap())
        .fold(0.0, f64::max);
    let bin_min = (0..ctid.len())
        .filter(|&k| ctid[k] == "BIN")
        .map(|k| chi2[k].unwrap())
        .fold(f64::INFINITY, f64::min);
    println!(
        "major-axis hits: binaries {bin_hits}/6, singles {single_hits}/6; χ² singles ≤ {single_max:.2}, binaries ≥ {bin_min:.2}"
    );
    assert_eq!(
        single_hits, 0,
        "a bright single was flagged by technique (i)"
    );
    assert!(
        bin_hits >= 5,
        "binaries recovered by technique (i): {bin_hits}/6"
    );
    assert!(
        bin_min > 3.0 * single_max,
        "technique (ii): binaries ≥ {bin_min}, singles ≤ {single_max}"
    );
}
