//! Hexagonal binning over a fixed rectangular extent (paper §4.2, fig. 11: solitary-asteroid
//! baselines binned in (trail length, residual angle)).
//!
//! The lattice is matplotlib's `hexbin`: with sx = (x_max − x_min)/nx and sy = (y_max − y_min)/ny,
//! scaled coordinates X = (x − x_min)/sx, Y = (y − y_min)/sy; cell centres lie on two
//! interleaved rectangular lattices, A at (i, j) for i ∈ 0..=nx, j ∈ 0..=ny and B at
//! (i + ½, j + ½) for i ∈ 0..nx, j ∈ 0..ny; a point belongs to the nearer centre under the
//! metric dX² + 3·dY² (which makes the cells hexagons in scaled space). Cells are numbered A
//! first (index i·(ny+1) + j), then B ((nx+1)(ny+1) + i·ny + j). Written here because no kept
//! crate offers this lattice; its numbering must stay stable, as baselines store cell indices.

use serde::{Deserialize, Serialize};

use super::KernelError;

/// A hex lattice over a fixed extent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HexGrid {
    /// Lower x edge (inclusive).
    pub x_min: f64,
    /// Upper x edge (inclusive).
    pub x_max: f64,
    /// Lower y edge (inclusive).
    pub y_min: f64,
    /// Upper y edge (inclusive).
    pub y_max: f64,
    /// Hexagons across x.
    pub nx: usize,
    /// Hexagons across y.
    pub ny: usize,
}

impl HexGrid {
    /// A lattice over [x_min, x_max] × [y_min, y_max]; errors for an empty or non-finite extent
    /// or zero cells.
    pub fn new(
        (x_min, x_max): (f64, f64),
        (y_min, y_max): (f64, f64),
        nx: usize,
        ny: usize,
    ) -> Result<HexGrid, KernelError> {
        let finite = [x_min, x_max, y_min, y_max].iter().all(|v| v.is_finite());
        if !finite || x_max <= x_min || y_max <= y_min {
            return Err(KernelError::InvalidParameter {
                name: "hex-grid extent",
                value: f64::NAN,
                reason: "must be finite with max > min on both axes",
            });
        }
        if nx == 0 || ny == 0 {
            return Err(KernelError::InvalidParameter {
                name: "hex-grid size",
                value: 0.0,
                reason: "nx and ny must be ≥ 1",
            });
        }
        Ok(HexGrid {
            x_min,
            x_max,
            y_min,
            y_max,
            nx,
            ny,
        })
    }

    /// Number of cells, (nx+1)(ny+1) + nx·ny.
    pub fn n_cells(&self) -> usize {
        (self.nx + 1) * (self.ny + 1) + self.nx * self.ny
    }

    fn scale(&self) -> (f64, f64) {
        (
            (self.x_max - self.x_min) / self.nx as f64,
            (self.y_max - self.y_min) / self.ny as f64,
        )
    }

    /// Cell holding (x, y); `None` outside the extent or for non-finite input.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        if !(x >= self.x_min && x <= self.x_max && y >= self.y_min && y <= self.y_max) {
            return None;
        }
        let (sx, sy) = self.scale();
        let xs = (x - self.x_min) / sx;
        let ys = (y - self.y_min) / sy;
        let (ix1, iy1) = (xs.round(), ys.round());
        let (ix2, iy2) = (xs.floor(), ys.floor());
        let d1 = (xs - ix1).powi(2) + 3.0 * (ys - iy1).powi(2);
        let d2 = (xs - ix2 - 0.5).powi(2) + 3.0 * (ys - iy2 - 0.5).powi(2);
        let na = (self.nx + 1) * (self.ny + 1);
        if d1 < d2 {
            Some(ix1 as usize * (self.ny + 1) + iy1 as usize)
        } else {
            // At the upper edges floor() can reach nx or ny; B has only nx × ny cells.
            let i = (ix2 as usize).min(self.nx - 1);
            let j = (iy2 as usize).min(self.ny - 1);
            Some(na + i * self.ny + j)
        }
    }

    /// Centre (x, y) of cell `idx`; `None` past the last cell.
    pub fn centre(&self, idx: usize) -> Option<(f64, f64)> {
        let (sx, sy) = self.scale();
        let na = (self.nx + 1) * (self.ny + 1);
        let (xs, ys) = if idx < na {
            ((idx / (self.ny + 1)) as f64, (idx % (self.ny + 1)) as f64)
        } else if idx < self.n_cells() {
            let k = idx - na;
            ((k / self.ny) as f64 + 0.5, (k % self.ny) as f64 + 0.5)
        } else {
            return None;
        };
        Some((self.x_min + xs * sx, self.y_min + ys * sy))
    }

    /// The six vertices of cell `idx` (for drawing), counter-clockwise from the right-hand one.
    pub fn vertices(&self, idx: usize) -> Option<[(f64, f64); 6]> {
        let (cx, cy) = self.centre(idx)?;
        let (sx, sy) = self.scale();
        // Vertices in scaled units, where the cell boundaries of the dX² + 3·dY² metric lie.
        let offs = [
            (0.5, -1.0 / 6.0),
            (0.5, 1.0 / 6.0),
            (0.0, 1.0 / 3.0),
            (-0.5, 1.0 / 6.0),
            (-0.5, -1.0 / 6.0),
            (0.0, -1.0 / 3.0),
        ];
        let mut v = [(0.0, 0.0); 6];
        for (k, (ox, oy)) in offs.iter().enumerate() {
            v[k] = (cx + ox * sx, cy + oy * sy);
        }
        Some(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> HexGrid {
        HexGrid::new((0.0, 8.0), (-1.5, 1.5), 16, 12).unwrap()
    }

    #[test]
    fn centres_map_to_their_own_cell() {
        let g = grid();
        for idx in 0..g.n_cells() {
            let (x, y) = g.centre(idx).unwrap();
            assert_eq!(g.cell_of(x, y), Some(idx), "cell {idx} at ({x},{y})");
        }
        assert_eq!(g.centre(g.n_cells()), None);
    }

    #[test]
    fn every_point_goes_to_the_nearest_centre_in_hex_metric() {
        // Brute force over all centres with the same metric.
        let g = grid();
        let (sx, sy) = g.scale();
        for a in 0..200 {
            for b in 0..60 {
                let x = 8.0 * a as f64 / 199.0;
                let y = -1.5 + 3.0 * b as f64 / 59.0;
                let idx = g.cell_of(x, y).unwrap();
                let d = |k: usize| {
                    let (cx, cy) = g.centre(k).unwrap();
                    ((x - cx) / sx).powi(2) + 3.0 * ((y - cy) / sy).powi(2)
                };
                let best = (0..g.n_cells()).map(d).fold(f64::INFINITY, f64::min);
                assert!(d(idx) <= best + 1e-9, "({x},{y}) → {idx}");
            }
        }
    }

    #[test]
    fn vertices_are_equidistant_from_neighbouring_centres() {
        // A vertex of an interior cell lies on the boundary: no other centre is nearer.
        let g = grid();
        let (sx, sy) = g.scale();
        let idx = g.cell_of(4.0, 0.0).unwrap();
        let (cx, cy) = g.centre(idx).unwrap();
        for (vx, vy) in g.vertices(idx).unwrap() {
            let d = |x: f64, y: f64| ((vx - x) / sx).powi(2) + 3.0 * ((vy - y) / sy).powi(2);
            let own = d(cx, cy);
            let best = (0..g.n_cells())
                .map(|k| {
                    let (x, y) = g.centre(k).unwrap();
                    d(x, y)
                })
                .fold(f64::INFINITY, f64::min);
            assert!((own - best).abs() < 1e-12, "vertex ({vx},{vy})");
        }
    }

    #[test]
    fn outside_and_nan_have_no_cell() {
        let g = grid();
        assert_eq!(g.cell_of(-0.01, 0.0), None);
        assert_eq!(g.cell_of(1.0, 1.6), None);
        assert_eq!(g.cell_of(f64::NAN, 0.0), None);
        assert!(HexGrid::new((1.0, 1.0), (0.0, 1.0), 3, 3).is_err());
        assert!(HexGrid::new((0.0, 1.0), (0.0, 1.0), 0, 3).is_err());
    }
}
