//! Validation of every received sample (issue #7 item 4) against real processes: the test
//! process plays a fake peer over `kmpc_link::ipc::Endpoint` and publishes crafted samples
//! (NaN, infinity, 1e300, a wrong layout version, replayed and out-of-order sequence numbers, a
//! gap, time going backwards, a plan answering an unpublished state); the real `kmpc-plant` /
//! `kmpc-controller` must reject and count each exactly and never act on one. The plant also
//! treats a stream of rejected plans like a missing one (its watchdog trips, reason `rejected`),
//! and resumes on the next valid plan.

use kmpc_controller::pair::ControllerEnd;
use kmpc_controller::report::ControllerReport;
use kmpc_link::ipc::{ControllerEndpoint, PlantEndpoint, Received, Side, Wake};
use kmpc_link::sample::{PlanSample, StateSample};
use kmpc_plant::report::PlantReport;
use kmpc_plant::watchdog::TripReason;
use kmpc_tests::{pair_options, read_report, read_trajectory, read_watchdog_modes, run_id, Proc};
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::vehicle::{Control, State};
use std::time::Duration;

/// Marker controls of crafted plans with valid values: seeing them applied would mean a
/// rejected plan was acted on.
const MARK_AX: f64 = -0.777;
const MARK_DELTA: f64 = 0.0123;

fn plan(sequence: u64, answers: u64, t: f64, control: [f64; 2]) -> PlanSample {
    let mut p = Plan::constant(t, 0.1, Control::new(control[0], control[1]));
    p.len = 30;
    for k in 0..30 {
        p.controls[k] = control;
    }
    PlanSample::new(sequence, answers, &p, 0, 1e-3)
}

fn counts(v: &kmpc_link::sample_check::ValidationReport) -> [u64; 7] {
    [
        "layout",
        "nonfinite",
        "range",
        "sequence",
        "gap",
        "time",
        "answers",
    ]
    .map(|k| v.by_kind[k])
}

#[test]
fn the_plant_rejects_and_counts_every_bad_plan_and_never_applies_one() {
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("bad-plans");
    let common = pair_options(&id, dir.path());
    let mut args: Vec<&str> = common.iter().map(String::as_str).collect();
    args.extend([
        "--scenario",
        "45:10",
        "--time-limit",
        "6",
        "--peer-timeout",
        "30",
    ]);
    let mut plant = Proc::start("kmpc-plant", "plant", dir.path(), &args);
    let link =
        ControllerEndpoint::connect(Side::Controller, &id, Wake::Event, Duration::from_secs(30))
            .expect("the fake controller connects to the plant");

    let good = [-0.3, 0.0];
    let mark = [MARK_AX, MARK_DELTA];
    let mut next = 0u64;
    let mut expected = [0u64; 7];
    let mut expected_lost = 0;
    let mut nan_phase = 0u64;
    loop {
        let state = match link.wait_latest(Duration::from_secs(30)).unwrap() {
            Received::Sample(s, _) => s,
            other => panic!("no state: {other:?}"),
        };
        if state.is_final() {
            break;
        }
        let (k, t) = (state.sequence, state.plant_time);
        if (20..35).contains(&k) {
            // 1.5 s of plans that are all rejected (NaN): the watchdog trips, reason `rejected`.
            link.publish(plan(next, k, t, [f64::NAN, 0.0])).unwrap();
            next += 1;
            nan_phase += 1;
            continue;
        }
        link.publish(plan(next, k, t, good)).unwrap();
        let (last_good_seq, last_good_t) = (next, t);
        next += 1;
        std::thread::sleep(Duration::from_millis(10));
        // One crafted plan after the good one, by state (kind index as in the report).
        let crafted = match k {
            2 => Some((plan(next, k, t, [f64::NAN, 0.0]), 1, true)),
            3 => Some((plan(next, k, t, [0.0, f64::INFINITY]), 1, true)),
            4 => Some((plan(next, k, t, [1e300, 0.0]), 2, true)),
            5 => {
                let mut p = plan(next, k, t, mark);
                p.layout_version = 99;
                Some((p, 0, false))
            }
            6 => Some((plan(last_good_seq, k, t, mark), 3, false)),
            7 => Some((plan(last_good_seq - 3, k, t, mark), 3, false)),
            8 => Some((plan(next, k, last_good_t - 0.05, mark), 5, false)),
            9 => {
                // Skips one number: rejected, one lost, the stream resynchronises on it.
                expected_lost += 1;
                next += 1;
                Some((plan(next, k, t, mark), 4, true))
            }
            10 => Some((plan(next, 10_000, t, mark), 6, true)),
            _ => None,
        };
        if let Some((p, kind, uses_sequence)) = crafted {
            link.publish(p).unwrap();
            expected[kind] += 1;
            if uses_sequence {
                next += 1;
            }
        }
    }
    expected[1] += nan_phase;
    plant.expect_success(Duration::from_secs(30));

    let report = read_report::<PlantReport>(&dir.path().join("plant.json"));
    let v = &report.plan_validation;
    assert_eq!(counts(v), expected, "rejections by kind: {v:?}");
    assert_eq!(v.rejected, expected.iter().sum::<u64>());
    assert_eq!(v.lost, expected_lost);
    // Never applied: no marker, every control finite and within the actuator limits.
    let rows = read_trajectory(&dir.path().join("trajectory.csv"));
    for r in &rows {
        assert!(
            r[7] != MARK_AX && r[8] != MARK_DELTA,
            "a rejected plan was applied: {r:?}"
        );
        assert!(r[7].is_finite() && (-5.0..=3.5).contains(&r[7]), "{r:?}");
        assert!(r[8].is_finite() && r[8].abs() <= delta_max(), "{r:?}");
    }
    // The rejected stretch tripped the watchdog once, reason `rejected`; valid plans ended it.
    let w = &report.watchdog;
    assert_eq!(w.trips, 1, "{w:?}");
    let i = &w.intervals[0];
    assert_eq!(i.reason, TripReason::Rejected, "{i:?}");
    assert!(i.fallback_start.is_some() && i.end.is_some(), "{i:?}");
    let modes = read_watchdog_modes(&dir.path().join("trajectory.csv"));
    assert!(modes.contains(&2) && modes.last() == Some(&0));
    println!("plant rejections {v:?}; watchdog {i:?}");
}

fn state(sequence: u64, t: f64) -> StateSample {
    let xi = State::from([22.0 * t, 0.0, 0.0, 0.0, 0.0, 22.0]);
    StateSample::new(
        sequence,
        t,
        &xi,
        &Control::zeros(),
        kmpc_link::rt::monotonic_ns(),
    )
}

#[test]
fn the_controller_rejects_and_counts_every_bad_state_and_never_solves_on_one() {
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("bad-states");
    let common = pair_options(&id, dir.path());
    let mut args: Vec<&str> = common.iter().map(String::as_str).collect();
    args.extend(["--scenario", "30:22", "--peer-timeout", "30"]);
    let mut controller = Proc::start("kmpc-controller", "controller", dir.path(), &args);
    let link = PlantEndpoint::connect(Side::Plant, &id, Wake::Event, Duration::from_secs(30))
        .expect("the fake plant connects to the controller");

    let answer = |expected: u64| match link.wait_latest(Duration::from_secs(30)).unwrap() {
        Received::Sample(p, _) => assert_eq!(p.answers, expected, "the plan answers {expected}"),
        other => panic!("no plan for state {expected}: {other:?}"),
    };
    let silent = || {
        std::thread::sleep(Duration::from_millis(150));
        assert_eq!(
            link.try_receive_latest().unwrap(),
            None,
            "a bad state was answered"
        );
    };
    let mut t = 0.0;
    let mut next = 0u64;
    let mut good = 0u64;
    let mut send_good = |next: &mut u64, t: &mut f64| {
        link.publish(state(*next, *t)).unwrap();
        answer(*next);
        *next += 1;
        *t += 0.1;
        good += 1;
    };
    let mut expected = [0u64; 7];
    for kind in 0..9 {
        send_good(&mut next, &mut t);
        let (bad, index, uses_sequence) = match kind {
            0 => {
                let mut s = state(next, t);
                s.state[1] = f64::NAN;
                (s, 1, true)
            }
            1 => {
                let mut s = state(next, t);
                s.state[5] = f64::INFINITY;
                (s, 1, true)
            }
            2 => {
                let mut s = state(next, t);
                s.state[0] = 1e300;
                (s, 2, true)
            }
            3 => {
                let mut s = state(next, t);
                s.layout_version = 99;
                (s, 0, false)
            }
            4 => (state(next - 1, t), 3, false),
            5 => (state(next - 3, t), 3, false),
            6 => (state(next, t - 0.25), 5, false),
            7 => {
                next += 1; // skips one: a gap
                (state(next, t), 4, true)
            }
            _ => {
                let mut s = state(next, t);
                s.applied_control[1] = -1e9;
                (s, 2, true)
            }
        };
        link.publish(bad).unwrap();
        expected[index] += 1;
        if uses_sequence {
            next += 1;
        }
        silent();
    }
    send_good(&mut next, &mut t);
    link.publish(StateSample {
        flags: StateSample::FINAL,
        ..state(next, t)
    })
    .unwrap();
    controller.expect_success(Duration::from_secs(30));

    let report = read_report::<ControllerReport>(&dir.path().join("controller.json"));
    let v = &report.state_validation;
    assert_eq!(counts(v), expected, "rejections by kind: {v:?}");
    assert_eq!(v.lost, 1);
    assert_eq!(report.deadline.cycles, good);
    assert_eq!(report.end, ControllerEnd::PlantFinished);
    println!("controller rejections {v:?}");
}

/// The steering limit of the HMMWV set [rad].
fn delta_max() -> f64 {
    kmpc_vehicle::params::Params::hmmwv().actuator.delta_max
}
