//! SVG plots of a sweep: success maps in the style of Fig. 3 / Fig. 4 (green pass, red fail
//! over U0 and L_OBS1; the pass share of the plant draws under `--perturb`) and the success
//! rate across T_update of Fig. 3D.

use super::report::SummaryEntry;
use super::RunRow;
use crate::plot::{line_plot, write_svg, Axes, Series};
use anyhow::{anyhow, Result};
use kmpc_vehicle::scenario::GridKind;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// One cell per scenario point: green pass, red fail, over U0 (x) and L_OBS1 (y); with several
/// plant draws per point, the shade between them is the pass share.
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
    let passes = cells.iter().filter(|r| r.outcome.passed).count();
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
        let shares = pass_shares(cells);
        chart
            .draw_series(shares.iter().map(|&(u, l, share, _)| {
                Rectangle::new(
                    [
                        (u - hu * 0.95, l - hl * 0.95),
                        (u + hu * 0.95, l + hl * 0.95),
                    ],
                    pass_colour(share).filled(),
                )
            }))
            .map_err(|e| anyhow!("{e}"))?;
        // With plant draws, each cell also says its pass share.
        if shares.iter().any(|p| p.3 > 1) {
            let font = ("sans-serif", 15)
                .into_font()
                .color(&WHITE)
                .pos(Pos::new(HPos::Center, VPos::Center));
            chart
                .draw_series(shares.iter().map(|&(u, l, share, _)| {
                    Text::new(format!("{:.0}%", 100.0 * share), (u, l), font.clone())
                }))
                .map_err(|e| anyhow!("{e}"))?;
        }
        Ok(())
    })
}

/// The pass share of every scenario point of `cells` as (U0, L_OBS1, share, runs): 0 or 1 for
/// one run per point, the share of the plant draws under `--perturb`.
fn pass_shares(cells: &[&RunRow]) -> Vec<(f64, f64, f64, usize)> {
    let mut points: Vec<(f64, f64, usize, usize)> = Vec::new();
    for r in cells {
        let pass = usize::from(r.outcome.passed);
        match points.iter_mut().find(|p| p.0 == r.u0 && p.1 == r.l_obs1) {
            Some(p) => {
                p.2 += pass;
                p.3 += 1;
            }
            None => points.push((r.u0, r.l_obs1, pass, 1)),
        }
    }
    points
        .into_iter()
        .map(|(u, l, passes, runs)| (u, l, passes as f64 / runs as f64, runs))
        .collect()
}

/// The colour of a pass share: orange-red (all failed) through to green (all passed).
fn pass_colour(share: f64) -> RGBColor {
    let (fail, pass) = ([213.0, 94.0, 0.0], [0.0, 132.0, 96.0]);
    let mix = |i: usize| (fail[i] + share * (pass[i] - fail[i])).round() as u8;
    RGBColor(mix(0), mix(1), mix(2))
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
