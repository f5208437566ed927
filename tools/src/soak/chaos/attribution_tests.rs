//! Tests of the attribution on hand-made records (times in seconds from a start at 1000 s).

use super::*;
use kmpc_link::ipc::FoundBy;

const T0: u64 = 1_000_000_000_000;

fn ns(s: f64) -> u64 {
    T0 + (s * 1e9).round() as u64
}

fn fault(index: usize, kind: FaultKind, start: f64, end: f64) -> FaultRecord {
    FaultRecord {
        index,
        kind: kind.name().to_string(),
        planned_at_s: start,
        duration_s: end - start,
        start_ns: ns(start),
        end_ns: ns(end),
        ..FaultRecord::default()
    }
}

fn cycle(t_s: f64, sequence: u64, missed: bool) -> Cycle {
    Cycle {
        maneuver: 0,
        cycle: sequence,
        published_ns: ns(t_s),
        t: 0.1 * sequence as f64,
        ipc_ns: 0,
        found_by: FoundBy::Event,
        solve_ns: 0,
        response_ns: if missed { 150_000_000 } else { 1_000_000 },
        status: 0,
        iterations: 1,
        missed,
        skipped: 0,
        sched_alpha_f: None,
        sched_cr: None,
    }
}

fn plan(t_s: f64) -> PlanTaken {
    PlanTaken {
        received_ns: ns(t_s),
        ..PlanTaken::default()
    }
}

fn rejection(t_s: f64, kind: &str, foreign: bool) -> RejectionRecord {
    RejectionRecord {
        at_ns: ns(t_s),
        maneuver: 0,
        sequence: 1,
        kind: tag(kind),
        foreign,
    }
}

fn mode(t_s: f64, mode: u8) -> WatchdogRecord {
    WatchdogRecord {
        at_ns: ns(t_s),
        maneuver: 0,
        t: 0.0,
        mode,
    }
}

fn maneuver(index: u64, span: [f64; 2], passed: bool) -> ManeuverRow {
    ManeuverRow {
        maneuver: index,
        l_obs1: 30.0,
        u0: 22.0,
        passed,
        t_end: span[1] - span[0],
        start_ns: ns(span[0]),
        end_ns: ns(span[1]),
        step_overruns: 0,
        verdict: if passed {
            "pass"
        } else {
            "fail: missed gate 2"
        }
        .to_string(),
    }
}

const LIMITS: AttributionLimits = AttributionLimits {
    t_update: 0.1,
    grace_s: 2.0,
    max_rejoin_ms: 1000.0,
    max_host_steal_pct: 1.0,
};

/// Three faults: a kill at 10 s restarted at 10.5 s, a burst of bad plans 20-20.5 s, a stop
/// 30-31 s; plans every 0.1 s except while the controller was down (10.0-10.7 s) or stopped.
fn records() -> ChaosRecords {
    let mut burst = fault(1, FaultKind::BadPlans, 20.0, 20.5);
    (burst.injected_nonfinite, burst.injected_range) = (2, 1);
    (burst.injected_replay, burst.injected_forged) = (1, 1);
    let plans = (0..700)
        .map(|i| 0.1 * i as f64)
        .filter(|t| !(10.0..10.7).contains(t) && !(30.0..31.02).contains(t))
        .map(plan)
        .collect();
    let mut cycles: Vec<Cycle> = (0..700)
        .map(|i| cycle(0.1 * i as f64 + 0.001, i, false))
        .collect();
    cycles.retain(|c| !(100..107).contains(&c.cycle));
    for c in cycles
        .iter_mut()
        .filter(|c| c.cycle == 310 || c.cycle == 450)
    {
        // 31.0 s: after the stop, in its window; 45.0 s: no fault.
        *c = cycle(0.1 * c.cycle as f64 + 0.001, c.cycle, true);
    }
    let mut injected_answer = cycle(46.05, 461, false);
    injected_answer.t = INJECTED_STATE_TIME;
    cycles.push(injected_answer);
    cycles.sort_by_key(|c| c.published_ns);
    ChaosRecords {
        faults: vec![
            fault(0, FaultKind::Kill, 10.0, 10.5),
            burst,
            fault(2, FaultKind::Stop, 30.0, 31.0),
        ],
        plans,
        modes: vec![
            mode(10.2, 1),
            mode(10.7, 0),
            mode(50.0, 1),
            mode(50.3, 2),
            mode(51.0, 0),
        ],
        plant_rejections: vec![
            rejection(20.1, "nonfinite", true),
            rejection(20.2, "range", true),
            rejection(20.3, "sequence", true),
            rejection(20.35, "nonfinite", true),
            rejection(20.4, "gap", true),
            rejection(40.0, "range", false),
        ],
        controller_rejections: vec![
            rejection(30.9, "gap", false),
            rejection(55.0, "nonfinite", true),
        ],
        cycles,
        maneuvers: vec![
            maneuver(0, [5.0, 11.0], false),
            maneuver(1, [11.0, 19.0], true),
            maneuver(2, [60.0, 65.0], false),
        ],
        unexpected_deaths: vec![ns(66.0)],
        reference: vec![([30.0, 22.0], true), ([20.0, 30.0], false)],
        steal: Vec::new(),
    }
}

#[test]
fn everything_is_given_to_the_fault_in_force_or_to_none() {
    let a = attribute(&records(), &LIMITS, [T0, ns(70.0)]);
    let [kill, burst, stop] = [&a.faults[0], &a.faults[1], &a.faults[2]];
    // The kill: down from 10.0 s, restarted at 10.5 s, first plan at 10.7 s.
    assert!(
        (kill.recovered_ms.unwrap() - 200.0).abs() < 1e-6,
        "{kill:?}"
    );
    assert!((kill.window_end_s - 12.7).abs() < 1e-9);
    assert_eq!((kill.watchdog_trips, kill.failed_maneuvers), (1, 1));
    assert!((kill.stale_plan_s - 0.5).abs() < 1e-9 && kill.fallback_s == 0.0);
    // States 100..=106 were published while no controller ran: lost, and the kill's.
    assert_eq!(kill.lost_states, 7);
    assert!(kill.ok, "{}", kill.problems);
    // The burst: five injected plans, each rejected for its own reason.
    assert_eq!(
        (
            burst.plans_rejected,
            burst.injected_rejected,
            burst.injected
        ),
        (5, 5, 5)
    );
    assert!(burst.ok, "{}", burst.problems);
    // The stop: the late plan after SIGCONT and the gap the controller saw are its.
    assert_eq!((stop.deadline_misses, stop.states_rejected), (1, 1));
    assert!(stop.ok);
    let u = &a.unexplained;
    assert_eq!(
        (
            u.deadline_misses,
            u.watchdog_trips,
            u.plans_rejected,
            u.states_rejected
        ),
        (1, 1, 1, 1)
    );
    assert_eq!(
        (u.failed_maneuvers, u.injected_answered, u.controller_deaths),
        (1, 1, 1)
    );
    assert_eq!(u.lost_states, 0);
    assert_eq!(a.reasons.len(), 1, "{:?}", a.reasons);
    let reason = &a.reasons[0];
    for part in [
        "no fault explains 1 deadline misses",
        "1 watchdog trips",
        "1 rejected plans",
        "1 rejected states",
        "1 failed maneuvers",
        "1 injected samples acted on",
        "1 controller deaths",
        "(first: deadline miss at 45.001 s (150.0 ms))",
    ] {
        assert!(reason.contains(part), "{part}: {reason}");
    }
    let examples = u.examples.join("\n");
    assert!(
        examples.contains("foreign state 1 rejected (nonfinite) at 55.000 s"),
        "{examples}"
    );
    assert!(
        examples.contains("watchdog trip at 50.000 s (0.700 s of fallback)"),
        "{examples}"
    );
    assert!(
        examples.contains("answered state 461 of plant time 0.0371 s"),
        "{examples}"
    );
}

#[test]
fn a_failure_outside_the_faults_is_the_formulations_or_the_hosts_if_they_explain_it() {
    let mut r = records();
    let mut nominal = maneuver(3, [66.0, 69.0], false);
    (nominal.l_obs1, nominal.u0) = (20.0, 30.0);
    r.maneuvers.push(nominal);
    // The same point failing during the kill fails for the formulation, not for the kill.
    let mut during_kill = maneuver(4, [9.0, 12.0], false);
    (during_kill.l_obs1, during_kill.u0) = (20.0, 30.0);
    r.maneuvers.push(during_kill);
    // The host took 5 % of the controller's core over 58-67 s: maneuver 2 (60-65 s) is its.
    r.steal = vec![
        (ns(50.0), [1.0, 2.0]),
        (ns(58.0), [1.0, 2.0]),
        (ns(67.0), [1.0, 2.45]),
    ];
    let a = attribute(&r, &LIMITS, [T0, ns(70.0)]);
    assert_eq!(
        a.faults[0].failed_maneuvers, 1,
        "only the maneuver that passes without faults"
    );
    assert_eq!(
        a.other_failures,
        OtherFailures {
            nominal: 2,
            host_steal: 1
        }
    );
    assert_eq!(a.unexplained.failed_maneuvers, 0);
    assert!((steal_pct(&r.steal, [ns(60.0), ns(65.0)]) - 5.0).abs() < 1e-9);
    assert_eq!(
        steal_pct(&r.steal, [ns(10.0), ns(68.0)]),
        0.0,
        "no sample after the span"
    );
}

#[test]
fn a_quiet_soak_with_well_handled_faults_passes() {
    let mut r = records();
    r.cycles.retain(|c| c.t != INJECTED_STATE_TIME);
    for c in r.cycles.iter_mut().filter(|c| c.published_ns > ns(40.0)) {
        c.missed = false;
    }
    r.modes.truncate(2);
    r.plant_rejections.pop();
    r.controller_rejections.pop();
    r.maneuvers.pop();
    r.unexpected_deaths.clear();
    let a = attribute(&r, &LIMITS, [T0, ns(70.0)]);
    assert!(a.reasons.is_empty(), "{:?}", a.reasons);
    assert_eq!(a.unexplained, Unexplained::default());
}

#[test]
fn each_fault_check_fails_with_its_reason() {
    let mut r = records();
    // One injected plan was accepted (only four rejections), the restart took 1.2 s, and the
    // stop could not be carried out.
    r.plant_rejections.remove(3);
    r.plans
        .retain(|p| !(ns(10.0)..ns(11.7)).contains(&p.received_ns));
    r.faults[2].problem = "the controller was not running".to_string();
    let a = attribute(&r, &LIMITS, [T0, ns(70.0)]);
    let text = a.reasons.join("\n");
    for part in [
        "fault 0 (kill at 10.0 s): the restarted controller's first plan came 1200 ms after the \
         restart (limit 1000 ms)",
        "fault 1 (bad-plans at 20.0 s): 5 bad samples injected, 4 rejected by the plant as \
         foreign (nonfinite 1 of 2, range 1 of 1, replayed 1 of 1, forged 1 of 1)",
        "fault 2 (stop at 30.0 s): the controller was not running",
    ] {
        assert!(text.contains(part), "{part}\n{text}");
    }
    // A kill after which no plan ever came.
    r.plans.retain(|p| p.received_ns < ns(10.0));
    let a = attribute(&r, &LIMITS, [T0, ns(70.0)]);
    assert!(
        a.reasons[0].contains("never sent a plan"),
        "{:?}",
        a.reasons
    );
}

#[test]
fn watchdog_stretches_open_at_a_trip_and_close_at_normal_control() {
    let modes = [
        mode(1.0, 1),
        mode(1.5, 2),
        mode(2.0, 0),
        mode(3.0, 2),
        mode(3.2, 2),
    ];
    let s = stretches(&modes, ns(4.0));
    assert_eq!(s.len(), 2);
    assert_eq!(
        (s[0].start, s[0].fallback, s[0].end),
        (ns(1.0), Some(ns(1.5)), ns(2.0))
    );
    // Straight into the fallback, still open at the end.
    assert_eq!(
        (s[1].start, s[1].fallback, s[1].end),
        (ns(3.0), Some(ns(3.0)), ns(4.0))
    );
}
