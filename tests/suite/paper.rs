//! The paper's statements that the foundation kernels can already reproduce.

use binast::sim::paper_checks;

#[test]
fn fig6_binary_tilts_the_major_axis_by_about_half_a_radian() {
    // Paper §4.2, fig. 6: 1-mag contrast, 1.5 px separation, 2 px trail, companion at ±1 rad
    // from the trail → major-axis orientation ≈ ±0.5 rad; a single asteroid stays at 0.
    let r = paper_checks::run(200, 7).unwrap();
    let single = &r.residuals[0].residual;
    let plus = &r.residuals[1].residual;
    let minus = &r.residuals[2].residual;
    assert!(single.median.abs() < 0.03, "{single:?}");
    assert!(single.q84 - single.q16 < 0.3, "{single:?}");
    assert!((0.4..0.8).contains(&plus.median), "{plus:?}");
    assert!((-0.8..-0.4).contains(&minus.median), "{minus:?}");
    // Separable from singles: the binary's 16–84 % band clears the single's.
    assert!(plus.q16 > single.q84 && minus.q84 < single.q16);
    // Against a baseline: the binary is nearly always a hit, singles rarely.
    assert!(r.hits.binary_hit_rate[0] > 0.9, "{:?}", r.hits);
    assert!(r.hits.single_hit_rate[0] < 0.05, "{:?}", r.hits);
    // Cross-track: a 1-mag binary one FWHM across the track is far outside the singles.
    assert!(r.chi2_binary.q16 > 10.0 * r.chi2_single_q99, "{r:?}");
}

#[test]
fn demo_runs_the_whole_chain_from_the_cli() {
    let dir = crate::pipeline::scratch("demo");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_binast"))
        .args(["demo", "--realisations", "20", "--size", "tiny", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for want in [
        "images in",
        "accepted",
        "field-star ellipticity filter 0.01",
        "completeness",
        "false-positive rate",
        "report:",
    ] {
        assert!(text.contains(want), "`{want}` missing from:\n{text}");
    }
    assert!(dir.join("report/report.html").is_file());
    // The gallery: technique (iii)'s strongest image as pictures (the demo's seed has hits).
    let html = std::fs::read_to_string(dir.join("report/report.html")).unwrap();
    assert!(dir.join("report/figures/gallery_1.svg").is_file());
    assert!(html.contains("Gallery") && html.contains("data − binary"));
    assert!(dir.join("data/images/shard=0").is_dir() && dir.join("data/truth.parquet").is_file());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_binast"))
        .args(["demo", "--realisations", "20", "--json"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["realisations"], 20);
}
