//! The reports the processes write are read back by the same types: a round trip is equal, and
//! a renamed or missing field is an error that names the file and the field.

use kmpc_controller::pair::{ControllerEnd, DeadlineMiss};
use kmpc_controller::report::{ControllerReport, DeadlineReport};
use kmpc_link::ipc::Wake;
use kmpc_link::latency::LatencyHistogram;
use kmpc_link::rt::RtStatus;
use kmpc_link::run_dir::{read_json, RunDir};
use kmpc_link::sample_check::ValidationReport;
use kmpc_plant::pair::{Clock, PlantCounters};
use kmpc_plant::report::{PlantReport, WatchdogReport};
use kmpc_plant::watchdog::{TripReason, WatchdogInterval};

fn rt() -> RtStatus {
    RtStatus {
        pinned: "ok (core 0)".to_string(),
        fifo: "not requested".to_string(),
        mlock: "refused: EPERM".to_string(),
        keep_awake: "not requested".to_string(),
    }
}

fn validation() -> ValidationReport {
    ValidationReport {
        rejected: 2,
        by_kind: [("range".to_string(), 1), ("gap".to_string(), 1)].into(),
        lost: 3,
        foreign: 0,
        last: Some("gap of 3".to_string()),
    }
}

fn plant_report() -> PlantReport {
    let mut hist = LatencyHistogram::new("end_to_end");
    hist.record_ns(12_345);
    PlantReport {
        run_id: "r".to_string(),
        clock: Clock::RealTime,
        l_obs1: 30.0,
        u0: 22.0,
        passed: true,
        verdict: "pass at t = 5.1 s".to_string(),
        maneuvers: 1,
        maneuvers_passed: 1,
        interrupted: false,
        t_end: 5.1,
        steps: 5100,
        counters: PlantCounters {
            states_published: 51,
            plans_received: 51,
            plans_skipped: 0,
            plans_late: 1,
            plans_flagged_late: 0,
            plans_stale: 0,
            step_overruns: 2,
        },
        rows_dropped: 0,
        plan_validation: validation(),
        watchdog: WatchdogReport {
            timeout_ms: 200.0,
            open_loop_max_ms: 1000.0,
            trips: 1,
            fallbacks: 0,
            time_tripped_s: 0.3,
            time_in_fallback_s: 0.0,
            intervals: vec![WatchdogInterval {
                start: 1.0,
                fallback_start: None,
                end: Some(1.3),
                reason: TripReason::NoPlan,
            }],
            unlisted: 0,
        },
        rt: rt(),
        latency: vec![hist.summary()],
    }
}

fn controller_report() -> ControllerReport {
    ControllerReport {
        run_id: "r".to_string(),
        method: "lhs-cr100".to_string(),
        label: "LHS-KMPC".to_string(),
        wake: Wake::Hybrid,
        instance: 0,
        end: ControllerEnd::PlantFinished,
        optimal: 50,
        inaccurate: 1,
        failed: 0,
        over_budget: 0,
        skipped_states: 0,
        found_by: [("spin".to_string(), 50), ("event".to_string(), 1)].into(),
        state_validation: validation(),
        maneuvers: 1,
        injected_delay: Some((150.0, 5)),
        deadline: DeadlineReport {
            deadline_ms: 100.0,
            cycles: 51,
            misses: 1,
            miss_rate: 1.0 / 51.0,
            worst_overrun_ms: 50.5,
            missed_cycles: vec![DeadlineMiss {
                maneuver: 0,
                cycle: 4,
                t: 0.4,
                response_ms: 150.5,
                overrun_ms: 50.5,
            }],
        },
        rt: rt(),
        latency: vec![LatencyHistogram::new("solve").summary()],
    }
}

#[test]
fn reports_round_trip_through_their_files() {
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::create(dir.path()).unwrap();
    run.write_json("plant.json", &plant_report()).unwrap();
    run.write_json("controller.json", &controller_report())
        .unwrap();
    let plant: PlantReport = read_json(&run.file("plant.json")).unwrap();
    let controller: ControllerReport = read_json(&run.file("controller.json")).unwrap();
    assert_eq!(plant, plant_report());
    assert_eq!(controller, controller_report());
}

#[test]
fn a_renamed_or_missing_field_is_an_error_naming_the_file_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::create(dir.path()).unwrap();
    run.write_json("controller.json", &controller_report())
        .unwrap();
    let path = run.file("controller.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("\"misses\"", "\"deadline_misses\"")).unwrap();
    let err = read_json::<ControllerReport>(&path)
        .unwrap_err()
        .to_string();
    assert!(err.contains("controller.json"), "{err}");
    assert!(
        err.contains("deadline_misses") || err.contains("misses"),
        "{err}"
    );

    run.write_json("plant.json", &plant_report()).unwrap();
    let path = run.file("plant.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let line = "\"plans_late\": 1,";
    assert!(text.contains(line), "{text}");
    std::fs::write(&path, text.replace(line, "")).unwrap();
    let err = read_json::<PlantReport>(&path).unwrap_err().to_string();
    assert!(
        err.contains("plant.json") && err.contains("missing field `plans_late`"),
        "{err}"
    );
}
