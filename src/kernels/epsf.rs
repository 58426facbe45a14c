//! An empirical, pixel-integrated PSF ("effective PSF") built from an image's own field stars
//! (Anderson & King 2000, PASP 112, 1360; as photutils' `EPSFBuilder` and PSFEx's pixel basis,
//! Bertin 2011, ASP Conf. 442, 435), for technique (iii).
//!
//! **Model.** ψ(Δx, Δy) is the fraction of a point source's flux that falls in a pixel whose
//! centre lies at offset (Δx, Δy) px from the source; a source of flux F at (x₀, y₀) is
//! predicted as F·ψ(i − x₀, j − y₀) in pixel (column i, row j). Because ψ is sampled at pixel
//! centres it already holds the pixel response: no further integration over the pixel. ψ is
//! tabulated on a grid of step 1/`oversampling` px covering |Δx|, |Δy| ≤ `radius_fwhm` × FWHM,
//! evaluated between nodes by the cubic B-spline of [`super::spline`], zero outside, and
//! normalised so that the sum over a pixel grid is 1 (Σ nodes / os² = 1).
//!
//! **Building it.** Start from a circular Gaussian of the measured seeing. Then iterate:
//! (1) fit each star's flux and position to the current ψ by weighted least squares
//! (Gauss–Newton steps from its previous fit, weights 1/variance, at most three, until a
//! step moves it less than 3·10⁻³ px, which leaves it ~3·10⁻⁵ px from its optimum); (2) remove the stars' mean position shift, so the
//! model stays centred where the windowed centroids put the stars (the gauge of the model);
//! (3) reject stars whose reduced χ² is an outlier (median + `star_clip` × 1.4826 MAD — blends,
//! galaxies, cosmic rays) and single samples beyond `pixel_clip` σ of the stars' median
//! residual at their node (about the median, not zero, so that the samples that carry a
//! correction every star shares are kept: [`ClippedSamples`]); (4) add to each node the
//! weighted mean of the normalised residuals (pixel/F − ψ) that fall nearest it, smoothed by a
//! normalised [1 2 1]-type convolution over neighbouring nodes (the fixed point still has zero
//! mean residual per node: the kernel's transfer function is positive below Nyquist);
//! (5) renormalise. Nodes no star sampled are filled by the smoothing.
//!
//! **Uncertainty.** Per node, the standard error of the smoothed correction: with S = Σ w·r
//! and W = Σ w over a node's samples (w = F²/V, the weight of a normalised residual r),
//! σ_ψ² = Σ_K t²·Σw²r² / (Σ_K t·W)² for the kernel taps t — the scatter of the samples
//! themselves, pooled exactly as the model was. A model pixel then has variance F²σ_ψ².
//!
//! **Variation across the field.** With `linear_variation` and a place `at` (the target),
//! the model is a plane in the stars' offsets d from that place, ψ + d·∇ψ: each star is
//! fitted to, and its residuals taken against, the model at its own offset, and step (4)
//! fits per node a weighted plane a + b·d to the smoothed residual sums, adding a to ψ and
//! b to ∇ψ (PSFEx's degree-1 model, evaluated at the target). The intercept's variance is
//! larger than the mean's by (M⁻¹)₀₀·W, capped at [`MAX_INFLATION`] (beyond it — stars all
//! on one side — the node takes the mean). The gradient starts at zero and converges more
//! slowly than ψ (in the test of a linear FWHM gradient, 65 % of the plain model's bias is
//! left after 8 iterations, 21 % after 30). Off by default: on the synthetic survey it did
//! not lower technique (iii)'s false-alarm rate (see `ARCHITECTURE.md`, decision 43).
//!
//! **Replicates** for technique (iii)'s null draws: [`Epsf::bootstrap`] gives the model's own
//! sampling error (the mean's); [`Epsf::star_replicate`] the PSF as one more star of the
//! field would show it, carried along the PSF's fitted smooth variation to the target's
//! place (the stars' spread about that variation, each star's noise replaced by the model's
//! error at the place, with DerSimonian–Laird's estimate of the spread: [`node_replicates`]),
//! which is what the target's PSF is to the model.
//!
//! Fails (typed [`KernelError`]) with fewer than `min_stars` usable stars or bad parameters.

use std::borrow::Cow;

use ndarray::{Array2, ArrayView2};

use super::KernelError;
use super::noise::PixelVariance;
use super::spline::{self, interpolate, interpolate_with_gradient, prefilter};

/// Spline padding of the node grid (zeros), so evaluation at the edge sees zeros.
const PAD: usize = 3;

pub use crate::core::config::EpsfParams;

/// A star as the builder used it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpsfStar {
    /// Fitted centre, px.
    pub x: f64,
    /// Fitted centre, px.
    pub y: f64,
    /// Fitted flux (within the model's extent), DN.
    pub flux: f64,
    /// Reduced χ² of the star against the final model.
    pub chi2_red: f64,
    /// Whether the star entered the final model.
    pub kept: bool,
}

/// An empirical PSF on an oversampled grid, with its per-node uncertainty.
#[derive(Debug, Clone)]
pub struct Epsf {
    /// Nodes per pixel.
    pub oversampling: usize,
    /// Half-size, px.
    pub radius_px: usize,
    /// Node values ψ, (2·radius·os + 1)², centre node at the source.
    pub values: Array2<f64>,
    /// Node uncertainties σ_ψ, same grid.
    pub sigma: Array2<f64>,
    /// The stars, in input order.
    pub stars: Vec<EpsfStar>,
    /// Each kept star's weighted residual sums against the final model (for
    /// [`Epsf::bootstrap`]); empty for models not built from stars.
    residuals: Vec<NodeSums>,
    /// The correction those sums give with every star counted once (what a replicate's is
    /// compared with; kept so a replicate pools the stars once, not twice).
    base_correction: Array2<f64>,
    /// Each kept star's scaled deviation gₛ·(r̄ₛ − r̄) (for [`Epsf::star_replicate`]).
    star_deviations: Vec<Array2<f64>>,
    /// Whether the stars were pooled by the local-linear fit.
    linear: bool,
    /// Spline coefficients of the padded value grid.
    coef: Array2<f64>,
}

/// One star's residuals pooled per node: S = Σ w·r and W = Σ w over its samples, and the
/// star's offset from the place the model is for, in units of [`OFFSET_UNIT_PX`].
#[derive(Debug, Clone)]
struct NodeSums {
    sum: Array2<f64>,
    w: Array2<f64>,
    d: (f64, f64),
}

/// Unit of the stars' offsets in the local-linear fit (conditioning only).
const OFFSET_UNIT_PX: f64 = 100.0;

/// Largest variance inflation of a node's intercept that the local-linear fit may cost
/// over the plain mean; beyond it (stars on one side of the target) the node takes the mean.
const MAX_INFLATION: f64 = 4.0;

impl Epsf {
    /// Wraps a node grid (odd side, centre node at the source), normalised to unit sum per
    /// pixel grid. Used by the builder, and to make a model from a known PSF in tests.
    pub fn from_nodes(values: Array2<f64>, sigma: Array2<f64>, oversampling: usize) -> Epsf {
        let n = values.nrows();
        let radius_px = (n - 1) / (2 * oversampling);
        let mut e = Epsf {
            oversampling,
            radius_px,
            values,
            sigma,
            stars: Vec::new(),
            residuals: Vec::new(),
            base_correction: Array2::zeros((0, 0)),
            star_deviations: Vec::new(),
            linear: false,
            coef: Array2::zeros((1, 1)),
        };
        e.normalise();
        e
    }

    fn centre(&self) -> f64 {
        (self.radius_px * self.oversampling) as f64
    }

    fn normalise(&mut self) {
        let os2 = (self.oversampling * self.oversampling) as f64;
        let s = self.values.sum() / os2;
        if s > 0.0 && s.is_finite() {
            self.values.mapv_inplace(|v| v / s);
            self.sigma.mapv_inplace(|v| v / s);
        }
        let n = self.values.nrows();
        let mut padded = Array2::zeros((n + 2 * PAD, n + 2 * PAD));
        padded
            .slice_mut(ndarray::s![PAD..PAD + n, PAD..PAD + n])
            .assign(&self.values);
        self.coef = prefilter(padded.view());
    }

    /// Node coordinates (column, row) of offset (dx, dy), or `None` outside the grid.
    fn node(&self, dx: f64, dy: f64) -> Option<(f64, f64)> {
        let os = self.oversampling as f64;
        let c = self.centre();
        let (u, v) = (dx * os + c, dy * os + c);
        let last = (self.values.nrows() - 1) as f64;
        (u >= 0.0 && v >= 0.0 && u <= last && v <= last).then_some((u, v))
    }

    /// ψ at offset (dx, dy) px of a pixel centre from the source; 0 outside the model.
    #[inline]
    pub fn value(&self, dx: f64, dy: f64) -> f64 {
        match self.node(dx, dy) {
            Some((u, v)) => interpolate(&self.coef.view(), u + PAD as f64, v + PAD as f64),
            None => 0.0,
        }
    }

    /// `[ψ, ∂ψ/∂dx, ∂ψ/∂dy]` at offset (dx, dy) px (derivatives per px, of the same spline
    /// [`Epsf::value`] evaluates); zeros outside the model.
    #[inline]
    pub fn value_and_gradient(&self, dx: f64, dy: f64) -> [f64; 3] {
        match self.node(dx, dy) {
            Some((u, v)) => {
                let [p, gu, gv] =
                    interpolate_with_gradient(&self.coef.view(), u + PAD as f64, v + PAD as f64);
                let os = self.oversampling as f64;
                [p, gu * os, gv * os]
            }
            None => [0.0; 3],
        }
    }

    /// Adds `weight`·ψ at every offset (`dx[i]`, `dy[j]`) to `values[[j, i]]`, and `weight`·σ_ψ
    /// to `sigma[[j, i]]` when `sigma` is given: the same numbers as [`Epsf::value`] and [`Epsf::sigma_at`] point
    /// by point (bit for bit), with each column's and each row's spline taps computed once —
    /// the inner loop of a trailed template, which evaluates ψ on a grid once per trail node.
    pub fn add_on_grid(
        &self,
        dx: &[f64],
        dy: &[f64],
        weight: f64,
        values: &mut Array2<f64>,
        mut sigma: Option<&mut Array2<f64>>,
    ) {
        let (cols, rows) = (
            self.axis_taps(dx.iter().copied()),
            self.axis_taps(dy.iter().copied()),
        );
        let nx = self.coef.ncols();
        let Some(flat) = self.coef.as_slice() else {
            // Not in standard layout (never built so): point by point.
            for ((j, i), v) in values.indexed_iter_mut() {
                *v += weight * self.value(dx[i], dy[j]);
                if let Some(s) = sigma.as_deref_mut() {
                    s[[j, i]] += weight * self.sigma_at(dx[i], dy[j]);
                }
            }
            return;
        };
        let pass = RowPass::of(flat, nx, &cols, &rows);
        let inside = inside_columns(&cols);
        for (j, row) in rows.iter().enumerate() {
            let Some(ty) = row else { continue };
            let mut out = values.row_mut(j);
            match (&pass, inside.clone(), out.as_slice_mut()) {
                (Some(p), Some(range), Some(out)) => p.add_row(ty, range, weight, out),
                _ => {
                    for (i, col) in cols.iter().enumerate() {
                        let Some(tx) = col else { continue };
                        let psi = match &pass {
                            Some(p) => p.sum(i, ty),
                            None => spline::interior_sum(flat, ty.rows(nx, tx), &tx.w, &ty.w),
                        };
                        out[i] += weight * psi;
                    }
                }
            }
            if let Some(s) = sigma.as_deref_mut() {
                let node_row = self.sigma.row(ty.node);
                let mut out = s.row_mut(j);
                for (i, col) in cols.iter().enumerate() {
                    let Some(tx) = col else { continue };
                    out[i] += weight * node_row[tx.node];
                }
            }
        }
    }

    /// The spline's taps along one axis at each offset of `d` (px), `None` outside the model
    /// (where [`Epsf::value`] is 0): what that function computes per axis and point, for
    /// callers that evaluate ψ at many points sharing a column or a row.
    fn axis_taps(&self, d: impl Iterator<Item = f64>) -> Vec<Option<AxisTap>> {
        let os = self.oversampling as f64;
        let (c, last) = (self.centre(), (self.values.nrows() - 1) as f64);
        d.map(|x| {
            let u = x * os + c;
            (u >= 0.0 && u <= last).then(|| {
                let (first, w, dw) = spline::taps_with_derivative(u + PAD as f64);
                AxisTap {
                    first: first as usize,
                    w,
                    dw,
                    node: u.round() as usize,
                }
            })
        })
        .collect()
    }

    /// σ_ψ at offset (dx, dy) (nearest node); 0 outside the model.
    pub fn sigma_at(&self, dx: f64, dy: f64) -> f64 {
        match self.node(dx, dy) {
            Some((u, v)) => self.sigma[[v.round() as usize, u.round() as usize]],
            None => 0.0,
        }
    }

    /// Number of stars in the final model.
    pub fn n_kept(&self) -> usize {
        self.stars.iter().filter(|s| s.kept).count()
    }

    /// A bootstrap replicate of the model: the kept stars resampled with replacement, and
    /// the model moved by the difference between the smoothed mean residual of the resample
    /// and that of the stars as they are — one Gauss–Newton step of the build from its fixed
    /// point (a one-step bootstrap; Davison & Hinkley 1997, §9.4). ψ_b − ψ then has the
    /// sampling covariance of ψ − ψ_true, smooth and correlated between nodes as the real
    /// error is, which white noise of variance σ_ψ² is not. `None` for a model not built from
    /// stars.
    pub fn bootstrap<R: rand::Rng>(&self, rng: &mut R) -> Option<Epsf> {
        let k = self.residuals.len();
        if k == 0 {
            return None;
        }
        let mut counts = vec![0.0f64; k];
        for _ in 0..k {
            counts[rng.random_range(0..k)] += 1.0;
        }
        let os = self.oversampling;
        let moved = correction(&self.residuals, &counts, os, self.linear).a - &self.base_correction;
        Some(self.moved_by(&moved, 1.0))
    }

    /// The PSF as one more star of the field would show it, carried to the model's place:
    /// ψ + a + gₛ·eₛ for one kept star s drawn uniformly, where per node uₛ = r̄ₛ − r̄ is the
    /// star's smoothed residual (as the build smooths them) less the stars' mean, a + b·dₛ a
    /// plane fitted to the uₛ over the stars' offsets dₛ from the place with the model's own
    /// weights 1/nₛ (nₛ the star's noise variance there, from its weights: the PSF's smooth
    /// variation), and eₛ = uₛ − a − b·dₛ what no plane explains ([`node_replicates`]). The
    /// variation left, τ², is the DerSimonian–Laird estimate from the weighted scatter about
    /// the plane; the place differs from the model by a plus a variation of variance
    /// τ² + Var(a), and gₛ² is that over eₛ's own variance (its noise, τ² and its leverage),
    /// so the replicate has the target's prediction error, with the star's noise taken out
    /// and the variation's shape (smooth, correlated between nodes) kept; where the stars
    /// agree within their noise it reduces to the model's sampling error, as
    /// [`Epsf::bootstrap`]. Nodes with too few stars or stars all on one side fit the mean
    /// (b = 0). Pixels the build clipped (> `pixel_clip` σ from the stars' median) are not in
    /// r̄ₛ, so for stars at very high S/N part of a strong variation is lost. `None` for fewer
    /// than two kept stars or a model not built from stars.
    pub fn star_replicate<R: rand::Rng>(&self, rng: &mut R) -> Option<Epsf> {
        let k = self.star_deviations.len();
        if k < 2 {
            return None;
        }
        let moved = &self.star_deviations[rng.random_range(0..k)];
        Some(self.moved_by(moved, 1.0))
    }

    /// The model with `f`·`moved` added to its nodes (non-finite sums taken as 0).
    fn moved_by(&self, moved: &Array2<f64>, f: f64) -> Epsf {
        let mut values = self.values.clone();
        values.scaled_add(f, moved);
        values.mapv_inplace(|v| if v.is_finite() { v } else { 0.0 });
        Epsf::from_nodes(values, self.sigma.clone(), self.oversampling)
    }
}

/// The spline's row pass over a grid of points: for every grid column and every
/// coefficient row the grid's rows read, rᵥ = Σ_b wx_b·Cᵥ,first+b — the inner sums of
/// [`spline::interior_sum`], each computed once rather than once per grid row that reads
/// it. ψ at a grid point is then the outer four-term sum, bit for bit the interior sum (the
/// same products, added in the same order). Worth it where grid rows are denser than the
/// nodes (a trailed template's 8 per px against 2 nodes per px: each rᵥ serves ~16 rows).
struct RowPass {
    v0: usize,
    side: usize,
    r: Vec<f64>,
}

impl RowPass {
    /// Grid rows per coefficient row below which the pass does not pay for itself.
    const MIN_REUSE: usize = 4;

    /// The pass over the grid of `cols` × `rows` taps on the row-major coefficients `flat`
    /// (rows of `nx`); `None` where the grid is too sparse for it to pay.
    fn of(
        flat: &[f64],
        nx: usize,
        cols: &[Option<AxisTap>],
        rows: &[Option<AxisTap>],
    ) -> Option<Self> {
        let firsts = rows.iter().flatten().map(|t| t.first);
        let (v0, v1) = (firsts.clone().min()?, firsts.max()?);
        let nv = v1 + 4 - v0;
        if 4 * rows.iter().flatten().count() < Self::MIN_REUSE * nv {
            return None;
        }
        let side = cols.len();
        let mut r = vec![0.0; nv * side];
        for (ci, tx) in cols.iter().enumerate() {
            let Some(tx) = tx else { continue };
            let w = &tx.w;
            for v in 0..nv {
                let c = &flat[(v0 + v) * nx + tx.first..][..4];
                r[v * side + ci] = w[0] * c[0] + w[1] * c[1] + w[2] * c[2] + w[3] * c[3];
            }
        }
        Some(RowPass { v0, side, r })
    }

    /// ψ at grid column `ci` and the grid row of taps `ty`.
    #[inline]
    fn sum(&self, ci: usize, ty: &AxisTap) -> f64 {
        let r = &self.r[(ty.first - self.v0) * self.side + ci..];
        let (w, s) = (&ty.w, self.side);
        w[0] * r[0] + w[1] * r[s] + w[2] * r[2 * s] + w[3] * r[3 * s]
    }

    /// `weight`·ψ added to `out[ci]` for every grid column `ci` in `cols` (all inside the
    /// model) on the grid row of taps `ty`: [`RowPass::sum`] over a whole row at once, the
    /// four coefficient rows read as contiguous slices (vectorisable; the same products,
    /// added in the same order).
    fn add_row(&self, ty: &AxisTap, cols: std::ops::Range<usize>, weight: f64, out: &mut [f64]) {
        let (w, s) = (&ty.w, self.side);
        let base = (ty.first - self.v0) * s;
        let row = |a: usize| &self.r[base + a * s..][..s][cols.clone()];
        let (r0, r1, r2, r3) = (row(0), row(1), row(2), row(3));
        for ((((o, &a), &b), &c), &d) in
            out[cols.clone()].iter_mut().zip(r0).zip(r1).zip(r2).zip(r3)
        {
            *o += weight * (w[0] * a + w[1] * b + w[2] * c + w[3] * d);
        }
    }
}

/// The grid columns inside the model when they form one run (as a grid of increasing
/// offsets does), `None` otherwise.
fn inside_columns(cols: &[Option<AxisTap>]) -> Option<std::ops::Range<usize>> {
    let lo = cols.iter().position(Option::is_some)?;
    let hi = cols.iter().rposition(Option::is_some)? + 1;
    cols[lo..hi].iter().all(Option::is_some).then_some(lo..hi)
}

/// One axis's spline taps at an offset inside the model ([`Epsf::axis_taps`]): the first
/// padded coefficient the spline reads, its weights and their derivatives (per node), and
/// the nearest node.
#[derive(Debug, Clone, Copy)]
struct AxisTap {
    first: usize,
    w: [f64; 4],
    dw: [f64; 4],
    node: usize,
}

impl AxisTap {
    /// Where the four coefficient rows read at this row tap and column tap `col` start in
    /// the flat coefficients of row length `nx`.
    #[inline]
    fn rows(&self, nx: usize, col: &AxisTap) -> [usize; 4] {
        [0, 1, 2, 3].map(|a| (self.first + a) * nx + col.first)
    }
}

/// One star's pixels: (column, row, value, variance), good pixels within the model's extent,
/// all inside the square of columns `i0 ..= i0 + 2r` and rows `j0 ..= j0 + 2r`.
struct Samples {
    px: Vec<(usize, usize, f64, f64)>,
    i0: usize,
    j0: usize,
    side: usize,
}

/// ψ's spline taps at the columns and rows of one star's stamp for a source at (x, y), each
/// computed once: ψ and its gradient at a pixel (i, j) of the stamp then cost a 4×4 sum, and
/// are [`Epsf::value`] and [`Epsf::value_and_gradient`] at (i − x, j − y) bit for bit. The
/// builder's inner loop (every star, every pass, every iteration) evaluates ψ so.
struct StampTaps<'a> {
    psf: &'a Epsf,
    /// The spline coefficients row-major (`None`: not so laid out, point by point).
    flat: Option<&'a [f64]>,
    at: (f64, f64),
    origin: (usize, usize),
    cols: Vec<Option<AxisTap>>,
    rows: Vec<Option<AxisTap>>,
}

impl<'a> StampTaps<'a> {
    fn new(psf: &'a Epsf, s: &Samples, (x, y): (f64, f64)) -> Self {
        let offsets = |o: usize, c: f64| (o..o + s.side).map(move |k| k as f64 - c);
        StampTaps {
            psf,
            flat: psf.coef.as_slice(),
            at: (x, y),
            origin: (s.i0, s.j0),
            cols: psf.axis_taps(offsets(s.i0, x)),
            rows: psf.axis_taps(offsets(s.j0, y)),
        }
    }

    /// The taps of pixel (i, j) of the stamp, `None` outside the model.
    #[inline]
    fn at(&self, i: usize, j: usize) -> Option<(&AxisTap, &AxisTap)> {
        let tx = self.cols[i - self.origin.0].as_ref()?;
        let ty = self.rows[j - self.origin.1].as_ref()?;
        Some((tx, ty))
    }

    /// ψ at pixel (i, j), as [`Epsf::value`] at (i − x, j − y).
    #[inline]
    fn value(&self, i: usize, j: usize) -> f64 {
        let Some(flat) = self.flat else {
            return self.psf.value(i as f64 - self.at.0, j as f64 - self.at.1);
        };
        let nx = self.psf.coef.ncols();
        self.at(i, j).map_or(0.0, |(tx, ty)| {
            spline::interior_sum(flat, ty.rows(nx, tx), &tx.w, &ty.w)
        })
    }

    /// `[ψ, ∂ψ/∂dx, ∂ψ/∂dy]` at pixel (i, j), as [`Epsf::value_and_gradient`].
    #[inline]
    fn value_and_gradient(&self, i: usize, j: usize) -> [f64; 3] {
        let Some(flat) = self.flat else {
            return self
                .psf
                .value_and_gradient(i as f64 - self.at.0, j as f64 - self.at.1);
        };
        let nx = self.psf.coef.ncols();
        let Some((tx, ty)) = self.at(i, j) else {
            return [0.0; 3];
        };
        let rows = ty.rows(nx, tx);
        let [p, gu, gv] =
            spline::interior_sum_with_gradient(flat, rows, (&tx.w, &tx.dw), (&ty.w, &ty.dw));
        let os = self.psf.oversampling as f64;
        [p, gu * os, gv * os]
    }
}

fn samples(
    image: &ArrayView2<f64>,
    variance: &PixelVariance,
    bad: &ArrayView2<bool>,
    x: f64,
    y: f64,
    r: usize,
) -> Option<Samples> {
    let (ny, nx) = image.dim();
    let (cx, cy) = (x.round() as isize, y.round() as isize);
    let r = r as isize;
    if cx - r < 0 || cy - r < 0 || cx + r >= nx as isize || cy + r >= ny as isize {
        return None;
    }
    let mut px = Vec::with_capacity(((2 * r + 1) * (2 * r + 1)) as usize);
    for j in (cy - r) as usize..=(cy + r) as usize {
        for i in (cx - r) as usize..=(cx + r) as usize {
            let v = image[[j, i]];
            let var = variance.at(j, i, v);
            if !bad[[j, i]] && v.is_finite() && var > 0.0 && var.is_finite() {
                px.push((i, j, v, var));
            }
        }
    }
    (px.len() > 9).then_some(Samples {
        px,
        i0: (cx - r) as usize,
        j0: (cy - r) as usize,
        side: (2 * r + 1) as usize,
    })
}

/// Gauss–Newton steps of a star's fit, at most.
const STAR_FIT_STEPS: usize = 3;

/// A star's fit stops once a step moves it less than this, px. The steps shrink ~100-fold
/// each (traced on the synthetic survey: in the builder's later iterations the first moves
/// a star 4·10⁻⁴ … 2·10⁻³ px, the second ~10⁻⁵), so the star is then left within ~3·10⁻⁵ px
/// of its optimum, while a star's position is known to ~4·10⁻³ px at best (S/N 500 at
/// 4 px FWHM). In those iterations one pass over the stamp fits a star.
const STAR_FIT_TOLERANCE_PX: f64 = 3e-3;

/// A star's last pass serves its residuals at positions this close to the pass (px; see
/// [`StarPass::value`]); farther, ψ is evaluated again.
const PASS_REUSE_PX: f64 = 1e-2;

/// A star's fit: flux (DN), position (px), reduced χ² at that position, and its last pass.
struct StarFit {
    flux: f64,
    x: f64,
    y: f64,
    chi2_red: f64,
    pass: StarPass,
}

/// ψ and its gradient `[ψ, ∂ψ/∂dx, ∂ψ/∂dy]` at every sample of one star's stamp (in the
/// order of `Samples::px`) for the source at `at` (px), as the last pass of its fit
/// evaluated them.
#[derive(Default)]
struct StarPass {
    at: (f64, f64),
    psi: Vec<[f64; 3]>,
}

impl StarPass {
    /// ψ at sample `k` for the source at `at` ([`StarPass::moved`]).
    #[cfg(test)]
    fn value(&self, k: usize, at: (f64, f64)) -> Option<f64> {
        self.moved(at, k + 1)?.at(k)
    }

    /// The pass as moved to a source at (x, y), for samples `0..samples`, to first order:
    /// ψ(dx − Δx, dy − Δy) ≈ ψ − ∂ψ/∂dx·Δx − ∂ψ/∂dy·Δy with Δ = (x, y) − `at`. The error,
    /// ½Δᵀ∇²ψΔ, is below 5·10⁻⁵·|∇²ψ| for |Δ| ≤ [`PASS_REUSE_PX`] (~10⁻⁵ of ψ's peak at
    /// 4 px FWHM). `None` farther away or for a pass of fewer samples.
    fn moved(&self, (x, y): (f64, f64), samples: usize) -> Option<MovedPass<'_>> {
        let (ddx, ddy) = (x - self.at.0, y - self.at.1);
        (ddx.abs().max(ddy.abs()) <= PASS_REUSE_PX && self.psi.len() >= samples).then_some(
            MovedPass {
                psi: &self.psi,
                shift: (ddx, ddy),
            },
        )
    }
}

/// A [`StarPass`] moved by `shift` px (see [`StarPass::value`]).
struct MovedPass<'a> {
    psi: &'a [[f64; 3]],
    shift: (f64, f64),
}

impl MovedPass<'_> {
    #[inline]
    fn at(&self, k: usize) -> Option<f64> {
        let [p, gx, gy] = *self.psi.get(k)?;
        Some(p - gx * self.shift.0 - gy * self.shift.1)
    }
}

/// Weighted least-squares fit of (F, x, y) of one star to ψ: Gauss–Newton steps from
/// (x, y) and `flux` (the flux solved linearly first where `flux` is not positive), on
/// the spline's analytic gradient ([`Epsf::value_and_gradient`]; model
/// m = F·ψ(i − x, j − y), so ∂m/∂x = −F·∂ψ/∂dx), at most [`STAR_FIT_STEPS`], until a step
/// moves the star less than [`STAR_FIT_TOLERANCE_PX`].
///
/// The χ² of a fit that converged is the last pass's, before its step, less the step's
/// predicted gain bᵀd (for the normal equations A·d = b, exact in the flux, which enters
/// linearly, and of second order in a position step below the tolerance): one pass over
/// the stamp fewer than evaluating it again at the end. A fit that did not converge makes
/// one more pass at its result, for its χ² and its [`StarPass`].
fn fit_star(psf: &Epsf, s: &Samples, x: f64, y: f64, flux: f64) -> StarFit {
    let (mut x, mut y) = (x, y);
    let mut flux = if flux > 0.0 && flux.is_finite() {
        flux
    } else {
        linear_flux(psf, s, x, y)
    };
    let mut pass = StarPass {
        at: (x, y),
        psi: Vec::with_capacity(s.px.len()),
    };
    let mut converged_chi2 = None;
    for _ in 0..STAR_FIT_STEPS {
        let (a, b, chi2) = normal_equations(psf, s, (x, y), flux, &mut pass);
        let Some(d) = solve3(a, b) else { break };
        flux += d[0];
        x -= d[1].clamp(-1.0, 1.0);
        y -= d[2].clamp(-1.0, 1.0);
        if d[1].abs().max(d[2].abs()) < STAR_FIT_TOLERANCE_PX {
            converged_chi2 = Some(chi2 - (b[0] * d[0] + b[1] * d[1] + b[2] * d[2]));
            break;
        }
    }
    let chi2 =
        converged_chi2.unwrap_or_else(|| normal_equations(psf, s, (x, y), flux, &mut pass).2);
    StarFit {
        flux,
        x,
        y,
        chi2_red: chi2 / (s.px.len().saturating_sub(3)).max(1) as f64,
        pass,
    }
}

/// One pass of a star's fit at (x, y) and `flux`: the normal equations A·d = b for
/// (dF, −dx, −dy) (A symmetric, its six distinct sums taken once) and χ² there, with ψ and
/// its gradient at every sample recorded in `pass`.
fn normal_equations(
    psf: &Epsf,
    s: &Samples,
    (x, y): (f64, f64),
    flux: f64,
    pass: &mut StarPass,
) -> ([[f64; 3]; 3], [f64; 3], f64) {
    let (mut a, mut b, mut chi2) = ([0.0f64; 6], [0.0f64; 3], 0.0);
    let taps = StampTaps::new(psf, s, (x, y));
    pass.at = (x, y);
    pass.psi.clear();
    for &(i, j, v, var) in &s.px {
        let g = taps.value_and_gradient(i, j);
        pass.psi.push(g);
        let jr = [g[0], flux * g[1], flux * g[2]];
        let r = v - flux * g[0];
        let w = 1.0 / var;
        chi2 += w * r * r;
        let (wj, wr) = ([w * jr[0], w * jr[1], w * jr[2]], w * r);
        b[0] += wr * jr[0];
        b[1] += wr * jr[1];
        b[2] += wr * jr[2];
        a[0] += wj[0] * jr[0];
        a[1] += wj[0] * jr[1];
        a[2] += wj[0] * jr[2];
        a[3] += wj[1] * jr[1];
        a[4] += wj[1] * jr[2];
        a[5] += wj[2] * jr[2];
    }
    let a = [[a[0], a[1], a[2]], [a[1], a[3], a[4]], [a[2], a[4], a[5]]];
    (a, b, chi2)
}

/// The weighted least-squares flux of ψ at (x, y).
fn linear_flux(psf: &Epsf, s: &Samples, x: f64, y: f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    let taps = StampTaps::new(psf, s, (x, y));
    for &(i, j, v, var) in &s.px {
        let p = taps.value(i, j);
        num += p * v / var;
        den += p * p / var;
    }
    if den > 0.0 { num / den } else { 0.0 }
}

/// Solves the 3×3 system `a·x = b` (Cramer's rule); `None` when singular.
pub(crate) fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&a);
    if !(d.abs() > 1e-300) || !d.is_finite() {
        return None;
    }
    let mut x = [0.0; 3];
    for (k, xk) in x.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][k] = b[r];
        }
        *xk = det(&m) / d;
    }
    Some(x)
}

/// A circular Gaussian of FWHM `fwhm_px` sampled at the nodes of an ePSF grid of half-width
/// `radius_px` px with `os` nodes per px: node (j, i) holds exp(−(dx² + dy²)/2σ²) with
/// (dx, dy) = ((i, j) − radius_px·os)/os px and σ = FWHM/√(8 ln 2); peak 1, not normalised
/// (`Epsf::from_nodes` normalises). The builder's starting model, and a known PSF for tests
/// and benchmarks.
pub fn gaussian_nodes(fwhm_px: f64, radius_px: usize, os: usize) -> Array2<f64> {
    let n = 2 * radius_px * os + 1;
    let c = (radius_px * os) as f64;
    let s2 = (fwhm_px / (8.0 * std::f64::consts::LN_2).sqrt()).powi(2);
    Array2::from_shape_fn((n, n), |(j, i)| {
        let (dx, dy) = ((i as f64 - c) / os as f64, (j as f64 - c) / os as f64);
        (-(dx * dx + dy * dy) / (2.0 * s2)).exp()
    })
}

/// The separable smoothing kernel [1 2 … os+1 … 2 1] (half-width `os` nodes = 1 px).
fn taps(os: usize) -> Vec<f64> {
    let half = os as isize;
    (-half..=half)
        .map(|k| (half + 1 - k.abs()) as f64)
        .collect()
}

/// `a` convolved separably with `taps` (zero outside the grid).
fn convolve(a: &Array2<f64>, taps: &[f64]) -> Array2<f64> {
    let (ny, nx) = a.dim();
    Array2::from_shape_vec((ny, nx), convolve_flat(a, taps))
        .unwrap_or_else(|_| Array2::zeros((ny, nx)))
}

/// [`convolve`]'s values, row-major.
fn convolve_flat(a: &Array2<f64>, taps: &[f64]) -> Vec<f64> {
    let half = taps.len() / 2;
    let (ny, nx) = a.dim();
    if ny == 0 || nx == 0 {
        return Vec::new();
    }
    // Output sample i reads input i + k − half for the taps k that land inside, in k order
    // from zero: tap by tap over the whole line (each tap one contiguous, vectorisable
    // slice), which adds the same products to each sample in the same order.
    let line = |src: &[f64], out: &mut [f64]| {
        let n = src.len();
        for (k, &t) in taps.iter().enumerate() {
            let (lo, hi) = (half.saturating_sub(k), n.min((n + half).saturating_sub(k)));
            if lo >= hi {
                continue;
            }
            let input = &src[lo + k - half..hi + k - half];
            for (o, &v) in out[lo..hi].iter_mut().zip(input) {
                *o += t * v;
            }
        }
    };
    let a = a.as_standard_layout();
    let flat = a.as_slice().unwrap_or_default();
    let mut rows = vec![0.0; ny * nx];
    for (src, out) in flat.chunks_exact(nx).zip(rows.chunks_exact_mut(nx)) {
        line(src, out);
    }
    // Along y, a whole output row at a time: each element still sums its taps in k order
    // from zero (the same sums as `line` with stride nx), in contiguous, vectorisable rows.
    let mut out = vec![0.0; ny * nx];
    for (j, dst) in out.chunks_exact_mut(nx).enumerate() {
        let (k0, k1) = (half.saturating_sub(j), taps.len().min(ny + half - j));
        for (k, &t) in taps.iter().enumerate().take(k1).skip(k0) {
            let src = &rows[(j + k - half) * nx..][..nx];
            for (o, &v) in dst.iter_mut().zip(src) {
                *o += t * v;
            }
        }
    }
    out
}

/// Builds the ePSF of the stars at `centres` (windowed centroids, px) on the
/// background-subtracted `image` with per-pixel `variance` (DN²) and `bad` pixels, as the
/// PSF is at `at` (px) under a linear variation across the field when
/// `p.linear_variation` (see [`correction`]); `None` or without it, the stars' weighted mean.
#[allow(clippy::too_many_arguments)]
pub fn build_epsf(
    image: ArrayView2<f64>,
    variance: &PixelVariance,
    bad: ArrayView2<bool>,
    centres: &[(f64, f64)],
    fwhm_px: f64,
    at: Option<(f64, f64)>,
    p: &EpsfParams,
) -> Result<Epsf, KernelError> {
    check_params(image.dim(), variance, bad.dim(), fwhm_px, p)?;
    let linear = p.linear_variation && at.is_some();
    let place = at.unwrap_or((0.0, 0.0));
    let (os, r) = (p.oversampling, radius_px(fwhm_px, p));
    let stamps: Vec<Option<Samples>> = centres
        .iter()
        .map(|&(x, y)| samples(&image, variance, &bad, x, y, r))
        .collect();
    let usable = stamps.iter().filter(|s| s.is_some()).count();
    if usable < p.min_stars {
        return Err(KernelError::TooFewStars {
            need: p.min_stars,
            got: usable,
        });
    }
    let n = 2 * r * os + 1;
    let mut psf = Epsf::from_nodes(gaussian_nodes(fwhm_px, r, os), Array2::zeros((n, n)), os);
    let mut stars: Vec<EpsfStar> = centres
        .iter()
        .zip(&stamps)
        .map(|(&(x, y), s)| EpsfStar {
            x,
            y,
            flux: s.as_ref().map_or(0.0, |s| linear_flux(&psf, s, x, y)),
            chi2_red: f64::NAN,
            kept: s.is_some(),
        })
        .collect();
    // The gradient of the model across the field (node units per OFFSET_UNIT_PX), zero
    // unless `linear`.
    let mut grad = (Array2::zeros((n, n)), Array2::zeros((n, n)));
    for it in 0..p.iterations {
        let models = star_models(&psf, &grad, &stars, place, linear);
        let passes = refit_stars(&models, &stamps, &mut stars, centres);
        reject_stars(&mut stars, p.star_clip);
        let last = it + 1 == p.iterations;
        let (models, passes) =
            at_fitted_offsets(models, passes, &psf, &grad, &stars, place, linear);
        let fit = StarsFit {
            models: &models,
            stamps: &stamps,
            passes: &passes,
            stars: &stars,
        };
        let (delta, sigma) = node_update(&fit, place, linear, p.pixel_clip, last);
        let mut values = &psf.values + &delta.a;
        values.mapv_inplace(|v| if v.is_finite() { v } else { 0.0 });
        grad.0 += &delta.bx;
        grad.1 += &delta.by;
        psf = Epsf::from_nodes(values, sigma.unwrap_or_else(|| psf.sigma.clone()), os);
    }
    let models = star_models(&psf, &grad, &stars, place, linear);
    let passes = refit_stars(&models, &stamps, &mut stars, centres);
    let (models, passes) = at_fitted_offsets(models, passes, &psf, &grad, &stars, place, linear);
    let kept = stars.iter().filter(|s| s.kept).count();
    if kept < p.min_stars {
        return Err(KernelError::TooFewStars {
            need: p.min_stars,
            got: kept,
        });
    }
    let fit = StarsFit {
        models: &models,
        stamps: &stamps,
        passes: &passes,
        stars: &stars,
    };
    psf.residuals = star_residuals(&fit, place, p.pixel_clip);
    let ones = vec![1.0; psf.residuals.len()];
    psf.base_correction = correction(&psf.residuals, &ones, os, linear).a;
    psf.star_deviations = star_deviations(&psf.residuals, &psf.base_correction, os);
    psf.linear = linear;
    psf.stars = stars;
    Ok(psf)
}

/// The model as each star sees it: ψ + dₓ·∂ₓψ + d_y·∂_yψ at the star's offset d from `at`
/// with `linear`, else ψ itself.
fn star_models<'a>(
    psf: &'a Epsf,
    grad: &(Array2<f64>, Array2<f64>),
    stars: &[EpsfStar],
    at: (f64, f64),
    linear: bool,
) -> Vec<Cow<'a, Epsf>> {
    stars
        .iter()
        .map(|st| {
            if !linear {
                // Every star sees the model itself: borrowed, not copied per star.
                return Cow::Borrowed(psf);
            }
            let (dx, dy) = (
                (st.x - at.0) / OFFSET_UNIT_PX,
                (st.y - at.1) / OFFSET_UNIT_PX,
            );
            let mut v = psf.values.clone();
            v.scaled_add(dx, &grad.0);
            v.scaled_add(dy, &grad.1);
            Cow::Owned(Epsf::from_nodes(v, psf.sigma.clone(), psf.oversampling))
        })
        .collect()
}

/// The models and passes the residuals are taken against once the stars are refitted: as
/// fitted, or with `linear` each star's model at its new offset (the stars moved) and no
/// passes, so that the residuals are evaluated there.
fn at_fitted_offsets<'a>(
    models: Vec<Cow<'a, Epsf>>,
    passes: Vec<StarPass>,
    psf: &'a Epsf,
    grad: &(Array2<f64>, Array2<f64>),
    stars: &[EpsfStar],
    at: (f64, f64),
    linear: bool,
) -> (Vec<Cow<'a, Epsf>>, Vec<StarPass>) {
    if !linear {
        return (models, passes);
    }
    let none = stars.iter().map(|_| StarPass::default()).collect();
    (star_models(psf, grad, stars, at, linear), none)
}

/// The stars as their last fits left them: per star its model, samples, last pass and fit.
struct StarsFit<'a, 'm> {
    models: &'a [Cow<'m, Epsf>],
    stamps: &'a [Option<Samples>],
    passes: &'a [StarPass],
    stars: &'a [EpsfStar],
}

impl StarsFit<'_, '_> {
    /// Per kept star, in order: its offset from `at` (in [`OFFSET_UNIT_PX`]) and its
    /// [`residual_samples`] against its model, those beyond `pixel_clip` σ of the stars'
    /// median residual at their node left out ([`ClippedSamples`]).
    fn kept(&self, at: (f64, f64), pixel_clip: f64) -> ClippedSamples {
        let stars: Vec<StarSamples> = self
            .stars
            .iter()
            .zip(self.stamps)
            .zip(self.models)
            .zip(self.passes)
            .filter_map(|(((st, s), model), pass)| {
                let s = s.as_ref().filter(|_| st.kept)?;
                let d = (
                    (st.x - at.0) / OFFSET_UNIT_PX,
                    (st.y - at.1) / OFFSET_UNIT_PX,
                );
                Some((d, residual_samples(model, s, st, pass).collect()))
            })
            .collect();
        let nodes = self.models.first().map_or(0, |m| m.values.len());
        ClippedSamples {
            centre: node_medians(&stars, nodes),
            stars,
            clip2: pixel_clip * pixel_clip,
        }
    }
}

/// One star's offset from the model's place and its samples (node, weight, residual).
type StarSamples = ((f64, f64), Vec<(usize, f64, f64)>);

/// The kept stars' samples with the sample clip: a sample counts where its residual lies
/// within `pixel_clip` σ of the stars' median residual at its node. About the median, not
/// about zero: while the model is still wrong every star's core is off by the same amount,
/// many σ for bright stars, and a clip about zero dropped exactly the samples that carry
/// the correction (the build then took ~16 iterations to converge at FWHM 3.4 px, against
/// 4 without the clip); a cosmic ray or a neighbour is off from the other stars.
struct ClippedSamples {
    stars: Vec<StarSamples>,
    /// Per node (flat), the median residual over the stars that sample it.
    centre: Vec<f64>,
    clip2: f64,
}

impl ClippedSamples {
    /// Per kept star, in order: its offset and its samples within the clip.
    fn iter(
        &self,
    ) -> impl Iterator<Item = ((f64, f64), impl Iterator<Item = (usize, f64, f64)> + '_)> + '_ {
        self.stars.iter().map(move |(d, samples)| {
            let kept = samples.iter().copied().filter(move |&(node, wt, r)| {
                let e = r - self.centre[node];
                e * e * wt <= self.clip2
            });
            (*d, kept)
        })
    }
}

/// Per node of a grid of `nodes`, the median of the stars' residuals there (0 where no
/// star samples it). Each star puts at most one sample on a node, so a node's median is
/// over stars. The samples are grouped by node with a counting sort (two passes, no
/// allocation per node).
fn node_medians(stars: &[StarSamples], nodes: usize) -> Vec<f64> {
    let mut start = vec![0usize; nodes + 1];
    for (_, samples) in stars {
        for &(node, _, _) in samples {
            start[node + 1] += 1;
        }
    }
    for k in 0..nodes {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut r = vec![0.0; start[nodes]];
    for (_, samples) in stars {
        for &(node, _, v) in samples {
            r[fill[node]] = v;
            fill[node] += 1;
        }
    }
    // The residuals of kept stars are finite; a node no star samples has no sample to clip.
    (0..nodes)
        .map(|k| match &mut r[start[k]..start[k + 1]] {
            [] => 0.0,
            v => super::stats::median_in_place(v),
        })
        .collect()
}

/// Each kept star's residual sums per node against its model and its offset from `at`.
fn star_residuals(fit: &StarsFit, at: (f64, f64), pixel_clip: f64) -> Vec<NodeSums> {
    let n = fit.models.first().map_or(0, |m| m.values.nrows());
    fit.kept(at, pixel_clip)
        .iter()
        .map(|(d, samples)| {
            let (mut sum, mut w) = (vec![0.0; n * n], vec![0.0; n * n]);
            for (node, wt, r) in samples {
                sum[node] += wt * r;
                w[node] += wt;
            }
            let grid = |v: Vec<f64>| {
                Array2::from_shape_vec((n, n), v).unwrap_or_else(|_| Array2::zeros((n, n)))
            };
            NodeSums {
                sum: grid(sum),
                w: grid(w),
                d,
            }
        })
        .collect()
}

/// Each star's smoothed residual minus the stars' mean `base`, carried to the model's place
/// and scaled per node so that it has the distribution of the model's error there (see
/// [`Epsf::star_replicate`] and [`node_replicates`]); zero where the star has no samples.
/// Empty for fewer than two stars.
fn star_deviations(sums: &[NodeSums], base: &Array2<f64>, os: usize) -> Vec<Array2<f64>> {
    let k = sums.len();
    if k < 2 {
        return Vec::new();
    }
    let t = taps(os);
    let t2: Vec<f64> = t.iter().map(|v| v * v).collect();
    let shape = base.dim();
    let base: Vec<f64> = base.iter().copied().collect();
    let mut devs = Vec::with_capacity(k);
    let mut noise = Vec::with_capacity(k);
    for star in sums {
        // One star alone fixes no slope, so its own correction is its smoothed mean
        // residual S̃/W̃ in either mode (what `correction` gives for it, without fitting a
        // plane to a single offset). Its noise variance is Σ t²·W / (Σ t·W)² with W the
        // inverse variances: infinite (no information) where the star has no samples, and
        // there its deviation is 0.
        let (num, den) = (convolve_flat(&star.w, &t2), convolve_flat(&star.w, &t));
        let smoothed = convolve_flat(&star.sum, &t);
        let (mut dev, mut n) = (vec![0.0; base.len()], vec![f64::INFINITY; base.len()]);
        for c in 0..base.len() {
            let d = den[c];
            if d > 0.0 {
                n[c] = num[c] / (d * d);
                if n[c].is_finite() {
                    dev[c] = smoothed[c] / d - base[c];
                }
            }
        }
        devs.push(dev);
        noise.push(n);
    }
    let mut out = vec![vec![0.0; base.len()]; k];
    let mut node = NodeStars::default();
    for at in 0..base.len() {
        // Per node, over the stars that sampled it (finite noise), in star order.
        node.clear();
        for (s, star) in sums.iter().enumerate() {
            if noise[s][at].is_finite() {
                node.push(s, devs[s][at], noise[s][at], star.d);
            }
        }
        node_replicates(&mut node);
        for (&s, &v) in node.star.iter().zip(&node.replicates) {
            out[s][at] = v;
        }
    }
    out.into_iter()
        .map(|v| Array2::from_shape_vec(shape, v).unwrap_or_else(|_| Array2::zeros(shape)))
        .collect()
}

/// The stars that sampled one node: index, deviation uₛ = r̄ₛ − r̄, its noise variance nₛ and
/// the star's offset dₛ from the model's place (in [`OFFSET_UNIT_PX`]).
#[derive(Default)]
struct NodeStars {
    star: Vec<usize>,
    dev: Vec<f64>,
    noise: Vec<f64>,
    d: Vec<(f64, f64)>,
    /// [`node_replicates`]' working space: the deviations about the node's fit (plane or mean).
    resid: Vec<f64>,
    /// [`node_replicates`]' result, one value per star in `star` order.
    replicates: Vec<f64>,
}

impl NodeStars {
    fn clear(&mut self) {
        self.star.clear();
        self.dev.clear();
        self.noise.clear();
        self.d.clear();
    }

    fn push(&mut self, s: usize, dev: f64, noise: f64, d: (f64, f64)) {
        self.star.push(s);
        self.dev.push(dev);
        self.noise.push(noise);
        self.d.push(d);
    }
}

/// Fewest stars at a node for [`node_replicates`] to fit the variation's plane (three
/// parameters, and enough left over to measure the scatter about it).
const MIN_PLANE_STARS: usize = 6;

/// One node's star replicate values, for the m stars that sampled it.
///
/// The PSF varies across the field: a star's deviation uₛ from the mean is the variation
/// between its place and the stars' mean place, plus the variation no smooth field explains
/// (variance τ², the same for every star), plus its noise (variance nₛ, from its weights).
/// What the target's PSF is to the model is the variation at the *target's* place: where the
/// stars surround the target the smooth part nearly cancels in the mean, and a star's
/// deviation taken whole overstates the model's error there (under a linear gradient of ±4 %
/// in FWHM it made the injected null about twice as heavy as the targets' Δχ², ARCHITECTURE
/// decision 64). So, per node, the deviations are fitted by weighted least squares with the
/// weights the model itself gives the stars, wₛ = 1/nₛ: a plane uₛ ≈ a + b·dₛ in the stars'
/// offsets dₛ from the target (p = 3 parameters), or where no plane is fixed the weighted
/// mean a (p = 1). With M = Σ w·f·fᵀ, M₂ = Σ w²·f·fᵀ (f = [1, dx, dy], or [1]) and the
/// residuals eₛ = uₛ − fₛ·β:
///
/// - τ² = max(0, (Q − (m − p)) / c), Q = Σ wₛeₛ², c = Σw − tr(M⁻¹M₂) — the
///   DerSimonian–Laird between-study variance (DerSimonian & Laird 1986, Controlled Clin.
///   Trials 7, 177, in its regression form), unbiased before the truncation at 0 for any
///   spread of the stars' noise, which a plain mean of the squared deviations less the mean
///   noise is not when the noise spans orders of magnitude (a few bright stars, many faint);
/// - the intercept's error, Var(a) = (M⁻¹)₀₀ + τ²(M⁻¹M₂M⁻¹)₀₀, so that the target's PSF
///   differs from the model by a plus a variation of variance want = τ² + Var(a);
/// - each residual's own variance, Var(eₛ) = τ² + nₛ − qₛ(1 + 2τ²wₛ) + τ²q′ₛ with
///   qₛ = fₛᵀM⁻¹fₛ and q′ₛ = fₛᵀM⁻¹M₂M⁻¹fₛ (exact for these weights: a bright star near the
///   target, with a large leverage, scatters less about the fit than a faint one far out).
///
/// Star s is carried to the target's place as a + gₛ·eₛ with gₛ² = want / Var(eₛ): each
/// replicate has the target's prediction error, with the star's own noise replaced by the
/// model's and the variation's shape kept. A plane is fitted from [`MIN_PLANE_STARS`] stars
/// up and where its intercept costs at most [`MAX_INFLATION`] × the mean's variance (stars
/// all on one side fix no intercept); otherwise the mean. With fewer than two stars, or a
/// node whose noise is not positive and finite, all zero.
fn node_replicates(node: &mut NodeStars) {
    let m = node.dev.len();
    node.replicates.clear();
    let weighted = node.noise.iter().all(|&n| n > 0.0 && n.is_finite());
    let Some(fit) = (m >= 2 && weighted).then(|| NodeFit::of(node)).flatten() else {
        node.replicates.resize(m, 0.0);
        return;
    };
    let features = |&(dx, dy): &(f64, f64)| match fit.params {
        3 => [1.0, dx, dy],
        _ => [1.0, 0.0, 0.0],
    };
    node.resid.clear();
    let resid = node
        .dev
        .iter()
        .zip(&node.d)
        .map(|(&u, d)| u - dot(&fit.coef, &features(d)));
    node.resid.extend(resid);
    let q: f64 = node
        .resid
        .iter()
        .zip(&node.noise)
        .map(|(e, n)| e * e / n)
        .sum();
    let c = fit.sum_w - fit.trace;
    let dof = (m - fit.params) as f64;
    let tau2 = if c > 0.0 {
        ((q - dof) / c).max(0.0)
    } else {
        0.0
    };
    let want = tau2 + fit.minv[0][0] + tau2 * fit.sandwich[0][0];
    let a = fit.coef[0];
    for ((&e, &n), d) in node.resid.iter().zip(&node.noise).zip(&node.d) {
        let f = features(d);
        let (qs, qs2) = (quadratic(&fit.minv, &f), quadratic(&fit.sandwich, &f));
        let var_e = tau2 + n - qs * (1.0 + 2.0 * tau2 / n) + tau2 * qs2;
        // An exact fit (no scatter, no noise left): nothing to scale.
        let g2 = want / var_e;
        let scaled = if g2.is_finite() && var_e > 0.0 {
            g2.sqrt() * e
        } else {
            0.0
        };
        node.replicates.push(a + scaled);
    }
}

/// A node's weighted least-squares fit of the stars' deviations ([`node_replicates`]):
/// coefficients β = [a, bx, by] (b = 0 for the mean), M⁻¹ and M⁻¹M₂M⁻¹ (zero outside the
/// fitted parameters), tr(M⁻¹M₂), Σw, and the number of parameters p.
struct NodeFit {
    coef: [f64; 3],
    minv: [[f64; 3]; 3],
    sandwich: [[f64; 3]; 3],
    trace: f64,
    sum_w: f64,
    params: usize,
}

impl NodeFit {
    /// The weighted plane in the offsets (weights 1/nₛ) from [`MIN_PLANE_STARS`] stars up
    /// where the offsets fix an intercept ([`fixes_an_intercept`]), else the weighted mean;
    /// both from one pass of sums (the mean's are the plane's first components). `None`
    /// where even the mean is not finite.
    fn of(node: &NodeStars) -> Option<NodeFit> {
        let (mut m, mut m2, mut rhs) = ([[0.0; 3]; 3], [[0.0; 3]; 3], [0.0; 3]);
        for ((&u, &n), &(dx, dy)) in node.dev.iter().zip(&node.noise).zip(&node.d) {
            let (w, f) = (1.0 / n, [1.0, dx, dy]);
            for r in 0..3 {
                rhs[r] += w * f[r] * u;
                for c in 0..3 {
                    m[r][c] += w * f[r] * f[c];
                    m2[r][c] += w * w * f[r] * f[c];
                }
            }
        }
        let plane = (node.dev.len() >= MIN_PLANE_STARS)
            .then(|| inverse3(m))
            .flatten()
            .filter(|minv| fixes_an_intercept(minv[0][0] * m[0][0]));
        let Some(minv) = plane else {
            return NodeFit::mean(m[0][0], m2[0][0], rhs[0]);
        };
        let product = |a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]| -> [[f64; 3]; 3] {
            std::array::from_fn(|r| {
                std::array::from_fn(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum())
            })
        };
        let a2 = product(&minv, &m2);
        Some(NodeFit {
            coef: std::array::from_fn(|r| dot(&minv[r], &rhs)),
            minv,
            sandwich: product(&a2, &minv),
            trace: (0..3).map(|k| a2[k][k]).sum(),
            sum_w: m[0][0],
            params: 3,
        })
    }

    /// The weighted mean from Σw, Σw² and Σw·u.
    fn mean(s1: f64, s2: f64, su: f64) -> Option<NodeFit> {
        let mut fit = NodeFit {
            coef: [su / s1, 0.0, 0.0],
            minv: [[0.0; 3]; 3],
            sandwich: [[0.0; 3]; 3],
            trace: s2 / s1,
            sum_w: s1,
            params: 1,
        };
        fit.minv[0][0] = 1.0 / s1;
        fit.sandwich[0][0] = s2 / (s1 * s1);
        fit.coef[0].is_finite().then_some(fit)
    }
}

/// a·b.
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// fᵀ·A·f.
fn quadratic(a: &[[f64; 3]; 3], f: &[f64; 3]) -> f64 {
    (0..3).map(|r| f[r] * dot(&a[r], f)).sum()
}

/// The correction of every node from the stars' residual sums, each star counted `counts`
/// times: the smoothed weighted mean residual, or with `linear` the intercept at the
/// target of a weighted least-squares plane in the stars' offsets (a + b·d), fitted per
/// node to the smoothed sums — the local-linear estimate, exact for a PSF varying linearly
/// across the field, whatever each star's weight in each node. Also the per-node variance
/// inflation of that intercept over the mean, (M⁻¹)₀₀·W (1 for the mean; nodes beyond
/// [`MAX_INFLATION`] or with a singular M take the mean).
fn correction(sums: &[NodeSums], counts: &[f64], os: usize, linear: bool) -> Correction {
    let n = sums.first().map_or(0, |s| s.w.nrows());
    let mut m = Moments::new(n, linear);
    for (r, &c) in sums.iter().zip(counts) {
        let f = offset_terms(r.d);
        for (k, g) in m.wm.iter_mut().enumerate() {
            g.scaled_add(c * f[k], &r.w);
        }
        for (k, g) in m.sm.iter_mut().enumerate() {
            g.scaled_add(c * f[k], &r.sum);
        }
    }
    m.correction(os, linear)
}

/// The offset terms [1, dx, dy, dx², dx·dy, dy²] of a star at offset `d`.
fn offset_terms((x, y): (f64, f64)) -> [f64; 6] {
    [1.0, x, y, x * x, x * y, y * y]
}

/// The stars' residual sums pooled per node before smoothing: W·[1, dx, dy, dx², dx·dy,
/// dy²] (`wm`, the first term only without `linear`) and S·[1, dx, dy] (`sm`).
struct Moments {
    wm: Vec<Array2<f64>>,
    sm: Vec<Array2<f64>>,
}

impl Moments {
    fn new(n: usize, linear: bool) -> Moments {
        let terms = if linear { 6 } else { 1 };
        Moments {
            wm: vec![Array2::<f64>::zeros((n, n)); terms],
            sm: vec![Array2::<f64>::zeros((n, n)); terms.min(3)],
        }
    }

    /// The correction of every node from these moments (see [`correction`]).
    fn correction(&self, os: usize, linear: bool) -> Correction {
        let (wm, sm) = (&self.wm, &self.sm);
        let n = wm[0].nrows();
        let t = taps(os);
        let wm: Vec<Array2<f64>> = wm.iter().map(|g| convolve(g, &t)).collect();
        let sm: Vec<Array2<f64>> = sm.iter().map(|g| convolve(g, &t)).collect();
        let mut out = Correction {
            a: Array2::zeros((n, n)),
            bx: Array2::zeros((n, n)),
            by: Array2::zeros((n, n)),
            inflation: Array2::from_elem((n, n), 1.0),
        };
        for j in 0..n {
            for i in 0..n {
                out.solve_node([j, i], &wm, &sm, linear);
            }
        }
        out
    }
}

/// Per node: the intercept a (the correction at the target), the slopes b (the gradient's
/// correction) and the intercept's variance inflation.
struct Correction {
    a: Array2<f64>,
    bx: Array2<f64>,
    by: Array2<f64>,
    inflation: Array2<f64>,
}

impl Correction {
    /// Solves node `at` from the smoothed moments (see [`correction`]).
    fn solve_node(&mut self, at: [usize; 2], wm: &[Array2<f64>], sm: &[Array2<f64>], linear: bool) {
        let w0 = wm[0][at];
        if !(w0 > 0.0) {
            return;
        }
        self.a[at] = sm[0][at] / w0;
        if !linear {
            return;
        }
        let m = [
            [w0, wm[1][at], wm[2][at]],
            [wm[1][at], wm[3][at], wm[4][at]],
            [wm[2][at], wm[4][at], wm[5][at]],
        ];
        if let Some((fit, f)) = intercept_plane(m, [sm[0][at], sm[1][at], sm[2][at]]) {
            self.a[at] = fit[0];
            self.bx[at] = fit[1];
            self.by[at] = fit[2];
            self.inflation[at] = f;
        }
    }
}

/// The weighted plane a + b·d solving the normal equations `m`·[a, bx, by] = `rhs` (`m` =
/// Σ w·f·fᵀ over f = [1, dx, dy]), and its intercept's variance inflation over the weighted
/// mean, (M⁻¹)₀₀·M₀₀; `None` for a singular `m` or an inflation beyond [`MAX_INFLATION`]
/// (offsets that fix no intercept at the place: stars all on one side of it). The one rule
/// for both the local-linear model and the star replicates.
fn intercept_plane(m: [[f64; 3]; 3], rhs: [f64; 3]) -> Option<([f64; 3], f64)> {
    let fit = solve3(m, rhs)?;
    let inflation = solve3(m, [1.0, 0.0, 0.0])?[0] * m[0][0];
    fixes_an_intercept(inflation).then_some((fit, inflation))
}

/// Whether a plane's intercept, whose variance is `inflation` × the weighted mean's, is
/// fixed well enough to be used: at most [`MAX_INFLATION`] (the one rule for the
/// local-linear model and the star replicates).
fn fixes_an_intercept(inflation: f64) -> bool {
    inflation.is_finite() && (1.0 - 1e-9..=MAX_INFLATION).contains(&inflation)
}

/// The inverse of a 3×3 matrix by its adjugate; `None` when singular (the test of
/// [`solve3`]).
fn inverse3(a: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let cof = |r: usize, c: usize| {
        let (r1, r2, c1, c2) = ((r + 1) % 3, (r + 2) % 3, (c + 1) % 3, (c + 2) % 3);
        a[r1][c1] * a[r2][c2] - a[r1][c2] * a[r2][c1]
    };
    let det = a[0][0] * cof(0, 0) + a[0][1] * cof(0, 1) + a[0][2] * cof(0, 2);
    if !(det.abs() > 1e-300) || !det.is_finite() {
        return None;
    }
    // (A⁻¹)ᵣ꜀ = cofactor(c, r) / det.
    Some(std::array::from_fn(|r| {
        std::array::from_fn(|c| cof(c, r) / det)
    }))
}

/// The samples of one star as (nearest node as a flat row-major index into the node grid,
/// weight F²/V, normalised residual pixel/F − ψ), those off the grid left out ([`ClippedSamples`]
/// applies the sample clip). ψ is the star's last `pass` moved to the star's position where
/// that lies within [`PASS_REUSE_PX`], else evaluated there.
fn residual_samples<'a>(
    psf: &'a Epsf,
    s: &'a Samples,
    st: &'a EpsfStar,
    pass: &'a StarPass,
) -> impl Iterator<Item = (usize, f64, f64)> + 'a {
    let side = psf.values.nrows();
    let n = side as f64;
    let os = psf.oversampling as f64;
    let c = psf.centre();
    // The nearest node of each column and each row of the stamp, rounded once per column
    // and row rather than per sample (the same numbers).
    let nodes = |o: usize, x: f64| -> Vec<Option<usize>> {
        (o..o + s.side)
            .map(|k| {
                let u = ((k as f64 - x) * os + c).round();
                (u >= 0.0 && u < n).then_some(u as usize)
            })
            .collect()
    };
    // Rows as the flat index of their first node.
    let cols = nodes(s.i0, st.x);
    let rows: Vec<Option<usize>> = nodes(s.j0, st.y)
        .into_iter()
        .map(|q| q.map(|q| q * side))
        .collect();
    let moved = pass.moved((st.x, st.y), s.px.len());
    let taps = moved
        .is_none()
        .then(|| StampTaps::new(psf, s, (st.x, st.y)));
    let psi = move |k: usize, i: usize, j: usize| match (&moved, &taps) {
        (Some(m), _) => m.at(k).unwrap_or(0.0),
        (None, Some(t)) => t.value(i, j),
        (None, None) => 0.0,
    };
    s.px.iter()
        .enumerate()
        .filter_map(move |(k, &(i, j, v, var))| {
            let (u, row) = (cols[i - s.i0]?, rows[j - s.j0]?);
            let r = v / st.flux - psi(k, i, j);
            let wt = st.flux * st.flux / var;
            Some((row + u, wt, r))
        })
}

/// The model's half-size, px: `radius_fwhm` × FWHM rounded up, within 4 … 64.
pub fn radius_px(fwhm_px: f64, p: &EpsfParams) -> usize {
    ((p.radius_fwhm * fwhm_px).ceil() as usize).clamp(4, 64)
}

fn check_params(
    dim: (usize, usize),
    variance: &PixelVariance,
    bad_dim: (usize, usize),
    fwhm_px: f64,
    p: &EpsfParams,
) -> Result<(), KernelError> {
    let var_dim = match variance {
        PixelVariance::Map(m) => m.dim(),
        PixelVariance::Model { .. } => dim,
    };
    for (what, got) in [("variance", var_dim), ("bad-pixel map", bad_dim)] {
        if got != dim {
            return Err(KernelError::ShapeMismatch {
                what,
                expected: dim,
                got,
            });
        }
    }
    let invalid = |name, value: f64, reason| KernelError::InvalidParameter {
        name,
        value,
        reason,
    };
    if !(fwhm_px > 0.0 && fwhm_px.is_finite()) {
        return Err(invalid("fwhm_px", fwhm_px, "must be a finite number > 0"));
    }
    if p.oversampling == 0 || p.oversampling > 8 {
        return Err(invalid(
            "oversampling",
            p.oversampling as f64,
            "must be 1 … 8",
        ));
    }
    if !(p.radius_fwhm > 0.0 && p.radius_fwhm.is_finite()) {
        return Err(invalid(
            "radius_fwhm",
            p.radius_fwhm,
            "must be a finite number > 0",
        ));
    }
    Ok(())
}

/// Fits every usable star to its model (`models`, one per star), then removes the stars'
/// mean shift from their windowed centroids (the model's gauge). Returns each star's last
/// pass (empty for a star without samples), from which its residuals against the same
/// models are taken.
fn refit_stars(
    models: &[Cow<Epsf>],
    stamps: &[Option<Samples>],
    stars: &mut [EpsfStar],
    centres: &[(f64, f64)],
) -> Vec<StarPass> {
    let mut passes = Vec::with_capacity(stars.len());
    for (((st, s), &(x0, y0)), psf) in stars.iter_mut().zip(stamps).zip(centres).zip(models) {
        let Some(s) = s else {
            passes.push(StarPass::default());
            continue;
        };
        let fit = fit_star(psf, s, st.x, st.y, st.flux);
        let moved = (fit.x - x0).hypot(fit.y - y0);
        if fit.flux > 0.0 && moved < 2.0 && fit.chi2_red.is_finite() {
            *st = EpsfStar {
                x: fit.x,
                y: fit.y,
                flux: fit.flux,
                chi2_red: fit.chi2_red,
                kept: st.kept,
            };
        } else {
            st.kept = false;
        }
        passes.push(fit.pass);
    }
    let kept: Vec<usize> = (0..stars.len()).filter(|&k| stars[k].kept).collect();
    if kept.is_empty() {
        return passes;
    }
    let (mut sx, mut sy) = (0.0, 0.0);
    for &k in &kept {
        sx += stars[k].x - centres[k].0;
        sy += stars[k].y - centres[k].1;
    }
    let (mx, my) = (sx / kept.len() as f64, sy / kept.len() as f64);
    for st in stars.iter_mut() {
        st.x -= mx;
        st.y -= my;
    }
    passes
}

/// Marks as not kept the stars whose reduced χ² lies above median + `clip` × 1.4826 MAD.
fn reject_stars(stars: &mut [EpsfStar], clip: f64) {
    let mut c: Vec<f64> = stars
        .iter()
        .filter(|s| s.kept)
        .map(|s| s.chi2_red)
        .collect();
    if c.len() < 3 {
        return;
    }
    let med = super::stats::median_finite(&mut c);
    let mut dev: Vec<f64> = c.iter().map(|v| (v - med).abs()).collect();
    let mad = super::stats::median_finite(&mut dev);
    let limit = med + clip * 1.4826 * mad.max(0.05 * med);
    for s in stars.iter_mut() {
        if s.kept && s.chi2_red > limit {
            s.kept = false;
        }
    }
}

/// The correction per node ([`correction`], every kept star counted once) and, `with_sigma`,
/// the per-node standard error of its intercept, both in units of ψ, from the kept stars'
/// residuals against their models. The samples go straight into the pooled moments: each
/// star puts at most one sample on a node (its pixels lie `os` nodes apart), so the sums
/// are those of [`correction`] over [`star_residuals`], bit for bit, without a grid per star.
fn node_update(
    fit: &StarsFit,
    at: (f64, f64),
    linear: bool,
    pixel_clip: f64,
    with_sigma: bool,
) -> (Correction, Option<Array2<f64>>) {
    let psf = &fit.models[0];
    let n = psf.values.nrows();
    let mut m = Moments::new(n, linear);
    let mut sum2 = vec![0.0; n * n];
    {
        // Flat slices of the freshly zeroed (so contiguous) grids, for the samples' flat
        // node indices.
        let mut wm: Vec<&mut [f64]> = m.wm.iter_mut().filter_map(|g| g.as_slice_mut()).collect();
        let mut sm: Vec<&mut [f64]> = m.sm.iter_mut().filter_map(|g| g.as_slice_mut()).collect();
        for (d, samples) in fit.kept(at, pixel_clip).iter() {
            let f = offset_terms(d);
            for (node, wt, r) in samples {
                for (k, g) in wm.iter_mut().enumerate() {
                    g[node] += f[k] * wt;
                }
                for (k, g) in sm.iter_mut().enumerate() {
                    g[node] += f[k] * (wt * r);
                }
                if with_sigma {
                    sum2[node] += wt * wt * r * r;
                }
            }
        }
    }
    if !with_sigma {
        return (m.correction(psf.oversampling, linear), None);
    }
    let sum2 = Array2::from_shape_vec((n, n), sum2).unwrap_or_else(|_| Array2::zeros((n, n)));
    let delta = m.correction(psf.oversampling, linear);
    // The smoothed mean is Σ_K t·S / Σ_K t·W with S = Σ w·r per node; its variance, with
    // Var(S) estimated by the samples' own Σ w²r², is Σ_K t²·Σw²r² / (Σ_K t·W)²; the
    // local-linear intercept's is that times its inflation.
    let t = taps(psf.oversampling);
    let t2: Vec<f64> = t.iter().map(|v| v * v).collect();
    let num = convolve(&sum2, &t2);
    let den = convolve(&m.wm[0], &t);
    let sigma = ndarray::Zip::from(&num)
        .and(&den)
        .and(&delta.inflation)
        .map_collect(|&n, &d, &f| {
            if d > 0.0 {
                (f * n / (d * d)).sqrt()
            } else {
                0.0
            }
        });
    (delta, Some(sigma))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve3_solves() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let x = [1.0, -2.0, 0.5];
        let b = [0, 1, 2].map(|r| a[r][0] * x[0] + a[r][1] * x[1] + a[r][2] * x[2]);
        let got = solve3(a, b).unwrap();
        for k in 0..3 {
            assert!((got[k] - x[k]).abs() < 1e-12);
        }
        assert!(solve3([[0.0; 3]; 3], b).is_none());
    }

    /// A·A⁻¹ = I for a non-symmetric matrix; a singular one has no inverse.
    #[test]
    fn inverse3_inverts() {
        let a = [[4.0, 1.0, 0.5], [-1.0, 3.0, 0.2], [0.7, 0.2, 2.0]];
        let inv = inverse3(a).unwrap();
        for (r, row) in a.iter().enumerate() {
            for c in 0..3 {
                let v: f64 = row
                    .iter()
                    .zip(&inv)
                    .map(|(x, inv_row)| x * inv_row[c])
                    .sum();
                assert!(
                    (v - f64::from(u8::from(r == c))).abs() < 1e-12,
                    "({r}, {c}): {v}"
                );
            }
        }
        assert!(inverse3([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]]).is_none());
    }

    /// A node's replicates from the stars that sampled it (equal noise n, so the
    /// DerSimonian–Laird terms reduce to closed forms): under an exact plane of deviations
    /// every replicate is the plane's intercept at the place (the variation carried there,
    /// nothing left to scatter); a scatter about the plane is kept, scaled by
    /// gₛ = √((τ² + (τ² + n)·(G⁻¹)₀₀) / ((τ² + n)(1 − hₛ))), hₛ the star's leverage
    /// fₛᵀG⁻¹fₛ (G = Σ f·fᵀ) and τ² = Σe²/(m − 3) − n; with too few stars, or all on one side
    /// of the place, the mean's version (p = 1, hₛ = 1/m).
    #[test]
    fn node_replicates_carry_the_plane_to_the_place_and_keep_the_scatter_about_it() {
        let d: Vec<(f64, f64)> = (0..8)
            .map(|s| (f64::from(s % 4) - 1.5, f64::from(s / 4) - 0.5))
            .collect();
        let plane: Vec<f64> = d.iter().map(|&(x, y)| 0.2 + 3.0 * x - 1.0 * y).collect();
        for v in replicates_of(&plane, &[1e-12; 8], &d) {
            assert!((v - 0.2).abs() < 1e-9, "{v}");
        }
        // ±e about the plane, orthogonal to it (alternating within each row and column
        // pattern). The offsets are centred, so (G⁻¹)₀₀ = 1/8, and hₛ = 1/8 + x²/Σx² + y²/Σy²
        // with Σx² = 10, Σy² = 2.
        let e = [1.0, -1.0, 1.0, -1.0, -1.0, 1.0, -1.0, 1.0];
        let dev: Vec<f64> = plane.iter().zip(&e).map(|(p, e)| p + e).collect();
        let noise = 0.1f64;
        let tau2: f64 = 8.0 / 5.0 - noise;
        let got = replicates_of(&dev, &[noise; 8], &d);
        for ((v, e), &(x, y)) in got.iter().zip(&e).zip(&d) {
            let h = 1.0 / 8.0 + x * x / 10.0 + y * y / 2.0;
            let g = ((tau2 + (tau2 + noise) / 8.0) / ((tau2 + noise) * (1.0 - h))).sqrt();
            assert!(
                (v - (0.2 + g * e)).abs() < 1e-9,
                "{v} against {}",
                0.2 + g * e
            );
        }
        // The mean's version: about the stars' mean ū, τ² from m − 1 degrees of freedom.
        let mean_version = |dev: &[f64], expect: &[f64]| {
            let m = dev.len() as f64;
            let mean = dev.iter().sum::<f64>() / m;
            let tau2 = dev.iter().map(|u| (u - mean).powi(2)).sum::<f64>() / (m - 1.0) - noise;
            let g = ((tau2 + (tau2 + noise) / m) / ((tau2 + noise) * (1.0 - 1.0 / m))).sqrt();
            for (v, u) in expect.iter().zip(dev) {
                let want = mean + g * (u - mean);
                assert!((v - want).abs() < 1e-9, "{v} against {want}");
            }
        };
        // Five stars: no plane.
        mean_version(&dev[..5], &replicates_of(&dev[..5], &[noise; 5], &d[..5]));
        // All on one side of the place (offsets 10 ± 0.5): the intercept is too uncertain.
        let far: Vec<(f64, f64)> = d.iter().map(|&(x, y)| (10.0 + x / 3.0, y / 3.0)).collect();
        mean_version(&dev, &replicates_of(&dev, &[noise; 8], &far));
        assert!(replicates_of(&[0.5], &[noise], &d[..1]) == vec![0.0]);
        assert!(replicates_of(&dev[..3], &[noise, 0.0, noise], &d[..3]) == vec![0.0; 3]);
    }

    fn node_of(dev: &[f64], noise: &[f64], d: &[(f64, f64)]) -> NodeStars {
        let mut node = NodeStars::default();
        for (s, ((&u, &n), &d)) in dev.iter().zip(noise).zip(d).enumerate() {
            node.push(s, u, n, d);
        }
        node
    }

    fn replicates_of(dev: &[f64], noise: &[f64], d: &[(f64, f64)]) -> Vec<f64> {
        let mut node = node_of(dev, noise, d);
        node_replicates(&mut node);
        node.replicates
    }

    /// For stars of unequal noise, the replicates against a slow reference built on the hat
    /// matrix H = F·M⁻¹·Fᵀ·W: the residuals (I − H)·u, τ² from Q and tr(M⁻¹M₂) = Σ wₛHₛₛ,
    /// the intercept's variance from row 0 of M⁻¹FᵀW and each residual's variance as the
    /// diagonal of (I − H)·V·(I − H)ᵀ with V = diag(τ² + nₛ) (the closed form
    /// τ² + nₛ − qₛ(1 + 2τ²wₛ) + τ²q′ₛ in [`node_replicates`] must agree with it).
    #[test]
    fn a_residuals_variance_about_the_plane_is_the_hat_matrix_one() {
        let d: Vec<(f64, f64)> = (0..9)
            .map(|s| {
                (
                    f64::from(s % 3) - 1.0 + 0.1 * f64::from(s),
                    f64::from(s / 3) - 1.2,
                )
            })
            .collect();
        let noise: Vec<f64> = (0..9).map(|s| 0.02 * 3f64.powi(s % 4)).collect();
        let dev: Vec<f64> = (0..9).map(|s| (f64::from(s) * 1.7).sin()).collect();
        let f: Vec<[f64; 3]> = d.iter().map(|&(x, y)| [1.0, x, y]).collect();
        let w: Vec<f64> = noise.iter().map(|n| 1.0 / n).collect();
        let mut m = [[0.0; 3]; 3];
        for (fs, ws) in f.iter().zip(&w) {
            for r in 0..3 {
                for c in 0..3 {
                    m[r][c] += ws * fs[r] * fs[c];
                }
            }
        }
        let hat = |s: usize, t: usize| dot(&f[s], &solve3(m, f[t]).unwrap()) * w[t];
        // The weighted fit and DerSimonian–Laird τ², from the hat matrix.
        let e: Vec<f64> = (0..9)
            .map(|s| dev[s] - (0..9).map(|t| hat(s, t) * dev[t]).sum::<f64>())
            .collect();
        let q: f64 = e.iter().zip(&w).map(|(e, w)| w * e * e).sum();
        let trace_m2: f64 = (0..9).map(|s| w[s] * hat(s, s)).sum::<f64>();
        let tau2 = ((q - 6.0) / (w.iter().sum::<f64>() - trace_m2)).max(0.0);
        assert!(tau2 > 0.0, "the test needs scatter beyond the noise");
        let v = |t: usize| tau2 + noise[t];
        let var_e = |s: usize| -> f64 {
            (0..9)
                .map(|t| (f64::from(u8::from(s == t)) - hat(s, t)).powi(2) * v(t))
                .sum()
        };
        // The intercept's variance, Σ_t (row 0 of M⁻¹FᵀW)_t² · V_t.
        let var_a: f64 = (0..9)
            .map(|t| (solve3(m, f[t]).unwrap()[0] * w[t]).powi(2) * v(t))
            .sum();
        let a = (0..9)
            .map(|t| solve3(m, f[t]).unwrap()[0] * w[t] * dev[t])
            .sum::<f64>();
        let got = replicates_of(&dev, &noise, &d);
        for s in 0..9 {
            let want = a + ((tau2 + var_a) / var_e(s)).sqrt() * e[s];
            assert!(
                (got[s] - want).abs() < 1e-9 * (1.0 + want.abs()),
                "star {s}: {} against {want}",
                got[s]
            );
        }
    }

    /// The replicates' spread is the target's prediction error: stars whose noise spans
    /// three orders of magnitude scatter by τ² about a plane, the target lies on it with its
    /// own τ², and the mean square of the replicates about their intercept matches that of
    /// the target about it, τ² + Var(a), over many nodes (within 5 %: 4 000 nodes of 12).
    #[test]
    fn the_replicates_spread_is_the_targets_prediction_error_for_unequal_noise() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (tau2, nodes) = (0.05f64, 4000);
        let d: Vec<(f64, f64)> = (0..12)
            .map(|s| {
                let a = f64::from(s) * 2.4;
                (
                    a.cos() * (0.3 + 0.06 * f64::from(s)),
                    a.sin() * (0.3 + 0.06 * f64::from(s)),
                )
            })
            .collect();
        let noise: Vec<f64> = (0..12)
            .map(|s| 0.002 * 10f64.powf(f64::from(s % 4)))
            .collect();
        let (mut spread, mut target) = (0.0, 0.0);
        for _ in 0..nodes {
            let mut z = || -> f64 { StandardNormal.sample(&mut rng) };
            let dev: Vec<f64> = (0..12)
                .map(|s| 0.1 + 0.4 * d[s].0 - 0.2 * d[s].1 + (tau2 + noise[s]).sqrt() * z())
                .collect();
            let reps = replicates_of(&dev, &noise, &d);
            let fit = NodeFit::of(&node_of(&dev, &noise, &d)).unwrap();
            spread += reps.iter().map(|r| (r - fit.coef[0]).powi(2)).sum::<f64>() / 12.0;
            target += (0.1 + tau2.sqrt() * z() - fit.coef[0]).powi(2);
        }
        let ratio = spread / target;
        assert!(
            (ratio - 1.0).abs() < 0.05,
            "replicates' mean square {spread} against the target's {target}"
        );
    }

    #[test]
    fn the_grid_evaluation_is_the_pointwise_one_bit_for_bit() {
        let n = 41;
        let sigma =
            Array2::from_shape_fn((n, n), |(j, i)| 1e-3 * (1.0 + (i * 7 + j * 3) as f64 % 5.0));
        // Lopsided, so that a column/row mix-up would show.
        let mut nodes = gaussian_nodes(4.0, 10, 2);
        for ((j, i), v) in nodes.indexed_iter_mut() {
            *v *= 1.0 + 0.3 * (i as f64 / 41.0) - 0.1 * (j as f64 / 41.0).powi(2);
        }
        let e = Epsf::from_nodes(nodes, sigma, 2);
        // Offsets inside, on and past the model's edge (±10 px), at odd phases: a grid about
        // as dense as the nodes (evaluated point by point) and one of a trailed template's
        // density (through the row pass).
        for (steps, (nx, ny)) in [((0.4037, 0.4871), (57, 43)), ((0.125, 0.1251), (185, 170))] {
            let dx: Vec<f64> = (0..nx).map(|k| -11.3 + steps.0 * k as f64).collect();
            let dy: Vec<f64> = (0..ny).map(|k| -10.0 + steps.1 * k as f64).collect();
            let (mut v, mut s) = (Array2::zeros((ny, nx)), Array2::zeros((ny, nx)));
            e.add_on_grid(&dx, &dy, 0.37, &mut v, Some(&mut s));
            let mut outside = 0;
            for j in 0..ny {
                for i in 0..nx {
                    let want = 0.37 * e.value(dx[i], dy[j]);
                    assert_eq!(v[[j, i]], want, "ψ at ({}, {})", dx[i], dy[j]);
                    assert_eq!(s[[j, i]], 0.37 * e.sigma_at(dx[i], dy[j]));
                    outside += usize::from(e.value(dx[i], dy[j]) == 0.0);
                }
            }
            assert!(
                outside > 0 && outside < ny * nx / 2,
                "{outside} points outside"
            );
        }
    }

    /// A star's fit returns the χ² of the parameters it returns: the converged shortcut
    /// (last pass less the step's predicted gain) against the sum evaluated there, from a
    /// start off in flux and position, with noise.
    #[test]
    fn a_star_fit_reports_the_chi2_of_its_result() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let e = Epsf::from_nodes(gaussian_nodes(4.0, 10, 2), Array2::zeros((41, 41)), 2);
        let (x0, y0, f0) = (30.3, 28.6, 5e4);
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let var = Array2::from_shape_fn((60, 60), |(j, i)| {
            25.0 + f0 * e.value(i as f64 - x0, j as f64 - y0)
        });
        let img = Array2::from_shape_fn((60, 60), |(j, i)| {
            f0 * e.value(i as f64 - x0, j as f64 - y0) + var[[j, i]].sqrt() * noise.sample(&mut rng)
        });
        let bad = Array2::from_elem((60, 60), false);
        let pv = PixelVariance::Map(var.view());
        let s = samples(&img.view(), &pv, &bad.view(), 30.0, 29.0, 10).unwrap();
        for (start, flux) in [
            ((30.0, 29.0), 4e4),
            ((30.32, 28.58), f0),
            ((30.3, 28.6), 0.0),
        ] {
            let fit = fit_star(&e, &s, start.0, start.1, flux);
            let (f, x, y, chi2) = (fit.flux, fit.x, fit.y, fit.chi2_red);
            assert!((x - x0).abs() < 0.05 && (y - y0).abs() < 0.05 && (f / f0 - 1.0).abs() < 0.02);
            // Left within 10⁻⁴ px of the optimum: a fit from the result hardly moves it.
            let again = fit_star(&e, &s, x, y, f);
            assert!(
                (again.x - x).abs().max((again.y - y).abs()) < 1e-4,
                "{:?} then {:?}",
                (x, y),
                (again.x, again.y)
            );
            // The last pass gives ψ at the result to first order, within 10⁻⁶ of its peak.
            let peak = e.value(0.0, 0.0);
            for (k, &(i, j, _, _)) in s.px.iter().enumerate() {
                let want = e.value(i as f64 - x, j as f64 - y);
                let got = fit
                    .pass
                    .value(k, (x, y))
                    .expect("the result is near its last pass");
                assert!(
                    (got - want).abs() < 1e-6 * peak,
                    "sample {k}: {got} against {want}"
                );
            }
            let direct: f64 = s
                .px
                .iter()
                .map(|&(i, j, v, var)| (v - f * e.value(i as f64 - x, j as f64 - y)).powi(2) / var)
                .sum::<f64>()
                / (s.px.len() - 3) as f64;
            assert!(
                (chi2 / direct - 1.0).abs() < 1e-6,
                "{chi2} against {direct}"
            );
            assert!((0.8..1.2).contains(&chi2), "reduced χ² {chi2}");
        }
    }

    /// The builder's stamp evaluation gives `Epsf::value` and `Epsf::value_and_gradient` at
    /// every pixel bit for bit, also where the stamp's corners lie outside the model, on a
    /// lopsided model (a column/row mix-up would show) and around a bad pixel.
    #[test]
    fn the_stamp_taps_are_the_pointwise_evaluation_bit_for_bit() {
        let mut nodes = gaussian_nodes(4.0, 10, 2);
        for ((j, i), v) in nodes.indexed_iter_mut() {
            *v *= 1.0 + 0.3 * (i as f64 / 41.0) - 0.1 * (j as f64 / 41.0).powi(2);
        }
        let e = Epsf::from_nodes(nodes, Array2::zeros((41, 41)), 2);
        let img = Array2::from_shape_fn((60, 70), |(j, i)| (i * 3 + j * 7) as f64 % 11.0 + 1.0);
        let mut bad = Array2::from_elem((60, 70), false);
        bad[[30, 33]] = true;
        let var = PixelVariance::Map(img.view());
        let (x, y) = (33.37, 29.71);
        let s = samples(&img.view(), &var, &bad.view(), x, y, 10).unwrap();
        assert_eq!(s.px.len(), 21 * 21 - 1);
        let taps = StampTaps::new(&e, &s, (x, y));
        let mut outside = 0;
        for &(i, j, _, _) in &s.px {
            let (dx, dy) = (i as f64 - x, j as f64 - y);
            assert_eq!(taps.value(i, j), e.value(dx, dy), "ψ at ({i}, {j})");
            let got = taps.value_and_gradient(i, j);
            assert_eq!(got, e.value_and_gradient(dx, dy), "∇ψ at ({i}, {j})");
            outside += usize::from(got == [0.0; 3]);
        }
        assert!(outside > 0, "no pixel outside the model");
    }

    /// The separable smoothing equals the definition — every tap that lands inside the
    /// grid, in tap order, along x then along y — bit for bit, on a grid narrower than the
    /// kernel in one direction.
    #[test]
    fn convolve_is_the_direct_sum_bit_for_bit() {
        let direct = |a: &Array2<f64>, t: &[f64]| {
            let half = (t.len() / 2) as isize;
            let (ny, nx) = a.dim();
            let pass = |src: &Array2<f64>, along_x: bool| {
                Array2::from_shape_fn((ny, nx), |(j, i)| {
                    let mut acc = 0.0;
                    for (k, w) in t.iter().enumerate() {
                        let o = k as isize - half;
                        let (jj, ii) = if along_x {
                            (j as isize, i as isize + o)
                        } else {
                            (j as isize + o, i as isize)
                        };
                        if jj >= 0 && ii >= 0 && (jj as usize) < ny && (ii as usize) < nx {
                            acc += w * src[[jj as usize, ii as usize]];
                        }
                    }
                    acc
                })
            };
            pass(&pass(a, true), false)
        };
        for (ny, nx, os) in [(41, 41, 2), (9, 3, 4), (1, 7, 2)] {
            let a = Array2::from_shape_fn((ny, nx), |(j, i)| {
                ((i * 13 + j * 7) % 10) as f64 * 0.1 - 0.3
            });
            let t = taps(os);
            let (got, want) = (convolve(&a, &t), direct(&a, &t));
            let bits = |m: &Array2<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "{ny}×{nx}, os {os}");
        }
        assert_eq!(convolve(&Array2::zeros((0, 4)), &taps(2)).dim(), (0, 4));
    }

    #[test]
    fn a_model_not_built_from_stars_has_no_bootstrap() {
        let e = Epsf::from_nodes(gaussian_nodes(4.0, 10, 2), Array2::zeros((41, 41)), 2);
        assert!(
            e.bootstrap(&mut crate::kernels::noise::item_rng(1, 0))
                .is_none()
        );
    }

    #[test]
    fn a_gaussian_model_sums_to_one_over_pixels_at_any_phase() {
        let e = Epsf::from_nodes(gaussian_nodes(4.0, 10, 2), Array2::zeros((41, 41)), 2);
        for &(x0, y0) in &[(0.0, 0.0), (0.3, -0.2), (0.5, 0.5)] {
            let s: f64 = (-10..=10)
                .flat_map(|j| (-10..=10).map(move |i| (i, j)))
                .map(|(i, j)| e.value(i as f64 - x0, j as f64 - y0))
                .sum();
            assert!((s - 1.0).abs() < 2e-3, "phase ({x0}, {y0}): {s}");
        }
    }

    #[test]
    fn the_models_gradient_is_that_of_the_profile_it_holds() {
        // A Gaussian of FWHM 4 px on a 2× grid: the gradient per px against central
        // differences of `value` (the same spline) and against the Gaussian's own,
        // ∂ψ/∂dx = −dx/σ²·ψ (to the spline's accuracy, a few per cent of the peak slope).
        let e = Epsf::from_nodes(gaussian_nodes(4.0, 10, 2), Array2::zeros((41, 41)), 2);
        let s2 = (4.0 / (8.0 * 2f64.ln()).sqrt()).powi(2);
        let peak_slope = e.value(0.0, 0.0) / s2.sqrt() * (-0.5f64).exp();
        let h = 1e-5;
        for &(dx, dy) in &[
            (0.3, -0.2),
            (1.7, 0.4),
            (-2.6, 3.1),
            (0.0, 0.0),
            (5.2, -4.9),
        ] {
            let [p, gx, gy] = e.value_and_gradient(dx, dy);
            assert!((p - e.value(dx, dy)).abs() < 1e-15);
            let fx = (e.value(dx + h, dy) - e.value(dx - h, dy)) / (2.0 * h);
            let fy = (e.value(dx, dy + h) - e.value(dx, dy - h)) / (2.0 * h);
            assert!(
                (gx - fx).abs() < 1e-8 && (gy - fy).abs() < 1e-8,
                "{dx},{dy}"
            );
            assert!(
                (gx + dx / s2 * p).abs() < 0.05 * peak_slope,
                "{dx},{dy}: {gx}"
            );
            assert!(
                (gy + dy / s2 * p).abs() < 0.05 * peak_slope,
                "{dx},{dy}: {gy}"
            );
        }
        assert_eq!(e.value_and_gradient(11.0, 0.0), [0.0; 3]);
    }
}
