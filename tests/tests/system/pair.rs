//! The process pair end to end: `kmpc-plant` and `kmpc-controller` as two processes over
//! iceoryx2, in both clocks; lockstep against the in-process harness bit for bit; the deadline
//! monitor against a deliberately slow controller.
//!
//! The plant loop and the harness step the maneuver with the same code
//! (`kmpc_vehicle::stepper::ManeuverStepper`), so the lockstep comparison tests the transport:
//! every state reaches the controller, every plan comes back to the step it answers, unchanged.

use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions, ClosedLoopResult};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::methods::Formulation;
use kmpc_controller::pair::ControllerEnd;
use kmpc_controller::report::ControllerReport;
use kmpc_plant::report::PlantReport;
use kmpc_tests::{read_report, read_trajectory, run_id, run_pair};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::scenario::DoubleLaneChange;
use std::time::Instant;

fn harness(method: &str, l: f64, u0: f64) -> ClosedLoopResult {
    harness_on(method, l, u0, PlantKind::Planar, Params::hmmwv())
}

/// The in-process run of `method` at `(l, u0)` on `plant` with `params`.
fn harness_on(method: &str, l: f64, u0: f64, plant: PlantKind, params: Params) -> ClosedLoopResult {
    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(l, u0);
    let method: Formulation = method.parse().unwrap();
    let mut controller = method
        .prepare()
        .unwrap()
        .build_on(plant, &config, &scenario, &params)
        .unwrap();
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: config.ocp.t_update,
        record_every: 1,
    };
    run_closed_loop(
        plant.model(&params).unwrap(),
        controller.as_mut(),
        &scenario,
        opts,
    )
}

/// Asserts that the pair's trajectory equals the harness's, every number bit for bit.
fn assert_same_trajectory(pair: &[[f64; 9]], reference: &ClosedLoopResult) {
    assert_eq!(
        pair.len(),
        reference.trajectory.len(),
        "number of plant steps"
    );
    for (i, (row, p)) in pair.iter().zip(&reference.trajectory).enumerate() {
        let mut expected = vec![p.t];
        expected.extend(p.state.iter());
        expected.extend(p.control.iter());
        let same = row
            .iter()
            .zip(&expected)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "step {i}: pair {row:?} vs harness {expected:?}");
    }
}

#[test]
fn lockstep_pair_reproduces_the_in_process_harness_bit_for_bit() {
    for (method, l, u0) in [("lhs-cr100", 30.0, 22.0), ("ll", 25.0, 30.0)] {
        let dir = tempfile::tempdir().unwrap();
        let scenario = format!("{l}:{u0}");
        let id = run_id(&format!("lockstep-{method}"));
        let common = ["--scenario", &scenario, "--wake", "event"];
        let plant: Vec<&str> = common
            .iter()
            .copied()
            .chain(["--clock", "lockstep"])
            .collect();
        let controller: Vec<&str> = common.iter().copied().chain(["--method", method]).collect();
        run_pair(&id, dir.path(), &plant, &controller);

        let reference = harness(method, l, u0);
        assert_same_trajectory(
            &read_trajectory(&dir.path().join("trajectory.csv")),
            &reference,
        );
        let plant = read_report::<PlantReport>(&dir.path().join("plant.json"));
        let controller = read_report::<ControllerReport>(&dir.path().join("controller.json"));
        assert_eq!(plant.passed, reference.verdict.passed(), "{method}");
        assert_eq!(plant.verdict, reference.verdict.to_string(), "{method}");
        let solves = reference.solves.len() as u64;
        assert_eq!(controller.deadline.cycles, solves, "{method}");
        assert_eq!(plant.counters.states_published, solves);
        assert_eq!(plant.counters.plans_received, solves);
        assert_eq!(plant.counters.plans_late, 0);
        assert_eq!(controller.end, ControllerEnd::PlantFinished);
    }
}

/// Issue #21: the plant process flies the roll plant as the harness does, roll columns and the
/// wheel-lift verdict included, and its state samples carry the roll states to the roll-aware
/// LL-MPC (bit-for-bit equality needs them: on the nominal set the body rolls).
#[test]
fn lockstep_pair_on_the_roll_plant_reproduces_the_harness_with_its_roll_columns() {
    let worst = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/vehicle/params/hmmwv-roll-worst.toml");
    let worst = worst.to_str().unwrap();
    let cases = [
        (Some(worst), Params::hmmwv_roll_worst(), (20.0, 30.0)),
        (None, Params::hmmwv(), (25.0, 27.0)),
    ];
    for (file, params, (l, u0)) in cases {
        let dir = tempfile::tempdir().unwrap();
        let id = run_id(&format!("lockstep-roll-{}", file.is_some()));
        let scenario = format!("{l}:{u0}");
        let mut common = vec![
            "--scenario",
            &scenario,
            "--wake",
            "event",
            "--plant",
            "roll",
        ];
        if let Some(file) = file {
            common.extend(["--params", file]);
        }
        let plant: Vec<&str> = common
            .iter()
            .copied()
            .chain(["--clock", "lockstep"])
            .collect();
        let controller: Vec<&str> = common.iter().copied().chain(["--method", "ll"]).collect();
        run_pair(&id, dir.path(), &plant, &controller);

        let reference = harness_on("ll", l, u0, PlantKind::Roll, params);
        let path = dir.path().join("trajectory.csv");
        assert_same_trajectory(&read_trajectory(&path), &reference);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("t,x,y,r,V,psi,U,a_x,delta_f,watchdog,phi,p,ltr_front,ltr_rear\n"));
        let mut rolled: f64 = 0.0;
        for (line, p) in text.lines().skip(1).zip(&reference.trajectory) {
            let roll: Vec<f64> = line
                .split(',')
                .skip(10)
                .map(|v| v.parse().unwrap())
                .collect();
            let want = p.roll.expect("the harness flew the roll plant");
            assert_eq!(
                roll,
                [want.phi, want.p, want.ltr[0], want.ltr[1]],
                "at t = {}",
                p.t
            );
            rolled = rolled.max(want.phi.abs());
        }
        let report = read_report::<PlantReport>(&dir.path().join("plant.json"));
        assert_eq!(report.verdict, reference.verdict.to_string());
        if file.is_some() {
            assert!(report.verdict.contains("wheel lift"), "{}", report.verdict);
        } else {
            assert!(rolled > 0.01, "the nominal body rolled {rolled} rad");
        }
    }
}

#[test]
fn real_time_pair_runs_a_maneuver_on_the_wall_clock() {
    let _cores = kmpc_tests::cores_shared();
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("real-time");
    let start = Instant::now();
    let common = ["--scenario", "25:30"];
    let plant: Vec<&str> = common
        .iter()
        .copied()
        .chain(["--clock", "real-time"])
        .collect();
    run_pair(&id, dir.path(), &plant, &common);
    let wall = start.elapsed().as_secs_f64();

    let plant = read_report::<PlantReport>(&dir.path().join("plant.json"));
    let controller = read_report::<ControllerReport>(&dir.path().join("controller.json"));
    let t_end = plant.t_end;
    // The plant runs on the wall clock: the run lasts at least the maneuver's plant time.
    assert!(wall >= t_end, "wall {wall:.3} s < plant time {t_end:.3} s");
    assert!(t_end > 3.0, "the maneuver ran ({t_end} s)");
    let trajectory = read_trajectory(&dir.path().join("trajectory.csv"));
    assert_eq!(trajectory.len() as f64, (t_end / 1e-3).round() + 1.0);
    assert!(
        trajectory
            .windows(2)
            .all(|w| (w[1][0] - w[0][0] - 1e-3).abs() < 1e-9),
        "one row per 1 ms plant step"
    );
    let published = plant.counters.states_published;
    assert_eq!(published, (t_end / 0.1).floor() as u64 + 1);
    // Every state gets a plan (the last one may still be in flight when the verdict falls).
    let received = plant.counters.plans_received;
    assert!(
        received + 1 >= published,
        "{received} plans for {published} states"
    );
    let cycles = controller.deadline.cycles;
    assert!(
        (received..=published).contains(&cycles),
        "{cycles} controller cycles, {received} plans received, {published} states"
    );
    let latency = |name: &str| {
        let found = plant.latency(name);
        found
            .unwrap_or_else(|| panic!("no `{name}` in {:?}", plant.latency))
            .count
    };
    // The plant's wake-up jitter was measured at every step, its send time at every state.
    assert_eq!(latency("wakeup_jitter"), trajectory.len() as u64);
    assert_eq!(latency("state_send"), published);
    // Every solved state says which part of the controller's wait found it.
    let found: u64 = ["pending", "spin", "approach", "event"]
        .iter()
        .map(|k| controller.found_by[*k])
        .sum();
    assert_eq!(found, cycles);
}

#[test]
fn a_slow_controller_misses_exactly_the_injected_deadlines() {
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("slow");
    let common = ["--scenario", "30:22"];
    let plant: Vec<&str> = common
        .iter()
        .copied()
        .chain(["--clock", "lockstep"])
        .collect();
    let controller: Vec<&str> = common
        .iter()
        .copied()
        .chain(["--inject-delay-ms", "150", "--inject-every", "5"])
        .collect();
    run_pair(&id, dir.path(), &plant, &controller);

    let report = read_report::<ControllerReport>(&dir.path().join("controller.json"));
    let deadline = &report.deadline;
    let cycles = deadline.cycles;
    // The lockstep trajectory does not depend on timing: the harness's solve count.
    assert_eq!(cycles, harness("lhs-cr100", 30.0, 22.0).solves.len() as u64);
    // Solves 5, 10, 15, ... (cycles 4, 9, 14, ...) take 150 ms more: past the 100 ms deadline.
    let expected: Vec<u64> = (0..cycles).filter(|k| (k + 1) % 5 == 0).collect();
    let missed: Vec<u64> = deadline.missed_cycles.iter().map(|m| m.cycle).collect();
    assert_eq!(missed, expected);
    assert_eq!(deadline.misses, expected.len() as u64);
    assert_eq!(deadline.deadline_ms, 100.0);
    let rate = deadline.miss_rate;
    assert!((rate - expected.len() as f64 / cycles as f64).abs() < 1e-12);
    let worst = deadline.worst_overrun_ms;
    assert!((50.0..100.0).contains(&worst), "worst overrun {worst} ms");
    for m in &deadline.missed_cycles {
        let (response, overrun) = (m.response_ms, m.overrun_ms);
        assert!(response >= 150.0 && (response - 100.0 - overrun).abs() < 1e-9);
    }
    // The plant saw every late plan flagged.
    let plant = read_report::<PlantReport>(&dir.path().join("plant.json"));
    assert_eq!(plant.counters.plans_flagged_late, expected.len() as u64);
}

/// The scheduled KMPC in the pair: the trajectory equals the harness's bit for bit, and every
/// cycle record carries the scheduling variable and the chosen CR of its solve, as the harness's
/// solve reports give them; a fixed model's records leave both empty.
#[test]
fn lockstep_pair_logs_the_schedule_of_each_cycle() {
    use kmpc_link::record::{cycles_file_name, CycleRecord};
    let (l, u0) = (30.0, 22.0);
    for method in ["lhs-sched", "lhs-cr70"] {
        let dir = tempfile::tempdir().unwrap();
        let scenario = format!("{l}:{u0}");
        let id = run_id(&format!("lockstep-{method}"));
        let common = ["--scenario", &scenario, "--wake", "event"];
        let plant: Vec<&str> = common
            .iter()
            .copied()
            .chain(["--clock", "lockstep"])
            .collect();
        let controller: Vec<&str> = common.iter().copied().chain(["--method", method]).collect();
        run_pair(&id, dir.path(), &plant, &controller);
        let reference = harness(method, l, u0);
        assert_same_trajectory(
            &read_trajectory(&dir.path().join("trajectory.csv")),
            &reference,
        );
        let cycles: Vec<CycleRecord> =
            kmpc_link::run_dir::read_csv(&dir.path().join(cycles_file_name(0))).unwrap();
        assert_eq!(cycles.len(), reference.solves.len(), "{method}");
        for (c, s) in cycles.iter().zip(&reference.solves) {
            assert_eq!(c.sched_alpha_f, s.schedule.map(|p| p.alpha_f), "{method}");
            assert_eq!(c.sched_cr, s.schedule.map(|p| p.cr), "{method}");
        }
        let scheduled = cycles.iter().filter(|c| c.sched_cr.is_some()).count();
        assert_eq!(
            scheduled,
            if method == "lhs-sched" {
                cycles.len()
            } else {
                0
            }
        );
    }
}
