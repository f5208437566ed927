//! `kmpc run` end to end: the run directory and the printed summary of a lockstep run, a bad
//! option refused before anything starts, and Ctrl-C stopping both processes cleanly.

use crate::common::{expect_success, kmpc_command, stderr};
use kmpc_controller::pair::ControllerEnd;
use kmpc_controller::report::{ControllerReport, CONTROLLER_REPORT_FILE};
use kmpc_plant::pair::Clock;
use kmpc_plant::report::{PlantReport, PLANT_REPORT_FILE};
use kmpc_tools::run::report::{RunReport, RUN_REPORT_FILE};
use serde::de::DeserializeOwned;
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Reads a report as its type; panics with the file and the field when it is not one.
fn read_report<T: DeserializeOwned>(path: &Path) -> T {
    kmpc_link::run_dir::read_json(path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_lockstep_run_writes_the_run_directory_and_prints_the_summary() {
    let out = tempfile::tempdir().unwrap();
    let id = format!("cli-lockstep-{}", std::process::id());
    let run = kmpc_command()
        .args([
            "run",
            "--clock",
            "lockstep",
            "--scenario",
            "25:30",
            "--run-id",
            &id,
        ])
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = expect_success(&run);
    assert!(stdout.contains("result: PASS"), "{stdout}");
    assert!(stdout.contains("deadline 100"), "{stdout}");
    assert!(
        stdout.contains("IPC one way (state -> controller)"),
        "{stdout}"
    );
    // The defaults: hybrid wake-ups; no SCHED_FIFO, mlockall or keep-awake, which the summary's
    // last line says, naming the options.
    assert!(stdout.contains(", hybrid wake-ups"), "{stdout}");
    let note = "note: measured without SCHED_FIFO, mlockall, keep-awake; for the real-time \
                figures add --fifo 80 --mlock --keep-awake (--fifo and --mlock need root; \
                docs/process-pair.md)";
    let lines: Vec<&str> = stdout.lines().collect();
    let at = lines.iter().position(|l| *l == note);
    assert!(
        at.is_some_and(|i| lines[i + 1].starts_with("run directory: ")),
        "the note closes the summary: {stdout}"
    );
    let dir = out.path().join(&id);
    for file in [
        "report.json",
        "trajectory.csv",
        "trajectory.svg",
        "latency.svg",
        "controller-solve.hgrm",
        "controller-ipc.hgrm",
        "plant-end_to_end.hgrm",
        "controller.toml",
    ] {
        assert!(dir.join(file).is_file(), "{file} missing");
    }
    let report = read_report::<RunReport>(&dir.join(RUN_REPORT_FILE));
    assert!(report.passed);
    assert_eq!(report.settings.clock, Clock::Lockstep);
    let deadline = report.deadline.as_ref().expect("a deadline report");
    assert_eq!(deadline.misses, 0);
    let cycles = deadline.cycles;
    assert_eq!(report.plant.counters.plans_received, cycles);
    let solve = report.latency("solve").expect("a solve-time summary");
    assert_eq!(solve.count, cycles);
    let svg = std::fs::read_to_string(dir.join("trajectory.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("path of the centre of gravity"));
}

#[test]
fn a_bad_scenario_is_refused_before_any_process_starts() {
    let out = tempfile::tempdir().unwrap();
    let run = kmpc_command()
        .args(["run", "--scenario", "30", "--run-id", "cli-bad"])
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = stderr(&run);
    assert!(err.contains("--scenario `30`"), "{err}");
    assert!(!out.path().join("cli-bad").exists(), "no run directory");
}

#[test]
fn a_plant_the_pair_cannot_fly_is_refused_before_any_process_starts() {
    let out = tempfile::tempdir().unwrap();
    let planar = out.path().join("planar.toml");
    let params = kmpc_vehicle::params::HMMWV_TOML;
    std::fs::write(&planar, params.split("\n[roll]\n").next().unwrap()).unwrap();
    let cases: [(&[&str], &str); 3] = [
        (
            &["--plant", "roll", "--params", planar.to_str().unwrap()],
            "no [roll] section",
        ),
        (&["--wheel-lift-ltr", "0.9"], "needs --plant roll"),
        (
            &["--plant", "roll", "--wheel-lift-ltr", "2"],
            "must be in (0, 1]",
        ),
    ];
    for (extra, want) in cases {
        let run = kmpc_command()
            .args(["run", "--run-id", "cli-bad-plant"])
            .args(extra)
            .arg("--out")
            .arg(out.path())
            .output()
            .unwrap();
        let err = stderr(&run);
        assert!(
            !run.status.success() && err.contains(want),
            "{extra:?}: {err}"
        );
        assert!(
            !out.path().join("cli-bad-plant").exists(),
            "no run directory"
        );
    }
}

#[test]
fn ctrl_c_stops_both_processes_cleanly() {
    let _cores = crate::common::cores();
    let out = tempfile::tempdir().unwrap();
    let id = format!("cli-ctrlc-{}", std::process::id());
    let mut run = kmpc_command()
        .args(["run", "--run-id", &id])
        .arg("--out")
        .arg(out.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let dir = out.path().join(&id);
    // Wait until the maneuver is under way (the plant writes its trajectory).
    let start = Instant::now();
    while std::fs::metadata(dir.join("trajectory.csv")).map_or(0, |m| m.len()) < 1000 {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: kill(2) on our own, not yet reaped, child.
    unsafe { libc::kill(run.id() as libc::pid_t, libc::SIGINT) };
    let stopped = Instant::now();
    let status = run.wait().unwrap();
    assert!(stopped.elapsed() < Duration::from_secs(5), "slow to stop");
    assert_eq!(status.code(), Some(130));
    // Both processes ended their loops and wrote their reports.
    let plant = read_report::<PlantReport>(&dir.join(PLANT_REPORT_FILE));
    let controller = read_report::<ControllerReport>(&dir.join(CONTROLLER_REPORT_FILE));
    assert!(plant.interrupted);
    assert!(plant.t_end < 5.0);
    assert_eq!(controller.end, ControllerEnd::Interrupted);
}
