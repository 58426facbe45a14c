//! How far a source's light reaches: the azimuthal profile of an image's empirical PSF
//! ([`super::epsf`]) and its power-law extrapolation past the model's edge, for technique
//! (iii)'s neighbour exclusion and injection sites.
//!
//! **Why not a Gaussian.** Seeing-limited PSFs have Moffat wings, I(r) ∝ (1 + r²/α²)^−β with
//! β ≈ 2.5–4.5 (Moffat 1969; Trujillo et al. 2001, MNRAS 328, 977), falling as r^−2β rather
//! than exp(−r²/2σ²). A star 4 mag brighter than the target, 4 FWHM away, still puts several
//! σ of light per pixel into the target's fit box where a Gaussian of the same FWHM has
//! fallen below the noise; the binary model then explains the wing with a companion on its
//! side (on the synthetic survey, a third of the false alarms among singles).
//!
//! **Profile.** ψ̄(k), the mean of the model's nodes whose distance from the centre lies in
//! [k − ½, k + ½) px, k = 0 … R − 1 for a model of half-size R px (the last ring fully inside
//! the square grid), and ψ(0) the centre node.
//!
//! **Extrapolation.** Past R − 1 the profile continues as the power law ψ̄(r) = ψ̄(rₑ)·(r/rₑ)^−γ
//! from rₑ = R − 1, with γ the least-squares slope of ln ψ̄ against ln r over the rings
//! k ∈ [R/2, R − 1] with ψ̄ > 0, clamped to [[`MIN_INDEX`], [`MAX_INDEX`]]. Over that range a
//! Moffat's local slope is 0.6–0.9 of its asymptotic 2β, so γ errs on the side of heavier
//! wings (more light, more exclusion); a Gaussian's steep slope is capped at `MAX_INDEX`.

use ndarray::ArrayView2;

use super::epsf::Epsf;

/// Heaviest wing the extrapolation assumes, as ψ ∝ r^−γ (a Moffat of β = 1.5 asymptotically;
/// flatter fits are taken as noise in the outer rings).
pub const MIN_INDEX: f64 = 3.0;

/// Steepest wing the extrapolation assumes (a Gaussian's profile is steeper still at the
/// model's edge; capping it keeps a reach that an unmodelled halo would not undercut much).
pub const MAX_INDEX: f64 = 10.0;

/// The radial profile of a PSF model and its power-law tail.
#[derive(Debug, Clone, PartialEq)]
pub struct Wing {
    /// ψ̄(k) for k = 0, 1, …, R − 1 px.
    pub profile: Vec<f64>,
    /// ψ at the centre node.
    pub centre: f64,
    /// γ of the tail ψ̄ ∝ r^−γ past the last ring.
    pub index: f64,
}

impl Wing {
    /// The profile and tail of `psf` (see the module docs).
    pub fn of(psf: &Epsf) -> Wing {
        let os = psf.oversampling as f64;
        let rings = psf.radius_px.max(1);
        let c = (psf.radius_px * psf.oversampling) as f64;
        let (mut sum, mut n) = (vec![0.0; rings], vec![0usize; rings]);
        for ((j, i), &v) in psf.values.indexed_iter() {
            let r = ((i as f64 - c).hypot(j as f64 - c)) / os;
            let k = (r + 0.5).floor() as usize;
            if k < rings {
                sum[k] += v;
                n[k] += 1;
            }
        }
        let profile: Vec<f64> = sum
            .iter()
            .zip(&n)
            .map(|(&s, &m)| if m > 0 { s / m as f64 } else { 0.0 })
            .collect();
        let cc = c as usize;
        Wing {
            index: tail_index(&profile),
            centre: psf.values[[cc, cc]],
            profile,
        }
    }

    /// ψ̄(r)/ψ(0): the fraction of a source's central pixel value found at `r` px, linear
    /// between rings, the power-law tail past the last. 1 at r ≤ 0; 0 for a model without
    /// a positive centre.
    pub fn fraction_at(&self, r: f64) -> f64 {
        if !(self.centre > 0.0) {
            return 0.0;
        }
        if !(r > 0.0) {
            return 1.0;
        }
        let last = self.profile.len() - 1;
        let e = last as f64;
        let f = if r >= e {
            self.profile[last] * (r / e.max(1.0)).powf(-self.index)
        } else {
            let k = r.floor() as usize;
            let t = r - k as f64;
            (1.0 - t) * self.profile[k] + t * self.profile[k + 1]
        };
        (f / self.centre).clamp(0.0, 1.0)
    }

    /// The smallest radius, px, beyond which the profile stays below `fraction` of ψ(0):
    /// where a source whose central pixel is `1/fraction` times a level falls to that level.
    /// 0 for `fraction` ≥ 1, infinite for `fraction` ≤ 0 or a model without a positive
    /// centre. Inside the model, the last ring above `fraction` and linear interpolation to
    /// the next; past it, the tail solved exactly, rₑ·(ψ̄(rₑ)/(fraction·ψ(0)))^(1/γ).
    pub fn radius_at(&self, fraction: f64) -> f64 {
        if fraction >= 1.0 {
            return 0.0;
        }
        if !(fraction > 0.0 && self.centre > 0.0) {
            return f64::INFINITY;
        }
        let level = fraction * self.centre;
        let last = self.profile.len() - 1;
        if self.profile[last] > level {
            let e = (last as f64).max(1.0);
            return e * (self.profile[last] / level).powf(1.0 / self.index);
        }
        // The outermost ring still above the level (noise can dip a ring early).
        match (0..last).rev().find(|&k| self.profile[k] > level) {
            Some(k) => {
                let (a, b) = (self.profile[k], self.profile[k + 1]);
                k as f64 + (a - level) / (a - b)
            }
            None => 0.0,
        }
    }
}

/// −slope of ln ψ̄ against ln k over the outer half of the rings with ψ̄ > 0, clamped to
/// [`MIN_INDEX`, `MAX_INDEX`]; `MIN_INDEX` with fewer than three such rings.
fn tail_index(profile: &[f64]) -> f64 {
    let last = profile.len().saturating_sub(1);
    let pts: Vec<(f64, f64)> = ((last / 2).max(1)..=last)
        .filter(|&k| profile[k] > 0.0)
        .map(|k| ((k as f64).ln(), profile[k].ln()))
        .collect();
    if pts.len() < 3 {
        return MIN_INDEX;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let gamma = -sxy / sxx;
    if gamma.is_finite() {
        gamma.clamp(MIN_INDEX, MAX_INDEX)
    } else {
        MIN_INDEX
    }
}

/// The radius, px, of the masked core a detection at (`x`, `y`) sits on the rim of: with
/// any of its 8 neighbours masked, √(n/π) for the n masked pixels within `half` px (the
/// saturated core of a bright star, whose unmasked rim is all a peak finder sees); 0 when no
/// neighbour is masked. Feeds [`Wing::fraction_at`] to scale the rim's value up to the star's.
pub fn masked_core_radius(bad: ArrayView2<bool>, x: usize, y: usize, half: usize) -> f64 {
    let (ny, nx) = bad.dim();
    let window = |h: usize| {
        let (j0, j1) = (y.saturating_sub(h), (y + h).min(ny.saturating_sub(1)));
        let (i0, i1) = (x.saturating_sub(h), (x + h).min(nx.saturating_sub(1)));
        (j0..=j1)
            .flat_map(move |j| (i0..=i1).map(move |i| (j, i)))
            .filter(|&(j, i)| bad[[j, i]])
            .count()
    };
    if x >= nx || y >= ny || window(1) == 0 {
        return 0.0;
    }
    (window(half.max(1)) as f64 / std::f64::consts::PI).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    /// A circular Moffat of FWHM `fwhm` and index `beta` on the nodes of a model of half-size
    /// `r` px, `os` nodes per px (point values: the wing test does not need pixel integration).
    fn moffat(fwhm: f64, beta: f64, r: usize, os: usize) -> Epsf {
        let n = 2 * r * os + 1;
        let c = (r * os) as f64;
        let alpha = fwhm / (2.0 * (2f64.powf(1.0 / beta) - 1.0).sqrt());
        let v = Array2::from_shape_fn((n, n), |(j, i)| {
            let d2 = ((i as f64 - c).powi(2) + (j as f64 - c).powi(2)) / (os * os) as f64;
            (1.0 + d2 / (alpha * alpha)).powf(-beta)
        });
        Epsf::from_nodes(v, Array2::zeros((n, n)), os)
    }

    fn moffat_fraction(fwhm: f64, beta: f64, r: f64) -> f64 {
        let alpha = fwhm / (2.0 * (2f64.powf(1.0 / beta) - 1.0).sqrt());
        (1.0 + r * r / (alpha * alpha)).powf(-beta)
    }

    #[test]
    fn inside_the_model_the_radius_is_the_profiles_own() {
        // Half the central value at half the FWHM, by the definition of the FWHM (ring
        // means of a convex profile sit a little above the profile at the ring's radius).
        let w = Wing::of(&moffat(6.0, 3.0, 15, 2));
        let r = w.radius_at(0.5);
        assert!((r - 3.0).abs() < 0.15, "half-maximum radius {r}");
        let r = w.radius_at(0.01);
        let exact =
            3.0 * ((0.01f64).powf(-1.0 / 3.0) - 1.0).sqrt() / (2f64.powf(1.0 / 3.0) - 1.0).sqrt();
        assert!((r - exact).abs() / exact < 0.04, "{r} against {exact}");
    }

    #[test]
    fn past_the_model_the_tail_reaches_at_least_as_far_as_the_moffat() {
        // β = 2.5 and 4, FWHM 6 px, model half-size 2.5 FWHM: the reach at 1e-4 of the peak
        // lies past the model; the extrapolated tail is shallower than the Moffat's, so
        // it errs long, but by less than a factor 1.6.
        for beta in [2.5, 4.0] {
            let w = Wing::of(&moffat(6.0, beta, 15, 2));
            assert!(
                w.index > MIN_INDEX && w.index < 2.0 * beta,
                "γ {} for β {beta}",
                w.index
            );
            let r = w.radius_at(1e-4);
            let alpha = 6.0 / (2.0 * (2f64.powf(1.0 / beta) - 1.0).sqrt());
            let exact = alpha * ((1e-4f64).powf(-1.0 / beta) - 1.0).sqrt();
            assert!(r > 15.0, "reach {r} inside the model for β {beta}");
            assert!(
                r >= exact && r < 1.6 * exact,
                "reach {r} against {exact} for β {beta}"
            );
            // And the fraction there agrees with the radius it came from.
            assert!((w.fraction_at(r) / 1e-4 - 1.0).abs() < 1e-9);
            assert!(moffat_fraction(6.0, beta, r) <= 1e-4);
        }
    }

    #[test]
    fn a_gaussian_reaches_less_far_than_a_moffat_of_the_same_seeing() {
        let n = 61;
        let s2 = (6.0 / 2.3548f64).powi(2);
        let g = Array2::from_shape_fn((n, n), |(j, i)| {
            let d2 = ((i as f64 - 30.0).powi(2) + (j as f64 - 30.0).powi(2)) / 4.0;
            (-d2 / (2.0 * s2)).exp()
        });
        let g = Wing::of(&Epsf::from_nodes(g, Array2::zeros((n, n)), 2));
        let m = Wing::of(&moffat(6.0, 2.5, 15, 2));
        assert_eq!(g.index, MAX_INDEX);
        assert!(g.radius_at(1e-3) < 0.7 * m.radius_at(1e-3));
    }

    #[test]
    fn a_saturated_core_is_measured_from_its_rim() {
        // A disk of radius 4 masked; the peak finder's maximum sits just outside it.
        let mut bad = Array2::from_elem((40, 40), false);
        for j in 0..40 {
            for i in 0..40 {
                bad[[j, i]] = ((i as f64 - 20.0).hypot(j as f64 - 20.0)) <= 4.0;
            }
        }
        let r = masked_core_radius(bad.view(), 25, 20, 12);
        assert!((r - 4.0).abs() < 0.3, "core radius {r}");
        assert_eq!(masked_core_radius(bad.view(), 30, 20, 12), 0.0);
        assert_eq!(masked_core_radius(bad.view(), 99, 20, 12), 0.0);
        // At the image's corner the window is clipped, not read out of bounds.
        assert_eq!(masked_core_radius(bad.view(), 0, 0, 12), 0.0);
    }

    #[test]
    fn edge_cases_give_no_reach_or_all_of_it() {
        let w = Wing::of(&moffat(6.0, 3.0, 15, 2));
        assert_eq!(w.radius_at(1.0), 0.0);
        assert_eq!(w.radius_at(2.0), 0.0);
        assert!(w.radius_at(0.0).is_infinite());
        assert!(w.radius_at(f64::NAN).is_infinite());
        assert_eq!(w.fraction_at(0.0), 1.0);
        assert_eq!(w.fraction_at(f64::NAN), 1.0);
        let flat = Wing::of(&Epsf::from_nodes(
            Array2::zeros((9, 9)),
            Array2::zeros((9, 9)),
            1,
        ));
        assert!(flat.radius_at(0.1).is_infinite());
        assert_eq!(flat.fraction_at(3.0), 0.0);
    }
}
