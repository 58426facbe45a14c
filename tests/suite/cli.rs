//! The command line, end to end: each test runs the built `binast` binary.

use std::process::Command;

fn binast(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_binast"))
        .args(args)
        .output()
        .expect("run binast");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(args: &[&str]) -> serde_json::Value {
    let (ok, out, err) = binast(args);
    assert!(ok, "binast {args:?} failed: {err}");
    assert_eq!(out.lines().count(), 1, "one JSON object on one line: {out}");
    serde_json::from_str(&out).unwrap()
}

#[test]
fn physics_trail_reproduces_the_papers_opposition_trails() {
    // Paper §3.1 (PS1, 45 s): 2 px (0.54″) at 2 au, 1.5 px (0.39″) at 3 au.
    let t = json(&[
        "physics", "trail", "--a-au", "2", "--survey", "ps1", "--json",
    ]);
    assert!(
        (t["trail_arcsec"].as_f64().unwrap() - 0.54).abs() < 0.005,
        "{t}"
    );
    assert!((t["trail_px"].as_f64().unwrap() - 2.0).abs() < 0.1, "{t}");
    let t = json(&[
        "physics",
        "trail",
        "--a-au",
        "3",
        "--exptime-s",
        "45",
        "--pixel-scale-arcsec",
        "0.26",
        "--json",
    ]);
    assert!(
        (t["trail_arcsec"].as_f64().unwrap() - 0.39).abs() < 0.005,
        "{t}"
    );
    assert!((t["trail_px"].as_f64().unwrap() - 1.5).abs() < 0.05, "{t}");
    // Paper §4.2 (LSST, 15 s): 0.18″ at 2 au, 0.13″ at 3 au.
    let t = json(&[
        "physics", "trail", "--a-au", "2", "--survey", "lsst", "--json",
    ]);
    assert!(
        (t["trail_arcsec"].as_f64().unwrap() - 0.18).abs() < 0.005,
        "{t}"
    );
    let t = json(&[
        "physics", "trail", "--a-au", "3", "--survey", "lsst", "--json",
    ]);
    assert!(
        (t["trail_arcsec"].as_f64().unwrap() - 0.13).abs() < 0.005,
        "{t}"
    );
}

#[test]
fn physics_hill_reproduces_one_arcsec_at_half_hill_for_10_km() {
    let h = json(&[
        "physics",
        "hill",
        "--diameter-km",
        "10",
        "--type",
        "S",
        "--a-au",
        "3",
        "--json",
    ]);
    let half = h["half_hill_angle_arcsec"].as_f64().unwrap();
    assert!((half - 1.0).abs() < 0.05, "{h}");
    let h = json(&[
        "physics",
        "hill",
        "--diameter-km",
        "10",
        "--type",
        "C",
        "--a-au",
        "2",
        "--json",
    ]);
    assert!(
        (0.7..1.4).contains(&h["half_hill_angle_arcsec"].as_f64().unwrap()),
        "{h}"
    );
}

#[test]
fn physics_vmag_json_and_text() {
    let args = [
        "physics",
        "vmag",
        "--diameter-km",
        "10",
        "--type",
        "S",
        "--r-au",
        "2",
        "--delta-au",
        "1",
    ];
    let v = json(&[&args[..], &["--json"]].concat());
    assert!((v["vmag"].as_f64().unwrap() - 13.84).abs() < 0.01, "{v}");
    assert_eq!(v["reference_h_mag"].as_f64().unwrap(), 3.34);
    let (ok, out, _) = binast(&args);
    assert!(ok && out.contains("V = 13.84"), "{out}");
}

#[test]
fn bad_physics_input_is_a_clear_error() {
    let (ok, _, err) = binast(&[
        "physics",
        "hill",
        "--diameter-km=-3",
        "--type",
        "S",
        "--a-au",
        "2",
    ]);
    assert!(!ok && err.contains("diameter_km"), "{err}");
    let (ok, _, err) = binast(&["physics", "trail", "--a-au", "0.8"]);
    assert!(!ok && err.contains("a_au"), "{err}");
    let (ok, _, err) = binast(&[
        "physics",
        "hill",
        "--diameter-km",
        "3",
        "--type",
        "X",
        "--a-au",
        "2",
    ]);
    assert!(!ok && err.contains("spectral type"), "{err}");
    let (ok, _, err) = binast(&["physics", "trail", "--a-au", "2", "--survey", "hst"]);
    assert!(!ok && err.contains("unknown survey"), "{err}");
}

#[test]
fn config_defaults_round_trip_and_check() {
    let (ok, out, _) = binast(&["config", "--defaults"]);
    assert!(ok);
    assert!(out.contains("linearity_dn = 20000"), "{out}");
    let parsed = binast::core::Config::from_toml_str(&out).unwrap();
    assert_eq!(parsed, binast::core::Config::default());
    let (ok, out, _) = binast(&["config", "--defaults", "--survey", "lsst"]);
    assert!(ok && out.contains("name = \"lsst\""), "{out}");

    let dir = std::env::temp_dir().join(format!("binast-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.toml");
    std::fs::write(&good, "[crosstrack]\nupscale = 4\n").unwrap();
    let (ok, out, _) = binast(&["config", "--check", good.to_str().unwrap()]);
    assert!(ok && out.contains("upscale = 4"), "{out}");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[crosstrack]\nupscal = 4\n").unwrap();
    let (ok, _, err) = binast(&["config", "--check", bad.to_str().unwrap()]);
    assert!(
        !ok && err.contains("bad.toml") && err.contains("upscal"),
        "{err}"
    );
    let (ok, _, err) = binast(&[
        "config",
        "--check",
        dir.join("missing.toml").to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("missing.toml"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn baseline_and_sensitivity_from_the_cli() {
    let dir = std::env::temp_dir().join(format!("binast-cli-bl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bl = dir.join("baselines.parquet");
    let (ok, out, err) = binast(&[
        "baseline",
        "--out",
        bl.to_str().unwrap(),
        "--amplitudes-dn",
        "5000",
        "--fwhm-px",
        "5",
        "--iterations",
        "4000",
        "--seed",
        "3",
        "--threads",
        "2",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("wrote") && out.contains("iterations/s"),
        "{out}"
    );
    let (maps, run) = binast::table::baselines::read(&bl).unwrap();
    assert_eq!(maps.len(), 1);
    assert_eq!(maps[0].counts.iter().sum::<u64>(), 4000);
    assert_eq!((run.survey.as_str(), run.seed), ("ps1", 3));

    let sens = dir.join("sens.parquet");
    let sens_cmd = |extra: &[&str]| {
        let base = [
            "simulate",
            "sensitivity",
            "--baselines",
            bl.to_str().unwrap(),
            "--out",
            sens.to_str().unwrap(),
        ];
        binast(&[&base[..], extra].concat())
    };
    let (ok, out, err) = sens_cmd(&[
        "--contrast-mag",
        "1",
        "--separation-px",
        "1.5",
        "--trail-px",
        "2",
        "--position-angle-rad",
        "1",
        "--realisations",
        "50",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("completeness"), "{out}");
    let (_, batches) = binast::table::read_parquet(&sens).unwrap();
    assert_eq!(
        batches.iter().map(|b| b.num_rows()).sum::<usize>(),
        2,
        "one row per hit fraction"
    );

    let (ok, _, err) = sens_cmd(&["--separation-px", "-1"]);
    assert!(!ok && err.contains("separation_px"), "{err}");

    // Bad input: a missing baselines file and an impossible iteration count are clear errors.
    let (ok, _, err) = binast(&[
        "simulate",
        "sensitivity",
        "--baselines",
        dir.join("nope.parquet").to_str().unwrap(),
        "--out",
        sens.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("nope.parquet"), "{err}");
    let (ok, _, err) = binast(&[
        "baseline",
        "--out",
        bl.to_str().unwrap(),
        "--iterations",
        "0",
    ]);
    assert!(!ok && err.contains("iterations"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn simulate_stamp_prints_spreads_as_json() {
    let v = json(&[
        "simulate",
        "stamp",
        "--fwhm-px",
        "5",
        "--trail-px",
        "2",
        "--trail-angle-rad",
        "0.4",
        "--companion-sep-px",
        "1.5",
        "--companion-angle-rad",
        "-1",
        "--contrast-mag",
        "1",
        "--realisations",
        "100",
        "--json",
    ]);
    assert_eq!(v["realisations"], 100);
    let r = v["residual_rad"]["median"].as_f64().unwrap();
    assert!((-0.8..-0.4).contains(&r), "{v}");
    for k in ["e1", "e2", "e", "theta_rad"] {
        assert!(
            v[k]["q16"].as_f64().unwrap() <= v[k]["q84"].as_f64().unwrap(),
            "{k}: {v}"
        );
    }
    let v = json(&[
        "simulate",
        "stamp",
        "--noise",
        "none",
        "--realisations",
        "3",
        "--json",
    ]);
    assert_eq!(
        v["residual_rad"]["q16"], v["residual_rad"]["q84"],
        "noise-free: no spread"
    );
}
