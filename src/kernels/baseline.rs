//! Hex-bin baseline maps of solitary asteroids and the hit rule of technique (i)
//! (paper §4.2 and §6, fig. 11).
//!
//! A map counts, for one (PSF amplitude, FWHM) configuration, where simulated single asteroids
//! fall in (trail length, residual angle). A measurement is a **hit** at fraction f when the
//! count of its cell is below f × the map's mean count (paper: f = 10 % and 1 %).
//!
//! The mean count is taken over the **non-empty** cells, so it does not depend on how much
//! empty space the fixed extents include. Then a cell at the threshold holds a fraction
//! f / n_nonempty of the singles: with the paper's 10 % ↔ 0.4 % this implies ≈ 25 occupied
//! cells, which is what its statement pins; we record n_nonempty so the implied probability is
//! always known.

use serde::Serialize;

use super::hexbin::HexGrid;

/// Counts of one baseline configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BaselineMap {
    /// PSF amplitude (peak of the untrailed Gaussian), DN.
    pub amplitude_dn: f64,
    /// Seeing FWHM, px.
    pub fwhm_px: f64,
    /// The lattice over (trail length px, residual angle rad).
    pub grid: HexGrid,
    /// Count per cell, indexed as [`HexGrid::cell_of`].
    pub counts: Vec<u64>,
    /// Simulated asteroids.
    pub iterations: u64,
    /// Of those, measurements flagged unusable (not binned).
    pub failed: u64,
    /// Of those, usable measurements outside the extents (not binned).
    pub outside: u64,
}

/// The outcome of looking a measurement up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BinLookup {
    /// Amplitude of the baseline used, DN.
    pub amplitude_dn: f64,
    /// FWHM of the baseline used, px.
    pub fwhm_px: f64,
    /// Cell index.
    pub cell: usize,
    /// Count in the cell.
    pub count: u64,
    /// Mean count over non-empty cells.
    pub mean_count: f64,
    /// One flag per requested fraction: count < fraction × mean_count.
    pub hits: Vec<bool>,
}

impl BaselineMap {
    /// An empty map.
    pub fn new(amplitude_dn: f64, fwhm_px: f64, grid: HexGrid) -> BaselineMap {
        BaselineMap {
            amplitude_dn,
            fwhm_px,
            counts: vec![0; grid.n_cells()],
            grid,
            iterations: 0,
            failed: 0,
            outside: 0,
        }
    }

    /// Cells with a count above zero.
    pub fn n_nonempty(&self) -> usize {
        self.counts.iter().filter(|&&c| c > 0).count()
    }

    /// Mean count over non-empty cells (0 for an empty map).
    pub fn mean_count(&self) -> f64 {
        let n = self.n_nonempty();
        if n == 0 {
            0.0
        } else {
            self.counts.iter().sum::<u64>() as f64 / n as f64
        }
    }

    /// Adds another map's counts (same configuration and grid).
    pub fn merge(&mut self, other: &BaselineMap) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        self.iterations += other.iterations;
        self.failed += other.failed;
        self.outside += other.outside;
    }

    /// Looks up a measurement at (`trail_px`, `residual_rad`); `None` outside the extents.
    pub fn lookup(&self, trail_px: f64, residual_rad: f64, fractions: &[f64]) -> Option<BinLookup> {
        let cell = self.grid.cell_of(trail_px, residual_rad)?;
        let count = self.counts[cell];
        let mean = self.mean_count();
        Some(BinLookup {
            amplitude_dn: self.amplitude_dn,
            fwhm_px: self.fwhm_px,
            cell,
            count,
            mean_count: mean,
            hits: fractions
                .iter()
                .map(|f| (count as f64) < f * mean)
                .collect(),
        })
    }
}

/// The baseline for a measurement of amplitude `amplitude_dn` and seeing `fwhm_px`: the maps
/// with the nearest FWHM, and among them the nearest amplitude (absolute differences; ties go
/// to the smaller value, i.e. the broader or fainter baseline, whose outlier regions are more
/// conservative). `None` for an empty set or non-finite input.
pub fn choose_baseline(
    maps: &[BaselineMap],
    amplitude_dn: f64,
    fwhm_px: f64,
) -> Option<&BaselineMap> {
    if !(amplitude_dn.is_finite() && fwhm_px.is_finite()) {
        return None;
    }
    let key = |m: &BaselineMap| {
        (
            (m.fwhm_px - fwhm_px).abs(),
            m.fwhm_px,
            (m.amplitude_dn - amplitude_dn).abs(),
            m.amplitude_dn,
        )
    };
    maps.iter().min_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        ka.0.total_cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
            .then(ka.3.total_cmp(&kb.3))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(amp: f64, fwhm: f64) -> BaselineMap {
        let g = HexGrid::new((0.0, 4.0), (-1.6, 1.6), 4, 4).unwrap();
        BaselineMap::new(amp, fwhm, g)
    }

    #[test]
    fn hit_thresholds_follow_the_mean_count() {
        let mut m = map(5000.0, 5.0);
        let c0 = m.grid.cell_of(2.0, 0.0).unwrap();
        let c1 = m.grid.cell_of(2.0, 1.0).unwrap();
        m.counts[c0] = 990;
        m.counts[c1] = 10;
        // Two non-empty cells: mean 500; thresholds 50 (10 %) and 5 (1 %).
        assert_eq!(m.mean_count(), 500.0);
        let l = m.lookup(2.0, 1.0, &[0.10, 0.01]).unwrap();
        assert_eq!((l.count, l.hits.clone()), (10, vec![true, false]));
        let l = m.lookup(2.0, 0.0, &[0.10, 0.01]).unwrap();
        assert_eq!(l.hits, vec![false, false]);
        // An empty cell is a hit at any fraction.
        let l = m.lookup(0.5, -1.2, &[0.10, 0.01]).unwrap();
        assert_eq!(l.hits, vec![true, true]);
        // Doubling every count doubles the mean: the same cells stay hits.
        for c in m.counts.iter_mut() {
            *c *= 2;
        }
        assert_eq!(m.mean_count(), 1000.0);
        assert_eq!(
            m.lookup(2.0, 1.0, &[0.10, 0.01]).unwrap().hits,
            vec![true, false]
        );
        assert!(m.lookup(5.0, 0.0, &[0.1]).is_none());
    }

    #[test]
    fn nearest_fwhm_then_nearest_amplitude() {
        let maps: Vec<_> = [2000.0, 3000.0, 4000.0, 5000.0]
            .iter()
            .flat_map(|&a| [4.0, 5.0, 6.0].map(|f| map(a, f)))
            .collect();
        let m = choose_baseline(&maps, 4300.0, 5.4).unwrap();
        assert_eq!((m.amplitude_dn, m.fwhm_px), (4000.0, 5.0));
        let m = choose_baseline(&maps, 9000.0, 9.0).unwrap();
        assert_eq!((m.amplitude_dn, m.fwhm_px), (5000.0, 6.0));
        // Ties go to the smaller value.
        let m = choose_baseline(&maps, 3500.0, 4.5).unwrap();
        assert_eq!((m.amplitude_dn, m.fwhm_px), (3000.0, 4.0));
        assert!(choose_baseline(&maps, f64::NAN, 5.0).is_none());
        assert!(choose_baseline(&[], 3000.0, 5.0).is_none());
    }
}
