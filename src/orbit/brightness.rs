//! Apparent V magnitude relative to Ceres (paper eq. 1).

use serde::Serialize;

use crate::core::error::{CoreError, require_positive};

/// The reference body of eq. (1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reference {
    /// Absolute magnitude H.
    pub h_mag: f64,
    /// Effective diameter, km.
    pub diameter_km: f64,
    /// Geometric albedo p_V.
    pub albedo: f64,
}

/// (1) Ceres as given by JPL's Small-Body Database: H = 3.34 (IRAS), effective diameter
/// 939.4 km (Park et al. 2016, Nature 537, 515), geometric albedo 0.090 (Li et al. 2006,
/// Icarus 182, 143).
pub const CERES: Reference = Reference {
    h_mag: 3.34,
    diameter_km: 939.4,
    albedo: 0.090,
};

/// Apparent V magnitude at zero phase angle, scaled from Ceres (paper eq. 1):
///
/// V = H_Ceres + 5·log₁₀(r·Δ) − 5·log₁₀(d / d_Ceres) − 2.5·log₁₀(p_V / p_V,Ceres)
///
/// `r_au` heliocentric and `delta_au` geocentric distance, `d_km` diameter, `albedo` p_V.
/// No phase function: the paper normalises at zero phase. Fails for non-positive inputs.
pub fn apparent_vmag(
    d_km: f64,
    albedo: f64,
    r_au: f64,
    delta_au: f64,
    reference: &Reference,
) -> Result<f64, CoreError> {
    require_positive("diameter_km", d_km)?;
    require_positive("albedo", albedo)?;
    require_positive("r_au", r_au)?;
    require_positive("delta_au", delta_au)?;
    Ok(reference.h_mag + 5.0 * (r_au * delta_au).log10()
        - 5.0 * (d_km / reference.diameter_km).log10()
        - 2.5 * (albedo / reference.albedo).log10())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ceres_itself_at_one_au_is_h() {
        let v = apparent_vmag(939.4, 0.09, 1.0, 1.0, &CERES).unwrap();
        assert!((v - 3.34).abs() < 1e-12);
    }

    #[test]
    fn paper_target_range() {
        // The paper's targets (4–60 km family members) reach V ≈ 14–16 at opposition: a 10 km
        // S type at a = 2 au is V ≈ 13.8, a 10 km C type at a = 3 au is V ≈ 17.5.
        let s = apparent_vmag(10.0, 0.20, 2.0, 1.0, &CERES).unwrap();
        assert!((s - 13.84).abs() < 0.01, "{s}");
        let c = apparent_vmag(10.0, 0.06, 3.0, 2.0, &CERES).unwrap();
        assert!((c - 17.535).abs() < 0.01, "{c}");
    }

    #[test]
    fn inverse_square_law() {
        let a = apparent_vmag(20.0, 0.1, 2.0, 1.0, &CERES).unwrap();
        let b = apparent_vmag(20.0, 0.1, 4.0, 2.0, &CERES).unwrap();
        assert!((b - a - 5.0 * 4f64.log10()).abs() < 1e-12);
    }
}
