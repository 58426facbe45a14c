//! Hill radius of an asteroid from its size and spectral type, and the angle it subtends
//! at opposition (paper §3.1, table 1).

use serde::{Deserialize, Serialize};

use crate::core::error::{CoreError, require_positive};
use crate::core::units::{ARCSEC_PER_RAD, KM_PER_AU};

/// Newtonian constant of gravitation, m³ kg⁻¹ s⁻² (CODATA 2018).
pub const G_SI: f64 = 6.674_30e-11;
/// Nominal solar mass parameter GM☉, m³ s⁻² (IAU 2015 Resolution B3).
pub const GM_SUN_SI: f64 = 1.327_124_4e20;

/// Representative spectral type (paper table 1, after Vernazza et al. 2021 and Warner 2019).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SpectralType {
    /// Stony: density 3.0 g/cm³, geometric albedo 0.20.
    S,
    /// Carbonaceous: density 1.8 g/cm³, geometric albedo 0.06.
    C,
}

impl SpectralType {
    /// Bulk density, g/cm³ (paper table 1).
    pub fn density_g_cm3(self) -> f64 {
        match self {
            SpectralType::S => 3.0,
            SpectralType::C => 1.8,
        }
    }

    /// Geometric albedo p_V (paper table 1).
    pub fn albedo(self) -> f64 {
        match self {
            SpectralType::S => 0.20,
            SpectralType::C => 0.06,
        }
    }
}

impl std::str::FromStr for SpectralType {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "S" | "s" => Ok(SpectralType::S),
            "C" | "c" => Ok(SpectralType::C),
            _ => Err(format!("unknown spectral type `{s}` (expected S or C)")),
        }
    }
}

/// Mass of a sphere of diameter `d_km` and bulk density `rho_g_cm3`, kg: m = ρ·π·d³/6.
pub fn sphere_mass_kg(d_km: f64, rho_g_cm3: f64) -> f64 {
    let d_m = d_km * 1e3;
    rho_g_cm3 * 1e3 * std::f64::consts::PI * d_m.powi(3) / 6.0
}

/// Hill radius r_H = a·(m / 3M☉)^(1/3), km, for semi-major axis `a_au` and mass `m_kg`
/// (paper §3.1). Circular orbit, primary much lighter than the Sun.
pub fn hill_radius_km(a_au: f64, m_kg: f64) -> f64 {
    let mass_ratio = G_SI * m_kg / GM_SUN_SI;
    a_au * KM_PER_AU * (mass_ratio / 3.0).cbrt()
}

/// The Hill sphere of a model asteroid seen from Earth at opposition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HillAngle {
    /// Diameter, km.
    pub diameter_km: f64,
    /// Spectral type used for density and albedo.
    pub spectral_type: SpectralType,
    /// Bulk density, g/cm³.
    pub density_g_cm3: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Semi-major axis, au.
    pub a_au: f64,
    /// Hill radius, km.
    pub hill_radius_km: f64,
    /// Geocentric distance at opposition, au (a − 1).
    pub opposition_delta_au: f64,
    /// Angle subtended by r_H at opposition, arcsec.
    pub hill_angle_arcsec: f64,
    /// Angle subtended by 0.5 r_H (where the known main-belt companions stop), arcsec.
    pub half_hill_angle_arcsec: f64,
}

/// Hill radius of a model asteroid and its angle at opposition (paper §3.1, fig. 3).
///
/// The host–companion axis is taken perpendicular to the line of sight, as the paper does,
/// so the angle is r_H / (a − 1 au). Fails for non-positive inputs or `a_au ≤ 1`
/// (no opposition for an orbit inside Earth's).
pub fn hill_angle(
    diameter_km: f64,
    spectral_type: SpectralType,
    a_au: f64,
) -> Result<HillAngle, CoreError> {
    require_positive("diameter_km", diameter_km)?;
    super::require_outer_orbit(a_au)?;
    let rho = spectral_type.density_g_cm3();
    let m = sphere_mass_kg(diameter_km, rho);
    let r_h = hill_radius_km(a_au, m);
    let delta = a_au - 1.0;
    let angle = r_h / (delta * KM_PER_AU) * ARCSEC_PER_RAD;
    Ok(HillAngle {
        diameter_km,
        spectral_type,
        density_g_cm3: rho,
        mass_kg: m,
        a_au,
        hill_radius_km: r_h,
        opposition_delta_au: delta,
        hill_angle_arcsec: angle,
        half_hill_angle_arcsec: 0.5 * angle,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn earth_hill_radius_is_about_1_5_million_km() {
        // Earth: m = 5.972e24 kg, a = 1 au → r_H ≈ 1.50e6 km (textbook value).
        let r = hill_radius_km(1.0, 5.972e24);
        assert!((r / 1.5e6 - 1.0).abs() < 0.01, "{r}");
    }

    #[test]
    fn ten_km_body_half_hill_is_about_an_arcsec() {
        // Paper §3.1: "observable separation distributions … extend to ∼1 arcsec for 10 km
        // diameter asteroids" at 0.5 r_H.
        let s3 = hill_angle(10.0, SpectralType::S, 3.0).unwrap();
        assert!((s3.half_hill_angle_arcsec - 0.99).abs() < 0.02, "{s3:?}");
        for t in [SpectralType::S, SpectralType::C] {
            for a in [2.0, 3.0] {
                let h = hill_angle(10.0, t, a).unwrap();
                assert!(
                    (0.7..1.4).contains(&h.half_hill_angle_arcsec),
                    "{t:?} a={a}: {h:?}"
                );
            }
        }
    }

    #[test]
    fn hill_angle_scales_linearly_with_diameter() {
        // r_H ∝ m^(1/3) ∝ d.
        let a = hill_angle(5.0, SpectralType::C, 2.5).unwrap();
        let b = hill_angle(50.0, SpectralType::C, 2.5).unwrap();
        assert!((b.hill_angle_arcsec / a.hill_angle_arcsec - 10.0).abs() < 1e-9);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(hill_angle(-1.0, SpectralType::S, 2.0).is_err());
        assert!(hill_angle(10.0, SpectralType::S, 1.0).is_err());
        assert!(hill_angle(10.0, SpectralType::S, f64::NAN).is_err());
    }
}
