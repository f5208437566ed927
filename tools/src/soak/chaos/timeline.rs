//! The chaos soak's timeline (`chaos-timeline.svg`): one lane per kind of event over the soak's
//! minutes, so a reader sees each fault and what followed it: the faults (coloured by kind),
//! the watchdog (the rest of the last plan, the fallback), deadline misses, rejected plans and
//! states, and the maneuvers (failed ones tall), with the controller instance in force.

use super::attribution::ChaosRecords;
use super::schedule::FaultKind;
use crate::plot::{series_colour, write_svg};
use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::path::Path;

/// The lanes, bottom to top.
const LANES: [&str; 7] = [
    "maneuvers",
    "rejected states",
    "rejected plans",
    "deadline misses",
    "watchdog",
    "controller instance",
    "faults",
];

/// A bar on lane `lane` from `x0` to `x1` [min], `height` of the lane (1 full).
struct Bar {
    lane: usize,
    x: [f64; 2],
    height: f64,
    colour: RGBColor,
}

/// Narrowest bar drawn [px], and the plot area's width it is measured on [px].
const MIN_BAR_PX: f64 = 2.0;
const PLOT_PX: f64 = 1300.0;

/// Colour of the stretches on the rest of the last plan.
const STALE: RGBColor = RGBColor(230, 140, 0);

/// Colour of a fault kind (the series colours, in [`FaultKind::ALL`]'s order).
pub fn kind_colour(kind: FaultKind) -> RGBColor {
    let i = FaultKind::ALL.iter().position(|k| *k == kind).unwrap_or(0);
    series_colour(i)
}

const GREY: RGBColor = RGBColor(150, 150, 150);
const RED: RGBColor = RGBColor(200, 0, 0);

/// Every bar of the timeline; `start_ns` is time 0, `end_ns` the end.
fn bars(r: &ChaosRecords, start_ns: u64, end_ns: u64) -> Vec<Bar> {
    let min = |ns: u64| ns.saturating_sub(start_ns) as f64 / 60e9;
    let mut out = Vec::new();
    for f in &r.faults {
        let end = f.end_ns.max(f.start_ns + 100_000_000);
        let colour = f.fault_kind().map_or(GREY, kind_colour);
        out.push(Bar {
            lane: 6,
            x: [min(f.start_ns), min(end)],
            height: 1.0,
            colour,
        });
    }
    // A new instance at each restart after a kill and after each death nobody asked for.
    let kills = r.faults.iter().filter(|f| f.kind == FaultKind::Kill.name());
    let mut restarts: Vec<u64> = kills.map(|f| f.end_ns).collect();
    restarts.extend(&r.unexpected_deaths);
    restarts.sort_unstable();
    restarts.push(end_ns);
    let mut from = start_ns;
    for (instance, t) in restarts.into_iter().enumerate() {
        // Alternating greys: the colours belong to the fault kinds.
        let colour = [RGBColor(90, 90, 90), RGBColor(175, 175, 175)][instance % 2];
        out.push(Bar {
            lane: 5,
            x: [min(from), min(t)],
            height: 0.5,
            colour,
        });
        from = t;
    }
    for pair in r.modes.windows(2).filter(|w| w[0].mode != 0) {
        let colour = if pair[0].mode == 2 { RED } else { STALE };
        out.push(Bar {
            lane: 4,
            x: [min(pair[0].at_ns), min(pair[1].at_ns)],
            height: 1.0,
            colour,
        });
    }
    out.extend(ticks(r, &min));
    out
}

/// The events drawn as ticks (at least a tenth of a second wide, so single ones show): misses,
/// rejections (injected ones grey and low), maneuvers (failed ones red and tall).
fn ticks(r: &ChaosRecords, min: &dyn Fn(u64) -> f64) -> Vec<Bar> {
    let tick = |lane: usize, ns: u64, (height, colour): (f64, RGBColor)| Bar {
        lane,
        x: [min(ns), min(ns) + 0.1 / 60.0],
        height,
        colour,
    };
    let mut out: Vec<Bar> = r
        .cycles
        .iter()
        .filter(|c| c.missed)
        .map(|c| tick(3, c.published_ns, (1.0, RED)))
        .collect();
    for (lane, rejections) in [(2, &r.plant_rejections), (1, &r.controller_rejections)] {
        out.extend(rejections.iter().map(|x| {
            let look = if x.foreign { (0.5, GREY) } else { (1.0, RED) };
            tick(lane, x.at_ns, look)
        }));
    }
    out.extend(
        r.maneuvers
            .iter()
            .filter(|m| m.verdict != "interrupted")
            .map(|m| {
                let look = if m.passed { (0.3, GREY) } else { (1.0, RED) };
                tick(0, m.end_ns, look)
            }),
    );
    out
}

/// Writes the timeline to `path`; returns the SVG.
pub fn timeline(
    path: &Path,
    r: &ChaosRecords,
    [start_ns, end_ns]: [u64; 2],
    title: &str,
) -> Result<String> {
    // Room on the right for the legend, past the end.
    let x_max = 1.15 * (end_ns.saturating_sub(start_ns) as f64 / 60e9).max(0.1);
    let bars = bars(r, start_ns, end_ns);
    write_svg(path, (1500, 560), |root| {
        let err = |e: &dyn std::fmt::Display| anyhow!("{}: {e}", path.display());
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(160)
            .build_cartesian_2d(0f64..x_max, 0f64..LANES.len() as f64)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(2 * LANES.len() + 1)
            .y_label_formatter(&|y| {
                let lane = y.floor() as usize;
                let centred = (y - y.floor() - 0.5).abs() < 1e-6;
                match (centred, LANES.get(lane)) {
                    (true, Some(name)) => (*name).to_string(),
                    _ => String::new(),
                }
            })
            .x_desc("time since the start [min]")
            .draw()
            .map_err(|e| err(&e))?;
        chart
            .draw_series(bars.iter().map(|b| {
                let y0 = b.lane as f64 + 0.5 - 0.4 * b.height;
                let y1 = b.lane as f64 + 0.5 + 0.4 * b.height;
                // At least two pixels wide: an hour spans 1300 of them, and a renderer drops a
                // bar narrower than one.
                let x1 = b.x[1].max(b.x[0] + MIN_BAR_PX * x_max / PLOT_PX);
                Rectangle::new([(b.x[0], y0), (x1, y1)], b.colour.filled())
            }))
            .map_err(|e| err(&e))?;
        let legend = FaultKind::ALL
            .map(|k| (k.name(), kind_colour(k)))
            .into_iter()
            .chain([
                ("rest of the last plan", STALE),
                ("fallback, miss, failure", RED),
                ("injected sample, passed maneuver", GREY),
            ]);
        for (name, colour) in legend {
            chart
                .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
                .map_err(|e| err(&e))?
                .label(name)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], colour.filled())
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(&e))?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::soak::chaos::faults::FaultRecord;

    #[test]
    fn a_short_fault_in_an_hour_is_still_drawn_at_least_two_pixels_wide() {
        let t0 = 1_000_000_000_000u64;
        let records = ChaosRecords {
            faults: vec![FaultRecord {
                kind: FaultKind::Stop.name().to_string(),
                start_ns: t0 + 1_800_000_000_000,
                end_ns: t0 + 1_800_200_000_000,
                ..FaultRecord::default()
            }],
            ..ChaosRecords::default()
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.svg");
        let svg = timeline(&path, &records, [t0, t0 + 3_600_000_000_000], "t").unwrap();
        let c = kind_colour(FaultKind::Stop);
        let fill = format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        // The fault's bar (not the legend's 14 px swatch) is a <rect> with its colour.
        let widths: Vec<f64> = svg
            .split("<rect")
            .filter(|r| r.to_uppercase().contains(&fill))
            .filter_map(|r| r.split("width=\"").nth(1)?.split('"').next()?.parse().ok())
            .collect();
        assert!(!widths.is_empty(), "no bar of the fault's colour in\n{svg}");
        assert!(widths.iter().all(|w| *w >= 2.0), "{widths:?}");
    }
}
