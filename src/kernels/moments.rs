//! Gaussian-weighted ("windowed") image moments, SExtractor style (paper §4.1 eqs. 2–4;
//! Bertin, SExtractor manual §"Windowed positional parameters"; design §3).
//!
//! The weight is a circular Gaussian W = exp(−r²/2σ_w²) whose FWHM is the image seeing
//! (as Deacon et al. 2017). The centroid is iterated,
//!
//! x ← x + 2·Σ W·I·(x_i − x) / Σ W·I   (likewise y),
//!
//! until a step is shorter than `tolerance_px` or after `max_iterations` steps; then
//!
//! I₁₁ = Σ W I dx² / Σ W I,  I₂₂ = Σ W I dy² / Σ W I,  I₁₂ = Σ W I dx dy / Σ W I
//!
//! about the windowed centroid (px², not corrected for the window), and
//! e₁ = (I₁₁ − I₂₂)/(I₁₁ + I₂₂), e₂ = 2I₁₂/(I₁₁ + I₂₂), e = √(e₁² + e₂²), θ = ½·atan2(e₂, e₁)
//! in (−π/2, π/2]. For a Gaussian source of covariance C the window turns C into
//! (C⁻¹ + σ_w⁻²·𝟙)⁻¹: same axes (θ is unbiased), smaller e.
//!
//! Input is background-subtracted, in any linear unit. A masked or non-finite pixel takes the
//! value of the pixel symmetric to it about the starting position when that one is good
//! (SExtractor's `MASK_TYPE CORRECT`: for a source symmetric about its centre the moments are
//! then unchanged), and is excluded (weight 0) otherwise; either way
//! [`MomentFlags::MASKED_IN_WINDOW`] is raised, since the measurement may be biased. Failures are flags, never
//! panics; a flagged-unusable measurement carries NaN shape values.

use bitflags::bitflags;
use ndarray::ArrayView2;
use serde::Serialize;

use super::KernelError;
use crate::core::angle::wrap_half_pi;
use crate::core::config::MomentParams;
use crate::core::units::fwhm_to_sigma;

bitflags! {
    /// Outcome flags of a moment measurement (0 = clean).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
    pub struct MomentFlags: u32 {
        /// Σ W·I ≤ 0: no positive signal under the window. Shape values are NaN.
        const NON_POSITIVE_FLUX = 1;
        /// Masked or non-finite pixels inside the summation box (excluded, so biased).
        const MASKED_IN_WINDOW = 1 << 1;
        /// The summation box extends past the stamp edge (truncated window).
        const WINDOW_OFF_STAMP = 1 << 2;
        /// The centroid moved more than `max_shift_fwhm`·FWHM from the start; iteration stopped
        /// at the last position inside the cap (likely a neighbour pulled it).
        const CENTROID_WANDERED = 1 << 3;
        /// `max_iterations` steps without a step below `tolerance_px`.
        const NOT_CONVERGED = 1 << 4;
        /// I₁₁ + I₂₂ ≤ 0: shape undefined. Shape values are NaN.
        const DEGENERATE = 1 << 5;
    }
}

impl MomentFlags {
    /// Flags after which the shape (e, θ) must not be used.
    pub const UNUSABLE: MomentFlags = MomentFlags::NON_POSITIVE_FLUX
        .union(MomentFlags::CENTROID_WANDERED)
        .union(MomentFlags::DEGENERATE);

    /// True when no flag in [`MomentFlags::UNUSABLE`] is set.
    pub fn usable(self) -> bool {
        !self.intersects(Self::UNUSABLE)
    }
}

impl Serialize for MomentFlags {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u32(self.bits())
    }
}

/// Second moments reduced to ellipticity and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Shape {
    /// (I₁₁ − I₂₂)/(I₁₁ + I₂₂).
    pub e1: f64,
    /// 2I₁₂/(I₁₁ + I₂₂).
    pub e2: f64,
    /// √(e₁² + e₂²).
    pub e: f64,
    /// Major-axis angle ½·atan2(e₂, e₁), rad, in (−π/2, π/2].
    pub theta: f64,
}

impl Shape {
    /// Shape of the moments (I₁₁, I₂₂, I₁₂); NaN fields when I₁₁ + I₂₂ ≤ 0 or non-finite.
    pub fn from_moments(i11: f64, i22: f64, i12: f64) -> Shape {
        let tr = i11 + i22;
        if !(tr > 0.0 && tr.is_finite()) {
            return Shape::nan();
        }
        let e1 = (i11 - i22) / tr;
        let e2 = 2.0 * i12 / tr;
        Shape {
            e1,
            e2,
            e: e1.hypot(e2),
            theta: wrap_half_pi(0.5 * e2.atan2(e1)),
        }
    }

    fn nan() -> Shape {
        Shape {
            e1: f64::NAN,
            e2: f64::NAN,
            e: f64::NAN,
            theta: f64::NAN,
        }
    }
}

/// A windowed moment measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Moments {
    /// Windowed centroid x (column), px.
    pub x: f64,
    /// Windowed centroid y (row), px.
    pub y: f64,
    /// Σ W·I at the final centroid (window-weighted flux), input units.
    pub flux_w: f64,
    /// Windowed I₁₁, px².
    pub i11: f64,
    /// Windowed I₂₂, px².
    pub i22: f64,
    /// Windowed I₁₂, px².
    pub i12: f64,
    /// Ellipticity and orientation.
    pub shape: Shape,
    /// Centroid steps taken.
    pub iterations: u32,
    /// Outcome flags.
    pub flags: MomentFlags,
}

/// The pixels a measurement may touch, copied once: masked and non-finite values become 0 so
/// the inner loops need no branches.
struct Region {
    data: Vec<f64>,
    bad: Option<Vec<bool>>,
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
}

#[derive(Default)]
struct Sums {
    s0: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
    off_stamp: bool,
    masked: bool,
}

impl Region {
    fn new(
        image: &ArrayView2<f64>,
        mask: Option<&ArrayView2<bool>>,
        xr: (f64, f64),
        yr: (f64, f64),
        centre: (f64, f64),
    ) -> Option<Region> {
        let (ny, nx) = image.dim();
        let x0 = xr.0.floor().max(0.0);
        let y0 = yr.0.floor().max(0.0);
        let x1 = xr.1.ceil().min(nx as f64 - 1.0);
        let y1 = yr.1.ceil().min(ny as f64 - 1.0);
        if !(x1 >= x0 && y1 >= y0) {
            return None;
        }
        let (x0, y0, x1, y1) = (x0 as usize, y0 as usize, x1 as usize, y1 as usize);
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let mut data = Vec::with_capacity(w * h);
        let mut bad: Option<Vec<bool>> = None;
        // Row by row over the box (a row of a standard-layout view is a slice): the copy
        // vectorises, and the rare bad pixels are marked after it.
        for i in y0..=y1 {
            let start = data.len();
            let row = image.row(i);
            match row.as_slice() {
                Some(r) => data.extend_from_slice(&r[x0..=x1]),
                None => data.extend((x0..=x1).map(|j| row[j])),
            }
            let row_mask = mask.map(|m| m.row(i));
            for (k, j) in (x0..=x1).enumerate() {
                let v = &mut data[start + k];
                if !v.is_finite() || row_mask.as_ref().is_some_and(|m| m[j]) {
                    bad.get_or_insert_with(|| vec![false; w * h])[start + k] = true;
                    *v = 0.0;
                }
            }
        }
        // Symmetric replacement: a bad pixel p takes the value at 2c − p, bilinearly
        // interpolated from good pixels (nearest good one if some of the four are bad).
        if let Some(b) = &bad {
            let orig = data.clone();
            for k in 0..data.len() {
                if !b[k] {
                    continue;
                }
                let (i, j) = ((y0 + k / w) as f64, (x0 + k % w) as f64);
                let (my, mx) = (
                    2.0 * centre.1 - i - y0 as f64,
                    2.0 * centre.0 - j - x0 as f64,
                );
                let (fy, fx) = (my.floor(), mx.floor());
                let (ty, tx) = (my - fy, mx - fx);
                let mut acc = 0.0;
                let mut wsum = 0.0;
                let mut nearest = (f64::INFINITY, 0.0);
                for (dy, dx) in [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0)] {
                    let (yy, xx) = (fy + dy, fx + dx);
                    if yy < 0.0 || xx < 0.0 || yy >= h as f64 || xx >= w as f64 {
                        continue;
                    }
                    let m = yy as usize * w + xx as usize;
                    if b[m] {
                        continue;
                    }
                    let wt = (if dy == 0.0 { 1.0 - ty } else { ty })
                        * (if dx == 0.0 { 1.0 - tx } else { tx });
                    acc += wt * orig[m];
                    wsum += wt;
                    let d = (yy - my).hypot(xx - mx);
                    if d < nearest.0 {
                        nearest = (d, orig[m]);
                    }
                }
                data[k] = if wsum > 0.999_999 {
                    acc / wsum
                } else if nearest.0 < 1.5 {
                    nearest.1
                } else {
                    0.0
                };
            }
        }
        Some(Region {
            data,
            bad,
            x0,
            y0,
            w,
            h,
        })
    }

    /// Weighted sums in a box of half-width `reach` about (xc, yc), with weights separable in
    /// x and y (exp(−r²/2σ²) = exp(−dx²/2σ²)·exp(−dy²/2σ²)), so each pass costs 2·(box side)
    /// exponentials and three multiply-adds per pixel.
    fn sums(&self, xc: f64, yc: f64, sigma: f64, reach: f64, stamp: (usize, usize)) -> Sums {
        let mut out = Sums::default();
        let (ny, nx) = stamp;
        let lo_x = (xc - reach).ceil();
        let hi_x = (xc + reach).floor();
        let lo_y = (yc - reach).ceil();
        let hi_y = (yc + reach).floor();
        out.off_stamp =
            lo_x < 0.0 || lo_y < 0.0 || hi_x > nx as f64 - 1.0 || hi_y > ny as f64 - 1.0;
        let rx0 = lo_x.max(self.x0 as f64) as isize - self.x0 as isize;
        let rx1 = hi_x.min((self.x0 + self.w - 1) as f64) as isize - self.x0 as isize;
        let ry0 = lo_y.max(self.y0 as f64) as isize - self.y0 as isize;
        let ry1 = hi_y.min((self.y0 + self.h - 1) as f64) as isize - self.y0 as isize;
        if rx1 < rx0 || ry1 < ry0 {
            return out;
        }
        let (rx0, rx1, ry0, ry1) = (rx0 as usize, rx1 as usize, ry0 as usize, ry1 as usize);
        let inv2s2 = 0.5 / (sigma * sigma);
        let ncol = rx1 - rx0 + 1;
        let mut wx = [0.0f64; 96];
        let mut dxs = [0.0f64; 96];
        let mut heap_w;
        let mut heap_d;
        let (wx, dxs): (&mut [f64], &mut [f64]) = if ncol <= 96 {
            (&mut wx[..ncol], &mut dxs[..ncol])
        } else {
            heap_w = vec![0.0; ncol];
            heap_d = vec![0.0; ncol];
            (&mut heap_w[..], &mut heap_d[..])
        };
        // Gaussian weights at unit steps by recurrence, three exponentials per axis instead of
        // one per sample: w(d + 1) = w(d)·e^(−(2d + 1)/2σ²), with the ratio itself updated by
        // the constant factor e^(−1/σ²) (relative error ~1e-15 per step).
        let q = (-2.0 * inv2s2).exp();
        let dx0 = (self.x0 + rx0) as f64 - xc;
        let (mut w, mut ratio) = (
            (-dx0 * dx0 * inv2s2).exp(),
            (-(2.0 * dx0 + 1.0) * inv2s2).exp(),
        );
        for (k, (wk, d)) in wx.iter_mut().zip(dxs.iter_mut()).enumerate() {
            *d = dx0 + k as f64;
            *wk = w;
            w *= ratio;
            ratio *= q;
        }
        let dy0 = (self.y0 + ry0) as f64 - yc;
        let (mut wy_next, mut ratio_y) = (
            (-dy0 * dy0 * inv2s2).exp(),
            (-(2.0 * dy0 + 1.0) * inv2s2).exp(),
        );
        for r in ry0..=ry1 {
            let dy = (self.y0 + r) as f64 - yc;
            let wy = wy_next;
            wy_next *= ratio_y;
            ratio_y *= q;
            let row = &self.data[r * self.w + rx0..r * self.w + rx1 + 1];
            let (mut r0, mut r1, mut r2) = (0.0, 0.0, 0.0);
            for ((&v, &w), &dx) in row.iter().zip(wx.iter()).zip(dxs.iter()) {
                let a = v * w;
                r0 += a;
                r1 += a * dx;
                r2 += a * dx * dx;
            }
            out.s0 += wy * r0;
            out.sx += wy * r1;
            out.sy += wy * dy * r0;
            out.sxx += wy * r2;
            out.syy += wy * dy * dy * r0;
            out.sxy += wy * dy * r1;
            if let Some(bad) = &self.bad {
                out.masked |= bad[r * self.w + rx0..r * self.w + rx1 + 1]
                    .iter()
                    .any(|&b| b);
            }
        }
        out
    }
}

/// Windowed moments of the source near (`x0`, `y0`) in `image` (see the module docs for the
/// definitions and flags). `window_fwhm` is the weight's FWHM in px, normally the image seeing.
/// `mask` marks bad pixels with `true`.
///
/// Errors (not measurement failures): `window_fwhm` not > 0, a non-finite start position, or a
/// mask whose shape differs from the image's.
pub fn weighted_moments(
    image: ArrayView2<f64>,
    mask: Option<ArrayView2<bool>>,
    x0: f64,
    y0: f64,
    window_fwhm: f64,
    p: &MomentParams,
) -> Result<Moments, KernelError> {
    check_arguments(&image, mask.as_ref(), (x0, y0), window_fwhm)?;
    let sigma = fwhm_to_sigma(window_fwhm);
    let w = Window {
        sigma,
        reach: p.extent_sigma * sigma,
        cap: p.max_shift_fwhm * window_fwhm,
        start: (x0, y0),
        stamp: image.dim(),
        p,
    };
    let margin = w.reach + w.cap + 1.0;
    let region_about = |c: (f64, f64)| {
        Region::new(
            &image,
            mask.as_ref(),
            (x0 - margin, x0 + margin),
            (y0 - margin, y0 + margin),
            c,
        )
    };
    let Some(mut region) = region_about((x0, y0)) else {
        let mut off = Moments::unmeasured(x0, y0);
        off.flags = MomentFlags::WINDOW_OFF_STAMP | MomentFlags::NON_POSITIVE_FLUX;
        return Ok(off);
    };
    let mut it = w.iterate(&region, (x0, y0));
    // Masked pixels were filled by symmetry about the start; if the centroid moved, fill them
    // again about the centroid and iterate once more from there.
    if region.bad.is_some()
        && (it.x - x0).hypot(it.y - y0) > 0.01
        && it.x.is_finite()
        && it.y.is_finite()
    {
        if let Some(r) = region_about((it.x, it.y)) {
            region = r;
            let again = w.iterate(&region, (it.x, it.y));
            it = Iteration {
                iterations: it.iterations + again.iterations,
                ..again
            };
        }
    }
    Ok(w.finish(&region, it))
}

/// [`weighted_moments`]' argument errors (measurement failures are flags, not errors).
fn check_arguments(
    image: &ArrayView2<f64>,
    mask: Option<&ArrayView2<bool>>,
    (x0, y0): (f64, f64),
    window_fwhm: f64,
) -> Result<(), KernelError> {
    if !(window_fwhm > 0.0 && window_fwhm.is_finite()) {
        return Err(KernelError::InvalidParameter {
            name: "window_fwhm",
            value: window_fwhm,
            reason: "must be a finite number > 0",
        });
    }
    if !(x0.is_finite() && y0.is_finite()) {
        return Err(KernelError::InvalidParameter {
            name: "start position",
            value: if x0.is_finite() { y0 } else { x0 },
            reason: "must be finite",
        });
    }
    if let Some(m) = mask
        && m.dim() != image.dim()
    {
        return Err(KernelError::ShapeMismatch {
            what: "mask",
            expected: image.dim(),
            got: m.dim(),
        });
    }
    Ok(())
}

impl Moments {
    /// No measurement yet at (x, y): NaN moments and shape, no flags.
    fn unmeasured(x: f64, y: f64) -> Moments {
        Moments {
            x,
            y,
            flux_w: 0.0,
            i11: f64::NAN,
            i22: f64::NAN,
            i12: f64::NAN,
            shape: Shape::nan(),
            iterations: 0,
            flags: MomentFlags::empty(),
        }
    }
}

/// The Gaussian window of one measurement: σ (px), the reach of its sums (px), how far the
/// centroid may move from `start` (px), and the stamp's shape.
struct Window<'a> {
    sigma: f64,
    reach: f64,
    cap: f64,
    start: (f64, f64),
    stamp: (usize, usize),
    p: &'a MomentParams,
}

/// Where a centroid iteration ended.
struct Iteration {
    x: f64,
    y: f64,
    converged: bool,
    flags: MomentFlags,
    iterations: u32,
}

impl Window<'_> {
    /// The windowed centroid iterated from `start` by the module docs' step
    /// x ← x + 2·Σ W·I·(x_i − x) / Σ W·I, until a step is below the tolerance, the centroid
    /// leaves the cap about the window's start (flagged), or the flux is not positive.
    fn iterate(&self, region: &Region, start: (f64, f64)) -> Iteration {
        let (x0, y0) = self.start;
        let (mut xc, mut yc) = start;
        let mut converged = false;
        let mut flags = MomentFlags::empty();
        let mut iterations = 0;
        for it in 0..self.p.max_iterations.max(1) {
            let s = region.sums(xc, yc, self.sigma, self.reach, self.stamp);
            iterations = it as u32 + 1;
            if !(s.s0 > 0.0) {
                break; // flagged by `finish` from the final sums
            }
            let dx = 2.0 * s.sx / s.s0;
            let dy = 2.0 * s.sy / s.s0;
            if (xc + dx - x0).hypot(yc + dy - y0) > self.cap {
                flags |= MomentFlags::CENTROID_WANDERED;
                break;
            }
            xc += dx;
            yc += dy;
            if dx.hypot(dy) < self.p.tolerance_px {
                converged = true;
                break;
            }
        }
        Iteration {
            x: xc,
            y: yc,
            converged,
            flags,
            iterations,
        }
    }

    /// The moments and flags from the final sums at the iteration's centroid.
    fn finish(&self, region: &Region, it: Iteration) -> Moments {
        let mut result = Moments::unmeasured(it.x, it.y);
        result.iterations = it.iterations;
        let mut flags = it.flags;
        let s = region.sums(it.x, it.y, self.sigma, self.reach, self.stamp);
        if !it.converged && !flags.contains(MomentFlags::CENTROID_WANDERED) && s.s0 > 0.0 {
            flags |= MomentFlags::NOT_CONVERGED;
        }
        if s.off_stamp {
            flags |= MomentFlags::WINDOW_OFF_STAMP;
        }
        if s.masked {
            flags |= MomentFlags::MASKED_IN_WINDOW;
        }
        result.flux_w = s.s0;
        if !(s.s0 > 0.0) {
            result.flags = flags | MomentFlags::NON_POSITIVE_FLUX;
            return result;
        }
        result.i11 = s.sxx / s.s0;
        result.i22 = s.syy / s.s0;
        result.i12 = s.sxy / s.s0;
        result.shape = Shape::from_moments(result.i11, result.i22, result.i12);
        if result.shape.e.is_nan() {
            flags |= MomentFlags::DEGENERATE;
        }
        if flags.contains(MomentFlags::CENTROID_WANDERED) {
            result.shape = Shape::nan();
        }
        result.flags = flags;
        result
    }
}

/// Unweighted (plain) first and second moments over every finite pixel of `image`:
/// flux Σ I, centroid Σ I·x / Σ I, and central second moments Σ I·dx² / Σ I etc. Used for
/// closed-form checks (a trail's variance L²/12, a binary's q/(1+q)²·d²); for real images the
/// windowed moments are the measurement. NaN fields when Σ I ≤ 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RawMoments {
    /// Σ I.
    pub flux: f64,
    /// Centroid x, px.
    pub x: f64,
    /// Centroid y, px.
    pub y: f64,
    /// Σ I dx² / Σ I, px².
    pub i11: f64,
    /// Σ I dy² / Σ I, px².
    pub i22: f64,
    /// Σ I dx dy / Σ I, px².
    pub i12: f64,
}

/// See [`RawMoments`]. Two passes (centroid, then central moments) for accuracy.
pub fn unweighted_moments(image: ArrayView2<f64>) -> RawMoments {
    let (mut f, mut fx, mut fy) = (0.0, 0.0, 0.0);
    for ((i, j), &v) in image.indexed_iter() {
        if v.is_finite() {
            f += v;
            fx += v * j as f64;
            fy += v * i as f64;
        }
    }
    if !(f > 0.0) {
        return RawMoments {
            flux: f,
            x: f64::NAN,
            y: f64::NAN,
            i11: f64::NAN,
            i22: f64::NAN,
            i12: f64::NAN,
        };
    }
    let (x, y) = (fx / f, fy / f);
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for ((i, j), &v) in image.indexed_iter() {
        if v.is_finite() {
            let dx = j as f64 - x;
            let dy = i as f64 - y;
            sxx += v * dx * dx;
            syy += v * dy * dy;
            sxy += v * dx * dy;
        }
    }
    RawMoments {
        flux: f,
        x,
        y,
        i11: sxx / f,
        i22: syy / f,
        i12: sxy / f,
    }
}
