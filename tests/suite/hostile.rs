//! A hostile input corpus, generated here from one good warp by editing its bytes (no file is
//! hand-made): truncated files, impossible headers, non-finite pixels and exposure times,
//! singular WCSs, companions of the wrong size, and a manifest with bad numbers, duplicates and
//! escaping paths. `binast measure` must turn each into its named rejection, naming the file
//! (or the manifest line and column), never panic, and account for every row.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use binast::fits::write::{KeyValue, PixelType, write_image};
use ndarray::Array2;

use crate::cli::binast;
use crate::pipeline::{ints, read_table, scratch, strings, warp};

const CARD: usize = 80;
const BLOCK: usize = 2880;

/// Byte offset of the first card of the primary header whose keyword is `key`.
fn card_offset(bytes: &[u8], key: &str) -> Option<usize> {
    let want = format!("{key:<8}");
    (0..bytes.len() / CARD)
        .map(|i| i * CARD)
        .take_while(|&o| &bytes[o..o + 3] != b"END" || bytes[o + 3] != b' ')
        .find(|&o| bytes[o..o + 8] == *want.as_bytes())
}

/// An 80-byte card `KEY     = value`.
fn card(key: &str, value: &str) -> Vec<u8> {
    format!("{key:<8}= {value:<70}").into_bytes()[..CARD].to_vec()
}

/// The file with `key`'s value replaced (the card must exist).
fn set_card(bytes: &[u8], key: &str, value: &str) -> Vec<u8> {
    let o = card_offset(bytes, key).unwrap_or_else(|| panic!("no {key} card"));
    let mut b = bytes.to_vec();
    b[o..o + CARD].copy_from_slice(&card(key, value));
    b
}

/// Offset of the END card.
fn end_offset(bytes: &[u8]) -> usize {
    (0..bytes.len() / CARD)
        .map(|i| i * CARD)
        .find(|&o| bytes[o..o + CARD].starts_with(b"END     "))
        .expect("an END card")
}

/// The file with `extra` inserted after the `after` card (FITS wants NAXISn in order), the
/// header keeping its length (the END block must have a spare blank card).
fn insert_card(bytes: &[u8], after: &str, extra: &[u8]) -> Vec<u8> {
    let at = card_offset(bytes, after).unwrap_or_else(|| panic!("no {after} card")) + CARD;
    let end = end_offset(bytes);
    assert!((end + CARD) % BLOCK != 0, "END is the block's last card");
    let mut b = bytes.to_vec();
    b.copy_within(at..end + CARD, at + CARD);
    b[at..at + CARD].copy_from_slice(extra);
    b
}

/// The file with its END card blanked.
fn without_end(bytes: &[u8]) -> Vec<u8> {
    let o = end_offset(bytes);
    let mut b = bytes.to_vec();
    b[o..o + 3].copy_from_slice(b"   ");
    b
}

/// One corpus entry: manifest cells after the path, the expected status, and text the reason
/// must contain.
struct Case {
    file: String,
    extra: String,
    status: &'static str,
    reason_has: String,
}

fn case(file: &str, status: &'static str, reason_has: &str) -> Case {
    Case {
        file: file.into(),
        extra: String::new(),
        status,
        reason_has: reason_has.into(),
    }
}

/// Writes a variant of the good warp whose pixels `edit` changes, with `keys` edited.
fn write_variant(
    dir: &Path,
    name: &str,
    edit: impl Fn(&mut Array2<f64>),
    keys: impl Fn(&mut Vec<(&'static str, KeyValue)>),
) {
    let w = warp(0.4, true, 77);
    let (mut img, _) = w.render_noisy(5, 0).unwrap();
    edit(&mut img);
    let mut k = w.header_keys();
    keys(&mut k);
    write_image(&dir.join(name), &img, PixelType::Float32, &k).unwrap();
}

fn set_key(k: &mut [(&'static str, KeyValue)], key: &str, v: KeyValue) {
    k.iter_mut().find(|(n, _)| *n == key).unwrap().1 = v;
}

#[test]
fn every_hostile_input_is_a_named_rejection_and_every_row_is_counted() {
    let dir = scratch("hostile");
    let w = warp(0.4, true, 77);
    let t = *w.target.as_ref().unwrap();
    write_variant(&dir, "good.fits", |_| {}, |_| {});
    let good = std::fs::read(dir.join("good.fits")).unwrap();
    let put = |name: &str, bytes: &[u8]| std::fs::write(dir.join(name), bytes).unwrap();
    let (nx, ny) = (400usize, 400usize);
    let data_bytes = nx * ny * 4;
    let header_len = good.len() - data_bytes.div_ceil(BLOCK) * BLOCK;

    let mut cases = vec![case("good.fits", "ok", "")];
    // Truncated at several offsets: empty, inside the first card, at the end of the header,
    // mid-data, one pixel short.
    for (label, at) in [
        ("0", 0),
        ("100", 100),
        ("header", header_len),
        ("half", header_len + data_bytes / 2),
        ("pixel", header_len + data_bytes - 4),
    ] {
        let name = format!("trunc-{label}.fits");
        put(&name, &good[..at]);
        let has = match at {
            0 => "empty file".to_string(),
            _ => format!("{name}: truncated"),
        };
        cases.push(case(&name, "fits_unreadable", &has));
    }
    put("bitpix12.fits", &set_card(&good, "BITPIX", "12"));
    cases.push(case("bitpix12.fits", "fits_unreadable", "illegal BITPIX"));
    put("bitpixtext.fits", &set_card(&good, "BITPIX", "'E'"));
    cases.push(case(
        "bitpixtext.fits",
        "fits_unreadable",
        "bitpixtext.fits",
    ));
    put("naxis0.fits", &set_card(&good, "NAXIS", "0"));
    cases.push(case("naxis0.fits", "bad_shape", "NAXIS = 0"));
    let naxis3 = set_card(&good, "NAXIS", "3");
    put(
        "naxis3.fits",
        &insert_card(&naxis3, "NAXIS2", &card("NAXIS3", "2")),
    );
    cases.push(case("naxis3.fits", "bad_shape", "NAXIS = 3"));
    // A degenerate third axis is still a 2-D image.
    put(
        "naxis3-1.fits",
        &insert_card(&naxis3, "NAXIS2", &card("NAXIS3", "1")),
    );
    cases.push(case("naxis3-1.fits", "ok", ""));
    put("noend.fits", &without_end(&good));
    cases.push(case("noend.fits", "fits_unreadable", "noend.fits"));
    let huge = set_card(
        &set_card(&good, "NAXIS1", "1000000000"),
        "NAXIS2",
        "1000000000",
    );
    put("huge.fits", &huge);
    cases.push(case("huge.fits", "bad_shape", "exceeds the limit"));
    let big = set_card(&set_card(&good, "NAXIS1", "8000"), "NAXIS2", "8000");
    put("big.fits", &big);
    cases.push(case("big.fits", "fits_unreadable", "truncated"));
    put("negaxis.fits", &set_card(&good, "NAXIS1", "-400"));
    cases.push(case("negaxis.fits", "fits_unreadable", "negaxis.fits"));
    put("garbage.fits", &good[header_len..]);
    cases.push(case("garbage.fits", "fits_unreadable", "garbage.fits"));
    std::fs::create_dir_all(dir.join("adir.fits")).unwrap();
    cases.push(case("adir.fits", "fits_unreadable", "not a regular file"));
    cases.push(case("missing.fits", "file_missing", "missing.fits"));

    // Compressed files: cut in half (cfitsio's gunzip runs out), and a gzipped all-zero mask
    // far smaller than one FITS block, which is fine.
    let gz = |bytes: &[u8]| {
        let mut c = Command::new("gzip")
            .arg("-c")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        c.stdin.take().unwrap().write_all(bytes).unwrap();
        c.wait_with_output().unwrap().stdout
    };
    let good_gz = gz(&good);
    put("half.fits.gz", &good_gz[..good_gz.len() / 2]);
    cases.push(case("half.fits.gz", "fits_unreadable", "half.fits.gz"));
    write_image(
        &dir.join("zeros.fits"),
        &Array2::zeros((ny, nx)),
        PixelType::Int32,
        &[],
    )
    .unwrap();
    let zeros_gz = gz(&std::fs::read(dir.join("zeros.fits")).unwrap());
    assert!(zeros_gz.len() < BLOCK, "{} bytes", zeros_gz.len());
    put("zeros.mask.fits.gz", &zeros_gz);

    // Non-finite pixels: masked where they are, fatal only where they hide the target or
    // cover everything.
    let (tx, ty) = w
        .wcs()
        .unwrap()
        .world_to_pixel(t.ra_deg, t.dec_deg)
        .unwrap();
    let (tx, ty) = (tx.round() as usize, ty.round() as usize);
    let n_stripes = 3 * nx;
    write_variant(
        &dir,
        "nonfinite.fits",
        |a| {
            let far = if ty > ny / 2 { 10 } else { ny - 10 };
            for (k, v) in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY]
                .iter()
                .enumerate()
            {
                a.row_mut(far + k).fill(*v);
            }
        },
        |_| {},
    );
    cases.push(case("nonfinite.fits", "ok", ""));
    write_variant(
        &dir,
        "inf-target.fits",
        |a| {
            a.slice_mut(ndarray::s![ty - 2..ty + 3, tx - 2..tx + 3])
                .fill(f64::INFINITY)
        },
        |_| {},
    );
    cases.push(case("inf-target.fits", "target_masked", "inf-target.fits"));
    write_variant(&dir, "all-inf.fits", |a| a.fill(f64::NEG_INFINITY), |_| {});
    cases.push(case("all-inf.fits", "no_valid_pixels", "all-inf.fits"));

    // Exposure times that are no exposure times.
    for (name, v) in [
        ("exp0.fits", KeyValue::Real(0.0)),
        ("expneg.fits", KeyValue::Real(-45.0)),
        ("exptext.fits", KeyValue::Text("forty-five".into())),
    ] {
        write_variant(&dir, name, |_| {}, |k| set_key(k, "EXPTIME", v.clone()));
        cases.push(case(name, "bad_exptime", "EXPTIME"));
    }
    // Inconsistent WCSs.
    write_variant(
        &dir,
        "singular.fits",
        |_| {},
        |k| {
            let row1 = (
                k.iter().find(|(n, _)| *n == "CD1_1").unwrap().1.clone(),
                k.iter().find(|(n, _)| *n == "CD1_2").unwrap().1.clone(),
            );
            set_key(k, "CD2_1", row1.0);
            set_key(k, "CD2_2", row1.1);
        },
    );
    cases.push(case("singular.fits", "singular_wcs", "singular.fits"));
    write_variant(
        &dir,
        "crpixtext.fits",
        |_| {},
        |k| set_key(k, "CRPIX1", KeyValue::Text("centre".into())),
    );
    cases.push(case("crpixtext.fits", "bad_wcs", "CRPIX1"));
    write_variant(
        &dir,
        "dec100.fits",
        |_| {},
        |k| set_key(k, "CRVAL2", KeyValue::Real(100.0)),
    );
    cases.push(case("dec100.fits", "bad_wcs", "CRVAL2"));

    // Companion files: wrong size, corrupt, missing, outside.
    write_image(
        &dir.join("mask-small.fits"),
        &Array2::zeros((ny - 1, nx)),
        PixelType::Int32,
        &[],
    )
    .unwrap();
    put("mask-trunc.fits", &good[..header_len + 1000]);
    for (mask, status, has) in [
        ("mask-small.fits", "mask_shape_mismatch", "400×399"),
        ("mask-trunc.fits", "mask_fits_unreadable", "mask-trunc.fits"),
        ("mask-none.fits", "mask_file_missing", "mask-none.fits"),
        ("../mask.fits", "path_outside_manifest", "mask_path"),
        ("zeros.mask.fits.gz", "ok", ""),
    ] {
        cases.push(Case {
            file: "good.fits".into(),
            extra: format!("{mask},"),
            status,
            reason_has: has.into(),
        });
    }
    cases.push(Case {
        file: "good.fits".into(),
        extra: ",mask-small.fits".into(),
        status: "variance_shape_mismatch",
        reason_has: "variance".into(),
    });

    // The manifest.
    let mut lines = vec![
        "image_id,image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr,mask_path,variance_path"
            .to_string(),
    ];
    let row = |id: &str, file: &str, ra: &str, dec: &str, extra: &str| {
        let extra = if extra.is_empty() { "," } else { extra };
        format!(
            "{id},{file},T1,{ra},{dec},{},{},{extra}",
            t.dra_cosdec_arcsec_per_hr, t.ddec_arcsec_per_hr
        )
    };
    let (ra, dec) = (t.ra_deg.to_string(), t.dec_deg.to_string());
    for (i, c) in cases.iter().enumerate() {
        lines.push(row(&format!("img{i}"), &c.file, &ra, &dec, &c.extra));
    }
    let mut manifest_cases: Vec<(&str, String)> = Vec::new();
    let mut bad_row = |line: String, has: &str| {
        lines.push(line);
        manifest_cases.push(("", has.to_string()));
    };
    bad_row(row("m1", "good.fits", "abc", &dec, ""), "column ra_deg");
    bad_row(row("m2", "good.fits", &ra, "95", ""), "column dec_deg");
    bad_row(row("m3", "good.fits", "nan", &dec, ""), "column ra_deg");
    bad_row(row("m4", "good.fits", "1e999", &dec, ""), "column ra_deg");
    bad_row(row("m5", "good.fits", &ra, "-inf", ""), "column dec_deg");
    bad_row(
        format!("m6,good.fits,,{ra},{dec},1,1,,"),
        "column target_id",
    );
    bad_row(format!("m7,good.fits,T1,{ra}"), "field(s)");
    bad_row(
        row("img0", "good.fits", &ra, &dec, ""),
        "duplicate image `img0`",
    );
    let first_path_row = lines.len() - 1;
    for p in ["../outside.fits", "/etc/hostname", "a/../../x.fits"] {
        lines.push(row(&format!("p{}", lines.len()), p, &ra, &dec, ""));
        manifest_cases.push(("path_outside_manifest", p.to_string()));
    }
    let mut text = lines.join("\n").into_bytes();
    // A row that is not UTF-8.
    text.extend_from_slice(b"\nm9,good\xff\xfe.fits,T1,1,1,1,1,,\n");
    manifest_cases.push(("", "UTF-8".to_string()));
    std::fs::write(dir.join("manifest.csv"), &text).unwrap();

    let out = dir.join("out");
    let (ok, stdout, stderr) = binast(&[
        "measure",
        "--manifest",
        dir.join("manifest.csv").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--chunk-rows",
        "7",
    ]);
    assert!(ok, "measure failed: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let images = read_table(&out.join("images"));
    let status = strings(&images, "status");
    let reason = strings(&images, "reason");
    let rows = strings(&images, "image_id");
    let n_rows = cases.len() + manifest_cases.len();
    assert_eq!(status.len(), n_rows, "one images row per manifest row");
    for (i, c) in cases.iter().enumerate() {
        assert_eq!(
            (status[i].as_str(), rows[i].as_str()),
            (c.status, format!("img{i}").as_str()),
            "{}: {}",
            c.file,
            reason[i]
        );
        assert!(
            reason[i].contains(&c.reason_has),
            "{}: reason `{}` lacks `{}`",
            c.file,
            reason[i],
            c.reason_has
        );
    }
    for (k, (code, has)) in manifest_cases.iter().enumerate() {
        let i = cases.len() + k;
        let want = if code.is_empty() {
            "bad_manifest_row"
        } else {
            code
        };
        assert_eq!(status[i], want, "manifest case {k}: {}", reason[i]);
        assert!(
            reason[i].contains(has.as_str()),
            "`{}` lacks `{has}`",
            reason[i]
        );
        if want == "bad_manifest_row" && i <= first_path_row {
            assert!(
                reason[i].contains(&format!("line {}", i + 2)),
                "{}",
                reason[i]
            );
        }
    }
    // The accepted non-finite image masks exactly the three stripes.
    let bad_px = ints(&images, "n_bad_px");
    let nf = cases
        .iter()
        .position(|c| c.file == "nonfinite.fits")
        .unwrap();
    assert_eq!(bad_px[nf], Some(n_stripes as i64));
    // The printed summary adds up to the manifest.
    let mut printed: BTreeMap<String, usize> = BTreeMap::new();
    for l in stdout
        .lines()
        .skip_while(|l| *l != "status:")
        .skip(1)
        .take_while(|l| l.starts_with("  "))
    {
        let mut it = l.split_whitespace();
        let (s, k) = (it.next().unwrap(), it.next().unwrap());
        printed.insert(s.into(), k.parse().unwrap());
    }
    let mut counted: BTreeMap<String, usize> = BTreeMap::new();
    for s in &status {
        *counted.entry(s.clone()).or_default() += 1;
    }
    assert_eq!(printed, counted, "{stdout}");
    assert_eq!(printed.values().sum::<usize>(), n_rows);
    assert!(!counted.contains_key("internal_error"));
}

#[test]
fn unreadable_manifests_and_inputs_are_clear_errors_that_write_nothing() {
    let dir = scratch("hostile-manifest");
    let cases: [(&str, &[u8], &str); 5] = [
        (
            "nocols.csv",
            b"image_path,ra_deg\nx.fits,1\n",
            "missing column(s) target_id, dec_deg",
        ),
        ("empty.csv", b"", "no header line"),
        ("blank.csv", b"\n\n", "no header line"),
        ("binary.parquet", b"PAR1\x00\x01garbage", "binary.parquet"),
        ("absent.csv", b"", "absent.csv"),
    ];
    for (name, bytes, has) in cases {
        if name != "absent.csv" {
            std::fs::write(dir.join(name), bytes).unwrap();
        }
        let out = dir.join(format!("out-{name}"));
        let (ok, _, err) = binast(&[
            "measure",
            "--manifest",
            dir.join(name).to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!ok, "{name} was accepted");
        assert!(err.contains(has), "{name}: `{err}` lacks `{has}`");
        assert!(err.contains(name), "{name}: `{err}` names no file");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists(), "{name}: an output folder was created");
    }
    // Bad companions of the run (configuration, catalogue, baselines) are errors before any
    // image is read.
    std::fs::write(
        dir.join("m.csv"),
        "image_path,target_id,ra_deg,dec_deg,dra_cosdec_arcsec_per_hr,ddec_arcsec_per_hr\n",
    )
    .unwrap();
    std::fs::write(dir.join("bad.toml"), "[detection]\ndetect_snr = 'high'\n").unwrap();
    std::fs::write(dir.join("bad-catalog.csv"), "ra,dec\n1,2\n").unwrap();
    std::fs::write(dir.join("bad-baselines.parquet"), "not parquet").unwrap();
    for (flag, file, has) in [
        ("--config", "bad.toml", "detect_snr"),
        ("--catalog", "bad-catalog.csv", "bad-catalog.csv"),
        (
            "--baselines",
            "bad-baselines.parquet",
            "bad-baselines.parquet",
        ),
    ] {
        let out = dir.join(format!("out-{file}"));
        let (ok, _, err) = binast(&[
            "measure",
            "--manifest",
            dir.join("m.csv").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            flag,
            dir.join(file).to_str().unwrap(),
        ]);
        assert!(!ok, "{file} was accepted");
        assert!(err.contains(has) && err.contains(file), "{file}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists(), "{file}: an output folder was created");
    }
}
