//! SVG plots of a run: the path through the gates, the controls and states against time with
//! their bounds and the watchdog's stretches, and the latency percentile distributions. Each
//! writes its file and returns the same SVG for `report.html`.

use crate::output::read_csv;
use crate::plot::{line_plot, write_svg, Axes, Series};
use anyhow::{anyhow, bail, Context, Result};
use kmpc_link::latency::read_percentile_distribution;
use kmpc_vehicle::params::ActuatorParams;
use kmpc_vehicle::scenario::DoubleLaneChange;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Deserialize;
use std::path::Path;

/// One row of the plant's `trajectory.csv` (header `t,x,y,r,V,psi,U,a_x,delta_f,watchdog`, on
/// the roll plant also `phi,p,ltr_front,ltr_rear`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryCsvRow {
    /// Plant time [s].
    pub t: f64,
    /// Position along the road [m].
    pub x: f64,
    /// Lateral position [m].
    pub y: f64,
    /// Yaw rate [rad/s].
    pub r: f64,
    /// Lateral speed [m/s].
    #[serde(rename = "V")]
    pub v: f64,
    /// Heading [rad].
    pub psi: f64,
    /// Longitudinal speed [m/s].
    #[serde(rename = "U")]
    pub u: f64,
    /// Longitudinal acceleration command [m/s^2].
    pub a_x: f64,
    /// Steering angle [rad].
    pub delta_f: f64,
    /// Watchdog mode: 0 normal, 1 following the rest of the last plan, 2 fallback law.
    pub watchdog: u8,
    /// Roll plant: roll angle [rad].
    #[serde(default)]
    pub phi: Option<f64>,
    /// Roll plant: roll rate [rad/s].
    #[serde(default)]
    pub p: Option<f64>,
    /// Roll plant: front axle load transfer ratio [-].
    #[serde(default)]
    pub ltr_front: Option<f64>,
    /// Roll plant: rear axle load transfer ratio [-].
    #[serde(default)]
    pub ltr_rear: Option<f64>,
}

/// Reads `trajectory.csv` through [`TrajectoryCsvRow`]; an error names the file and the row, or
/// says that the file has no rows (a plant that stopped before its first step).
pub fn read_trajectory(path: &Path) -> Result<Vec<TrajectoryCsvRow>> {
    let rows = read_csv(path)?;
    if rows.is_empty() {
        bail!("{}: no rows (the plant recorded no step)", path.display());
    }
    Ok(rows)
}

/// At most this many points per curve go into a plot (longer runs are thinned evenly).
const MAX_PLOT_POINTS: usize = 2000;

/// Every k-th row of `rows` so that at most [`MAX_PLOT_POINTS`] remain (the last row kept).
fn thinned(rows: &[TrajectoryCsvRow]) -> Vec<TrajectoryCsvRow> {
    let step = rows.len().div_ceil(MAX_PLOT_POINTS).max(1);
    let mut out: Vec<_> = rows.iter().step_by(step).copied().collect();
    if let (Some(last), Some(kept)) = (rows.last(), out.last()) {
        if last != kept {
            out.push(*last);
        }
    }
    out
}

/// The path y(x) of the run's `rows` with both gates and the lane boundaries.
pub fn trajectory_with_gates(
    path: &Path,
    title: &str,
    scenario: &DoubleLaneChange,
    rows: &[TrajectoryCsvRow],
) -> Result<String> {
    let gates = scenario.gates();
    let lane = scenario.config.lane_y;
    let xy: Vec<(f64, f64)> = thinned(rows).iter().map(|r| (r.x, r.y)).collect();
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
        let grey = RGBColor(90, 90, 90);
        for y in lane {
            chart
                .draw_series(LineSeries::new(
                    [(0.0, y), (x_max, y)],
                    grey.stroke_width(1),
                ))
                .map_err(|e| anyhow!("{e}"))?;
        }
        let blocked = RGBColor(213, 94, 0).mix(0.35);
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
        let blue = crate::plot::series_colour(0);
        chart
            .draw_series(LineSeries::new(xy.iter().copied(), blue.stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label("path of the centre of gravity")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        Ok(())
    })
}

/// The bounds the controls and states are drawn against.
#[derive(Debug, Clone, Copy)]
pub struct Bounds {
    /// Steering and acceleration limits, eqs. (24)-(25).
    pub actuator: ActuatorParams,
    /// Lowest predicted speed [m/s].
    pub u_min: f64,
    /// Heading bound [rad].
    pub psi_max: f64,
    /// Lane boundaries [m].
    pub lane_y: [f64; 2],
    /// Wheel-lift threshold |LTR| (drawn on the roll plant's LTR panel).
    pub wheel_lift_ltr: f64,
}

/// One panel of [`states_and_controls`]: a signal and its bounds against time.
struct Panel {
    label: &'static str,
    signal: Vec<(f64, f64)>,
    bounds: Vec<Vec<(f64, f64)>>,
}

/// `f` of every row against time.
fn curve(rows: &[TrajectoryCsvRow], f: impl Fn(&TrajectoryCsvRow) -> f64) -> Vec<(f64, f64)> {
    rows.iter().map(|r| (r.t, f(r))).collect()
}

/// The constant `v` over the rows' times (a bound).
fn constant(rows: &[TrajectoryCsvRow], v: f64) -> Vec<(f64, f64)> {
    curve(rows, |_| v)
}

/// The five panels delta_f, a_x, U, psi and y against time, with their bounds; on the roll
/// plant also the roll angle and both axles' LTR against the wheel-lift threshold.
fn panels(rows: &[TrajectoryCsvRow], b: &Bounds) -> Vec<Panel> {
    let mut panels = planar_panels(rows, b);
    if rows.first().is_some_and(|r| r.ltr_front.is_some()) {
        let value = |v: Option<f64>| v.unwrap_or(f64::NAN);
        panels.push(Panel {
            label: "roll phi [rad]",
            signal: curve(rows, |r| value(r.phi)),
            bounds: vec![],
        });
        for (label, pick) in [
            (
                "LTR front [-]",
                (|r: &TrajectoryCsvRow| r.ltr_front) as fn(&TrajectoryCsvRow) -> Option<f64>,
            ),
            ("LTR rear [-]", |r: &TrajectoryCsvRow| r.ltr_rear),
        ] {
            panels.push(Panel {
                label,
                signal: curve(rows, |r| value(pick(r))),
                bounds: vec![
                    constant(rows, -b.wheel_lift_ltr),
                    constant(rows, b.wheel_lift_ltr),
                ],
            });
        }
    }
    panels
}

/// The panels every plant has: delta_f, a_x, U, psi and y.
fn planar_panels(rows: &[TrajectoryCsvRow], b: &Bounds) -> Vec<Panel> {
    let a = b.actuator;
    vec![
        Panel {
            label: "delta_f [rad]",
            signal: curve(rows, |r| r.delta_f),
            bounds: vec![constant(rows, -a.delta_max), constant(rows, a.delta_max)],
        },
        Panel {
            label: "a_x [m/s^2]",
            signal: curve(rows, |r| r.a_x),
            bounds: vec![
                curve(rows, |r| a.ax_min(r.u)),
                curve(rows, |r| a.ax_max(r.u)),
            ],
        },
        Panel {
            label: "U [m/s]",
            signal: curve(rows, |r| r.u),
            bounds: vec![constant(rows, b.u_min)],
        },
        Panel {
            label: "psi [rad]",
            signal: curve(rows, |r| r.psi),
            bounds: vec![constant(rows, -b.psi_max), constant(rows, b.psi_max)],
        },
        Panel {
            label: "y [m]",
            signal: curve(rows, |r| r.y),
            bounds: vec![constant(rows, b.lane_y[0]), constant(rows, b.lane_y[1])],
        },
    ]
}

/// The stretches `[t0, t1]` in which the watchdog was not in normal mode, with the mode.
pub fn watchdog_stretches(rows: &[TrajectoryCsvRow]) -> Vec<(f64, f64, u8)> {
    let mut out: Vec<(f64, f64, u8)> = Vec::new();
    for w in rows.windows(2) {
        let (r, next) = (w[0], w[1]);
        if r.watchdog == 0 {
            continue;
        }
        match out.last_mut() {
            Some(last) if last.2 == r.watchdog && last.1 == r.t => last.1 = next.t,
            _ => out.push((r.t, next.t, r.watchdog)),
        }
    }
    out
}

/// The controls and states against time (delta_f, a_x, U, psi, y), one panel each, with their
/// bounds (dashed) and the watchdog's stretches shaded (orange: following the last plan, red:
/// fallback law).
pub fn states_and_controls(
    path: &Path,
    title: &str,
    rows: &[TrajectoryCsvRow],
    bounds: &Bounds,
) -> Result<String> {
    let stretches = watchdog_stretches(rows);
    let rows = thinned(rows);
    let panels = panels(&rows, bounds);
    let t_end = rows.last().map_or(1.0, |r| r.t).max(1e-3);
    write_svg(path, (1000, 60 + 220 * panels.len() as u32), |root| {
        let root = root
            .titled(title, ("sans-serif", 20))
            .map_err(|e| anyhow!("{e}"))?;
        let areas = root.split_evenly((panels.len(), 1));
        for (area, panel) in areas.iter().zip(&panels) {
            draw_panel(area, panel, t_end, &stretches)?;
        }
        Ok(())
    })
}

/// One panel of [`states_and_controls`] on `area`.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    t_end: f64,
    stretches: &[(f64, f64, u8)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let values = panel.signal.iter().chain(panel.bounds.iter().flatten());
    let (lo, hi) = values
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else if lo.is_finite() {
        (lo - 1.0, lo + 1.0)
    } else {
        (-1.0, 1.0) // no finite value at all
    };
    let pad = 0.08 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(panel.label)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for &(t0, t1, mode) in stretches {
        let shade = if mode == 1 {
            RGBColor(230, 159, 0).mix(0.3)
        } else {
            RGBColor(213, 40, 0).mix(0.3)
        };
        chart
            .draw_series([Rectangle::new(
                [(t0, lo - pad), (t1, hi + pad)],
                shade.filled(),
            )])
            .map_err(|e| anyhow!("{e}"))?;
    }
    let bound_colour = crate::plot::series_colour(1);
    for bound in &panel.bounds {
        chart
            .draw_series(DashedLineSeries::new(
                bound.iter().copied(),
                6,
                4,
                bound_colour.stroke_width(1),
            ))
            .map_err(|e| anyhow!("{e}"))?;
    }
    let blue = crate::plot::series_colour(0);
    chart
        .draw_series(LineSeries::new(
            panel.signal.iter().copied(),
            blue.stroke_width(2),
        ))
        .map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Percentile plots of the `.hgrm` files `(label, path)`: latency against the number of nines
/// (1 = p90, 2 = p99, 3 = p99.9), log latency axis. Empty histograms are left out; `None` (and
/// no file) when all are empty.
pub fn latency_percentiles(
    path: &Path,
    title: &str,
    files: &[(&str, &Path)],
) -> Result<Option<String>> {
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
        return Ok(None);
    }
    let axes = Axes {
        title,
        x_label: "percentile (nines: 1 = p90, 2 = p99, 3 = p99.9)",
        y_label: "latency [us]",
        log_x: false,
        log_y: true,
    };
    line_plot(path, &axes, &series).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: f64, watchdog: u8) -> TrajectoryCsvRow {
        TrajectoryCsvRow {
            t,
            x: t,
            y: 0.0,
            r: 0.0,
            v: 0.0,
            psi: 0.0,
            u: 20.0,
            a_x: 0.0,
            delta_f: 0.0,
            watchdog,
            phi: None,
            p: None,
            ltr_front: None,
            ltr_rear: None,
        }
    }

    #[test]
    fn watchdog_stretches_join_rows_of_one_mode() {
        let modes = [0, 1, 1, 2, 2, 0, 1, 0];
        let rows: Vec<_> = modes
            .iter()
            .enumerate()
            .map(|(i, &m)| row(i as f64, m))
            .collect();
        assert_eq!(
            watchdog_stretches(&rows),
            vec![(1.0, 3.0, 1), (3.0, 5.0, 2), (6.0, 7.0, 1)]
        );
    }

    #[test]
    fn long_runs_are_thinned_and_keep_their_last_row() {
        let rows: Vec<_> = (0..5001).map(|i| row(i as f64, 0)).collect();
        let kept = thinned(&rows);
        assert!(kept.len() <= MAX_PLOT_POINTS + 1, "{}", kept.len());
        assert_eq!(kept.last().unwrap().t, 5000.0);
    }
}
