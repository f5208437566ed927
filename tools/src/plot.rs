//! Line plots as SVG (plotters): rendered to a string (which the HTML reports inline) and written
//! atomically to a file, from the same function.

use crate::output::write_atomically;
use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use std::path::Path;

/// One named curve.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y); non-finite and (for log axes) non-positive values are skipped. Curves of
    /// a few points are drawn with a marker on each point.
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
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
}

/// Curves with at most this many points also get a marker on each point.
const MAX_MARKED_POINTS: usize = 30;

/// Writes `series` as an SVG line plot to `path`; returns the SVG.
pub fn line_plot(path: &Path, axes: &Axes, series: &[Series]) -> Result<String> {
    line_plot_panels(path, &[(axes, series)])
}

/// Writes several line plots side by side into one SVG at `path`; returns the SVG.
pub fn line_plot_panels(path: &Path, panels: &[(&Axes, &[Series])]) -> Result<String> {
    let width = 900 * panels.len().max(1) as u32;
    write_svg(path, (width, 600), |root| {
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, (axes, series)) in areas.iter().zip(panels) {
            draw_line_chart(area, axes, series).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        }
        Ok(())
    })
}

/// Draws one line chart on `area`; the axis ranges fit the data.
fn draw_line_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    axes: &Axes,
    series: &[Series],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let keep = |&(x, y): &(f64, f64)| {
        x.is_finite() && y.is_finite() && (!axes.log_y || y > 0.0) && (!axes.log_x || x > 0.0)
    };
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(keep)
        .collect();
    if all.is_empty() {
        return Err(anyhow!("nothing to plot in `{}`", axes.title));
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
    let (x0, x1) = match (axes.log_x, x1 > x0) {
        (_, true) => (x0, x1),
        (true, false) => (x0 / 2.0, x0 * 2.0),
        (false, false) => (x0, x0 + 1.0),
    };
    let (y0, y1) = if axes.log_y {
        (y0 * 0.8, if y1 > y0 { y1 * 1.25 } else { y0 * 10.0 })
    } else {
        // A flat curve (one T_update, one budget) gets a visible range around its value.
        let pad = if y1 - y0 > 1e-9 * y1.abs().max(1.0) {
            0.05 * (y1 - y0)
        } else {
            (0.05 * y0.abs()).max(0.5)
        };
        (y0 - pad, y1 + pad)
    };
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(axes.title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70);
    let palette = |i: usize| series_colour(i).to_rgba();
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart.map_err(|e| anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .x_desc(axes.x_label)
                .y_desc(axes.y_label)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
            for (i, s) in series.iter().enumerate() {
                let color = palette(i);
                let points: Vec<(f64, f64)> = s.points.iter().copied().filter(keep).collect();
                chart
                    .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))
                    .map_err(|e| anyhow!("{e}"))?
                    .label(s.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
                if points.len() <= MAX_MARKED_POINTS {
                    chart
                        .draw_series(
                            points
                                .into_iter()
                                .map(|p| Circle::new(p, 3, color.filled())),
                        )
                        .map_err(|e| anyhow!("{e}"))?;
                }
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
        }};
    }
    match (axes.log_x, axes.log_y) {
        (false, false) => draw!(builder.build_cartesian_2d(x0..x1, y0..y1)),
        (false, true) => draw!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())),
        (true, false) => draw!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1)),
        (true, true) => {
            draw!(builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale()))
        }
    }
    Ok(())
}

/// Renders an SVG of `size` pixels on a white background with `draw`.
pub fn render_svg<F>(size: (u32, u32), draw: F) -> Result<String>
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
    Ok(svg)
}

/// Renders an SVG of `size` pixels with `draw` (see [`render_svg`]), writes it atomically to
/// `path` and returns it, so that a report inlines the very SVG of the file.
pub fn write_svg<F>(path: &Path, size: (u32, u32), draw: F) -> Result<String>
where
    F: FnOnce(&DrawingArea<SVGBackend, plotters::coord::Shift>) -> Result<()>,
{
    let svg = render_svg(size, draw).with_context(|| format!("cannot plot {}", path.display()))?;
    write_atomically(path, |w| Ok(w.write_all(svg.as_bytes())?))?;
    Ok(svg)
}

/// Line colours that read on white (contrast at least 3:1, the WCAG level for graphics; no
/// yellow, no light orange or sky blue) and stay apart for colour-blind readers: Okabe and Ito's
/// darker hues, Paul Tol's purple and olive, then black, repeated past seven series.
pub fn series_colour(i: usize) -> RGBColor {
    SERIES_COLOURS[i % SERIES_COLOURS.len()]
}

/// The colours of [`series_colour`], in order.
pub const SERIES_COLOURS: [RGBColor; 7] = [
    RGBColor(0, 114, 178),  // blue
    RGBColor(213, 94, 0),   // vermillion
    RGBColor(0, 132, 96),   // bluish green, darkened
    RGBColor(170, 68, 153), // purple
    RGBColor(136, 102, 0),  // olive brown
    RGBColor(51, 34, 136),  // indigo
    RGBColor(0, 0, 0),      // black
];

/// WCAG contrast ratio of `c` against white (1 to 21).
pub fn contrast_on_white(c: RGBColor) -> f64 {
    let linear = |v: u8| {
        let s = f64::from(v) / 255.0;
        if s <= 0.04045 {
            s / 12.92
        } else {
            ((s + 0.055) / 1.055).powf(2.4)
        }
    };
    let l = 0.2126 * linear(c.0) + 0.7152 * linear(c.1) + 0.0722 * linear(c.2);
    1.05 / (l + 0.05)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_series_colour_reads_on_white() {
        for (i, c) in SERIES_COLOURS.iter().enumerate() {
            let ratio = contrast_on_white(*c);
            assert!(ratio >= 3.0, "colour {i} {c:?}: contrast {ratio:.2} < 3");
        }
        // Yellow, the colour of the old budget-study.svg's NL-MPC line, does not.
        assert!(contrast_on_white(RGBColor(255, 225, 25)) < 1.5);
    }

    #[test]
    fn a_plot_is_the_same_svg_in_the_file_and_the_string() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.svg");
        let axes = Axes {
            title: "t",
            x_label: "x",
            y_label: "y",
            log_x: false,
            log_y: false,
        };
        let series = [Series {
            label: "a".into(),
            points: vec![(0.0, 1.0), (1.0, 2.0)],
        }];
        let svg = line_plot(&path, &axes, &series).unwrap();
        assert!(svg.starts_with("<svg"));
        assert_eq!(std::fs::read_to_string(&path).unwrap(), svg);
    }
}
