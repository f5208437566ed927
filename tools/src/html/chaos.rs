//! The chaos part of a soak's report: the faults by kind, the timeline, the per-fault table
//! (what each fault caused and whether its own checks held), what no fault explains, each
//! controller instance's memory and the shared-memory check.

use super::{fixed, Figure, Page};
use crate::soak::chaos::ChaosSummary;

/// Appends the chaos section of `c` (with its timeline `figure`) to `page`.
pub fn chaos_section(page: &mut Page, c: &ChaosSummary, figure: Option<&Figure>) {
    page.heading(2, "Faults");
    let kinds: Vec<String> = c
        .faults_by_kind
        .iter()
        .map(|(k, n)| format!("{n} {}", k.name()))
        .collect();
    let u = &c.unexplained;
    page.key_values(
        "Chaos",
        &[
            (
                "faults",
                format!("{} ({})", c.faults.len(), kinds.join(", ")),
            ),
            (
                "schedule",
                match (&c.settings.schedule_file, c.settings.every_s) {
                    (Some(f), _) => format!("file {}", f.display()),
                    (None, Some(every)) => {
                        format!("one per {every} s, seed {}", c.settings.seed)
                    }
                    _ => "-".to_string(),
                },
            ),
            ("restarts", c.restarts.to_string()),
            ("worst rejoin [ms]", fixed(c.worst_rejoin_ms, 0)),
            (
                "injected samples rejected",
                format!("{} of {}", c.injected[1], c.injected[0]),
            ),
            (
                "unexplained",
                format!(
                    "{} misses, {} lost states, {} watchdog trips, {} rejected plans, {} rejected \
                     states, {} failed maneuvers, {} injected samples acted on, {} controller \
                     deaths",
                    u.deadline_misses,
                    u.lost_states,
                    u.watchdog_trips,
                    u.plans_rejected,
                    u.states_rejected,
                    u.failed_maneuvers,
                    u.injected_answered,
                    u.controller_deaths
                ),
            ),
            (
                "shared memory",
                format!(
                    "{} entries before, {} after, {} left behind",
                    c.shared_memory.before,
                    c.shared_memory.after,
                    c.shared_memory.left_behind.len()
                ),
            ),
        ],
    );
    if let Some(figure) = figure {
        page.figure(figure);
    }
    fault_table(page, c);
    if !u.examples.is_empty() {
        page.heading(3, "What no fault explains (the first ten)");
        for e in &u.examples {
            page.paragraph(e);
        }
    }
    instances_table(page, c);
}

/// Each controller instance's memory over its life.
fn instances_table(page: &mut Page, c: &ChaosSummary) {
    let rows: Vec<Vec<String>> = c
        .controller_instances
        .iter()
        .map(|i| {
            vec![
                i.instance.to_string(),
                format!("{:.0} - {:.0}", i.sampled_s[0], i.sampled_s[1]),
                i.growth.map_or("-".to_string(), |g| {
                    fixed(g.baseline_kib.map(|b| b as f64), 0)
                }),
                i.growth
                    .map_or("not judged (shorter than the warm-up)".to_string(), |g| {
                        g.growth_kib.to_string()
                    }),
            ]
        })
        .collect();
    page.table(
        "Controller instances: resident memory over each one's life",
        &["instance", "sampled [s]", "baseline [KiB]", "growth [KiB]"],
        &rows,
    );
}

/// The per-fault table (as `chaos-faults.csv`).
fn fault_table(page: &mut Page, c: &ChaosSummary) {
    let rows: Vec<Vec<String>> = c
        .faults
        .iter()
        .map(|f| {
            vec![
                f.index.to_string(),
                f.kind.clone(),
                format!("{:.1}", f.at_s),
                format!("{:.3}", f.duration_s),
                fixed(f.recovered_ms, 0),
                f.deadline_misses.to_string(),
                f.lost_states.to_string(),
                f.watchdog_trips.to_string(),
                format!("{:.2} / {:.2}", f.stale_plan_s, f.fallback_s),
                format!("{} / {}", f.plans_rejected, f.states_rejected),
                format!("{} / {}", f.injected_rejected, f.injected),
                f.failed_maneuvers.to_string(),
                if f.ok {
                    "ok".to_string()
                } else {
                    format!("FAIL: {}", f.problems)
                },
            ]
        })
        .collect();
    page.table(
        "Each fault and what it caused (chaos-faults.csv)",
        &[
            "#",
            "fault",
            "at [s]",
            "lasted [s]",
            "recovered [ms]",
            "misses",
            "lost",
            "watchdog trips",
            "stale plan / fallback [s]",
            "rejected plans / states",
            "injected rejected / sent",
            "failed maneuvers",
            "checks",
        ],
        &rows,
    );
}
