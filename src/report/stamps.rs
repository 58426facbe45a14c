//! The report's gallery: one technique (iii) candidate as five pictures side by side — the
//! target's pixels, its fitted single and binary models, and what each model leaves, in units
//! of each pixel's noise — because astronomers look at stamps before they believe a table.

use plotters::prelude::*;

use super::plots::{PlotError, svg_figure};

/// One candidate image's stamps (row-major, `width` × `width`).
#[derive(Debug, Clone, PartialEq)]
pub struct Stamp<'a> {
    /// Width (= height), px.
    pub width: usize,
    /// Image − background, DN; NaN where no fit may use the pixel.
    pub data: &'a [f64],
    /// The fitted single model, DN.
    pub single: &'a [f64],
    /// The fitted binary model, DN.
    pub binary: &'a [f64],
    /// Each pixel's noise σ, DN.
    pub sigma: &'a [f64],
}

/// Screen pixels per stamp pixel.
const SCALE: u32 = 7;
/// Residuals are shown from −RANGE σ (blue) to +RANGE σ (red).
const RESIDUAL_RANGE: f64 = 5.0;
/// Pixels no fit may use.
const UNUSABLE: RGBColor = RGBColor(230, 190, 60);

impl Stamp<'_> {
    fn valid(&self) -> bool {
        let n = self.width * self.width;
        self.width > 0
            && [self.data, self.single, self.binary, self.sigma]
                .iter()
                .all(|v| v.len() == n)
    }
}

/// Grey level of `v` between `lo` (black) and `hi` (white), by an asinh stretch that keeps a
/// faint companion beside a bright primary visible.
fn grey(v: f64, lo: f64, hi: f64) -> RGBColor {
    if !v.is_finite() {
        return UNUSABLE;
    }
    let soft = 0.05 * (hi - lo).max(f64::MIN_POSITIVE);
    let t = ((v - lo).max(0.0) / soft).asinh() / ((hi - lo).max(0.0) / soft).asinh().max(1e-12);
    let g = (255.0 * t.clamp(0.0, 1.0)).round() as u8;
    RGBColor(g, g, g)
}

/// Blue (−) – white – red (+) for a residual of `z` σ.
fn diverging(z: f64) -> RGBColor {
    if !z.is_finite() {
        return UNUSABLE;
    }
    let t = (z / RESIDUAL_RANGE).clamp(-1.0, 1.0);
    let fade = (255.0 * (1.0 - t.abs())).round() as u8;
    if t >= 0.0 {
        RGBColor(255, fade, fade)
    } else {
        RGBColor(fade, fade, 255)
    }
}

/// The five panels of `s` as one SVG figure: data, single, binary (a common stretch from the
/// data's lowest to its highest pixel), then (data − single)/σ and (data − binary)/σ.
/// Stamp rows run upwards (FITS orientation: pixel row 0 at the bottom).
pub fn gallery_row(s: &Stamp) -> Result<String, PlotError> {
    if !s.valid() {
        return Err(PlotError(format!(
            "stamps of width {} hold {}, {}, {}, {} values",
            s.width,
            s.data.len(),
            s.single.len(),
            s.binary.len(),
            s.sigma.len()
        )));
    }
    let finite = || s.data.iter().copied().filter(|v| v.is_finite());
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo < hi { (lo, hi) } else { (0.0, 1.0) };
    let resid = |m: &[f64]| -> Vec<f64> {
        (0..s.data.len())
            .map(|k| (s.data[k] - m[k]) / s.sigma[k])
            .collect()
    };
    let (rs, rb) = (resid(s.single), resid(s.binary));
    let panels: [(&str, Vec<RGBColor>); 5] = [
        ("data", s.data.iter().map(|&v| grey(v, lo, hi)).collect()),
        (
            "single",
            s.single.iter().map(|&v| grey(v, lo, hi)).collect(),
        ),
        (
            "binary",
            s.binary.iter().map(|&v| grey(v, lo, hi)).collect(),
        ),
        ("data − single", rs.iter().map(|&z| diverging(z)).collect()),
        ("data − binary", rb.iter().map(|&z| diverging(z)).collect()),
    ];
    let side = s.width as u32 * SCALE;
    let (pad, title) = (8u32, 18u32);
    let size = (5 * (side + pad) + pad, side + title + pad);
    svg_figure(size, |root| {
        for (k, (name, colours)) in panels.iter().enumerate() {
            let x0 = (pad + k as u32 * (side + pad)) as i32;
            let y0 = title as i32;
            root.draw(&Text::new(
                *name,
                (x0, 3),
                ("sans-serif", 13).into_font().color(&BLACK),
            ))
            .map_err(super::plots::err)?;
            for (p, c) in colours.iter().enumerate() {
                let (i, j) = ((p % s.width) as i32, (p / s.width) as i32);
                let top = y0 + (s.width as i32 - 1 - j) * SCALE as i32;
                let left = x0 + i * SCALE as i32;
                root.draw(&Rectangle::new(
                    [(left, top), (left + SCALE as i32, top + SCALE as i32)],
                    c.filled(),
                ))
                .map_err(super::plots::err)?;
            }
        }
        Ok(())
    })
}

/// The pixels of `s` as CSV: x, y (image pixel, 0-based, from the stamp's first column `x0`
/// and row `y0`), then data, single, binary and sigma (DN; empty where no fit may use it).
pub fn pixels_csv(s: &Stamp, x0: i64, y0: i64) -> String {
    let mut out = String::from("x,y,data_dn,single_dn,binary_dn,sigma_dn\n");
    if !s.valid() {
        return out;
    }
    let v = |a: &[f64], k: usize| {
        let x = a[k];
        if x.is_finite() {
            x.to_string()
        } else {
            String::new()
        }
    };
    for k in 0..s.data.len() {
        let (i, j) = ((k % s.width) as i64, (k / s.width) as i64);
        out.push_str(&format!(
            "{},{},{},{},{},{}\n",
            x0 + i,
            y0 + j,
            v(s.data, k),
            v(s.single, k),
            v(s.binary, k),
            v(s.sigma, k)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_follow_their_scales() {
        assert_eq!(grey(0.0, 0.0, 10.0), RGBColor(0, 0, 0));
        assert_eq!(grey(10.0, 0.0, 10.0), RGBColor(255, 255, 255));
        // asinh: a tenth of the range gets asinh(2)/asinh(20) = 39 % of the grey, not 10 %.
        assert_eq!(grey(1.0, 0.0, 10.0).0, 100);
        assert_eq!(grey(f64::NAN, 0.0, 1.0), UNUSABLE);
        assert_eq!(diverging(0.0), RGBColor(255, 255, 255));
        assert_eq!(diverging(9.0), RGBColor(255, 0, 0));
        assert_eq!(diverging(-5.0), RGBColor(0, 0, 255));
    }

    #[test]
    fn a_gallery_row_draws_every_pixel_of_five_panels_and_refuses_bad_shapes() {
        let d = [1.0, 2.0, 3.0, f64::NAN];
        let m = [1.0, 2.0, 3.0, 4.0];
        let sig = [1.0; 4];
        let s = Stamp {
            width: 2,
            data: &d,
            single: &m,
            binary: &m,
            sigma: &sig,
        };
        let svg = gallery_row(&s).unwrap();
        assert_eq!(svg.matches("<rect").count(), 1 + 5 * 4, "{svg}");
        assert!(svg.contains("data − binary"));
        let short = Stamp { width: 3, ..s };
        assert!(gallery_row(&short).is_err());
    }
}
