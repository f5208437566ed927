//! The soak's verdict: PASS unless a sample was lost, a deadline was missed, a process's
//! resident memory grew by more than the allowance after the warm-up, or the per-minute response
//! p99 drifted by more than the allowed factor from the first full minute to the last. Minutes in
//! which the host stole more than a limit of a pinned core are left out of the drift: they
//! measure the host, not the pair (in the one-hour soak of 2026-12-15 the host took up to 51 % of
//! both cores for minutes at a time, and the response p99 rose with it to 27 ms).

use super::minutes::MinuteRow;
use super::records::ProcSample;
use serde::{Deserialize, Serialize};

/// The limits the verdict applies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Criteria {
    /// Warm-up [s]: memory growth is measured from the first sample after it.
    pub warmup_s: f64,
    /// Largest allowed resident-memory growth after the warm-up [KiB].
    pub max_rss_growth_kib: u64,
    /// Largest allowed ratio between the response p99 of the first and the last full minute.
    pub max_p99_drift: f64,
    /// A full minute in which the host stole more than this share of either pinned core [%] is
    /// left out of the drift; a minute without a steal figure counts as quiet.
    pub max_host_steal_pct: f64,
}

/// Resident memory of one process over the soak.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RssGrowth {
    /// First sample after the warm-up [KiB] (`None`: the soak ended within the warm-up).
    pub baseline_kib: Option<u64>,
    /// Largest sample after the warm-up [KiB].
    pub max_after_warmup_kib: u64,
    /// Growth: largest minus baseline [KiB].
    pub growth_kib: u64,
    /// Peak resident memory (VmHWM) at the last sample [KiB].
    pub hwm_kib: u64,
}

/// The response p99 of the first and the last full minute the host left alone, and their ratio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drift {
    /// First and last full minute (equal when there is only one).
    pub minutes: [usize; 2],
    /// Their response p99 [ms].
    pub p99_ms: [f64; 2],
    /// Larger over smaller (1 with fewer than two full minutes).
    pub ratio: f64,
    /// Full minutes left out for host steal above the limit.
    pub left_out: Vec<usize>,
}

/// PASS or FAIL with the reasons.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// True for PASS.
    pub pass: bool,
    /// Why it failed (empty on PASS).
    pub reasons: Vec<String>,
    /// Plant and controller memory.
    pub rss: [RssGrowth; 2],
    /// Response p99 drift; `None` without a full minute.
    pub drift: Option<Drift>,
}

/// Resident memory of one controller instance over its life (a chaos soak restarts it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstanceMemory {
    /// 0 for the first start, N for the N-th restart.
    pub instance: u32,
    /// Its first and last memory sample, from the start of the soak [s].
    pub sampled_s: [f64; 2],
    /// Growth after its own warm-up (`None`: it lived shorter than the warm-up).
    pub growth: Option<RssGrowth>,
}

/// Memory growth of process `who` (0 plant, 1 controller) after `warmup_s`.
pub fn rss_growth(samples: &[ProcSample], who: usize, warmup_s: f64) -> RssGrowth {
    growth_after(samples.iter(), who, warmup_s)
}

/// Memory growth of process `who` over `samples` from `from_s` on.
fn growth_after<'a>(
    samples: impl Iterator<Item = &'a ProcSample> + Clone,
    who: usize,
    from_s: f64,
) -> RssGrowth {
    let last_hwm = samples.clone().last().map_or(0, |s| s.hwm_kib[who]);
    let after: Vec<u64> = samples
        .filter(|s| s.t_s >= from_s)
        .map(|s| s.rss_kib[who])
        .collect();
    let baseline = after.first().copied();
    let max = after.iter().copied().max().unwrap_or(0);
    RssGrowth {
        baseline_kib: baseline,
        max_after_warmup_kib: max,
        growth_kib: baseline.map_or(0, |b| max.saturating_sub(b)),
        hwm_kib: last_hwm,
    }
}

/// Each controller instance's memory after its own warm-up: the first instance's from the soak's
/// `warmup_s`, a restarted one's from its first sample plus `warmup_s`.
pub fn instance_memory(samples: &[ProcSample], warmup_s: f64) -> Vec<InstanceMemory> {
    let mut instances: Vec<u32> = samples.iter().map(|s| s.instance).collect();
    instances.dedup();
    instances.sort_unstable();
    instances.dedup();
    instances
        .into_iter()
        .map(|instance| {
            let mine = samples.iter().filter(move |s| s.instance == instance);
            let first = mine.clone().next().map_or(0.0, |s| s.t_s);
            let last = mine.clone().next_back().map_or(0.0, |s| s.t_s);
            let from = if instance == 0 {
                warmup_s
            } else {
                first + warmup_s
            };
            let growth = growth_after(mine, 1, from);
            InstanceMemory {
                instance,
                sampled_s: [first, last],
                growth: growth.baseline_kib.map(|_| growth),
            }
        })
        .collect()
}

/// The response p99 drift over the full minutes (at least 59 s covered, with cycles) in which
/// the host stole at most `max_steal_pct` of either pinned core; `None` without such a minute.
pub fn drift(minutes: &[MinuteRow], max_steal_pct: f64) -> Option<Drift> {
    let (quiet, left_out): (Vec<&MinuteRow>, Vec<&MinuteRow>) = minutes
        .iter()
        .filter(|m| m.is_full())
        .partition(|m| m.worst_steal_pct().is_none_or(|s| s <= max_steal_pct));
    let (first, last) = (quiet.first()?, quiet.last()?);
    let p = [first.response_ms[1], last.response_ms[1]];
    let ratio = if p[0] > 0.0 && p[1] > 0.0 {
        p[0].max(p[1]) / p[0].min(p[1])
    } else {
        1.0
    };
    Some(Drift {
        minutes: [first.minute, last.minute],
        p99_ms: p,
        ratio,
        left_out: left_out.iter().map(|m| m.minute).collect(),
    })
}

/// Judges the soak: `lost` samples and `misses` over all minutes, memory and drift.
pub fn judge(
    criteria: &Criteria,
    minutes: &[MinuteRow],
    rss: &[ProcSample],
    lost: u64,
    misses: u64,
) -> Verdict {
    let mut reasons = Vec::new();
    if lost > 0 {
        reasons.push(format!("{lost} lost samples"));
    }
    if misses > 0 {
        reasons.push(format!("{misses} deadline misses"));
    }
    let instances = instance_memory(rss, criteria.warmup_s);
    // The controller's figure is its worst instance's (one instance without restarts).
    let worst = instances
        .iter()
        .filter_map(|i| Some((i.instance, i.growth?)))
        .max_by_key(|(_, g)| g.growth_kib);
    // Without a judged instance: no baseline (a reason below), the last peak as sampled.
    let controller = worst.map_or_else(|| rss_growth(rss, 1, f64::INFINITY), |w| w.1);
    let growth = [rss_growth(rss, 0, criteria.warmup_s), controller];
    let controller_name = match worst {
        Some((n, _)) if instances.len() > 1 => format!("controller instance {n}"),
        _ => "controller".to_string(),
    };
    for (name, g) in ["plant", controller_name.as_str()].iter().zip(&growth) {
        if g.growth_kib > criteria.max_rss_growth_kib {
            reasons.push(format!(
                "{name} resident memory grew {} KiB after the warm-up (limit {} KiB)",
                g.growth_kib, criteria.max_rss_growth_kib
            ));
        }
        if g.baseline_kib.is_none() {
            reasons.push(format!(
                "{name} resident memory not sampled after the {} s warm-up",
                criteria.warmup_s
            ));
        }
    }
    let drift = drift(minutes, criteria.max_host_steal_pct);
    if drift.is_none() && minutes.iter().any(MinuteRow::is_full) {
        reasons.push(format!(
            "response p99 drift not judged: the host stole more than {} % of a pinned core in \
             every full minute",
            criteria.max_host_steal_pct
        ));
    }
    if let Some(d) = drift.as_ref().filter(|d| d.ratio > criteria.max_p99_drift) {
        // What the host took from the cores in those minutes tells whether the drift is ours.
        let steal = d
            .minutes
            .map(|m| minutes.get(m).and_then(|row| row.steal_pct));
        let steal = match steal {
            [Some(a), Some(b)] => format!(
                "; host steal on the plant's / controller's core {:.1} / {:.1} % in minute {}, \
                 {:.1} / {:.1} % in minute {}",
                a[0], a[1], d.minutes[0], b[0], b[1], d.minutes[1]
            ),
            _ => String::new(),
        };
        reasons.push(format!(
            "response p99 drifted {:.2}x from minute {} ({:.3} ms) to minute {} ({:.3} ms) (limit \
             {}x){steal}",
            d.ratio, d.minutes[0], d.p99_ms[0], d.minutes[1], d.p99_ms[1], criteria.max_p99_drift
        ));
    }
    Verdict {
        pass: reasons.is_empty(),
        reasons,
        rss: growth,
        drift,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t_s: f64, plant: u64, controller: u64) -> ProcSample {
        ProcSample {
            t_s,
            rss_kib: [plant, controller],
            hwm_kib: [plant, controller],
            steal_s: None,
            instance: 0,
        }
    }

    fn minute(i: usize, seconds: f64, p99: f64) -> MinuteRow {
        MinuteRow {
            minute: i,
            seconds,
            maneuvers: 1,
            successes: 1,
            cycles: 600,
            deadline_misses: 0,
            lost: 0,
            plant_step_overruns: 0,
            rejected: None,
            ipc_ms: [0.0; 3],
            end_to_end_ms: [0.0; 3],
            solve_ms: [0.0; 3],
            response_ms: [1.0, p99, p99],
            rss_kib: [0; 2],
            steal_pct: None,
        }
    }

    const CRITERIA: Criteria = Criteria {
        warmup_s: 10.0,
        max_rss_growth_kib: 1024,
        max_p99_drift: 2.0,
        max_host_steal_pct: 1.0,
    };

    #[test]
    fn a_clean_soak_passes() {
        let rss = [
            sample(5.0, 1000, 9000),
            sample(12.0, 3000, 20000),
            sample(60.0, 3500, 20500),
        ];
        let minutes = [
            minute(0, 60.0, 4.0),
            minute(1, 60.0, 6.0),
            minute(2, 3.0, 40.0),
        ];
        let v = judge(&CRITERIA, &minutes, &rss, 0, 0);
        assert!(v.pass, "{:?}", v.reasons);
        assert_eq!(v.rss[0].growth_kib, 500);
        // The partial last minute is not part of the drift.
        assert_eq!(v.drift.unwrap().minutes, [0, 1]);
    }

    #[test]
    fn minutes_the_host_stole_from_are_left_out_of_the_drift() {
        let rss = [sample(12.0, 3000, 20000), sample(60.0, 3000, 20000)];
        let with_steal = |i, p99, steal: [f64; 2]| MinuteRow {
            steal_pct: Some(steal),
            ..minute(i, 60.0, p99)
        };
        // Minute 2 is 5x minute 0, but the host took 26 % of the controller's core in it.
        let minutes = [
            with_steal(0, 2.0, [0.0, 0.1]),
            with_steal(1, 2.9, [1.0, 0.2]),
            with_steal(2, 10.0, [0.3, 26.0]),
        ];
        let v = judge(&CRITERIA, &minutes, &rss, 0, 0);
        assert!(v.pass, "{:?}", v.reasons);
        let d = v.drift.unwrap();
        assert_eq!((d.minutes, d.left_out), ([0, 1], vec![2]));
        assert!((d.ratio - 1.45).abs() < 1e-12, "{}", d.ratio);
        // The same minutes with a quiet host fail on the drift.
        let quiet = minutes.clone().map(|m| MinuteRow {
            steal_pct: Some([0.0, 0.0]),
            ..m
        });
        let v = judge(&CRITERIA, &quiet, &rss, 0, 0);
        assert!(
            !v.pass && v.reasons[0].contains("drifted 5.00x"),
            "{:?}",
            v.reasons
        );
        // A host that stole in every full minute leaves the drift unjudged: no pass.
        let v = judge(&CRITERIA, &minutes[2..], &rss, 0, 0);
        assert!(
            !v.pass && v.reasons[0].contains("drift not judged"),
            "{:?}",
            v.reasons
        );
    }

    #[test]
    fn each_criterion_fails_the_soak_with_its_reason() {
        let rss = [sample(12.0, 3000, 20000), sample(60.0, 3000, 21100)];
        let minutes = [minute(0, 60.0, 2.0), minute(1, 60.0, 4.5)];
        let v = judge(&CRITERIA, &minutes, &rss, 3, 1);
        assert!(!v.pass);
        let text = v.reasons.join("; ");
        for part in [
            "3 lost samples",
            "1 deadline misses",
            "controller resident memory grew 1100 KiB",
            "drifted 2.25x",
        ] {
            assert!(text.contains(part), "{text}");
        }
        assert_eq!(v.reasons.len(), 4);
        // With steal times (within the limit) the drift's reason says what the host took in
        // both minutes.
        let stolen = [
            MinuteRow {
                steal_pct: Some([0.5, 1.0]),
                ..minute(0, 60.0, 2.0)
            },
            MinuteRow {
                steal_pct: Some([0.3, 0.8]),
                ..minute(1, 60.0, 4.5)
            },
        ];
        let v = judge(&CRITERIA, &stolen, &rss, 0, 0);
        assert!(
            v.reasons[1].contains(
                "host steal on the plant's / controller's core 0.5 / 1.0 % in minute 0, 0.3 / \
                 0.8 % in minute 1"
            ),
            "{:?}",
            v.reasons
        );
        // Memory that was never sampled after the warm-up is not a pass either.
        let early = judge(&CRITERIA, &minutes[..1], &rss[..0], 0, 0);
        assert!(!early.pass && early.reasons[0].contains("not sampled"));
    }
}
