//! Unit conversions shared by every layer.

/// 2·√(2·ln 2): FWHM = this × σ for a Gaussian.
pub const FWHM_PER_SIGMA: f64 = 2.354_820_045_030_949_4;

/// Gaussian σ from its full width at half maximum (same unit in and out).
pub fn fwhm_to_sigma(fwhm: f64) -> f64 {
    fwhm / FWHM_PER_SIGMA
}

/// Gaussian FWHM from its σ (same unit in and out).
pub fn sigma_to_fwhm(sigma: f64) -> f64 {
    sigma * FWHM_PER_SIGMA
}

/// Arcseconds per radian.
pub const ARCSEC_PER_RAD: f64 = 206_264.806_247_096_36;

/// Kilometres per astronomical unit (IAU 2012 exact definition).
pub const KM_PER_AU: f64 = 149_597_870.7;

/// Magnitude difference → flux ratio, `10^(−0.4·Δm)` (Δm ≥ 0 gives a ratio ≤ 1).
pub fn mag_to_flux_ratio(delta_mag: f64) -> f64 {
    10f64.powf(-0.4 * delta_mag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fwhm_sigma_roundtrip_and_definition() {
        // Half maximum of exp(−x²/2σ²) is at x = σ√(2 ln 2).
        let sigma = 1.7;
        let half = (sigma * (2.0 * 2f64.ln()).sqrt()) * 2.0;
        assert!((sigma_to_fwhm(sigma) - half).abs() < 1e-12);
        assert!((fwhm_to_sigma(sigma_to_fwhm(3.3)) - 3.3).abs() < 1e-12);
    }

    #[test]
    fn magnitude_ratio() {
        assert!((mag_to_flux_ratio(5.0) - 0.01).abs() < 1e-15);
        assert!((mag_to_flux_ratio(0.0) - 1.0).abs() < 1e-15);
    }
}
