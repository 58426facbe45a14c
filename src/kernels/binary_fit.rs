//! Technique (iii): the target's pixels fitted as one trailed source and as two, with the
//! image's own PSF ([`super::epsf`]) integrated along the ephemeris trail.
//!
//! **Models** (pixel (i, j) = (column, row), variance V_ij):
//! - single: m = F·T(i − x, j − y) + b(i, j);
//! - binary: m = F₁·T(i − x₁, j − y₁) + F₂·T(i − x₂, j − y₂) + b(i, j), F₁ ≥ F₂ ≥ 0;
//!
//! with b the residual background: a constant or (the default, [`FitBackground::Plane`]) a
//! plane b₀ + bₓ(i − ī) + b_y(j − j̄) about the fitted pixels' mean position — without the
//! slopes, the wing of a bright neighbour or an unmodelled gradient across the box is better
//! explained by a companion on its side than by a single.
//!
//! where T(Δx, Δy) = Σₖ wₖ ψ(Δx − tₖ cos φ, Δy − tₖ sin φ) is the ePSF ψ averaged over the
//! trail of length L at angle φ (Gauss–Legendre nodes tₖ ∈ [−L/2, L/2], weights wₖ summing to 1,
//! spacing ≤ ¼ px), tabulated once on a grid of step 1/[`TEMPLATE_STEPS_PER_PX`] px and read
//! bilinearly. Fluxes and background enter linearly and are solved exactly (weighted least
//! squares) for any trial positions — variable projection (Golub & Pereyra 1973) — so the
//! non-linear search runs over positions only: 2 for the single, 4 for the binary.
//!
//! **Search.** Single: Levenberg–Marquardt ([`refine`]) from the given start. Binary: the
//! companion on a square grid (step `grid_step_px`) over the disk of radius
//! `search_radius_fwhm` × FWHM around the single fit, primary held at the single fit; the
//! best `starts` grid points, each also tried with the pair placed symmetrically about the
//! photocentre, are refined by Levenberg–Marquardt over all four coordinates, raced by
//! successive halving: every start `race_steps` steps, then the better half as many more,
//! until one is left to converge. (Run to convergence, the starts meet at one minimum in
//! most fits, and the symmetric ones spend their first steps undoing the split.)
//! Statistic
//! Δχ² = χ²_single − χ²_binary (≥ 0 up to the optimiser).
//!
//! **Uncertainties** come from the inverse Fisher matrix (JᵀV⁻¹J)⁻¹ of all the binary's
//! parameters at the optimum (positions, fluxes and background: 7 or 9), propagated to the separation d, position angle
//! ψ = atan2(y₂ − y₁, x₂ − x₁) (image frame, rad in (−π, π]) and Δm = −2.5 log₁₀(F₂/F₁).
//!
//! The variance of each pixel is the caller's (variance map, or gain/sky model) plus the PSF
//! model's own, (F·σ_T)², evaluated once at the single fit, so that both models are judged
//! on the same weights.

use ndarray::{Array2, ArrayView2};

use super::KernelError;
use super::epsf::Epsf;
use super::noise::PixelVariance;
use super::quadrature::gauss_legendre;

/// The quadrature of a trail of length `l` px at `angle_rad`: (offset x, offset y, weight)
/// of Gauss–Legendre nodes spaced ≤ ¼ px, weights summing to 1.
pub fn trail_nodes(l: f64, angle_rad: f64) -> Vec<(f64, f64, f64)> {
    let n_nodes = ((4.0 * l).ceil() as usize + 1).min(super::quadrature::MAX_ORDER);
    let (t, w) = gauss_legendre(n_nodes);
    let (c, s) = (angle_rad.cos(), angle_rad.sin());
    t.iter()
        .zip(w)
        .map(|(&tk, &wk)| (0.5 * l * tk * c, 0.5 * l * tk * s, 0.5 * wk))
        .collect()
}

/// T(dx, dy) = Σₖ wₖ ψ(dx − oₓₖ, dy − oᵧₖ) evaluated exactly (no template) over the
/// [`trail_nodes`] `nodes`.
pub fn trailed_value(psf: &Epsf, nodes: &[(f64, f64, f64)], dx: f64, dy: f64) -> f64 {
    nodes
        .iter()
        .map(|&(ox, oy, wk)| wk * psf.value(dx - ox, dy - oy))
        .sum()
}

/// [`trailed_value`] at every offset (`dx[i]`, `dy[j]`), added to `values[[j, i]]`, and the
/// σ_ψ sum Σₖ wₖ·σ_ψ(·) likewise to `sigma` when given: node by node over the whole grid,
/// the same terms in the same order (bit for bit), so that each node's spline taps are
/// computed once per row and column ([`Epsf::add_on_grid`]) rather than once per point.
pub fn trailed_on_grid(
    psf: &Epsf,
    nodes: &[(f64, f64, f64)],
    dx: &[f64],
    dy: &[f64],
    values: &mut Array2<f64>,
    mut sigma: Option<&mut Array2<f64>>,
) {
    for &(ox, oy, wk) in nodes {
        let x: Vec<f64> = dx.iter().map(|&d| d - ox).collect();
        let y: Vec<f64> = dy.iter().map(|&d| d - oy).collect();
        psf.add_on_grid(&x, &y, wk, values, sigma.as_deref_mut());
    }
}

/// Template grid nodes per pixel.
pub const TEMPLATE_STEPS_PER_PX: usize = 8;

/// The ePSF integrated along the trail, tabulated for fast bilinear lookup.
#[derive(Debug, Clone)]
pub struct TrailedPsf {
    values: Array2<f64>,
    sigma: Array2<f64>,
    /// Offset of the template's centre node from its first node, px.
    centre_px: f64,
    /// Trail length, px.
    pub trail_px: f64,
    /// Trail angle, rad.
    pub angle_rad: f64,
}

impl TrailedPsf {
    /// T of `psf` along a trail of `trail_px` at `angle_rad` (radians from +x towards +y).
    pub fn new(psf: &Epsf, trail_px: f64, angle_rad: f64) -> TrailedPsf {
        let l = if trail_px.is_finite() {
            trail_px.max(0.0)
        } else {
            0.0
        };
        let nodes = trail_nodes(l, angle_rad);
        let half_px = psf.radius_px as f64 + 0.5 * l + 1.0;
        let steps = TEMPLATE_STEPS_PER_PX as f64;
        let n = 2 * (half_px * steps).ceil() as usize + 1;
        let c0 = ((n - 1) / 2) as f64;
        let mut values = Array2::zeros((n, n));
        let mut sigma = Array2::zeros((n, n));
        let offsets: Vec<f64> = (0..n).map(|i| (i as f64 - c0) / steps).collect();
        trailed_on_grid(
            psf,
            &nodes,
            &offsets,
            &offsets,
            &mut values,
            Some(&mut sigma),
        );
        TrailedPsf {
            values,
            sigma,
            centre_px: c0 / steps,
            trail_px: l,
            angle_rad,
        }
    }

    /// The cells of offset (dx, dy) on grid `a`, `None` outside.
    #[inline]
    fn cells(a: &Array2<f64>, centre_px: f64, dx: f64, dy: f64) -> Option<(Cell, Cell)> {
        let steps = TEMPLATE_STEPS_PER_PX as f64;
        let n = a.nrows();
        let cu = Cell::of((dx + centre_px) * steps, n)?;
        let cv = Cell::of((dy + centre_px) * steps, n)?;
        Some((cu, cv))
    }

    #[inline]
    fn bilinear(a: &Array2<f64>, centre_px: f64, dx: f64, dy: f64) -> f64 {
        Self::cells(a, centre_px, dx, dy).map_or(0.0, |(cu, cv)| {
            Cell::interpolate(Self::corners(a, cu.node, cv.node), cu, cv)
        })
    }

    /// The four nodes of the cell whose low corner is (`iu`, `iv`), inside the square grid
    /// `a`: [a₀₀, a₀₁, a₁₀, a₁₁] (row, column), read from the flat storage where it is
    /// row-major (every template is: built by `Array2::zeros`).
    #[inline]
    fn corners(a: &Array2<f64>, iu: usize, iv: usize) -> [f64; 4] {
        match a.as_slice() {
            Some(flat) => Cell::corners_in(flat, a.ncols(), iu, iv),
            None => [
                a[[iv, iu]],
                a[[iv, iu + 1]],
                a[[iv + 1, iu]],
                a[[iv + 1, iu + 1]],
            ],
        }
    }

    /// T(dx, dy): the fraction of a unit-flux trailed source in a pixel at offset (dx, dy)
    /// from the trail's midpoint.
    #[inline]
    pub fn value(&self, dx: f64, dy: f64) -> f64 {
        Self::bilinear(&self.values, self.centre_px, dx, dy)
    }

    /// T(dx, dy) and its gradient (∂T/∂Δx, ∂T/∂Δy): the bilinear interpolant and its
    /// derivatives, constant in Δx (Δy) across each cell of 1/[`TEMPLATE_STEPS_PER_PX`] px;
    /// zeros outside the template.
    #[inline]
    pub fn value_and_gradient(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        let a = &self.values;
        Self::cells(a, self.centre_px, dx, dy).map_or((0.0, 0.0, 0.0), |(cu, cv)| {
            Cell::interpolate_with_gradient(Self::corners(a, cu.node, cv.node), cu, cv)
        })
    }

    /// σ_T(dx, dy), the template's own uncertainty.
    pub fn sigma_at(&self, dx: f64, dy: f64) -> f64 {
        Self::bilinear(&self.sigma, self.centre_px, dx, dy)
    }
}

/// One axis of the bilinear lookup at a pixel column (or row): the cell's first node and
/// the fraction f across it, with 1 − f. The template's one bilinear rule: the pointwise
/// methods and [`TemplateLookup`] both evaluate through it.
#[derive(Debug, Clone, Copy)]
struct Cell {
    node: usize,
    f: f64,
    one_minus_f: f64,
}

impl Cell {
    /// The cell of node coordinate `u` on an axis of `n` nodes, `None` outside (NaN too).
    #[inline]
    fn of(u: f64, n: usize) -> Option<Cell> {
        (u >= 0.0 && u < (n - 1) as f64).then(|| {
            let node = u as usize;
            let f = u - node as f64;
            Cell {
                node,
                f,
                one_minus_f: 1.0 - f,
            }
        })
    }

    /// The corners [a₀₀, a₀₁, a₁₀, a₁₁] of the cell at (`iu`, `iv`) in the row-major `flat`
    /// of row length `n`.
    #[inline]
    fn corners_in(flat: &[f64], n: usize, iu: usize, iv: usize) -> [f64; 4] {
        let k = iv * n + iu;
        [flat[k], flat[k + 1], flat[k + n], flat[k + n + 1]]
    }

    /// The bilinear interpolant of corners `a` at cells `cu` (across) and `cv` (down).
    #[inline]
    fn interpolate([a00, a01, a10, a11]: [f64; 4], cu: Cell, cv: Cell) -> f64 {
        let (fu, fv, gu, gv) = (cu.f, cv.f, cu.one_minus_f, cv.one_minus_f);
        (a00 * gu + a01 * fu) * gv + (a10 * gu + a11 * fu) * fv
    }

    /// [`Cell::interpolate`] and its derivatives per px.
    #[inline]
    fn interpolate_with_gradient(a: [f64; 4], cu: Cell, cv: Cell) -> (f64, f64, f64) {
        let [a00, a01, a10, a11] = a;
        let steps = TEMPLATE_STEPS_PER_PX as f64;
        let (fu, fv, gu, gv) = (cu.f, cv.f, cu.one_minus_f, cv.one_minus_f);
        let gx = ((a01 - a00) * gv + (a11 - a10) * fv) * steps;
        let gy = ((a10 - a00) * gu + (a11 - a01) * fu) * steps;
        (Cell::interpolate(a, cu, cv), gx, gy)
    }
}

/// [`TrailedPsf::value`] and [`TrailedPsf::value_and_gradient`] at every pixel of a fit box
/// for a source at (x, y), the per-axis part (cell and fraction) computed once per column
/// and per row: the pixels share their columns and rows, so a template costs a cell read
/// per pixel — the inner loop of every trial position and every Levenberg–Marquardt step.
/// The same numbers as the pointwise methods, bit for bit.
struct TemplateLookup<'a> {
    model: &'a TrailedPsf,
    /// The template's nodes row-major (`None`: not so laid out, read by index).
    flat: Option<&'a [f64]>,
    cols: Vec<Option<Cell>>,
    rows: Vec<Option<Cell>>,
}

impl<'a> TemplateLookup<'a> {
    fn new(model: &'a TrailedPsf, px: &Pixels, (x, y): (f64, f64)) -> Self {
        let steps = TEMPLATE_STEPS_PER_PX as f64;
        let n = model.values.nrows();
        // As `TrailedPsf::cells` per pixel: the pixel's offset, then its node coordinate.
        let axis = |first: f64, len: usize, c: f64| -> Vec<Option<Cell>> {
            (0..len)
                .map(|k| Cell::of((first + k as f64 - c + model.centre_px) * steps, n))
                .collect()
        };
        TemplateLookup {
            model,
            flat: model.values.as_slice(),
            cols: axis(px.origin.0, px.extent.0, x),
            rows: axis(px.origin.1, px.extent.1, y),
        }
    }

    /// The corners and cells of pixel (`col`, `row`) of the box, `None` outside. Always
    /// inlined: once per pixel and trial, and left a call by `#[inline]` (callgrind).
    #[inline(always)]
    fn cell(&self, col: usize, row: usize) -> Option<([f64; 4], Cell, Cell)> {
        let (cu, cv) = (self.cols[col]?, self.rows[row]?);
        let corners = match self.flat {
            Some(flat) => Cell::corners_in(flat, self.model.values.ncols(), cu.node, cv.node),
            None => TrailedPsf::corners(&self.model.values, cu.node, cv.node),
        };
        Some((corners, cu, cv))
    }

    /// T at pixel (`col`, `row`) of the box, as [`TrailedPsf::value`].
    #[inline]
    fn value(&self, col: usize, row: usize) -> f64 {
        self.cell(col, row)
            .map_or(0.0, |(a, cu, cv)| Cell::interpolate(a, cu, cv))
    }

    /// T and its gradient at pixel (`col`, `row`), as [`TrailedPsf::value_and_gradient`].
    #[inline]
    fn value_and_gradient(&self, col: usize, row: usize) -> (f64, f64, f64) {
        self.cell(col, row).map_or((0.0, 0.0, 0.0), |(a, cu, cv)| {
            Cell::interpolate_with_gradient(a, cu, cv)
        })
    }
}

pub use crate::core::config::{FitBackground, FitParams};

/// One fitted source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Source {
    /// Trail midpoint, column px.
    pub x: f64,
    /// Trail midpoint, row px.
    pub y: f64,
    /// Flux, DN.
    pub flux: f64,
}

/// The result of the single and binary fits.
#[derive(Debug, Clone, PartialEq)]
pub struct BinaryFit {
    /// The single-source fit.
    pub single: Source,
    /// The first-pass single at which the PSF model's variance (F·σ_T)² was added to the
    /// weights.
    pub weighted_at: Source,
    /// Residual background of the single fit.
    pub single_background: Plane,
    /// χ² of the single fit.
    pub chi2_single: f64,
    /// The brighter component of the binary fit.
    pub primary: Source,
    /// The fainter component (flux 0 when the fit found none).
    pub companion: Source,
    /// Residual background of the binary fit.
    pub binary_background: Plane,
    /// χ² of the binary fit.
    pub chi2_binary: f64,
    /// Pixels fitted.
    pub n_pixels: usize,
    /// χ²_single − χ²_binary, ≥ 0.
    pub delta_chi2: f64,
    /// Separation, px, and its 1σ error.
    pub separation_px: (f64, f64),
    /// Position angle of the companion from the primary in the image frame (radians from +x
    /// towards +y, in (−π, π]), and its 1σ error.
    pub position_angle_rad: (f64, f64),
    /// Δm = −2.5 log₁₀(F₂/F₁) ≥ 0, and its 1σ error (∞ when F₂ = 0).
    pub delta_mag: (f64, f64),
}

/// A residual background: `level` at (`x0`, `y0`) and slopes per px in x and y (zero for a
/// constant background).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Plane {
    /// DN/px at (x0, y0).
    pub level: f64,
    /// ∂b/∂x, DN/px per px.
    pub slope_x: f64,
    /// ∂b/∂y, DN/px per px.
    pub slope_y: f64,
    /// Column of the reference point, px (the mean position of the fitted pixels).
    pub x0: f64,
    /// Row of the reference point, px.
    pub y0: f64,
}

impl Plane {
    /// b(x, y) = level + slope_x·(x − x0) + slope_y·(y − y0), DN/px.
    pub fn at(&self, x: f64, y: f64) -> f64 {
        self.level + self.slope_x * (x - self.x0) + self.slope_y * (y - self.y0)
    }
}

/// The fitted pixels: offsets from the stamp origin, values, weights 1/V; the reference
/// point of the background plane and whether its slopes are fitted; and the weighted sums
/// that do not depend on the sources' positions (see [`Pixels::refresh`]).
struct Pixels {
    x: Vec<f64>,
    y: Vec<f64>,
    /// Each pixel's column and row counted from `origin`, for [`TemplateLookup`].
    col: Vec<usize>,
    row: Vec<usize>,
    /// The first column and row of the fit box, and its width and height.
    origin: (f64, f64),
    extent: (usize, usize),
    v: Vec<f64>,
    w: Vec<f64>,
    centre: (f64, f64),
    plane: bool,
    /// Σ w·bᵢ·bⱼ over the background's basis functions b.
    bb: [[f64; 3]; 3],
    /// Σ w·bᵢ·v.
    bv: [f64; 3],
    /// Σ w·v².
    vv: f64,
}

impl Pixels {
    fn len(&self) -> usize {
        self.v.len()
    }

    /// The background's basis functions at pixel `p`: 1 and, for a plane, x − x̄, y − ȳ.
    fn basis(&self, p: usize) -> [f64; 3] {
        if self.plane {
            [1.0, self.x[p] - self.centre.0, self.y[p] - self.centre.1]
        } else {
            [1.0, 0.0, 0.0]
        }
    }

    /// Number of background parameters.
    fn n_background(&self) -> usize {
        if self.plane { 3 } else { 1 }
    }

    /// Recomputes the position-independent sums after the values or weights changed.
    fn refresh(&mut self) {
        let n = self.len().max(1) as f64;
        self.centre = (
            self.x.iter().sum::<f64>() / n,
            self.y.iter().sum::<f64>() / n,
        );
        let (mut bb, mut bv, mut vv) = ([[0.0; 3]; 3], [0.0; 3], 0.0);
        for p in 0..self.len() {
            let (b, w, v) = (self.basis(p), self.w[p], self.v[p]);
            vv += w * v * v;
            for i in 0..3 {
                bv[i] += w * b[i] * v;
                for j in 0..3 {
                    bb[i][j] += w * b[i] * b[j];
                }
            }
        }
        (self.bb, self.bv, self.vv) = (bb, bv, vv);
    }
}

/// Fluxes and background of a linear fit.
#[derive(Debug, Clone, Copy, Default)]
struct Linear {
    f1: f64,
    f2: f64,
    bg: Plane,
}

/// One template's weighted sums: its row of the normal equations.
#[derive(Debug, Clone, Copy, Default)]
struct TemplateSums {
    /// Σ w·t².
    tt: f64,
    /// Σ w·t·bᵢ over the background's basis functions.
    tb: [f64; 3],
    /// Σ w·t·v.
    tv: f64,
    /// Σ w·t·t₁ with the primary's template t₁ (binary fits only).
    cross: f64,
}

/// The sums of template `t` over `px`, and its cross term with `other` when given.
fn template_sums(px: &Pixels, t: &[f64], other: Option<&[f64]>) -> TemplateSums {
    let mut s = TemplateSums::default();
    let (cx, cy) = px.centre;
    for p in 0..px.len() {
        let wt = px.w[p] * t[p];
        s.tt += wt * t[p];
        s.tv += wt * px.v[p];
        s.tb[0] += wt;
        s.tb[1] += wt * (px.x[p] - cx);
        s.tb[2] += wt * (px.y[p] - cy);
        if let Some(o) = other {
            s.cross += wt * o[p];
        }
    }
    if !px.plane {
        s.tb[1] = 0.0;
        s.tb[2] = 0.0;
    }
    s
}

/// Weighted least squares of the pixel values on one or two templates (their sums `s1`,
/// `s2`, the latter with its cross term) and the background's basis: the coefficients and
/// χ², or `None` when singular.
///
/// The normal equations A·c = r are assembled from the sums alone (the background's block
/// is cached in [`Pixels`]), and χ² = Σw·v² − cᵀr at the solution, so a trial position costs
/// one pass over the pixels per new template — the inner loop of every search.
fn linear_fit(px: &Pixels, s1: &TemplateSums, s2: Option<&TemplateSums>) -> Option<(Linear, f64)> {
    let nt = 1 + usize::from(s2.is_some());
    let nb = px.n_background();
    let k = nt + nb;
    let mut a = [[0.0f64; 5]; 5];
    let mut r = [0.0f64; 5];
    a[0][0] = s1.tt;
    r[0] = s1.tv;
    if let Some(s2) = s2 {
        a[1][1] = s2.tt;
        a[0][1] = s2.cross;
        a[1][0] = s2.cross;
        r[1] = s2.tv;
    }
    for i in 0..nb {
        a[0][nt + i] = s1.tb[i];
        a[nt + i][0] = s1.tb[i];
        if let Some(s2) = s2 {
            a[1][nt + i] = s2.tb[i];
            a[nt + i][1] = s2.tb[i];
        }
        r[nt + i] = px.bv[i];
        for j in 0..nb {
            a[nt + i][nt + j] = px.bb[i][j];
        }
    }
    let x = solve_leading(a, r, k)?;
    let chi2 = (px.vv - (0..k).map(|i| x[i] * r[i]).sum::<f64>()).max(0.0);
    let (f2, b) = if nt == 2 {
        (x[1], &x[2..])
    } else {
        (0.0, &x[1..])
    };
    let bg = Plane {
        level: b[0],
        slope_x: if px.plane { b[1] } else { 0.0 },
        slope_y: if px.plane { b[2] } else { 0.0 },
        x0: px.centre.0,
        y0: px.centre.1,
    };
    Some((Linear { f1: x[0], f2, bg }, chi2))
}

/// Solves the leading `k` × `k` block of `a`·x = `b` (k ≤ N) by Gaussian elimination with
/// partial pivoting; `None` when singular. Written here because it runs for every trial
/// position of the search: a fixed-size system on the stack, no allocation, no LAPACK.
#[allow(clippy::needless_range_loop)] // rows r and c of one matrix, as the algebra reads
fn solve_leading<const N: usize>(
    mut a: [[f64; N]; N],
    mut b: [f64; N],
    k: usize,
) -> Option<[f64; N]> {
    let scale = (0..k).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    for c in 0..k {
        let piv = (c..k).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if !(a[piv][c].abs() > 1e-14 * scale) {
            return None;
        }
        a.swap(c, piv);
        b.swap(c, piv);
        for r in c + 1..k {
            let f = a[r][c] / a[c][c];
            for q in c..k {
                a[r][q] -= f * a[c][q];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0f64; N];
    for r in (0..k).rev() {
        let s: f64 = (r + 1..k).map(|q| a[r][q] * x[q]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

fn template(model: &TrailedPsf, px: &Pixels, x: f64, y: f64) -> Vec<f64> {
    let at = TemplateLookup::new(model, px, (x, y));
    px.col
        .iter()
        .zip(&px.row)
        .map(|(&i, &j)| at.value(i, j))
        .collect()
}

/// χ² and (F, b) of the single model at (x, y).
fn single_at(model: &TrailedPsf, px: &Pixels, x: f64, y: f64) -> (f64, Linear) {
    let t = template(model, px, x, y);
    match linear_fit(px, &template_sums(px, &t, None), None) {
        Some((c, chi2)) if c.f1 > 0.0 => (chi2, c),
        _ => (f64::INFINITY, Linear::default()),
    }
}

/// χ² and (F₁, F₂, b) of the binary model at the two positions, both fluxes ≥ 0 (a
/// component with a negative flux is dropped and the other refitted alone).
fn binary_at(model: &TrailedPsf, px: &Pixels, p: &[f64]) -> (f64, Linear) {
    let t1 = template(model, px, p[0], p[1]);
    let s1 = template_sums(px, &t1, None);
    binary_with(model, px, (&t1, &s1), (p[2], p[3]))
}

/// [`binary_at`] with the primary's template `t1` and its sums already evaluated (the grid
/// search holds the primary fixed).
fn binary_with(
    model: &TrailedPsf,
    px: &Pixels,
    primary: (&[f64], &TemplateSums),
    (x2, y2): (f64, f64),
) -> (f64, Linear) {
    binary_with_template(px, primary, &template(model, px, x2, y2))
}

/// [`binary_with`] with the companion's template `t2` already evaluated.
fn binary_with_template(
    px: &Pixels,
    (t1, s1): (&[f64], &TemplateSums),
    t2: &[f64],
) -> (f64, Linear) {
    let s2 = template_sums(px, t2, Some(t1));
    if let Some((c, chi2)) = linear_fit(px, s1, Some(&s2)) {
        if c.f1 >= 0.0 && c.f2 >= 0.0 {
            return (chi2, c);
        }
    }
    let one = |s: &TemplateSums| linear_fit(px, s, None).filter(|(c, _)| c.f1 > 0.0);
    // The survivor's flux goes where its template sits.
    let second = |c: Linear| Linear {
        f1: 0.0,
        f2: c.f1,
        bg: c.bg,
    };
    match (one(s1), one(&s2)) {
        (Some((_, ca)), Some((b, cb))) if cb < ca => (cb, second(b)),
        (Some((a, ca)), _) => (ca, a),
        (None, Some((b, cb))) => (cb, second(b)),
        (None, None) => (f64::INFINITY, Linear::default()),
    }
}

/// The template of a source at (`x`, `y`) on every pixel of the fitted pixels' bounding box
/// widened by `margin` px on each side: a companion a whole number of pixels (gx, gy) from
/// the primary has at pixel (i, j) the primary's template at (i − gx, j − gy), so the grid
/// search reads each trial's template instead of interpolating it (the values are the same
/// lookups at the same offsets, up to the rounding of the offset's subtraction).
struct ShiftedTemplate {
    values: Vec<f64>,
    i0: i64,
    j0: i64,
    width: i64,
}

impl ShiftedTemplate {
    fn new(model: &TrailedPsf, px: &Pixels, (x, y): (f64, f64), margin: i64) -> ShiftedTemplate {
        let bounds = |c: &[f64]| {
            let lo = c.iter().copied().fold(f64::INFINITY, f64::min) as i64;
            let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max) as i64;
            (lo - margin, hi + margin)
        };
        let ((i0, i1), (j0, j1)) = (bounds(&px.x), bounds(&px.y));
        let width = i1 - i0 + 1;
        let mut values = Vec::with_capacity((width * (j1 - j0 + 1)).max(0) as usize);
        for j in j0..=j1 {
            for i in i0..=i1 {
                values.push(model.value(i as f64 - x, j as f64 - y));
            }
        }
        ShiftedTemplate {
            values,
            i0,
            j0,
            width,
        }
    }

    /// Into `out`, the template of the source moved by (`gx`, `gy`) px at every fitted pixel
    /// (`at`: each pixel's index in the unshifted table, [`ShiftedTemplate::indices`]).
    fn shifted(&self, at: &[i64], (gx, gy): (i64, i64), out: &mut Vec<f64>) {
        let by = gy * self.width + gx;
        out.clear();
        out.extend(at.iter().map(|&k| self.values[(k - by) as usize]));
    }

    /// Each fitted pixel's index in the table for no shift: the shift then moves every
    /// index by one constant.
    fn indices(&self, px: &Pixels) -> Vec<i64> {
        px.x.iter()
            .zip(&px.y)
            .map(|(&i, &j)| (j as i64 - self.j0) * self.width + (i as i64 - self.i0))
            .collect()
    }
}

/// χ² and the linear solution at positions `q` (one source: x, y; two: x₁, y₁, x₂, y₂),
/// fluxes and background solved exactly; ∞ for a binary component farther than `limit.2`
/// from (`limit.0`, `limit.1`) (the search region).
fn chi2_at(
    model: &TrailedPsf,
    px: &Pixels,
    q: &[f64],
    limit: Option<(f64, f64, f64)>,
) -> (f64, Linear) {
    let outside = |x: f64, y: f64| limit.is_some_and(|(cx, cy, r)| (x - cx).hypot(y - cy) > r);
    if q.len() == 2 {
        single_at(model, px, q[0], q[1])
    } else if outside(q[0], q[1]) || outside(q[2], q[3]) {
        (f64::INFINITY, Linear::default())
    } else {
        binary_at(model, px, q)
    }
}

/// The normal equations (JᵀWJ, JᵀW·r, size k) of every parameter of the model at positions
/// `q` with linear solution `c`, in the order (x, y) of each source, the sources' fluxes,
/// the background's coefficients (k = 3·sources + 1 or 3 ≤ 9); r = v − m. The position
/// columns are ∂m/∂xₛ = −Fₛ·∂T/∂Δx (and y), from [`TrailedPsf::value_and_gradient`].
fn normal_equations(
    model: &TrailedPsf,
    px: &Pixels,
    q: &[f64],
    c: &Linear,
) -> ([[f64; 9]; 9], [f64; 9], usize) {
    let ns = q.len() / 2;
    let nb = px.n_background();
    let k = 3 * ns + nb;
    // The size as a constant, so the per-pixel rank-one update unrolls (same sums, same order).
    let (a, g) = match k {
        4 => accumulate::<4>(model, px, q, c),
        6 => accumulate::<6>(model, px, q, c),
        7 => accumulate::<7>(model, px, q, c),
        _ => accumulate::<9>(model, px, q, c),
    };
    (a, g, k)
}

/// The upper triangle of [`normal_equations`] for `K` = 3·sources + background parameters,
/// mirrored into the lower and padded to 9.
fn accumulate<const K: usize>(
    model: &TrailedPsf,
    px: &Pixels,
    q: &[f64],
    c: &Linear,
) -> ([[f64; 9]; 9], [f64; 9]) {
    let ns = q.len() / 2;
    let nb = px.n_background();
    let flux = [c.f1, c.f2];
    let bg = [c.bg.level, c.bg.slope_x, c.bg.slope_y];
    let (mut a, mut g, mut row) = ([[0.0f64; K]; K], [0.0f64; K], [0.0f64; K]);
    let at: Vec<TemplateLookup> = (0..ns)
        .map(|s| TemplateLookup::new(model, px, (q[2 * s], q[2 * s + 1])))
        .collect();
    for p in 0..px.len() {
        let mut m = 0.0;
        for s in 0..ns {
            let (t, tx, ty) = at[s].value_and_gradient(px.col[p], px.row[p]);
            row[2 * s] = -flux[s] * tx;
            row[2 * s + 1] = -flux[s] * ty;
            row[2 * ns + s] = t;
            m += flux[s] * t;
        }
        let b = px.basis(p);
        for u in 0..nb {
            row[3 * ns + u] = b[u];
            m += bg[u] * b[u];
        }
        let (w, r) = (px.w[p], px.v[p] - m);
        for u in 0..K {
            let wu = w * row[u];
            g[u] += wu * r;
            for v in u..K {
                a[u][v] += wu * row[v];
            }
        }
    }
    let (mut full, mut grad) = ([[0.0f64; 9]; 9], [0.0f64; 9]);
    for u in 0..K {
        grad[u] = g[u];
        for v in 0..K {
            // Mirror the upper triangle into the lower.
            full[u][v] = if v >= u { a[u][v] } else { a[v][u] };
        }
    }
    (full, grad)
}

/// A refinement has converged when a step lowers χ² by less than this: far below the
/// Δχ² of 1 that separates parameter values by 1σ, and below the precision of any
/// `p_single` (a null's Δχ² spread is several units). Traced on the synthetic survey, the
/// gains fall ~10-fold or faster per step near the optimum, so a refinement stops within
/// ~10⁻³ of its minimum χ² (0.03σ in its parameters); 10⁻⁴ took a fifth more steps.
const LM_TOLERANCE: f64 = 1e-2;

/// Levenberg–Marquardt (Marquardt 1963, J. SIAM 11, 431) over the positions `start` (one
/// source or two), run to convergence: [`Refinement`]. Returns (positions, χ²).
fn refine(
    model: &TrailedPsf,
    px: &Pixels,
    start: &[f64],
    limit: Option<(f64, f64, f64)>,
    max_steps: u64,
) -> (Vec<f64>, f64) {
    let mut r = Refinement::start(model, px, start, limit);
    r.advance(model, px, limit, max_steps);
    (r.q, r.chi2)
}

/// A Levenberg–Marquardt refinement that can be paused and resumed (the binary search races
/// its starts). Each step solves the damped normal equations of all parameters (positions,
/// fluxes, background; [`normal_equations`]), moves the positions only, and re-solves the
/// linear parameters exactly there ([`chi2_at`]: variable projection, with the full Jacobian
/// giving the positions' Schur-complement step, as in Kaufman 1975). A step is taken only
/// when it lowers χ²; the damping λ falls tenfold after a success and rises tenfold after a
/// failure. It is done when a step gains less than [`LM_TOLERANCE`] or when no damping
/// helps.
///
/// Written here, not taken from a crate: the residuals are re-solved linearly inside each
/// trial and the parameter count is tiny and fixed, so a stack-sized solver is all it needs.
struct Refinement {
    q: Vec<f64>,
    chi2: f64,
    c: Linear,
    lambda: f64,
    steps: u64,
    done: bool,
}

impl Refinement {
    fn start(
        model: &TrailedPsf,
        px: &Pixels,
        start: &[f64],
        limit: Option<(f64, f64, f64)>,
    ) -> Refinement {
        let (chi2, c) = chi2_at(model, px, start, limit);
        Refinement {
            q: start.to_vec(),
            chi2,
            c,
            lambda: 1e-3,
            steps: 0,
            done: !chi2.is_finite(),
        }
    }

    /// Steps until done or until `max_steps` steps in all.
    fn advance(
        &mut self,
        model: &TrailedPsf,
        px: &Pixels,
        limit: Option<(f64, f64, f64)>,
        max_steps: u64,
    ) {
        while !self.done && self.steps < max_steps {
            self.steps += 1;
            self.done = !self.step(model, px, limit);
        }
    }

    /// One step; false when it is the last (no damping helps, or the gain is below
    /// [`LM_TOLERANCE`]).
    fn step(&mut self, model: &TrailedPsf, px: &Pixels, limit: Option<(f64, f64, f64)>) -> bool {
        let n = self.q.len();
        let (a, g, k) = normal_equations(model, px, &self.q, &self.c);
        while self.lambda < 1e8 {
            let mut d = a;
            for u in 0..k {
                // A parameter the pixels do not constrain (a component with no flux) stays put.
                d[u][u] = if a[u][u] > 0.0 {
                    a[u][u] * (1.0 + self.lambda)
                } else {
                    1.0
                };
            }
            if let Some(step) = solve_leading(d, g, k) {
                let trial: Vec<f64> = (0..n).map(|u| self.q[u] + step[u]).collect();
                let (t_chi2, t_c) = chi2_at(model, px, &trial, limit);
                if t_chi2 < self.chi2 {
                    self.lambda = (0.1 * self.lambda).max(1e-9);
                    let gain = self.chi2 - t_chi2;
                    (self.q, self.chi2, self.c) = (trial, t_chi2, t_c);
                    return gain >= LM_TOLERANCE;
                }
            }
            self.lambda *= 10.0;
        }
        false
    }
}

/// The pixels of the fit box around (x0, y0) with finite values and positive variance.
fn gather(
    image: &ArrayView2<f64>,
    variance: &PixelVariance,
    bad: &ArrayView2<bool>,
    (x0, y0): (f64, f64),
    radius: f64,
    exclude: &[(f64, f64, f64)],
    plane: bool,
) -> Pixels {
    let (ny, nx) = image.dim();
    let r = radius.ceil() as isize;
    let (cx, cy) = (x0.round() as isize, y0.round() as isize);
    let (i0, i1) = ((cx - r).max(0), (cx + r).min(nx as isize - 1));
    let (j0, j1) = ((cy - r).max(0), (cy + r).min(ny as isize - 1));
    let mut px = Pixels {
        x: vec![],
        y: vec![],
        col: vec![],
        row: vec![],
        origin: (i0 as f64, j0 as f64),
        extent: ((i1 - i0 + 1).max(0) as usize, (j1 - j0 + 1).max(0) as usize),
        v: vec![],
        w: vec![],
        centre: (0.0, 0.0),
        plane,
        bb: [[0.0; 3]; 3],
        bv: [0.0; 3],
        vv: 0.0,
    };
    for j in j0..=j1 {
        for i in i0..=i1 {
            let (ju, iu) = (j as usize, i as usize);
            let v = image[[ju, iu]];
            let var = variance.at(ju, iu, v);
            let (fi, fj) = (i as f64, j as f64);
            let inside = (fi - x0).hypot(fj - y0) <= radius;
            let excluded = exclude
                .iter()
                .any(|&(ex, ey, er)| (fi - ex).hypot(fj - ey) <= er);
            if inside
                && !excluded
                && !bad[[ju, iu]]
                && v.is_finite()
                && var > 0.0
                && var.is_finite()
            {
                px.x.push(i as f64);
                px.y.push(j as f64);
                px.col.push((i - i0) as usize);
                px.row.push((j - j0) as usize);
                px.v.push(v);
                px.w.push(1.0 / var);
            }
        }
    }
    px.refresh();
    px
}

/// The pixels a fit reads: background-subtracted image, per-pixel variance, bad pixels.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Image − background, DN.
    pub image: ArrayView2<'a, f64>,
    /// Variance of each pixel, DN².
    pub variance: PixelVariance<'a>,
    /// Pixels no fit may use.
    pub bad: ArrayView2<'a, bool>,
}

/// Fits the target near `start` in `frame` (a residual background is fitted) as one and as
/// two trailed sources, leaving out pixels within the `exclude` circles (x, y, radius px:
/// unrelated neighbours, cosmic rays).
///
/// Fails with [`KernelError::InvalidParameter`] for a non-positive FWHM,
/// [`KernelError::NonFinitePixels`] with fewer than 10 usable pixels and
/// [`KernelError::NonPositiveFlux`] when no single source of positive flux fits.
pub fn fit_single_and_binary(
    frame: &Frame,
    model: &TrailedPsf,
    start: (f64, f64),
    exclude: &[(f64, f64, f64)],
    fwhm_px: f64,
    p: &FitParams,
) -> Result<BinaryFit, KernelError> {
    let f = fit_both(frame, model, start, exclude, fwhm_px, p)?;
    let (s, chi2_s, cs) = &f.single;
    let (b, chi2_b, cb) = &f.binary;
    Ok(summarise(
        model,
        &f.px,
        f.weighted_at,
        (s, *chi2_s, *cs),
        (b, *chi2_b, *cb),
    ))
}

/// The single and binary fits of [`fit_single_and_binary`], not yet summarised.
fn fit_both(
    frame: &Frame,
    model: &TrailedPsf,
    start: (f64, f64),
    exclude: &[(f64, f64, f64)],
    fwhm_px: f64,
    p: &FitParams,
) -> Result<Fitted, KernelError> {
    if !(fwhm_px > 0.0 && fwhm_px.is_finite()) {
        return Err(KernelError::InvalidParameter {
            name: "fwhm_px",
            value: fwhm_px,
            reason: "must be a finite number > 0",
        });
    }
    let radius = p.box_radius(fwhm_px, model.trail_px);
    let mut px = gather(
        &frame.image,
        &frame.variance,
        &frame.bad,
        start,
        radius,
        exclude,
        p.background == FitBackground::Plane,
    );
    if px.len() < 10 {
        return Err(KernelError::NonFinitePixels { count: px.len() });
    }

    let (s, _) = refine(model, &px, &[start.0, start.1], None, p.max_iterations);
    let (_, c) = single_at(model, &px, s[0], s[1]);
    if !(c.f1 > 0.0) {
        return Err(KernelError::NonPositiveFlux);
    }
    // Add the model's own variance, then refit the single on the final weights.
    let weighted_at = Source {
        x: s[0],
        y: s[1],
        flux: c.f1,
    };
    for k in 0..px.len() {
        let sig = c.f1 * model.sigma_at(px.x[k] - s[0], px.y[k] - s[1]);
        px.w[k] = 1.0 / (1.0 / px.w[k] + sig * sig);
    }
    px.refresh();
    let (s, chi2_s) = refine(model, &px, &s, None, p.max_iterations);
    let (_, cs) = single_at(model, &px, s[0], s[1]);
    let (b, chi2_b) = search_binary(model, &px, (s[0], s[1]), fwhm_px, p);
    let (_, cb) = binary_at(model, &px, &b);
    Ok(Fitted {
        px,
        weighted_at,
        single: (s, chi2_s, cs),
        binary: (b, chi2_b, cb),
    })
}

/// The two fits before they are summarised: the pixels (with their final weights), the
/// place the model's variance was evaluated, and per model its positions, χ² and linear
/// solution.
struct Fitted {
    px: Pixels,
    weighted_at: Source,
    single: (Vec<f64>, f64, Linear),
    binary: (Vec<f64>, f64, Linear),
}

impl Fitted {
    /// Δχ² = χ²_single − χ²_binary, at least 0 (as [`BinaryFit::delta_chi2`]).
    fn delta_chi2(&self) -> f64 {
        (self.single.1 - self.binary.1).max(0.0)
    }
}

/// [`fit_single_and_binary`]'s Δχ² alone, without the uncertainties of the binary's
/// parameters (the Fisher matrix and its propagation): what a null draw needs, bit for bit
/// the same number.
pub fn fit_delta_chi2(
    frame: &Frame,
    model: &TrailedPsf,
    start: (f64, f64),
    exclude: &[(f64, f64, f64)],
    fwhm_px: f64,
    p: &FitParams,
) -> Result<f64, KernelError> {
    fit_both(frame, model, start, exclude, fwhm_px, p).map(|f| f.delta_chi2())
}

/// Grid search of the companion, then local refinement of the best starts.
fn search_binary(
    model: &TrailedPsf,
    px: &Pixels,
    (xs, ys): (f64, f64),
    fwhm_px: f64,
    p: &FitParams,
) -> (Vec<f64>, f64) {
    let rmax = p.search_radius_fwhm * fwhm_px + 0.5 * model.trail_px;
    let step = p.grid_step_px.max(0.1);
    let k = (rmax / step).ceil() as i64;
    let mut grid: Vec<(f64, [f64; 4])> = Vec::new();
    let t1 = template(model, px, xs, ys);
    let s1 = template_sums(px, &t1, None);
    // A whole-pixel step moves the companion by whole pixels: its template is the primary's
    // read shifted (the default 1-px grid); any other step interpolates each trial.
    let whole = (step.fract() == 0.0).then_some(step as i64);
    let shifted = whole.map(|w| ShiftedTemplate::new(model, px, (xs, ys), k * w));
    let at = shifted
        .as_ref()
        .map(|st| st.indices(px))
        .unwrap_or_default();
    let mut t2 = Vec::with_capacity(px.len());
    for gy in -k..=k {
        for gx in -k..=k {
            let (dx, dy) = (gx as f64 * step, gy as f64 * step);
            let d = dx.hypot(dy);
            if d < p.min_separation_px || d > rmax {
                continue;
            }
            let q = [xs, ys, xs + dx, ys + dy];
            let chi2 = match (&shifted, whole) {
                (Some(st), Some(w)) => {
                    st.shifted(&at, (gx * w, gy * w), &mut t2);
                    binary_with_template(px, (&t1, &s1), &t2).0
                }
                _ => binary_with(model, px, (&t1, &s1), (q[2], q[3])).0,
            };
            grid.push((chi2, q));
        }
    }
    grid.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Both components stay within the search region (plus a pixel for the primary's shift).
    let limit = Some((xs, ys, rmax + 1.0));
    let mut runs: Vec<Refinement> = Vec::with_capacity(2 * p.starts.max(1));
    for (_, q) in grid.iter().take(p.starts.max(1)) {
        let (dx, dy) = (q[2] - q[0], q[3] - q[1]);
        let symmetric = [xs - 0.5 * dx, ys - 0.5 * dy, xs + 0.5 * dx, ys + 0.5 * dy];
        for start in [q.as_slice(), symmetric.as_slice()] {
            runs.push(Refinement::start(model, px, start, limit));
        }
    }
    // The race (successive halving): every start `race_steps` steps, then the better half
    // (lower χ², the first of equals) as many more, until one is left to converge; with
    // `race_steps` 0 every start converges and the best is kept.
    let race = if p.race_steps == 0 {
        p.max_iterations
    } else {
        p.race_steps.min(p.max_iterations)
    };
    let mut budget = 0;
    while runs.len() > 1 {
        budget = (budget + race).min(p.max_iterations);
        for r in runs.iter_mut() {
            r.advance(model, px, limit, budget);
        }
        runs.sort_by(|a, b| a.chi2.total_cmp(&b.chi2));
        let keep = if budget == p.max_iterations {
            1
        } else {
            runs.len().div_ceil(2)
        };
        runs.truncate(keep);
    }
    let no_fit = || (vec![xs, ys, xs, ys], f64::INFINITY);
    let Some(mut best) = runs.pop() else {
        return no_fit();
    };
    best.advance(model, px, limit, p.max_iterations);
    if best.chi2.is_finite() {
        (best.q, best.chi2)
    } else {
        no_fit()
    }
}

/// Orders the components (brighter first), computes Δχ², separation, angle and Δm with their
/// errors from the Fisher matrix.
fn summarise(
    model: &TrailedPsf,
    px: &Pixels,
    weighted_at: Source,
    (s, chi2_s, cs): (&[f64], f64, Linear),
    (b, chi2_b, cb): (&[f64], f64, Linear),
) -> BinaryFit {
    let (mut p1, mut p2) = (
        Source {
            x: b[0],
            y: b[1],
            flux: cb.f1,
        },
        Source {
            x: b[2],
            y: b[3],
            flux: cb.f2,
        },
    );
    if p2.flux > p1.flux {
        std::mem::swap(&mut p1, &mut p2);
    }
    let (dx, dy) = (p2.x - p1.x, p2.y - p1.y);
    let d = dx.hypot(dy);
    let pa = dy.atan2(dx);
    let dm = if p2.flux > 0.0 {
        -2.5 * (p2.flux / p1.flux).log10()
    } else {
        f64::INFINITY
    };
    let errs = if p2.flux > 0.0 && d > 0.0 {
        propagate(model, px, &p1, &p2)
    } else {
        [f64::INFINITY; 3]
    };
    BinaryFit {
        single: Source {
            x: s[0],
            y: s[1],
            flux: cs.f1,
        },
        single_background: cs.bg,
        weighted_at,
        chi2_single: chi2_s,
        primary: p1,
        companion: p2,
        binary_background: cb.bg,
        chi2_binary: chi2_b,
        n_pixels: px.len(),
        delta_chi2: (chi2_s - chi2_b).max(0.0),
        separation_px: (d, errs[0]),
        position_angle_rad: (pa, errs[1]),
        delta_mag: (dm, errs[2]),
    }
}

/// The pictures of a fit: the target's pixels and both fitted models on a square box, with
/// each pixel's noise, for a reader to judge the fit by eye.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamps {
    /// Column of the box's first pixel, px.
    pub x0: usize,
    /// Row of the box's first pixel, px.
    pub y0: usize,
    /// Box width (= height), px.
    pub width: usize,
    /// Image − background, DN, row-major; NaN at pixels no fit may use.
    pub data: Vec<f64>,
    /// The single model F·T + b, DN.
    pub single: Vec<f64>,
    /// The binary model F₁·T₁ + F₂·T₂ + b, DN.
    pub binary: Vec<f64>,
    /// The noise σ of each pixel as the fit weighs it (pixel variance plus the PSF model's,
    /// (F·σ_T)²), DN; NaN where unknown.
    pub sigma: Vec<f64>,
}

/// [`Stamps`] of `fit` on the square of half-width ⌈`fit_radius_fwhm`·FWHM + L/2⌉ around the
/// single fit (the fit box's bounding square, clipped to the image): residuals
/// (data − model)/σ show what each model leaves.
pub fn stamps(
    frame: &Frame,
    model: &TrailedPsf,
    fit: &BinaryFit,
    fwhm_px: f64,
    p: &FitParams,
) -> Stamps {
    let (ny, nx) = frame.bad.dim();
    let r = p.box_radius(fwhm_px, model.trail_px).ceil().max(1.0) as usize;
    let s = fit.single;
    let (cx, cy) = (
        (s.x.round().max(0.0) as usize).min(nx.saturating_sub(1)),
        (s.y.round().max(0.0) as usize).min(ny.saturating_sub(1)),
    );
    // A square box, shifted (not cut) at the image's edges where the image allows.
    let width = (2 * r + 1).min(nx).min(ny);
    let x0 = cx.saturating_sub(r).min(nx - width);
    let y0 = cy.saturating_sub(r).min(ny - width);
    let n = width * width;
    let mut out = Stamps {
        x0,
        y0,
        width,
        data: Vec::with_capacity(n),
        single: Vec::with_capacity(n),
        binary: Vec::with_capacity(n),
        sigma: Vec::with_capacity(n),
    };
    let at = |src: &Source, x: f64, y: f64| src.flux * model.value(x - src.x, y - src.y);
    for j in y0..y0 + width {
        for i in x0..x0 + width {
            let (x, y) = (i as f64, j as f64);
            let single = at(&s, x, y) + fit.single_background.at(x, y);
            let binary =
                at(&fit.primary, x, y) + at(&fit.companion, x, y) + fit.binary_background.at(x, y);
            let v = frame.image[[j, i]];
            let w = fit.weighted_at;
            let psf = w.flux * model.sigma_at(x - w.x, y - w.y);
            // The fit's weights: the variance at the pixel's value, plus the PSF model's.
            let var = frame.variance.at(j, i, v) + psf * psf;
            let usable = !frame.bad[[j, i]] && v.is_finite() && var > 0.0 && var.is_finite();
            out.data.push(if usable { v } else { f64::NAN });
            out.single.push(single);
            out.binary.push(binary);
            out.sigma.push(if usable { var.sqrt() } else { f64::NAN });
        }
    }
    out
}

/// Δχ² of `draws` singles made from the fitted single model of `fit` and the pixels' own
/// noise, each fitted exactly as the target was: the null distribution of the statistic for
/// this image, PSF, trail, brightness and noise (a parametric bootstrap).
///
/// Each draw is the single model F·T + b on the target's fit box (the same bad and excluded
/// pixels) plus Gaussian noise of the pixel variance (`frame.variance` at the model value,
/// plus the PSF model's (F·σ_T)²). Draws whose fit fails are left out.
#[allow(clippy::too_many_arguments)]
pub fn null_delta_chi2<R: rand::Rng>(
    frame: &Frame,
    model: &TrailedPsf,
    fit: &BinaryFit,
    exclude: &[(f64, f64, f64)],
    fwhm_px: f64,
    p: &FitParams,
    draws: usize,
    rng: &mut R,
) -> Vec<f64> {
    let (ny, nx) = frame.bad.dim();
    let radius = p.box_radius(fwhm_px, model.trail_px);
    let r = radius.ceil() as usize + 1;
    let s = fit.single;
    let (cx, cy) = (s.x.round().max(0.0) as usize, s.y.round().max(0.0) as usize);
    let (i0, j0) = (cx.saturating_sub(r), cy.saturating_sub(r));
    let (i1, j1) = ((cx + r + 1).min(nx), (cy + r + 1).min(ny));
    if i1 <= i0 || j1 <= j0 {
        return Vec::new();
    }
    let shape = (j1 - j0, i1 - i0);
    let offset = |i: usize, j: usize| ((i0 + i) as f64 - s.x, (j0 + j) as f64 - s.y);
    let mean = Array2::from_shape_fn(shape, |(j, i)| {
        let (dx, dy) = offset(i, j);
        s.flux * model.value(dx, dy) + fit.single_background.at((i0 + i) as f64, (j0 + j) as f64)
    });
    // Fitting a draw adds the PSF term again: it gets the pixel variance alone.
    let pixel_var = Array2::from_shape_fn(shape, |(j, i)| {
        frame.variance.at(j0 + j, i0 + i, mean[[j, i]])
    });
    let sd = Array2::from_shape_fn(shape, |(j, i)| {
        let (dx, dy) = offset(i, j);
        let psf_sig = s.flux * model.sigma_at(dx, dy);
        (pixel_var[[j, i]] + psf_sig * psf_sig).sqrt()
    });
    let box_bad = frame.bad.slice(ndarray::s![j0..j1, i0..i1]);
    let shifted: Vec<(f64, f64, f64)> = exclude
        .iter()
        .map(|&(x, y, r)| (x - i0 as f64, y - j0 as f64, r))
        .collect();
    let start = (s.x - i0 as f64, s.y - j0 as f64);
    let normal = rand_distr::StandardNormal;
    let mut out = Vec::with_capacity(draws);
    for _ in 0..draws {
        let img = ndarray::Zip::from(&mean)
            .and(&sd)
            .map_collect(|&m, &sd| m + sd * rand_distr::Distribution::<f64>::sample(&normal, rng));
        let f = Frame {
            image: img.view(),
            variance: PixelVariance::Map(pixel_var.view()),
            bad: box_bad.view(),
        };
        if let Ok(d) = fit_delta_chi2(&f, model, start, &shifted, fwhm_px, p) {
            out.push(d);
        }
    }
    out
}

/// 1σ errors of (d, ψ, Δm) from the inverse Fisher matrix F⁻¹, F = JᵀV⁻¹J, of
/// (x₁, y₁, x₂, y₂, F₁, F₂) and the background's parameters (1 or 3): the background's slopes,
/// when fitted, take their share of the errors.
fn propagate(model: &TrailedPsf, px: &Pixels, p1: &Source, p2: &Source) -> [f64; 3] {
    const H: f64 = 1e-3;
    let row = |k: usize| -> [f64; 9] {
        let (i, j) = (px.x[k], px.y[k]);
        let grad = |s: &Source| {
            let gx =
                (model.value(i - s.x - H, j - s.y) - model.value(i - s.x + H, j - s.y)) / (2.0 * H);
            let gy =
                (model.value(i - s.x, j - s.y - H) - model.value(i - s.x, j - s.y + H)) / (2.0 * H);
            (s.flux * gx, s.flux * gy, model.value(i - s.x, j - s.y))
        };
        let (a1, b1, t1) = grad(p1);
        let (a2, b2, t2) = grad(p2);
        let b = px.basis(k);
        [a1, b1, a2, b2, t1, t2, b[0], b[1], b[2]]
    };
    // Only the block of positions and fluxes is needed.
    fn block<const N: usize>(c: [[f64; N]; N]) -> [[f64; 6]; 6] {
        std::array::from_fn(|r| std::array::from_fn(|k| c[r][k]))
    }
    let cov = if px.plane {
        invert::<9>(fisher(px, row)).map(block)
    } else {
        invert::<7>(fisher(px, |k| {
            let r = row(k);
            std::array::from_fn(|i| r[i])
        }))
        .map(block)
    };
    let Some(cov) = cov else {
        return [f64::INFINITY; 3];
    };
    let (dx, dy) = (p2.x - p1.x, p2.y - p1.y);
    let d2 = dx * dx + dy * dy;
    let d = d2.sqrt();
    let ln10 = std::f64::consts::LN_10;
    let g_d = [-dx / d, -dy / d, dx / d, dy / d, 0.0, 0.0];
    let g_pa = [dy / d2, -dx / d2, -dy / d2, dx / d2, 0.0, 0.0];
    let g_m = [
        0.0,
        0.0,
        0.0,
        0.0,
        2.5 / (ln10 * p1.flux),
        -2.5 / (ln10 * p2.flux),
    ];
    // The gradients vanish on the background's parameters.
    let quad = |g: &[f64; 6]| {
        let mut s = 0.0;
        for r in 0..6 {
            for c in 0..6 {
                s += g[r] * cov[r][c] * g[c];
            }
        }
        s.max(0.0).sqrt()
    };
    [quad(&g_d), quad(&g_pa), quad(&g_m)]
}

/// Σₖ wₖ·rₖ·rₖᵀ over the pixels, rₖ = `row(k)`.
fn fisher<const N: usize>(px: &Pixels, row: impl Fn(usize) -> [f64; N]) -> [[f64; N]; N] {
    let mut f = [[0.0f64; N]; N];
    for k in 0..px.len() {
        let r = row(k);
        for i in 0..N {
            for j in 0..N {
                f[i][j] += px.w[k] * r[i] * r[j];
            }
        }
    }
    f
}

/// Inverse of a symmetric positive-definite N×N matrix by Gauss–Jordan elimination with
/// partial pivoting; `None` when (numerically) singular. (A fixed-size system on the stack:
/// no linear-algebra crate in the tree does this without LAPACK or allocation.)
fn invert<const N: usize>(a: [[f64; N]; N]) -> Option<[[f64; N]; N]> {
    let mut m = a;
    let mut inv = [[0.0f64; N]; N];
    for (k, row) in inv.iter_mut().enumerate() {
        row[k] = 1.0;
    }
    let scale = (0..N).map(|k| a[k][k].abs()).fold(0.0, f64::max);
    for col in 0..N {
        let piv = (col..N).max_by(|&r, &s| m[r][col].abs().total_cmp(&m[s][col].abs()))?;
        if !(m[piv][col].abs() > 1e-14 * scale) {
            return None;
        }
        m.swap(col, piv);
        inv.swap(col, piv);
        let p = m[col][col];
        for c in 0..N {
            m[col][c] /= p;
            inv[col][c] /= p;
        }
        for r in 0..N {
            if r != col {
                let f = m[r][col];
                if f != 0.0 {
                    for c in 0..N {
                        m[r][c] -= f * m[col][c];
                        inv[r][c] -= f * inv[col][c];
                    }
                }
            }
        }
    }
    Some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Gaussian ePSF (σ 2 px) on a 2× grid of radius 8 px, node (row, column) uncertainty
    /// `sigma(j, i)`.
    fn gaussian_epsf(sigma: impl Fn(usize, usize) -> f64) -> Epsf {
        let (os, r) = (2usize, 8usize);
        let n = 2 * r * os + 1;
        let nodes = crate::kernels::epsf::gaussian_nodes(
            2.0 * (8.0 * std::f64::consts::LN_2).sqrt(),
            r,
            os,
        );
        let sig = Array2::from_shape_fn((n, n), |(j, i)| sigma(j, i));
        Epsf::from_nodes(nodes, sig, os)
    }

    /// The fit's lookup gives the trailed template and its gradient at every fitted pixel bit
    /// for bit as the pointwise methods, for a box cut by the image's corner and reaching
    /// past the template, a source off the box, and a pixel left out.
    #[test]
    fn the_template_lookup_is_the_pointwise_evaluation_bit_for_bit() {
        let psf = gaussian_epsf(|_, _| 0.0);
        let model = TrailedPsf::new(&psf, 3.1, 0.7);
        let img = Array2::from_elem((40, 50), 1.0);
        let mut bad = Array2::from_elem((40, 50), false);
        bad[[3, 4]] = true;
        let var = PixelVariance::Map(img.view());
        let px = gather(&img.view(), &var, &bad.view(), (4.3, 2.8), 14.0, &[], true);
        assert_eq!(px.origin, (0.0, 0.0));
        for at in [(4.3, 2.8), (-3.6, 9.2)] {
            let look = TemplateLookup::new(&model, &px, at);
            let t = template(&model, &px, at.0, at.1);
            let mut outside = 0;
            for (p, &tp) in t.iter().enumerate() {
                let (dx, dy) = (px.x[p] - at.0, px.y[p] - at.1);
                assert_eq!(tp, model.value(dx, dy));
                let got = look.value_and_gradient(px.col[p], px.row[p]);
                assert_eq!(got, model.value_and_gradient(dx, dy));
                outside += usize::from(tp == 0.0);
            }
            assert!(
                outside > 0 && outside < px.len(),
                "{outside} outside at {at:?}"
            );
        }
    }

    #[test]
    fn the_trailed_grid_is_the_pointwise_sum_bit_for_bit() {
        let psf = gaussian_epsf(|j, i| 1e-3 * (1 + (i + 2 * j) % 3) as f64);
        let trail = trail_nodes(2.3, -0.4);
        let dx: Vec<f64> = (0..31).map(|k| -10.2 + 0.71 * k as f64).collect();
        let dy: Vec<f64> = (0..27).map(|k| -9.6 + 0.77 * k as f64).collect();
        let (mut v, mut s) = (Array2::zeros((27, 31)), Array2::zeros((27, 31)));
        trailed_on_grid(&psf, &trail, &dx, &dy, &mut v, Some(&mut s));
        let mut only = Array2::zeros((27, 31));
        trailed_on_grid(&psf, &trail, &dx, &dy, &mut only, None);
        for j in 0..27 {
            for i in 0..31 {
                assert_eq!(v[[j, i]], trailed_value(&psf, &trail, dx[i], dy[j]));
                let sigma: f64 = trail
                    .iter()
                    .map(|&(ox, oy, wk)| wk * psf.sigma_at(dx[i] - ox, dy[j] - oy))
                    .sum();
                assert_eq!(s[[j, i]], sigma);
                assert_eq!(only[[j, i]], v[[j, i]]);
            }
        }
        assert!(v.iter().any(|&x| x > 0.01) && v.iter().any(|&x| x == 0.0));
    }

    #[test]
    fn a_shifted_template_reads_what_interpolation_gives() {
        // A Gaussian ePSF trailed 1.5 px; the fitted pixels a disk with a hole (an excluded
        // neighbour), so the bounding box and the pixel set differ.
        let model = TrailedPsf::new(&gaussian_epsf(|_, _| 0.0), 1.5, 0.7);
        let img = Array2::from_elem((41, 41), 1.0);
        let bad = Array2::from_elem((41, 41), false);
        let var = PixelVariance::Model {
            sky_var: 1.0,
            gain: f64::INFINITY,
        };
        let px = gather(
            &img.view(),
            &var,
            &bad.view(),
            (20.3, 19.6),
            9.0,
            &[(26.0, 20.0, 2.5)],
            true,
        );
        let (xs, ys) = (20.37, 19.58);
        let st = ShiftedTemplate::new(&model, &px, (xs, ys), 6);
        let (mut got, at) = (Vec::new(), st.indices(&px));
        for (gx, gy) in [(0, 0), (3, -2), (-6, 6), (1, 5)] {
            st.shifted(&at, (gx, gy), &mut got);
            let want = template(&model, &px, xs + gx as f64, ys + gy as f64);
            for (a, b) in got.iter().zip(&want) {
                assert!(
                    (a - b).abs() <= 1e-15,
                    "shift ({gx}, {gy}): {a} against {b}"
                );
            }
            assert!(want.iter().any(|&v| v > 0.01), "the source lies in the box");
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // matrix indices read as the algebra does
    fn solve_leading_solves_the_leading_block_and_refuses_a_singular_one() {
        let mut a = [[0.0; 5]; 5];
        for r in 0..5 {
            for c in 0..5 {
                a[r][c] = 1.0 / (1.0 + r as f64 + c as f64) + if r == c { 0.5 } else { 0.0 };
            }
        }
        // Entries outside the leading block must not matter.
        a[4][4] = f64::NAN;
        let want = [1.0, -2.0, 0.5, 3.0];
        let mut b = [0.0; 5];
        for r in 0..4 {
            b[r] = (0..4).map(|c| a[r][c] * want[c]).sum();
        }
        let x = solve_leading(a, b, 4).unwrap();
        for k in 0..4 {
            assert!((x[k] - want[k]).abs() < 1e-10, "{x:?}");
        }
        // Two equal rows and columns: singular.
        let mut s = a;
        for c in 0..5 {
            s[1][c] = s[0][c];
        }
        for r in 0..5 {
            s[r][1] = s[r][0];
        }
        assert!(solve_leading(s, b, 3).is_none());
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // matrix indices read as the algebra does
    fn invert_inverts() {
        let mut a = [[0.0; 7]; 7];
        for r in 0..7 {
            for c in 0..7 {
                a[r][c] = 1.0 / (1.0 + r as f64 + c as f64) + if r == c { 1.0 } else { 0.0 };
            }
        }
        let inv = invert::<7>(a).unwrap();
        for r in 0..7 {
            for c in 0..7 {
                let s: f64 = (0..7).map(|k| a[r][k] * inv[k][c]).sum();
                assert!((s - if r == c { 1.0 } else { 0.0 }).abs() < 1e-10);
            }
        }
    }
}
