//! Target-selection physics (paper §3.1): Hill radius and its angle at opposition, apparent
//! brightness relative to Ceres, and the opposition non-sidereal rate and trail; and JPL
//! Horizons ephemerides (`horizons`).
//!
//! The physics uses circular orbits coplanar with Earth's (the paper's simplification for
//! delimiting the separation space); distances are au, sizes km, angles arcsec at the edges.

pub mod brightness;
pub mod hill;
pub mod horizons;
pub mod motion;

pub use brightness::{CERES, apparent_vmag};
pub use hill::{HillAngle, SpectralType, hill_angle};
pub use motion::{OppositionTrail, opposition_rate_arcsec_per_hr, opposition_trail};

/// `a_au` must be finite and > 1 au: an orbit inside Earth's has no opposition.
fn require_outer_orbit(a_au: f64) -> Result<(), crate::core::CoreError> {
    if a_au.is_finite() && a_au > 1.0 {
        Ok(())
    } else {
        Err(crate::core::CoreError::InvalidArgument {
            name: "a_au",
            value: a_au,
            reason: "must be > 1 au for an opposition to exist",
        })
    }
}
