//! SVG plots of a sweep: success maps in the style of Fig. 3 / Fig. 4 (green pass, red fail over
//! U0 and L_OBS1) and the success rate across T_update of Fig. 3D.

use super::report::SummaryEntry;
use super::RunRow;
use crate::plot::{line_plot, write_svg, Axes, Series};
use anyhow::{anyhow, Result};
use kmpc_vehicle::scenario::GridKind;
use plotters::prelude::*;
use std::path::Path;

/// One cell per run: green pass, red fail, over U0 (x) and L_OBS1 (y).
pub fn success_map(
    path: &Path,
    label: &str,
    t_update: f64,
    grid: GridKind,
    cells: &[&RunRow],
) -> Result<String> {
    let ([l0, l1], [u0, u1]) = grid.ranges();
    let mut ls: Vec<f64> = cells.iter().map(|r| r.l_obs1).collect();
    let mut us: Vec<f64> = cells.iter().map(|r| r.u0).collect();
    ls.sort_by(f64::total_cmp);
    ls.dedup();
    us.sort_by(f64::total_cmp);
    us.dedup();
    let half = |v: &[f64], lo: f64, hi: f64| {
        if v.len() > 1 {
            (hi - lo) / (v.len() - 1) as f64 / 2.0
        } else {
            1.0
        }
    };
    let (hl, hu) = (half(&ls, l0, l1), half(&us, u0, u1));
    let passes = cells.iter().filter(|r| r.verdict.passed()).count();
    let title = format!(
        "{label}, T_update = {t_update} s: {passes}/{} pass ({:.0}%)",
        cells.len(),
        100.0 * passes as f64 / cells.len().max(1) as f64
    );
    write_svg(path, (640, 520), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d((u0 - hu)..(u1 + hu), (l0 - hl)..(l1 + hl))
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("U0 [m/s]")
            .y_desc("L_OBS1 [m]")
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series(cells.iter().map(|r| {
                let color = if r.verdict.passed() {
                    RGBColor(0, 132, 96)
                } else {
                    RGBColor(213, 94, 0)
                };
                Rectangle::new(
                    [
                        (r.u0 - hu * 0.95, r.l_obs1 - hl * 0.95),
                        (r.u0 + hu * 0.95, r.l_obs1 + hl * 0.95),
                    ],
                    color.filled(),
                )
            }))
            .map_err(|e| anyhow!("{e}"))?;
        Ok(())
    })
}

/// Success rate against T_update, one line per formulation (Fig. 3D).
pub fn success_vs_t_update(path: &Path, summary: &[SummaryEntry]) -> Result<String> {
    let mut labels: Vec<&str> = summary.iter().map(|e| e.label.as_str()).collect();
    labels.dedup();
    let series: Vec<Series> = labels
        .iter()
        .map(|label| Series {
            label: label.to_string(),
            points: summary
                .iter()
                .filter(|e| e.label == *label)
                .map(|e| (e.t_update, e.success_rate))
                .collect(),
        })
        .collect();
    let axes = Axes {
        title: "Success rate against the execution horizon (Fig. 3D)",
        x_label: "T_update [s]",
        y_label: "success [%]",
        log_x: false,
        log_y: false,
    };
    line_plot(path, &axes, &series)
}
