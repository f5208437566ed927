//! `kmpc run` end to end: the run directory and the printed summary of a lockstep run, a bad
//! option refused before anything starts, and Ctrl-C stopping both processes cleanly.

mod common;

use common::{expect_success, kmpc_command, stderr};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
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
    let report = read_json(&dir.join("report.json"));
    assert_eq!(report["passed"], true);
    assert_eq!(report["settings"]["clock"], "lockstep");
    assert_eq!(report["deadline"]["misses"], 0);
    let cycles = report["deadline"]["cycles"].as_u64().unwrap();
    assert_eq!(report["plant"]["plans_received"].as_u64().unwrap(), cycles);
    let solve = report["latency"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "solve")
        .unwrap();
    assert_eq!(solve["count"].as_u64().unwrap(), cycles);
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
fn ctrl_c_stops_both_processes_cleanly() {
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
    let plant = read_json(&dir.join("plant.json"));
    let controller = read_json(&dir.join("controller.json"));
    assert_eq!(plant["interrupted"], true);
    assert!(plant["t_end"].as_f64().unwrap() < 5.0);
    assert_eq!(controller["end"], "interrupted");
}
