//! Opposition non-sidereal rate of a circular orbit and the trail it leaves in one exposure
//! (paper §3.1: "inner belt asteroids (a ∼ 2 au) at opposition have linear non-sidereal
//! trailing of 2 pixels (0.54″) and outer belt asteroids (a ∼ 3 au) … 1.5 pixels (0.39″)" in
//! 45 s PS1 exposures).

use serde::Serialize;

use crate::core::error::{CoreError, require_positive};
use crate::core::units::ARCSEC_PER_RAD;

/// Gaussian gravitational constant k, rad/day: Earth's mean motion on a 1 au circular orbit
/// (and the heliocentric speed there, au/day).
pub const GAUSS_K: f64 = 0.017_202_098_95;

/// Apparent (retrograde) angular rate at opposition of a body on a circular, coplanar orbit of
/// radius `a_au`, seen from Earth on a 1 au circular orbit, arcsec per hour:
///
/// ω = k·(1 − a^(−1/2)) / (a − 1)
///
/// (Earth moves at k au/day, the body at k/√a; at opposition both velocities are parallel and
/// perpendicular to the line of sight, which is a − 1 au long.) Fails for `a_au ≤ 1`.
pub fn opposition_rate_arcsec_per_hr(a_au: f64) -> Result<f64, CoreError> {
    super::require_outer_orbit(a_au)?;
    let rad_per_day = GAUSS_K * (1.0 - a_au.powf(-0.5)) / (a_au - 1.0);
    Ok(rad_per_day * ARCSEC_PER_RAD / 24.0)
}

/// Opposition trail of one exposure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OppositionTrail {
    /// Semi-major axis, au.
    pub a_au: f64,
    /// Exposure time, s.
    pub exptime_s: f64,
    /// Pixel scale, arcsec/px.
    pub pixel_scale_arcsec: f64,
    /// Sky-plane rate, arcsec/hr.
    pub rate_arcsec_per_hr: f64,
    /// Trail length, arcsec.
    pub trail_arcsec: f64,
    /// Trail length, pixels.
    pub trail_px: f64,
}

/// Trail of a circular-orbit body at opposition in an exposure of `exptime_s` seconds on a
/// detector of `pixel_scale_arcsec`: length = rate × exposure.
pub fn opposition_trail(
    a_au: f64,
    exptime_s: f64,
    pixel_scale_arcsec: f64,
) -> Result<OppositionTrail, CoreError> {
    require_positive("exptime_s", exptime_s)?;
    require_positive("pixel_scale_arcsec", pixel_scale_arcsec)?;
    let rate = opposition_rate_arcsec_per_hr(a_au)?;
    let trail_arcsec = rate * exptime_s / 3600.0;
    Ok(OppositionTrail {
        a_au,
        exptime_s,
        pixel_scale_arcsec,
        rate_arcsec_per_hr: rate,
        trail_arcsec,
        trail_px: trail_arcsec / pixel_scale_arcsec,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_ps1_and_lsst_trails() {
        // PS1 45 s, 0.26″/px: 0.54″ (2 px) at 2 au, 0.39″ (1.5 px) at 3 au (paper §3.1).
        let t2 = opposition_trail(2.0, 45.0, 0.26).unwrap();
        assert!((t2.trail_arcsec - 0.54).abs() < 0.005, "{t2:?}");
        assert!((t2.trail_px - 2.0).abs() < 0.1, "{t2:?}");
        let t3 = opposition_trail(3.0, 45.0, 0.26).unwrap();
        assert!((t3.trail_arcsec - 0.39).abs() < 0.005, "{t3:?}");
        assert!((t3.trail_px - 1.5).abs() < 0.05, "{t3:?}");
        // LSST 15 s: 0.18″ at 2 au, 0.13″ at 3 au (paper §4.2).
        let l2 = opposition_trail(2.0, 15.0, 0.20).unwrap();
        assert!((l2.trail_arcsec - 0.18).abs() < 0.005, "{l2:?}");
        let l3 = opposition_trail(3.0, 15.0, 0.20).unwrap();
        assert!((l3.trail_arcsec - 0.13).abs() < 0.005, "{l3:?}");
    }

    #[test]
    fn rate_falls_with_distance() {
        let mut last = f64::INFINITY;
        for a in [1.5, 2.0, 2.5, 3.0, 3.5, 5.2] {
            let r = opposition_rate_arcsec_per_hr(a).unwrap();
            assert!(r < last);
            last = r;
        }
        assert!(opposition_rate_arcsec_per_hr(0.7).is_err());
    }
}
