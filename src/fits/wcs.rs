//! Celestial WCS of a gnomonic (TAN) image: sky ↔ pixel, and the local Jacobian that turns an
//! ephemeris rate into a motion direction and trail length in pixels (design §3).
//!
//! Implements the TAN projection of Calabretta & Greisen (2002, A&A 395, 1077; FITS WCS paper
//! II, §5.1.3) with the default LONPOLE = 180°: for a point (α, δ) and reference (α₀, δ₀),
//!
//! ```text
//! D = sin δ sin δ₀ + cos δ cos δ₀ cos(α − α₀)
//! ξ = cos δ sin(α − α₀) / D,   η = (sin δ cos δ₀ − cos δ sin δ₀ cos(α − α₀)) / D   (rad)
//! (x, y)_FITS = CRPIX + CD⁻¹ · (ξ, η)·180/π
//! ```
//!
//! The linear part may be given as `CDi_j`, as `PCi_j` × `CDELTi`, as the old `PC00i00j` ×
//! `CDELTi` (PS1 warps and stacks), or as `CDELTi` with `CROTA2` (AIPS). Distortion terms are
//! *not applied*: TPV (`PVi_j`, DECam) and SIP (`A_`/`B_`) are reported in [`Wcs::ignored`].
//! Over a cutout their effect on a *direction* is the local change of the linear terms (a few
//! 10⁻³ rad at most for DECam's TPV), and on positions a fraction of a pixel near CRPIX.
//!
//! Coordinates returned are 0-based pixels (FITS pixel 1 ↦ 0).

use super::header::Header;
use crate::core::angle::wrap_degrees;

const D2R: f64 = std::f64::consts::PI / 180.0;

/// Largest accepted ratio of a pixel's long to short side (see [`Wcs::from_header`]).
pub const MAX_ASPECT: f64 = 100.0;

/// Singular values (largest, smallest) of a 2×2 matrix: the square roots of the eigenvalues
/// of MᵀM, σ² = (T ± √(T² − 4D²)) / 2 with T = ‖M‖²_F and D = det M.
fn singular_values(m: &[[f64; 2]; 2]) -> (f64, f64) {
    let t = m.iter().flatten().map(|v| v * v).sum::<f64>();
    let d = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let root = (t * t - 4.0 * d * d).max(0.0).sqrt();
    let big = ((t + root) / 2.0).sqrt();
    // σ_min = |D| / σ_max avoids cancellation in (T − root).
    (big, d.abs() / big)
}

/// Why a header holds no usable WCS.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WcsError {
    /// A keyword the WCS needs is absent.
    #[error("no WCS: {0} missing")]
    Missing(&'static str),
    /// A keyword is present but unusable (not a number, not finite).
    #[error("WCS keyword {key}: {reason}")]
    Invalid {
        /// Keyword.
        key: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A projection or convention binast does not implement.
    #[error("unsupported WCS: {0}")]
    Unsupported(String),
    /// The linear transformation cannot be inverted.
    #[error("singular WCS matrix (determinant {0:e})")]
    Singular(f64),
}

impl WcsError {
    /// Short stable code for an `images.status` column.
    pub fn code(&self) -> &'static str {
        match self {
            WcsError::Missing(_) => "no_wcs",
            WcsError::Invalid { .. } => "bad_wcs",
            WcsError::Unsupported(_) => "unsupported_wcs",
            WcsError::Singular(_) => "singular_wcs",
        }
    }
}

/// A TAN world coordinate system.
#[derive(Debug, Clone, PartialEq)]
pub struct Wcs {
    /// Reference pixel, FITS 1-based (x, y).
    pub crpix: [f64; 2],
    /// Reference sky position (RA, Dec), deg.
    pub crval: [f64; 2],
    /// Linear transformation, deg per pixel: (ξ, η) = cd · (Δx, Δy).
    pub cd: [[f64; 2]; 2],
    inv: [[f64; 2]; 2],
    /// Which header form gave `cd` (`CD`, `PC+CDELT`, `PC00i00j+CDELT`, `CDELT+CROTA2`).
    pub form: &'static str,
    /// Distortion terms present in the header and not applied, if any.
    pub ignored: Option<String>,
}

fn need(h: &Header, key: &'static str) -> Result<f64, WcsError> {
    match h.real_checked(key) {
        Ok(Some(v)) => Ok(v),
        Ok(None) => Err(WcsError::Missing(key)),
        Err(e) => Err(WcsError::Invalid {
            key,
            reason: e.to_string(),
        }),
    }
}

fn opt(h: &Header, key: &'static str) -> Result<Option<f64>, WcsError> {
    h.real_checked(key).map_err(|e| WcsError::Invalid {
        key,
        reason: e.to_string(),
    })
}

impl Wcs {
    /// Builds the WCS from a header. Errors name the keyword; an image without `CTYPE1/2` has
    /// no celestial WCS ([`WcsError::Missing`]).
    pub fn from_header(h: &Header) -> Result<Wcs, WcsError> {
        let c1 = h.text("CTYPE1").ok_or(WcsError::Missing("CTYPE1"))?;
        let c2 = h.text("CTYPE2").ok_or(WcsError::Missing("CTYPE2"))?;
        let (p1, p2) = (projection(c1, "RA")?, projection(c2, "DEC")?);
        if p1 != p2 {
            return Err(WcsError::Unsupported(format!(
                "CTYPE1 `{c1}` and CTYPE2 `{c2}` differ"
            )));
        }
        for key in ["CUNIT1", "CUNIT2"] {
            if let Some(u) = h.text(key) {
                if !u.is_empty() && !u.eq_ignore_ascii_case("deg") {
                    return Err(WcsError::Unsupported(format!("{key} = `{u}`")));
                }
            }
        }
        if let Some(lp) = opt(h, "LONPOLE")? {
            if (lp - 180.0).abs() > 1e-9 {
                return Err(WcsError::Unsupported(format!("LONPOLE = {lp} (only 180)")));
            }
        }
        let crpix = [need(h, "CRPIX1")?, need(h, "CRPIX2")?];
        let crval = [need(h, "CRVAL1")?, need(h, "CRVAL2")?];
        if !(-90.0..=90.0).contains(&crval[1]) {
            return Err(WcsError::Invalid {
                key: "CRVAL2",
                reason: format!("{} is not a declination", crval[1]),
            });
        }
        let (cd, form) = linear_part(h)?;
        let det = cd[0][0] * cd[1][1] - cd[0][1] * cd[1][0];
        let scale = cd.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        if !(det.is_finite() && det.abs() > 1e-12 * scale * scale && det != 0.0) {
            return Err(WcsError::Singular(det));
        }
        // Pixels are squares on the sky to a few per cent in any survey; a matrix whose
        // singular values differ by more than MAX_ASPECT is a corrupt header (a mistyped or
        // missing CD element), not a camera.
        let (s_max, s_min) = singular_values(&cd);
        if !(s_max <= MAX_ASPECT * s_min) {
            return Err(WcsError::Invalid {
                key: form,
                reason: format!(
                    "pixels would be {:.3e} times longer than wide (singular values {s_max:e}, {s_min:e} deg)",
                    s_max / s_min
                ),
            });
        }
        let inv = [
            [cd[1][1] / det, -cd[0][1] / det],
            [-cd[1][0] / det, cd[0][0] / det],
        ];
        let ignored = match p1 {
            Projection::Tpv => Some("TPV distortion (PVi_j) not applied".to_string()),
            Projection::TanSip => Some("SIP distortion (A_/B_) not applied".to_string()),
            Projection::Tan if h.contains("A_ORDER") || h.contains("B_ORDER") => {
                Some("SIP distortion (A_/B_) not applied".to_string())
            }
            Projection::Tan if h.contains("PV1_1") || h.contains("PV2_1") => {
                Some("PVi_j terms with TAN (SCAMP TPV convention) not applied".to_string())
            }
            Projection::Tan => None,
        };
        Ok(Wcs {
            crpix,
            crval,
            cd,
            inv,
            form,
            ignored,
        })
    }

    /// Mean pixel scale √|det CD|, arcsec per pixel.
    pub fn pixel_scale_arcsec(&self) -> f64 {
        let cd = &self.cd;
        (cd[0][0] * cd[1][1] - cd[0][1] * cd[1][0]).abs().sqrt() * 3600.0
    }

    /// Sky (RA, Dec) in degrees → 0-based pixel (x, y). `None` for points 90° or more from
    /// the reference (the TAN projection's far side) or non-finite input.
    pub fn world_to_pixel(&self, ra_deg: f64, dec_deg: f64) -> Option<(f64, f64)> {
        let (a, d) = (ra_deg * D2R, dec_deg * D2R);
        let (a0, d0) = (self.crval[0] * D2R, self.crval[1] * D2R);
        let (sd, cd) = d.sin_cos();
        let (sd0, cd0) = d0.sin_cos();
        let (sda, cda) = (a - a0).sin_cos();
        let den = sd * sd0 + cd * cd0 * cda;
        if !(den > 1e-12) {
            return None;
        }
        let xi = cd * sda / den / D2R;
        let eta = (sd * cd0 - cd * sd0 * cda) / den / D2R;
        let i = &self.inv;
        let x = self.crpix[0] + i[0][0] * xi + i[0][1] * eta - 1.0;
        let y = self.crpix[1] + i[1][0] * xi + i[1][1] * eta - 1.0;
        (x.is_finite() && y.is_finite()).then_some((x, y))
    }

    /// 0-based pixel (x, y) → sky (RA in [0, 360), Dec), degrees.
    pub fn pixel_to_world(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x + 1.0 - self.crpix[0], y + 1.0 - self.crpix[1]);
        let c = &self.cd;
        let xi = (c[0][0] * dx + c[0][1] * dy) * D2R;
        let eta = (c[1][0] * dx + c[1][1] * dy) * D2R;
        let (a0, d0) = (self.crval[0] * D2R, self.crval[1] * D2R);
        let (sd0, cd0) = d0.sin_cos();
        let den = cd0 - eta * sd0;
        let a = a0 + xi.atan2(den);
        let d = (eta * cd0 + sd0).atan2(xi.hypot(den));
        (wrap_degrees(a / D2R), d / D2R)
    }

    /// Local Jacobian at (RA, Dec): pixels per arcsec of motion towards east (`[0]`, i.e.
    /// Δα·cos δ) and north (`[1]`), each as (Δx, Δy). Central differences of the exact
    /// projection over ±1″ (truncation error ~10⁻¹¹ relative). `None` at the poles or off
    /// the projection.
    pub fn jacobian(&self, ra_deg: f64, dec_deg: f64) -> Option<[[f64; 2]; 2]> {
        let cosd = (dec_deg * D2R).cos();
        if !(cosd > 1e-9) {
            return None;
        }
        let h = 1.0 / 3600.0;
        let east = self.diff(ra_deg + h / cosd, dec_deg, ra_deg - h / cosd, dec_deg)?;
        let north = self.diff(ra_deg, dec_deg + h, ra_deg, dec_deg - h)?;
        Some([east, north])
    }

    fn diff(&self, a1: f64, d1: f64, a2: f64, d2: f64) -> Option<[f64; 2]> {
        let p = self.world_to_pixel(a1, d1)?;
        let q = self.world_to_pixel(a2, d2)?;
        Some([(p.0 - q.0) / 2.0, (p.1 - q.1) / 2.0])
    }

    /// Apparent motion in pixels per hour for an ephemeris rate (dα·cos δ, dδ/dt) in arcsec
    /// per hour (JPL Horizons' `dRA*cosD`, `d(DEC)/dt`), through [`Wcs::jacobian`].
    pub fn motion_px_per_hr(
        &self,
        ra_deg: f64,
        dec_deg: f64,
        dra_cosdec: f64,
        ddec: f64,
    ) -> Option<(f64, f64)> {
        let [e, n] = self.jacobian(ra_deg, dec_deg)?;
        Some((
            e[0] * dra_cosdec + n[0] * ddec,
            e[1] * dra_cosdec + n[1] * ddec,
        ))
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Projection {
    Tan,
    TanSip,
    Tpv,
}

fn projection(ctype: &str, axis: &str) -> Result<Projection, WcsError> {
    let c = ctype.trim().to_ascii_uppercase();
    let rest = c
        .strip_prefix(axis)
        .map(|r| r.trim_start_matches('-'))
        .ok_or_else(|| WcsError::Unsupported(format!("CTYPE `{ctype}` (need {axis}--TAN)")))?;
    match rest {
        "TAN" => Ok(Projection::Tan),
        "TAN-SIP" => Ok(Projection::TanSip),
        "TPV" => Ok(Projection::Tpv),
        _ => Err(WcsError::Unsupported(format!(
            "projection `{ctype}` (TAN, TAN-SIP and TPV are read)"
        ))),
    }
}

fn linear_part(h: &Header) -> Result<([[f64; 2]; 2], &'static str), WcsError> {
    const CD: [&str; 4] = ["CD1_1", "CD1_2", "CD2_1", "CD2_2"];
    const PC: [&str; 4] = ["PC1_1", "PC1_2", "PC2_1", "PC2_2"];
    const PC_OLD: [&str; 4] = ["PC001001", "PC001002", "PC002001", "PC002002"];
    let read = |keys: [&'static str; 4], default: [f64; 4]| -> Result<[f64; 4], WcsError> {
        let mut m = default;
        for (v, k) in m.iter_mut().zip(keys) {
            if let Some(x) = opt(h, k)? {
                *v = x;
            }
        }
        Ok(m)
    };
    let any = |keys: [&str; 4]| keys.iter().any(|k| h.contains(k));
    let m = |v: [f64; 4]| [[v[0], v[1]], [v[2], v[3]]];
    if any(CD) {
        // Missing CD terms default to 0 (WCS paper I, §2.1.2).
        return Ok((m(read(CD, [0.0; 4])?), "CD"));
    }
    let cdelt = [need(h, "CDELT1")?, need(h, "CDELT2")?];
    let scale = |pc: [f64; 4]| {
        [
            [cdelt[0] * pc[0], cdelt[0] * pc[1]],
            [cdelt[1] * pc[2], cdelt[1] * pc[3]],
        ]
    };
    if any(PC) {
        return Ok((scale(read(PC, [1.0, 0.0, 0.0, 1.0])?), "PC+CDELT"));
    }
    if any(PC_OLD) {
        return Ok((scale(read(PC_OLD, [1.0, 0.0, 0.0, 1.0])?), "PC00i00j+CDELT"));
    }
    let rho = opt(h, "CROTA2")?.unwrap_or(0.0) * D2R;
    let (s, c) = rho.sin_cos();
    Ok((
        [[cdelt[0] * c, -cdelt[1] * s], [cdelt[0] * s, cdelt[1] * c]],
        "CDELT+CROTA2",
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tan(cd: [f64; 4]) -> Header {
        let mut h = Header::from_pairs([
            ("CTYPE1", "'RA---TAN'"),
            ("CTYPE2", "'DEC--TAN'"),
            ("CRPIX1", "100.5"),
            ("CRPIX2", "80.0"),
            ("CRVAL1", "359.99"),
            ("CRVAL2", "-30.0"),
        ]);
        for (k, v) in ["CD1_1", "CD1_2", "CD2_1", "CD2_2"].iter().zip(cd) {
            h.set(k, &v.to_string());
        }
        h
    }

    #[test]
    fn round_trip_and_reference_pixel() {
        let s = 0.26 / 3600.0;
        let (c, si) = (0.7f64.cos(), 0.7f64.sin());
        let w = Wcs::from_header(&tan([-s * c, s * si, s * si, s * c])).unwrap();
        let (x, y) = w.world_to_pixel(359.99, -30.0).unwrap();
        assert!((x - 99.5).abs() < 1e-9 && (y - 79.0).abs() < 1e-9);
        for &(px, py) in &[(0.0, 0.0), (1399.0, 3.0), (700.2, 1200.9)] {
            let (a, d) = w.pixel_to_world(px, py);
            let (qx, qy) = w.world_to_pixel(a, d).unwrap();
            assert!(
                (qx - px).abs() < 1e-8 && (qy - py).abs() < 1e-8,
                "{qx} {qy}"
            );
        }
        assert!((w.pixel_scale_arcsec() - 0.26).abs() < 1e-12);
    }

    #[test]
    fn jacobian_maps_east_and_north_through_the_matrix() {
        // East to −x, north to +y (the usual sky orientation): an eastward motion moves left.
        let s = 0.25 / 3600.0;
        let w = Wcs::from_header(&tan([-s, 0.0, 0.0, s])).unwrap();
        let (vx, vy) = w.motion_px_per_hr(359.99, -30.0, 10.0, 0.0).unwrap();
        assert!((vx + 40.0).abs() < 1e-6 && vy.abs() < 1e-6, "{vx} {vy}");
        let (vx, vy) = w.motion_px_per_hr(359.99, -30.0, 0.0, 5.0).unwrap();
        assert!(vx.abs() < 1e-6 && (vy - 20.0).abs() < 1e-6);
    }

    #[test]
    fn header_forms_agree() {
        let s = 5.555e-5;
        let pc_old = Header::from_pairs([
            ("CTYPE1", "RA---TAN"),
            ("CTYPE2", "DEC--TAN"),
            ("CRPIX1", "1"),
            ("CRPIX2", "1"),
            ("CRVAL1", "10"),
            ("CRVAL2", "10"),
            ("CDELT1", "5.555e-5"),
            ("CDELT2", "5.555e-5"),
            ("PC001001", "-1."),
            ("PC001002", "0."),
            ("PC002001", "0."),
            ("PC002002", "1."),
        ]);
        let w = Wcs::from_header(&pc_old).unwrap();
        assert_eq!(w.form, "PC00i00j+CDELT");
        assert_eq!(w.cd, [[-s, 0.0], [0.0, s]]);
        let mut rot = pc_old.clone();
        for k in ["PC001001", "PC001002", "PC002001", "PC002002"] {
            rot = Header::from_pairs(rot.iter().filter(|(kk, _)| *kk != k).collect::<Vec<_>>());
        }
        rot.set("CROTA2", "90");
        let w = Wcs::from_header(&rot).unwrap();
        assert_eq!(w.form, "CDELT+CROTA2");
        assert!((w.cd[0][1] + s).abs() < 1e-15 && w.cd[0][0].abs() < 1e-15);
    }

    #[test]
    fn errors_name_what_is_wrong() {
        let mut h = tan([0.0, 0.0, 0.0, 0.0]);
        assert_eq!(Wcs::from_header(&h).unwrap_err().code(), "singular_wcs");
        h.set("CTYPE1", "RA---SIN");
        assert_eq!(Wcs::from_header(&h).unwrap_err().code(), "unsupported_wcs");
        assert_eq!(
            Wcs::from_header(&Header::new()).unwrap_err(),
            WcsError::Missing("CTYPE1")
        );
        let mut h = tan([1e-4, 0.0, 0.0, 1e-4]);
        h.set("CRPIX1", "'abc'");
        assert_eq!(Wcs::from_header(&h).unwrap_err().code(), "bad_wcs");
        let mut h = tan([1e-4, 0.0, 0.0, 1e-4]);
        h.set("CTYPE1", "RA---TPV");
        h.set("CTYPE2", "DEC--TPV");
        assert!(
            Wcs::from_header(&h)
                .unwrap()
                .ignored
                .unwrap()
                .contains("TPV")
        );
    }

    #[test]
    fn singular_values_and_stretched_pixels() {
        // diag(3, 2) rotated: singular values 3 and 2 whatever the rotation.
        let (c, si) = (0.4f64.cos(), 0.4f64.sin());
        let m = [[3.0 * c, -2.0 * si], [3.0 * si, 2.0 * c]];
        let (a, b) = singular_values(&m);
        assert!(
            (a - 3.0).abs() < 1e-12 && (b - 2.0).abs() < 1e-12,
            "{a} {b}"
        );
        let s = 0.26 / 3600.0;
        // A mistyped element (degrees instead of arcsec-scale) stretches a pixel 10⁴ times.
        let e = Wcs::from_header(&tan([s, 6.0e-1, 0.0, s])).unwrap_err();
        assert_eq!(e.code(), "bad_wcs");
        assert!(e.to_string().contains("longer than wide"), "{e}");
        // A 2:1 binned axis is fine.
        assert!(Wcs::from_header(&tan([2.0 * s, 0.0, 0.0, s])).is_ok());
    }
}
