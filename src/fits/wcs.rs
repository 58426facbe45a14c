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
//! `CDELTi` (PS1 warps and stacks), or as `CDELTi` with `CROTA2` (AIPS).
//!
//! Distortions are applied, as [`Distortion`] says: **TPV** (`RA---TPV`, DECam, SCAMP; the
//! FITS registry's draft by Calabretta et al.), a polynomial of degree ≤ 7 in the intermediate
//! world coordinates (ξ, η) (degrees) and r = √(ξ² + η²), applied between the linear part and
//! the projection,
//!
//! ```text
//! ξ' = Σₖ PV1_k · tₖ(ξ, η),   η' = Σₖ PV2_k · tₖ(η, ξ)   (k = 0 … 39; PVi_1 defaults to 1)
//! ```
//!
//! with the terms 1, ξ, η, r, ξ², ξη, η², ξ³, ξ²η, ξη², η³, r³, … (r^odd at k = 3, 11, 23,
//! 39); and **SIP** (`RA---TAN-SIP`, Shupe et al. 2005), polynomials `A_p_q`, `B_p_q` in the
//! pixel offsets (u, v) from CRPIX added before the linear part. Sky → pixel inverts either by
//! Newton's method on the forward polynomial (to 10⁻⁹ px; SIP's `AP_`/`BP_` are not needed).
//! Stamps cut far from CRPIX, as DECam's are (CRPIX1 ≈ 12 800 on a 77-px cutout), are
//! misplaced by ~10 px without them.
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
    /// The distortion applied (identity for plain TAN).
    pub distortion: Distortion,
    /// Distortion terms present in the header and not applied, if any.
    pub ignored: Option<String>,
}

/// A distortion of the linear WCS (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub enum Distortion {
    /// Plain TAN.
    None,
    /// TPV: `PV1_k` and `PV2_k`, k = 0 … 39, on (ξ, η) in degrees.
    Tpv(Box<[[f64; TPV_TERMS]; 2]>),
    /// SIP: the terms (p, q, A_p_q) and (p, q, B_p_q) on pixel offsets.
    Sip(Vec<(i32, i32, f64)>, Vec<(i32, i32, f64)>),
}

pub use super::header::TPV_TERMS;

impl Distortion {
    /// The note written to `images.wcs_note`.
    fn note(&self) -> Option<String> {
        match self {
            Distortion::None => None,
            Distortion::Tpv(_) => Some("TPV distortion applied".into()),
            Distortion::Sip(..) => Some("SIP distortion applied".into()),
        }
    }

    /// Forward: TPV maps (ξ, η) deg → (ξ', η'); SIP maps (u, v) px → (u + f, v + g).
    fn forward(&self, a: f64, b: f64) -> (f64, f64) {
        match self {
            Distortion::None => (a, b),
            Distortion::Tpv(pv) => (tpv_poly(&pv[0], a, b), tpv_poly(&pv[1], b, a)),
            Distortion::Sip(ca, cb) => (a + sip_poly(ca, a, b), b + sip_poly(cb, a, b)),
        }
    }

    /// Inverse of [`Distortion::forward`] by Newton's method from the undistorted point,
    /// with a central-difference Jacobian; `None` when it does not converge.
    fn inverse(&self, a: f64, b: f64) -> Option<(f64, f64)> {
        if matches!(self, Distortion::None) {
            return Some((a, b));
        }
        let (tol, h) = match self {
            Distortion::Tpv(_) => (1e-13, 1e-7),
            _ => (1e-10, 1e-3),
        };
        let (mut x, mut y) = (a, b);
        for _ in 0..50 {
            let (fx, fy) = self.forward(x, y);
            let (rx, ry) = (fx - a, fy - b);
            if rx.abs().max(ry.abs()) < tol {
                return Some((x, y));
            }
            let (p, m) = (self.forward(x + h, y), self.forward(x - h, y));
            let (q, n) = (self.forward(x, y + h), self.forward(x, y - h));
            let j = [
                [(p.0 - m.0) / (2.0 * h), (q.0 - n.0) / (2.0 * h)],
                [(p.1 - m.1) / (2.0 * h), (q.1 - n.1) / (2.0 * h)],
            ];
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !(det.abs() > 1e-12) {
                return None;
            }
            x -= (j[1][1] * rx - j[0][1] * ry) / det;
            y -= (-j[1][0] * rx + j[0][0] * ry) / det;
            if !(x.is_finite() && y.is_finite()) {
                return None;
            }
        }
        None
    }
}

/// Σₖ c_k tₖ(x, y) with TPV's term order (see the module docs).
fn tpv_poly(c: &[f64; TPV_TERMS], x: f64, y: f64) -> f64 {
    let r = x.hypot(y);
    let mut sum = c[0];
    let mut k = 1;
    for n in 1..=7i32 {
        // Degree n: xⁿ, xⁿ⁻¹y, …, yⁿ, then rⁿ for odd n.
        for j in 0..=n {
            sum += c[k] * x.powi(n - j) * y.powi(j);
            k += 1;
            if n == 1 && j == 1 {
                // r follows the linear terms (k = 3).
                sum += c[k] * r;
                k += 1;
            }
        }
        if n % 2 == 1 && n > 1 {
            sum += c[k] * r.powi(n);
            k += 1;
        }
    }
    debug_assert_eq!(k, TPV_TERMS);
    sum
}

fn sip_poly(c: &[(i32, i32, f64)], u: f64, v: f64) -> f64 {
    c.iter().map(|&(p, q, a)| a * u.powi(p) * v.powi(q)).sum()
}

/// The TPV coefficients of a header (`PVi_1` defaults to 1, the others to 0).
fn tpv_terms(h: &Header) -> Result<Box<[[f64; TPV_TERMS]; 2]>, WcsError> {
    let mut pv = Box::new([[0.0; TPV_TERMS]; 2]);
    pv[0][1] = 1.0;
    pv[1][1] = 1.0;
    for (axis, row) in pv.iter_mut().enumerate() {
        for (k, c) in row.iter_mut().enumerate() {
            let key = format!("PV{}_{k}", axis + 1);
            if let Some(v) = opt_owned(h, &key)? {
                *c = v;
            }
        }
    }
    Ok(pv)
}

/// The SIP terms `A_p_q` (or `B_p_q`) of a header, up to `A_ORDER`.
fn sip_terms(h: &Header, name: &str) -> Result<Vec<(i32, i32, f64)>, WcsError> {
    let order = opt_owned(h, &format!("{name}_ORDER"))?.unwrap_or(0.0);
    if !(0.0..=9.0).contains(&order) {
        return Err(WcsError::Invalid {
            key: if name == "A" { "A_ORDER" } else { "B_ORDER" },
            reason: format!("{order} is not a SIP order (0–9)"),
        });
    }
    let order = order as i32;
    let mut out = Vec::new();
    for p in 0..=order {
        for q in 0..=order - p {
            if let Some(v) = opt_owned(h, &format!("{name}_{p}_{q}"))? {
                out.push((p, q, v));
            }
        }
    }
    Ok(out)
}

/// [`opt`] for a keyword built at run time (the error names the keyword family).
fn opt_owned(h: &Header, key: &str) -> Result<Option<f64>, WcsError> {
    h.real_checked(key).map_err(|e| WcsError::Invalid {
        key: if key.starts_with("PV") {
            "PVi_j"
        } else {
            "A_p_q/B_p_q"
        },
        reason: format!("{key}: {e}"),
    })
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
        // A blank CTYPE is a linear (pixel) axis: no celestial WCS, as when it is absent.
        let ctype = |k: &'static str| {
            h.text(k)
                .filter(|c| !c.trim().is_empty())
                .ok_or(WcsError::Missing(k))
        };
        let (c1, c2) = (ctype("CTYPE1")?, ctype("CTYPE2")?);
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
        let distortion = match p1 {
            Projection::Tpv => Distortion::Tpv(tpv_terms(h)?),
            Projection::TanSip => Distortion::Sip(sip_terms(h, "A")?, sip_terms(h, "B")?),
            Projection::Tan => Distortion::None,
        };
        let ignored = match p1 {
            Projection::Tan if h.contains("A_ORDER") || h.contains("B_ORDER") => {
                Some("SIP terms (A_/B_) with plain TAN not applied".to_string())
            }
            Projection::Tan if h.contains("PV1_1") || h.contains("PV2_1") => {
                Some("PVi_j terms with plain TAN (SCAMP's TPV convention) not applied".to_string())
            }
            _ => distortion.note(),
        };
        Ok(Wcs {
            crpix,
            crval,
            cd,
            inv,
            form,
            distortion,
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
        let (xi, eta) = match &self.distortion {
            Distortion::Tpv(_) => self.distortion.inverse(xi, eta)?,
            _ => (xi, eta),
        };
        let i = &self.inv;
        let (u, v) = (i[0][0] * xi + i[0][1] * eta, i[1][0] * xi + i[1][1] * eta);
        let (u, v) = match &self.distortion {
            Distortion::Sip(..) => self.distortion.inverse(u, v)?,
            _ => (u, v),
        };
        let (x, y) = (self.crpix[0] + u - 1.0, self.crpix[1] + v - 1.0);
        (x.is_finite() && y.is_finite()).then_some((x, y))
    }

    /// 0-based pixel (x, y) → sky (RA in [0, 360), Dec), degrees.
    pub fn pixel_to_world(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x + 1.0 - self.crpix[0], y + 1.0 - self.crpix[1]);
        let (dx, dy) = match &self.distortion {
            Distortion::Sip(..) => self.distortion.forward(dx, dy),
            _ => (dx, dy),
        };
        let c = &self.cd;
        let (xi, eta) = (c[0][0] * dx + c[0][1] * dy, c[1][0] * dx + c[1][1] * dy);
        let (xi, eta) = match &self.distortion {
            Distortion::Tpv(_) => self.distortion.forward(xi, eta),
            _ => (xi, eta),
        };
        let (xi, eta) = (xi * D2R, eta * D2R);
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
        h.set("PV1_4", "'x'");
        assert_eq!(Wcs::from_header(&h).unwrap_err().code(), "bad_wcs");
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
