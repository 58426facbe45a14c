//! The report's figures as SVG text (plotters' SVG backend; the browser lays out the text).

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::kernels::baseline::BaselineMap;

/// Drawing a figure failed (plotters' error, whose type depends on the backend, as text).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("plot: {0}")]
pub struct PlotError(pub String);

type Result<T> = std::result::Result<T, PlotError>;

pub(crate) fn err<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError(format!("{e:?}"))
}

const ALL: RGBColor = RGBColor(150, 150, 150);
const ANOMALOUS: RGBColor = RGBColor(200, 40, 40);

pub(crate) type Root<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A figure of `size` px drawn by `draw` on a white SVG canvas, as SVG text.
pub(crate) fn svg_figure(
    size: (u32, u32),
    draw: impl FnOnce(&Root) -> Result<()>,
) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(&root)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// The series legend, boxed the same way in every figure.
fn draw_legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Result<()> {
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(err)
}

/// A legend key for a line series: a 16-px stroke in `style`.
fn line_key(style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style)
}

/// Histogram of all vs anomalous measurements (fractions per bin), bars side by side.
/// `bins`: (lo, hi, frac_all, frac_anomalous).
pub fn histogram_pair(title: &str, x_label: &str, bins: &[(f64, f64, f64, f64)]) -> Result<String> {
    svg_figure((720, 420), |root| {
        let x0 = bins.iter().map(|b| b.0).fold(f64::INFINITY, f64::min);
        let x1 = bins.iter().map(|b| b.1).fold(f64::NEG_INFINITY, f64::max);
        let y1 = bins
            .iter()
            .map(|b| b.2.max(b.3))
            .fold(0.0, f64::max)
            .max(1e-3)
            * 1.15;
        let (x0, x1) = if x0.is_finite() && x1 > x0 {
            (x0, x1)
        } else {
            (0.0, 1.0)
        };
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .x_desc(x_label)
            .y_desc("fraction")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(bins.iter().map(|&(lo, hi, a, _)| {
                let m = lo + 0.5 * (hi - lo);
                Rectangle::new([(lo + 0.05 * (hi - lo), 0.0), (m, a)], ALL.filled())
            }))
            .map_err(err)?
            .label("all")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], ALL.filled()));
        chart
            .draw_series(bins.iter().map(|&(lo, hi, _, b)| {
                let m = lo + 0.5 * (hi - lo);
                Rectangle::new([(m, 0.0), (hi - 0.05 * (hi - lo), b)], ANOMALOUS.filled())
            }))
            .map_err(err)?
            .label("anomalous")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], ANOMALOUS.filled()));
        draw_legend(&mut chart)?;
        Ok(())
    })
}

/// A baseline hex-bin map (counts on a log colour scale) with measurements overlaid.
pub fn hexmap(title: &str, map: &BaselineMap, points: &[(f64, f64, bool)]) -> Result<String> {
    svg_figure((760, 520), |root| {
        let g = &map.grid;
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(g.x_min..g.x_max, g.y_min..g.y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .disable_mesh()
            .x_desc("trail length (px)")
            .y_desc("residual angle (rad)")
            .draw()
            .map_err(err)?;
        let max = map.counts.iter().copied().max().unwrap_or(1).max(1) as f64;
        chart
            .draw_series((0..g.n_cells()).filter_map(|c| {
                let n = map.counts[c];
                let v = g.vertices(c)?;
                let t = if n == 0 {
                    0.0
                } else {
                    (n as f64).ln_1p() / max.ln_1p()
                };
                let col = RGBColor(
                    (255.0 - 225.0 * t) as u8,
                    (255.0 - 160.0 * t) as u8,
                    (255.0 - 60.0 * t) as u8,
                );
                Some(Polygon::new(v.to_vec(), col.filled()))
            }))
            .map_err(err)?;
        chart
            .draw_series(points.iter().map(|&(x, y, hit)| {
                Circle::new(
                    (x, y),
                    5,
                    if hit {
                        ANOMALOUS.filled()
                    } else {
                        BLACK.filled()
                    },
                )
            }))
            .map_err(err)?;
        Ok(())
    })
}

/// A target's cross-track profile against its star model (± σ band), fig. 12 style.
pub fn profile(
    title: &str,
    bin_px: f64,
    target: &[f64],
    model: &[f64],
    sigma: &[f64],
) -> Result<String> {
    svg_figure((620, 400), |root| {
        let n = target.len().max(1);
        let c = 0.5 * (n as f64 - 1.0);
        let x = |k: usize| (k as f64 - c) * bin_px;
        let finite = |v: &f64| v.is_finite();
        let hi = target
            .iter()
            .chain(model.iter())
            .filter(|v| finite(v))
            .fold(0.0f64, |m, v| m.max(*v))
            .max(1e-9)
            * 1.1;
        let lo = target
            .iter()
            .filter(|v| finite(v))
            .fold(0.0f64, |m, v| m.min(*v));
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x(0)..x(n - 1), lo..hi)
            .map_err(err)?;
        chart
            .configure_mesh()
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .x_desc("cross-track offset (px)")
            .y_desc("DN")
            .draw()
            .map_err(err)?;
        let band: Vec<(f64, f64)> = (0..model.len())
            .filter(|&k| model[k].is_finite() && sigma.get(k).is_some_and(|s| s.is_finite()))
            .map(|k| (x(k), model[k] + sigma[k]))
            .chain(
                (0..model.len())
                    .rev()
                    .filter(|&k| {
                        model[k].is_finite() && sigma.get(k).is_some_and(|s| s.is_finite())
                    })
                    .map(|k| (x(k), model[k] - sigma[k])),
            )
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, ALL.mix(0.35).filled())))
            .map_err(err)?;
        let line = |v: &[f64]| -> Vec<(f64, f64)> {
            v.iter()
                .enumerate()
                .filter(|(_, y)| y.is_finite())
                .map(|(k, &y)| (x(k), y))
                .collect()
        };
        chart
            .draw_series(LineSeries::new(line(model), BLACK.stroke_width(2)))
            .map_err(err)?
            .label("star model ± σ")
            .legend(line_key(BLACK.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(line(target), ANOMALOUS.stroke_width(2)))
            .map_err(err)?
            .label("target")
            .legend(line_key(ANOMALOUS.stroke_width(2)));
        draw_legend(&mut chart)?;
        Ok(())
    })
}

/// One curve of [`roc`]: its label and points (false-positive rate, true-positive rate), in
/// order of decreasing score (the curve starts at the origin).
pub type RocCurve = (String, Vec<(f64, f64)>);

/// ROC curves of several techniques on one plot, with the diagonal of a score that carries
/// no information.
pub fn roc(title: &str, curves: &[RocCurve]) -> Result<String> {
    svg_figure((620, 580), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)
            .map_err(err)?;
        chart
            .configure_mesh()
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .x_desc("false-positive rate (singles)")
            .y_desc("completeness (binaries)")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (1.0, 1.0)],
                ALL.stroke_width(1),
            ))
            .map_err(err)?;
        for (k, (label, pts)) in curves.iter().enumerate() {
            let col = PALETTE[k % PALETTE.len()];
            let line = std::iter::once((0.0, 0.0)).chain(pts.iter().copied());
            chart
                .draw_series(LineSeries::new(line, col.stroke_width(2)))
                .map_err(err)?
                .label(label.as_str())
                .legend(line_key(col.stroke_width(2)));
        }
        draw_legend(&mut chart)?;
        Ok(())
    })
}

/// Line colours of the multi-series figures, one per technique in catalog order.
const PALETTE: [RGBColor; 4] = [
    ANOMALOUS,
    RGBColor(40, 90, 200),
    RGBColor(30, 140, 60),
    RGBColor(120, 60, 160),
];

/// One line of [`rates`]: its label and points (x, rate, binomial error).
pub type RateSeries = (String, Vec<(f64, f64, f64)>);

/// Completeness (with binomial error bars) against a binned variable, one line per technique.
/// `series`: (label, points (x, rate, err)).
pub fn rates(title: &str, x_label: &str, series: &[RateSeries]) -> Result<String> {
    svg_figure((680, 440), |root| {
        let xs = series.iter().flat_map(|s| s.1.iter().map(|p| p.0));
        let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        let (x0, x1) = if x1 > x0 {
            (x0 - 0.25, x1 + 0.25)
        } else {
            (0.0, 1.0)
        };
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, 0.0..1.05)
            .map_err(err)?;
        chart
            .configure_mesh()
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .x_desc(x_label)
            .y_desc("rate")
            .draw()
            .map_err(err)?;
        for (k, (label, pts)) in series.iter().enumerate() {
            let col = PALETTE[k % PALETTE.len()];
            chart
                .draw_series(pts.iter().map(|&(x, y, e)| {
                    PathElement::new(vec![(x, (y - e).max(0.0)), (x, (y + e).min(1.05))], col)
                }))
                .map_err(err)?;
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    col.stroke_width(2),
                ))
                .map_err(err)?
                .label(label.as_str())
                .legend(line_key(col.stroke_width(2)));
        }
        draw_legend(&mut chart)?;
        Ok(())
    })
}
