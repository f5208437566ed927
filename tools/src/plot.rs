//! Line plots as SVG (plotters), written atomically.

use crate::output::write_atomically;
use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::path::Path;

/// One named curve.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y); non-finite and (for log axes) non-positive values are skipped.
    pub points: Vec<(f64, f64)>,
}

/// Axis labels and scaling of a plot.
pub struct Axes<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Label of the x axis.
    pub x_label: &'a str,
    /// Label of the y axis.
    pub y_label: &'a str,
    /// Logarithmic y axis.
    pub log_y: bool,
}

/// Writes `series` as an SVG line plot to `path`.
pub fn line_plot(path: &Path, axes: &Axes, series: &[Series]) -> Result<()> {
    let keep = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!axes.log_y || y > 0.0);
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(keep)
        .collect();
    if all.is_empty() {
        return Err(anyhow!("nothing to plot in {}", path.display()));
    }
    let fold = |f: fn(f64, f64) -> f64, init: f64, pick: fn(&(f64, f64)) -> f64| {
        all.iter().map(pick).fold(init, f)
    };
    let (x0, x1) = (
        fold(f64::min, f64::INFINITY, |p| p.0),
        fold(f64::max, f64::NEG_INFINITY, |p| p.0),
    );
    let (y0, y1) = (
        fold(f64::min, f64::INFINITY, |p| p.1),
        fold(f64::max, f64::NEG_INFINITY, |p| p.1),
    );
    let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
    write_svg(path, (900, 600), |root| {
        let mut builder = ChartBuilder::on(root);
        builder
            .caption(axes.title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70);
        let palette = |i: usize| Palette99::pick(i).to_rgba();
        macro_rules! draw {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(axes.x_label)
                    .y_desc(axes.y_label)
                    .draw()
                    .map_err(|e| anyhow!("{e}"))?;
                for (i, s) in series.iter().enumerate() {
                    let color = palette(i);
                    chart
                        .draw_series(LineSeries::new(
                            s.points.iter().copied().filter(keep),
                            color.stroke_width(2),
                        ))
                        .map_err(|e| anyhow!("{e}"))?
                        .label(s.label.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()
                    .map_err(|e| anyhow!("{e}"))?;
            }};
        }
        if axes.log_y {
            let (lo, hi) = (y0 * 0.8, if y1 > y0 { y1 * 1.25 } else { y0 * 10.0 });
            draw!(builder
                .build_cartesian_2d(x0..x1, (lo..hi).log_scale())
                .map_err(|e| anyhow!("{e}"))?);
        } else {
            let pad = 0.05 * (y1 - y0).max(1e-12);
            draw!(builder
                .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
                .map_err(|e| anyhow!("{e}"))?);
        }
        Ok(())
    })
}

/// Renders an SVG of `size` pixels on a white background with `draw`, then writes it atomically.
pub fn write_svg<F>(path: &Path, size: (u32, u32), draw: F) -> Result<()>
where
    F: FnOnce(&DrawingArea<SVGBackend, plotters::coord::Shift>) -> Result<()>,
{
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        draw(&root)?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    write_atomically(path, |w| Ok(w.write_all(svg.as_bytes())?))
}
