//! The soak's per-minute table: the streamed records bucketed by wall-clock minute since the
//! start, with HDR latency percentiles per minute (for drift), deadline misses, lost states,
//! maneuvers and successes, the plant's step overruns, and the last resident-memory sample of
//! each minute.

use super::records::{lost_states, Cycle, ManeuverRow, PlanTaken, ProcSample};
use kmpc_link::latency::LatencyHistogram;
use serde::{Deserialize, Serialize};

/// One minute of the soak.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MinuteRow {
    /// Minute index (0 for the first).
    pub minute: usize,
    /// Seconds of the minute the soak covered (60 except for the last).
    pub seconds: f64,
    /// Maneuvers that ended in it.
    pub maneuvers: u64,
    /// Of which passed.
    pub successes: u64,
    /// Controller cycles.
    pub cycles: u64,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// States the controller never received.
    pub lost: u64,
    /// The plant's real-time steps that woke more than a step late, in the maneuvers that ended
    /// in the minute (they follow the host's steal time).
    pub plant_step_overruns: u64,
    /// Rejected samples in the minute: `None` (an empty cell) while the processes count
    /// rejections only as totals (`validation` in `soak.json`), not per record.
    pub rejected: Option<u64>,
    /// IPC one way (state) p50 / p99 / max [ms].
    pub ipc_ms: [f64; 3],
    /// End to end (state published -> plan at the plant) p50 / p99 / max [ms].
    pub end_to_end_ms: [f64; 3],
    /// Solve p50 / p99 / max [ms].
    pub solve_ms: [f64; 3],
    /// Response (state published -> plan published) p50 / p99 / max [ms].
    pub response_ms: [f64; 3],
    /// Last resident memory of the plant and the controller in the minute [KiB] (0: none).
    pub rss_kib: [u64; 2],
    /// Share of the minute the host took from the plant's and the controller's core (steal
    /// time) [%]; `None` when not pinned or not reported.
    pub steal_pct: Option<[f64; 2]>,
}

/// Histograms and counters of one minute while it is filled.
struct Bucket {
    maneuvers: u64,
    successes: u64,
    cycles: u64,
    misses: u64,
    lost: u64,
    step_overruns: u64,
    ipc: LatencyHistogram,
    end_to_end: LatencyHistogram,
    solve: LatencyHistogram,
    response: LatencyHistogram,
    rss_kib: [u64; 2],
    /// First and last (seconds, steal seconds of both cores) sampled in the minute.
    steal: Option<[(f64, [f64; 2]); 2]>,
}

impl Bucket {
    fn new() -> Self {
        Self {
            maneuvers: 0,
            successes: 0,
            cycles: 0,
            misses: 0,
            lost: 0,
            step_overruns: 0,
            ipc: LatencyHistogram::new("ipc"),
            end_to_end: LatencyHistogram::new("end_to_end"),
            solve: LatencyHistogram::new("solve"),
            response: LatencyHistogram::new("response"),
            rss_kib: [0; 2],
            steal: None,
        }
    }

    /// Steal time between the first and the last sample of the minute, per core [%].
    fn steal_pct(&self) -> Option<[f64; 2]> {
        let [(t0, s0), (t1, s1)] = self.steal?;
        (t1 > t0).then(|| [0, 1].map(|i| 100.0 * (s1[i] - s0[i]) / (t1 - t0)))
    }
}

/// p50, p99 and max of `h` [ms] (zeros when empty).
fn percentiles_ms(h: &LatencyHistogram) -> [f64; 3] {
    let s = h.summary();
    [s.p50_us / 1e3, s.p99_us / 1e3, s.max_us / 1e3]
}

/// Buckets everything by minute since `start_ns` over `elapsed_s` seconds.
pub fn per_minute(
    start_ns: u64,
    elapsed_s: f64,
    cycles: &[Cycle],
    plans: &[PlanTaken],
    maneuvers: &[ManeuverRow],
    rss: &[ProcSample],
) -> Vec<MinuteRow> {
    let n = ((elapsed_s / 60.0).ceil() as usize).max(1);
    let mut buckets: Vec<Bucket> = (0..n).map(|_| Bucket::new()).collect();
    let minute_of = |ns: u64| ((ns.saturating_sub(start_ns) / 60_000_000_000) as usize).min(n - 1);
    for (c, lost) in cycles.iter().zip(lost_states(cycles)) {
        let b = &mut buckets[minute_of(c.published_ns)];
        b.cycles += 1;
        b.misses += u64::from(c.missed);
        b.lost += lost;
        b.ipc.record_ns(c.ipc_ns);
        b.solve.record_ns(c.solve_ns);
        b.response.record_ns(c.response_ns);
    }
    for p in plans {
        buckets[minute_of(p.received_ns)]
            .end_to_end
            .record_ns(p.end_to_end_ns);
    }
    for m in maneuvers.iter().filter(|m| m.verdict != "interrupted") {
        let b = &mut buckets[minute_of(m.end_ns)];
        b.maneuvers += 1;
        b.successes += u64::from(m.passed);
    }
    // Overruns also count in an interrupted maneuver.
    for m in maneuvers {
        buckets[minute_of(m.end_ns)].step_overruns += m.step_overruns;
    }
    for s in rss {
        let b = &mut buckets[((s.t_s / 60.0) as usize).min(n - 1)];
        b.rss_kib = s.rss_kib;
        if let Some(steal) = s.steal_s {
            let first = b.steal.map_or((s.t_s, steal), |[first, _]| first);
            b.steal = Some([first, (s.t_s, steal)]);
        }
    }
    buckets
        .iter()
        .enumerate()
        .map(|(i, b)| MinuteRow {
            minute: i,
            seconds: (elapsed_s - 60.0 * i as f64).clamp(0.0, 60.0),
            maneuvers: b.maneuvers,
            successes: b.successes,
            cycles: b.cycles,
            deadline_misses: b.misses,
            lost: b.lost,
            plant_step_overruns: b.step_overruns,
            rejected: None,
            ipc_ms: percentiles_ms(&b.ipc),
            end_to_end_ms: percentiles_ms(&b.end_to_end),
            solve_ms: percentiles_ms(&b.solve),
            response_ms: percentiles_ms(&b.response),
            rss_kib: b.rss_kib,
            steal_pct: b.steal_pct(),
        })
        .collect()
}

impl MinuteRow {
    /// True when the minute covers at least 59 s and has cycles (the drift compares those).
    pub fn is_full(&self) -> bool {
        self.seconds >= 59.0 && self.cycles > 0
    }

    /// The larger steal share of the two pinned cores [%], if reported.
    pub fn worst_steal_pct(&self) -> Option<f64> {
        self.steal_pct
            .map(|[plant, controller]| plant.max(controller))
    }
}

/// The minute with the most steal time on either pinned core, and that share [%].
pub fn worst_steal(minutes: &[MinuteRow]) -> Option<(usize, f64)> {
    minutes
        .iter()
        .filter_map(|m| Some((m.minute, m.worst_steal_pct()?)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// Header of `soak.csv`.
pub const CSV_HEADER: &str =
    "minute,seconds,maneuvers,successes,cycles,deadline_misses,lost,rejected,\
ipc_p50_ms,ipc_p99_ms,ipc_max_ms,e2e_p50_ms,e2e_p99_ms,e2e_max_ms,solve_p50_ms,solve_p99_ms,\
solve_max_ms,response_p50_ms,response_p99_ms,response_max_ms,rss_plant_kib,rss_controller_kib,\
steal_plant_core_pct,steal_controller_core_pct,plant_step_overruns";

impl MinuteRow {
    /// The row as a line of `soak.csv`.
    pub fn csv_line(&self) -> String {
        let ms = |v: &[f64; 3]| format!("{:.4},{:.4},{:.4}", v[0], v[1], v[2]);
        format!(
            "{},{:.1},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.minute,
            self.seconds,
            self.maneuvers,
            self.successes,
            self.cycles,
            self.deadline_misses,
            self.lost,
            self.rejected.map_or(String::new(), |r| r.to_string()),
            ms(&self.ipc_ms),
            ms(&self.end_to_end_ms),
            ms(&self.solve_ms),
            ms(&self.response_ms),
            self.rss_kib[0],
            self.rss_kib[1],
            self.steal_pct
                .map_or(",".to_string(), |s| format!("{:.2},{:.2}", s[0], s[1])),
            self.plant_step_overruns
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t_s: f64, steal_s: Option<[f64; 2]>) -> ProcSample {
        ProcSample {
            t_s,
            rss_kib: [1, 2],
            hwm_kib: [1, 2],
            steal_s,
            instance: 0,
        }
    }

    #[test]
    fn steal_time_is_the_share_of_each_minute_between_its_first_and_last_sample() {
        let rss = [
            sample(1.0, Some([10.0, 20.0])),
            sample(31.0, Some([10.3, 20.0])),
            sample(61.0, Some([10.3, 20.0])),
            sample(91.0, Some([10.3, 23.0])),
            sample(125.0, None),
        ];
        let minutes = per_minute(0, 130.0, &[], &[], &[], &rss);
        let steal: Vec<Option<[f64; 2]>> = minutes.iter().map(|m| m.steal_pct).collect();
        let [a, b] = [steal[0].unwrap(), steal[1].unwrap()];
        assert!((a[0] - 1.0).abs() < 1e-9 && a[1] == 0.0, "{a:?}");
        assert!(b[0] == 0.0 && (b[1] - 10.0).abs() < 1e-9, "{b:?}");
        // Unpinned (no steal reported), and a minute with one sample only: no figure.
        assert_eq!(steal[2], None);
        let (minute, pct) = worst_steal(&minutes).unwrap();
        assert!(minute == 1 && (pct - 10.0).abs() < 1e-9, "{minute} {pct}");
        // This machine reports steal time for its CPUs; a CPU it does not have gives none.
        let now = super::super::records::read_steal([0, 0]).expect("/proc/stat has cpu0");
        assert!(now[0] >= 0.0 && now[0] == now[1]);
        assert_eq!(super::super::records::read_steal([0, 4096]), None);
        assert!(minutes[1].csv_line().ends_with(",0.00,10.00,0"));
        assert!(minutes[2].csv_line().ends_with(",2,,,0"));
    }

    #[test]
    fn step_overruns_count_in_the_minute_their_maneuver_ended_interrupted_or_not() {
        let maneuver = |index: u64, end_s: f64, step_overruns: u64, verdict: &str| ManeuverRow {
            maneuver: index,
            l_obs1: 30.0,
            u0: 20.0,
            passed: true,
            t_end: 0.0,
            start_ns: 0,
            end_ns: 5_000_000_000 + (end_s * 1e9) as u64,
            step_overruns,
            verdict: verdict.to_string(),
        };
        let maneuvers = [
            maneuver(0, 10.0, 3, "pass"),
            maneuver(1, 59.5, 4, "pass"),
            maneuver(2, 61.0, 7, "pass"),
            maneuver(3, 125.0, 2, "interrupted"),
        ];
        let minutes = per_minute(5_000_000_000, 130.0, &[], &[], &maneuvers, &[]);
        let overruns: Vec<u64> = minutes.iter().map(|m| m.plant_step_overruns).collect();
        assert_eq!(overruns, [7, 7, 2]);
        let ended: Vec<u64> = minutes.iter().map(|m| m.maneuvers).collect();
        assert_eq!(
            ended,
            [2, 1, 0],
            "an interrupted maneuver is not counted as flown"
        );
        assert!(minutes[0].csv_line().ends_with(",7"));
    }
}
