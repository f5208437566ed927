//! SVG plots of a run: the path through the gates, and the latency percentile distributions.

use crate::plot::{line_plot, write_svg, Axes, Series};
use anyhow::{anyhow, Context, Result};
use kmpc_link::latency::read_percentile_distribution;
use kmpc_vehicle::scenario::DoubleLaneChange;
use plotters::prelude::*;
use std::path::Path;

/// The path y(x) of `trajectory.csv` rows `(x, y)` with both gates and the lane boundaries.
pub fn trajectory_with_gates(
    path: &Path,
    title: &str,
    scenario: &DoubleLaneChange,
    xy: &[(f64, f64)],
) -> Result<()> {
    let gates = scenario.gates();
    let lane = scenario.config.lane_y;
    let x_max = xy.iter().map(|p| p.0).fold(scenario.finish_x(), f64::max);
    write_svg(path, (1000, 420), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..x_max, (lane[0] - 0.5)..(lane[1] + 0.5))
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        let grey = RGBColor(120, 120, 120);
        for y in lane {
            chart
                .draw_series(LineSeries::new(
                    [(0.0, y), (x_max, y)],
                    grey.stroke_width(1),
                ))
                .map_err(|e| anyhow!("{e}"))?;
        }
        let blocked = RGBColor(220, 80, 60).mix(0.35);
        for g in gates {
            // The gate's band is open; the rest of the road at the gate is blocked.
            for (lo, hi) in [(lane[0] - 0.5, g.y_lo), (g.y_hi, lane[1] + 0.5)] {
                chart
                    .draw_series([Rectangle::new(
                        [(g.x_lo, lo), (g.x_hi, hi)],
                        blocked.filled(),
                    )])
                    .map_err(|e| anyhow!("{e}"))?;
            }
        }
        chart
            .draw_series(LineSeries::new(xy.iter().copied(), BLUE.stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label("path of the centre of gravity")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        Ok(())
    })
}

/// Percentile plots of the `.hgrm` files `(label, path)`: latency against the number of nines
/// (1 = p90, 2 = p99, 3 = p99.9), log latency axis. Empty histograms are left out.
pub fn latency_percentiles(path: &Path, title: &str, files: &[(&str, &Path)]) -> Result<()> {
    let mut series = Vec::new();
    for (label, file) in files {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read {}", file.display()))?;
        let rows =
            read_percentile_distribution(&text).map_err(|e| anyhow!("{}: {e}", file.display()))?;
        let points: Vec<(f64, f64)> = rows
            .iter()
            .filter(|(_, q)| *q < 1.0)
            .map(|&(v, q)| ((1.0 / (1.0 - q)).log10(), v))
            .collect();
        if !points.is_empty() {
            series.push(Series {
                label: label.to_string(),
                points,
            });
        }
    }
    if series.is_empty() {
        return Ok(());
    }
    line_plot(
        path,
        &Axes {
            title,
            x_label: "percentile (nines: 1 = p90, 2 = p99, 3 = p99.9)",
            y_label: "latency [us]",
            log_x: false,
            log_y: true,
        },
        &series,
    )
}
