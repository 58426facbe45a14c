//! The Horizons parser on real replies (`tests/data/horizons/`, astroquery and sbpy test data).

use binast::orbit::horizons::{HorizonsError, parse};

fn reply(name: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/horizons")
        .join(name);
    std::fs::read_to_string(p).unwrap()
}

#[test]
fn ceres_range_reply() {
    let e = parse(&reply("ceres_ephemerides_range.txt")).unwrap();
    assert_eq!(e.target, "1 Ceres (A801 AA)");
    assert_eq!(e.rows.len(), 4);
    let r = e.rows[0];
    // First row: 2022-Jun-10 00:00, JD 2459740.5, RA 101.73343, Dec 26.78554,
    // dRA*cosD 64.31742, d(DEC)/dt -1.85528, APmag 8.741.
    assert_eq!(r.jd_ut, 2459740.5);
    assert_eq!((r.ra_deg, r.dec_deg), (101.73343, 26.78554));
    assert_eq!(
        (r.dra_cosdec_arcsec_per_hr, r.ddec_arcsec_per_hr),
        (64.31742, -1.85528)
    );
    assert_eq!(r.vmag, Some(8.741));
    assert!(r.r_au.unwrap() > 2.5 && r.delta_au.unwrap() > 2.5);
    // Halfway between the first two rows.
    let m = e.at(2459745.5).unwrap();
    assert!((m.ra_deg - 0.5 * (101.73343 + 106.56175)).abs() < 1e-9);
}

#[test]
fn sbpy_reply_with_fewer_columns() {
    let e = parse(&reply("TestEphemerisCLI-ceres-horizons.txt")).unwrap();
    assert!(e.rows.len() > 10);
    assert_eq!(e.rows[0].dra_cosdec_arcsec_per_hr, -9.07628);
    assert_eq!(e.rows[0].r_au, Some(2.923502437983));
}

#[test]
fn object_without_h_parses_with_no_magnitude() {
    let e = parse(&reply("no_H.txt")).unwrap();
    assert_eq!(e.target, "(1935 UZ)");
    assert_eq!(e.rows.len(), 1);
    assert_eq!(e.rows[0].vmag, None);
}

#[test]
fn error_reply_says_what_horizons_said() {
    let e = parse(&reply("tlist_error.txt")).unwrap_err();
    assert!(matches!(e, HorizonsError::NoTable(_)));
    assert!(e.to_string().contains("no TLIST values found"), "{e}");
}
