//! The command line, end to end: each test runs the built `binast` binary.

use std::process::Command;

/// Runs the built binary: (success, stdout, stderr).
pub fn binast(args: &[&str]) -> (bool, String, String) {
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

/// `binast manifest` places a synthetic warp on the real Ceres ephemeris, and `binast
/// measure` turns the manifest into the measurement tables, accounting for every row.
#[test]
fn manifest_then_measure_from_the_command_line() {
    use binast::orbit::horizons;
    let dir = crate::pipeline::scratch("cli-manifest");
    let eph_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/horizons/ceres_ephemerides_range.txt");
    let eph = horizons::parse(&std::fs::read_to_string(&eph_path).unwrap()).unwrap();
    // Mid-exposure at JD 2459745.5 (between two tabulated days).
    let mid_jd = 2459745.5;
    let at = eph.at(mid_jd).unwrap();
    let mut w = crate::pipeline::warp(0.4, true, 21);
    w.centre_deg = (at.ra_deg + 4.0 / 3600.0, at.dec_deg);
    w.mjd = mid_jd - 2_400_000.5 - w.exptime_s / 2.0 / 86400.0;
    w.target = Some(binast::sim::synthetic_warp::TargetSpec {
        ra_deg: at.ra_deg,
        dec_deg: at.dec_deg,
        dra_cosdec_arcsec_per_hr: at.dra_cosdec_arcsec_per_hr,
        ddec_arcsec_per_hr: at.ddec_arcsec_per_hr,
        amplitude_dn: 4000.0,
        companion: None,
    });
    std::fs::create_dir_all(dir.join("warps")).unwrap();
    w.write(&dir.join("warps/a.fits"), 3, 0).unwrap();
    // A second epoch outside the ephemeris span is reported, not placed.
    let mut late = w.clone();
    late.mjd += 400.0;
    late.write(&dir.join("warps/b.fits"), 3, 1).unwrap();
    let pattern = format!("{}/warps/*.fits", dir.display());
    let manifest = dir.join("manifest.csv");
    let (ok, out, err) = binast(&[
        "manifest",
        "--images",
        &pattern,
        "--horizons",
        eph_path.to_str().unwrap(),
        "--out",
        manifest.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("1 placed, 1 not placed"), "{out}");
    assert!(
        out.contains("b.fits") && out.contains("outside every ephemeris"),
        "{out}"
    );
    let m = binast::pipeline::Manifest::read(&manifest).unwrap();
    let r = m.rows[0].as_ref().unwrap();
    assert_eq!(r.image_path, "warps/a.fits");
    assert!(r.target_id.contains("Ceres"));
    assert!((r.ra_deg - at.ra_deg).abs() < 1e-9 && (r.dec_deg - at.dec_deg).abs() < 1e-9);
    assert!((r.dra_cosdec_arcsec_per_hr - at.dra_cosdec_arcsec_per_hr).abs() < 1e-9);

    let out_dir = dir.join("tables");
    let (ok, out, err) = binast(&[
        "measure",
        "--manifest",
        manifest.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--threads",
        "2",
        "--stage-times",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("measured 1 image(s)") && out.contains("ok"),
        "{out}"
    );
    for t in binast::table::measurements::TABLES {
        assert!(
            out_dir
                .join(t)
                .join("shard=0/part-000000.parquet")
                .is_file(),
            "{t}"
        );
    }
    // --stage-times: every stage's wall-clock time, and none of it in the tables.
    assert!(out.contains("time per stage over 1 image(s)"), "{out}");
    for stage in binast::pipeline::measure::clock::Stage::ALL {
        let line = out
            .lines()
            .find(|l| l.trim_start().starts_with(stage.name()))
            .unwrap_or_else(|| panic!("no line for {}: {out}", stage.name()));
        let ms: f64 = line[2 + stage.name().len()..]
            .split_whitespace()
            .nth(2)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        assert!(ms >= 0.0, "{line}");
    }
    let untimed = dir.join("untimed");
    let (ok, _, err) = binast(&[
        "measure",
        "--manifest",
        manifest.to_str().unwrap(),
        "--out",
        untimed.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    for t in binast::table::measurements::TABLES {
        let part = |d: &std::path::Path| {
            std::fs::read(d.join(t).join("shard=0/part-000000.parquet")).unwrap()
        };
        assert_eq!(part(&out_dir), part(&untimed), "{t}");
    }
    // Again without --resume: refused, nothing overwritten.
    let (ok, _, err) = binast(&[
        "measure",
        "--manifest",
        manifest.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("--resume"), "{err}");
    let (ok, out, _) = binast(&[
        "measure",
        "--manifest",
        manifest.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--resume",
    ]);
    assert!(
        ok && out.contains("1 kept from the interrupted run"),
        "{out}"
    );
    // Shards: two runs into one folder, Hive partitions shard=0 and shard=1.
    let sharded = dir.join("sharded");
    for s in ["0/2", "1/2"] {
        let (ok, _, err) = binast(&[
            "measure",
            "--manifest",
            manifest.to_str().unwrap(),
            "--out",
            sharded.to_str().unwrap(),
            "--shard",
            s,
        ]);
        assert!(ok, "{err}");
    }
    assert!(sharded.join("images/shard=1").is_dir());
    // With baselines, technique (i) rows carry their hex cell; with a catalogue, a static
    // source 1″ from the target, 2 mag fainter, rejects the image.
    let b = dir.join("b.parquet");
    let (ok, _, err) = binast(&[
        "baseline",
        "--out",
        b.to_str().unwrap(),
        "--amplitudes-dn",
        "4000",
        "--fwhm-px",
        "4.5",
        "--iterations",
        "3000",
    ]);
    assert!(ok, "{err}");
    let cat = dir.join("cat.csv");
    std::fs::write(
        &cat,
        format!(
            "ra,dec,mag,flags\n{},{},17,\n{},{},15,sso\n",
            at.ra_deg,
            at.dec_deg + 1.0 / 3600.0,
            at.ra_deg,
            at.dec_deg
        ),
    )
    .unwrap();
    let with = dir.join("with");
    let (ok, out, err) = binast(&[
        "measure",
        "--manifest",
        manifest.to_str().unwrap(),
        "--out",
        with.to_str().unwrap(),
        "--baselines",
        b.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("ok"), "{out}");
    let major = crate::pipeline::read_table(&with.join("major_axis"));
    assert_eq!(crate::pipeline::strings(&major, "flag"), ["ok"]);
    let count = crate::pipeline::floats(&major, "bin_count")[0];
    let mean = crate::pipeline::floats(&major, "mean_bin_count")[0].unwrap();
    assert!(count.is_some() && mean > 0.0, "{count:?} {mean}");
    let contaminated = dir.join("contaminated");
    let (ok, out, err) = binast(&[
        "measure",
        "--manifest",
        manifest.to_str().unwrap(),
        "--out",
        contaminated.to_str().unwrap(),
        "--catalog",
        cat.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("contaminated"), "{out}");
    // A manifest without the required columns is a clear error.
    std::fs::write(dir.join("bad.csv"), "image_path,ra_deg\nx.fits,1\n").unwrap();
    let (ok, _, err) = binast(&[
        "measure",
        "--manifest",
        dir.join("bad.csv").to_str().unwrap(),
        "--out",
        dir.join("x").to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("missing column") && err.contains("target_id"),
        "{err}"
    );
}

/// `binast sql` over tables written by `measure`: the catalog, formats, and errors.
#[test]
fn sql_over_measured_tables() {
    let dir = crate::pipeline::scratch("cli-sql");
    let mut text = String::from(
        "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,vmag\n",
    );
    for i in 0..3u64 {
        let w = crate::pipeline::warp(0.7 * i as f64, i == 1, 40 + i);
        let t = w.target.unwrap();
        w.write(&dir.join(format!("w{i}.fits")), 5, i).unwrap();
        text.push_str(&format!(
            "w{i}.fits,T{},{},{},{},{},15\n",
            i % 2,
            t.ra_deg,
            t.dec_deg,
            t.dra_cosdec_arcsec_per_hr,
            t.ddec_arcsec_per_hr
        ));
    }
    text.push_str("missing.fits,T9,1,1,1,1,15\n");
    std::fs::write(dir.join("m.csv"), text).unwrap();
    let data = dir.join("data");
    let (ok, _, err) = binast(&[
        "measure",
        "--manifest",
        dir.join("m.csv").to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let d = data.to_str().unwrap();
    let catalog = concat!(env!("CARGO_MANIFEST_DIR"), "/sql");
    // The built-in catalog lists the same queries.
    let (ok, builtin, _) = binast(&["sql", "--list"]);
    assert!(ok && builtin.contains("selection_effects"), "{builtin}");

    let (ok, out, err) = binast(&["sql", "--list", "--catalog", catalog]);
    assert!(ok, "{err}");
    assert!(
        out.contains("crosstrack_thresholds") && out.contains("major_axis_candidates"),
        "{out}"
    );

    let (ok, out, err) = binast(&[
        "sql",
        "--data",
        d,
        "--catalog",
        catalog,
        "--name",
        "image_status",
        "--format",
        "csv",
    ]);
    assert!(ok, "{err}");
    assert!(out.starts_with("status,n_images,fraction\n"), "{out}");
    assert!(
        out.contains("ok,3,0.75") && out.contains("file_missing,1,0.25"),
        "{out}"
    );

    let (ok, out, err) = binast(&[
        "sql",
        "--data",
        d,
        "SELECT count(*) AS n, count(DISTINCT shard) AS shards FROM images",
        "--format",
        "json",
    ]);
    assert!(ok, "{err}");
    assert_eq!(out.trim(), r#"{"n":4,"shards":1}"#);

    let (ok, out, err) = binast(&[
        "sql",
        "--data",
        d,
        "SELECT 'a|b' AS label, count(*) AS n FROM images",
        "--format",
        "markdown",
    ]);
    assert!(ok, "{err}");
    assert_eq!(out, "| label | n |\n|---|---|\n| a\\|b | 4 |\n");

    let (ok, out, err) = binast(&[
        "sql",
        "--data",
        d,
        "SELECT target_id, count(*) AS n FROM stars JOIN images USING (row) GROUP BY target_id ORDER BY target_id",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("| target_id |") && out.contains("T0"), "{out}");

    let pq = dir.join("t.parquet");
    let (ok, _, err) = binast(&[
        "sql",
        "--data",
        d,
        "--catalog",
        catalog,
        "--name",
        "crosstrack_thresholds",
        "--format",
        "parquet",
        "--output",
        pq.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (_, b) = binast::table::read_parquet(&pq).unwrap();
    assert_eq!(b[0].num_rows(), 1);

    // A syntax error points at its position; writing is refused without --allow-write.
    let (ok, _, err) = binast(&["sql", "--data", d, "SELECT status\nFROM images WHER x"]);
    assert!(
        !ok && err.contains("   2 | FROM images WHER x") && err.contains('^'),
        "{err}"
    );
    let (ok, _, err) = binast(&["sql", "--data", d, "CREATE TABLE x AS SELECT 1"]);
    assert!(!ok && err.contains("read-only"), "{err}");
    let (ok, _, err) = binast(&[
        "sql",
        "--data",
        d,
        "--allow-write",
        "COPY (SELECT 1 AS x) TO '/tmp/binast-escape.csv'",
    ]);
    assert!(!ok && err.contains("outside the data folder"), "{err}");
    let (ok, _, err) = binast(&[
        "sql",
        "--data",
        d,
        "--allow-write",
        "COPY (SELECT 1 AS x) TO '../escape.csv'",
    ]);
    assert!(!ok && err.contains("outside the data folder"), "{err}");
    let (ok, _, err) = binast(&[
        "sql",
        "--data",
        d,
        "--allow-write",
        "COPY (SELECT 1 AS x) TO 'exports/one.csv'",
    ]);
    assert!(ok, "{err}");
    assert!(
        data.join("exports/one.csv").exists(),
        "relative COPY targets land in the data folder"
    );
    // Reading a table outside the folder is fine; inserting into it, or copying through a
    // symbolic link that leads out, is not.
    let outside = dir.join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    std::fs::write(outside.join("x.csv"), "x\n1\n").unwrap();
    let ext = format!(
        "CREATE EXTERNAL TABLE ext (x BIGINT) STORED AS CSV LOCATION '{}/' OPTIONS ('format.has_header' 'true');",
        outside.display()
    );
    let (ok, out, err) = binast(&[
        "sql",
        "--data",
        d,
        "--allow-write",
        "--format",
        "csv",
        &format!("{ext} SELECT sum(x) AS s FROM ext"),
    ]);
    assert!(ok && out.contains("s\n1"), "{out} {err}");
    let (ok, _, err) = binast(&[
        "sql",
        "--data",
        d,
        "--allow-write",
        &format!("{ext} INSERT INTO ext VALUES (2)"),
    ]);
    assert!(
        !ok && err.contains("INSERT INTO ext") && err.contains("outside the data folder"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_dir(&outside).unwrap().count(),
        1,
        "nothing written outside"
    );
    std::os::unix::fs::symlink(&outside, data.join("link")).unwrap();
    let (ok, _, err) = binast(&[
        "sql",
        "--data",
        d,
        "--allow-write",
        "COPY (SELECT 1 AS x) TO 'link/escape.csv'",
    ]);
    assert!(!ok && err.contains("outside the data folder"), "{err}");
    assert_eq!(
        std::fs::read_dir(&outside).unwrap().count(),
        1,
        "nothing written outside"
    );
    std::fs::remove_file(data.join("link")).unwrap();
    let (ok, _, err) = binast(&["sql", "--data", d, "--name", "nope", "--catalog", catalog]);
    assert!(!ok && err.contains("no query `nope`"), "{err}");

    // The prompt, fed through a pipe: dot commands, a statement over three lines, an error
    // that does not end the session but makes the exit non-zero, a catalog question in CSV,
    // and nothing after .quit.
    let script = ".tables\n.schema binary_fit\nSELECT status,\n  count(*) AS n\nFROM images GROUP BY status ORDER BY status;\nSELECT nope FROM images;\n.format csv\n.run image_status\n.quit\nSELECT 'after quit' AS x;\n";
    let (ok, out, err) = binast_stdin(&["sql", "--data", d], script);
    assert!(!ok && err.contains("1 of 3 statements failed"), "{err}");
    assert!(
        out.contains("tables: ")
            && out.contains("binary_fit")
            && out.contains("major_axis_anomalies"),
        "{out}"
    );
    assert!(
        out.lines()
            .any(|l| l.contains("flux_dn") && l.contains("[DN]") && l.contains("single fit: flux")),
        "the schema shows units and descriptions: {out}"
    );
    assert!(
        out.lines()
            .any(|l| l.contains("file_missing") && l.contains("| 1 ")),
        "the multi-line statement ran: {out}"
    );
    assert!(err.contains("nope"), "the error is reported: {err}");
    assert!(out.contains("status,n_images,fraction\n"), "{out}");
    assert!(!out.contains("after quit"), "{out}");
    let (ok, out, err) = binast_stdin(&["sql", "--data", d], "SELECT 41 + 1 AS x;\n");
    assert!(
        ok && out.contains("42"),
        "a script without errors exits 0: {err}"
    );
    let (ok, _, err) = binast(&["sql"]);
    assert!(
        !ok && err.contains("--data DIR alone for the prompt"),
        "{err}"
    );
}

/// binast with `input` on its standard input (a pipe, not a terminal).
fn binast_stdin(args: &[&str], input: &str) -> (bool, String, String) {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_binast"))
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run binast");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().expect("wait for binast");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
