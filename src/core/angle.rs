//! Angle conventions (design §3).
//!
//! Angles are radians, counter-clockwise from +x (the column axis) towards +y (the row axis) in
//! image coordinates. Axial quantities — a major axis, a trail direction treated as a line — live
//! in the half-open interval (−π/2, π/2]. Degrees appear only at the edges (CLI, reports).

use std::f64::consts::{FRAC_PI_2, PI};

/// Wraps an axial angle into (−π/2, π/2].
///
/// An axis at angle `a` is the same axis as `a + kπ` for any integer `k`; this returns the
/// representative in (−π/2, π/2]. Non-finite input returns NaN (never panics).
///
/// ```
/// use binast::core::angle::wrap_half_pi;
/// use std::f64::consts::PI;
/// assert!((wrap_half_pi(PI) - 0.0).abs() < 1e-15);
/// assert_eq!(wrap_half_pi(-PI / 2.0), PI / 2.0);
/// ```
pub fn wrap_half_pi(a: f64) -> f64 {
    if !a.is_finite() {
        return f64::NAN;
    }
    // r in [0, π)
    let r = a.rem_euclid(PI);
    // Map [0, π) to (−π/2, π/2]: values above π/2 move down by π.
    if r > FRAC_PI_2 { r - PI } else { r }
}

/// Wraps a directed angle into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    if !a.is_finite() {
        return f64::NAN;
    }
    let r = a.rem_euclid(2.0 * PI);
    if r > PI { r - 2.0 * PI } else { r }
}

/// Wraps a right ascension (or any longitude) into [0°, 360°), degrees.
///
/// `f64::rem_euclid` alone returns 360.0 for tiny negative inputs (−1e−20 rounds up to the
/// modulus); that case is mapped to 0. Non-finite input gives NaN.
///
/// ```
/// use binast::core::angle::wrap_degrees;
/// assert_eq!(wrap_degrees(-1e-20), 0.0);
/// assert_eq!(wrap_degrees(-90.0), 270.0);
/// assert_eq!(wrap_degrees(720.5), 0.5);
/// ```
pub fn wrap_degrees(a: f64) -> f64 {
    if !a.is_finite() {
        return f64::NAN;
    }
    let r = a.rem_euclid(360.0);
    if r >= 360.0 { 0.0 } else { r }
}

/// Residual between a measured major-axis angle `theta` and a motion direction `motion`,
/// both radians: `wrap_half_pi(theta − motion)` (paper §4.1, "residual angle").
///
/// The motion direction may be given as a directed angle (any range): an ellipse's major axis
/// has no sign, so the motion is treated as an axis too. A single trailed source with no noise
/// has residual 0; the sign says on which side of the trail the major axis lies
/// (positive = counter-clockwise from the motion).
pub fn residual_angle(theta: f64, motion: f64) -> f64 {
    wrap_half_pi(theta - motion)
}

/// Angular separation of two sky positions (haversine formula, exact at small separations),
/// arcsec; RA and Dec in degrees.
pub fn separation_arcsec(ra1: f64, dec1: f64, ra2: f64, dec2: f64) -> f64 {
    let (d1, d2) = (dec1.to_radians(), dec2.to_radians());
    let (dd, da) = (d2 - d1, (ra2 - ra1).to_radians());
    let a = (dd / 2.0).sin().powi(2) + d1.cos() * d2.cos() * (da / 2.0).sin().powi(2);
    2.0 * a.sqrt().min(1.0).asin().to_degrees() * 3600.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_half_pi_range_and_periodicity() {
        for k in -2000..=2000 {
            let a = k as f64 * 0.00731;
            let w = wrap_half_pi(a);
            assert!(w > -FRAC_PI_2 && w <= FRAC_PI_2, "{a} -> {w}");
            // a and w differ by a multiple of π
            let m = (a - w) / PI;
            assert!((m - m.round()).abs() < 1e-9, "{a} -> {w}");
        }
        assert_eq!(wrap_half_pi(FRAC_PI_2), FRAC_PI_2);
        assert_eq!(wrap_half_pi(-FRAC_PI_2), FRAC_PI_2);
        assert!(wrap_half_pi(f64::NAN).is_nan());
        assert!(wrap_half_pi(f64::INFINITY).is_nan());
    }

    #[test]
    fn wrap_pi_range() {
        for k in -2000..=2000 {
            let a = k as f64 * 0.0173;
            let w = wrap_pi(a);
            assert!(w > -PI && w <= PI);
            let m = (a - w) / (2.0 * PI);
            assert!((m - m.round()).abs() < 1e-9);
        }
    }

    #[test]
    fn residual_ignores_motion_sense() {
        // Moving towards +x or −x is the same axis.
        let r1 = residual_angle(0.3, 0.1);
        let r2 = residual_angle(0.3, 0.1 + PI);
        assert!((r1 - r2).abs() < 1e-12);
        assert!((r1 - 0.2).abs() < 1e-12);
        // Across the wrap: θ just below π/2, motion just above −π/2 → small residual.
        let r = residual_angle(FRAC_PI_2 - 0.01, -FRAC_PI_2 + 0.01);
        assert!((r - (-0.02)).abs() < 1e-12);
    }
}
