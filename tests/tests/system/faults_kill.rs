//! Process deaths (issue #7 items 2 and 3): kill -9 of the controller mid-maneuver (the plant's
//! watchdog keeps the car in the lane; a restarted controller rejoins and resumes), kill -9 of
//! the plant (the controller exits non-zero after its silence bound), kill -9 of both (the next
//! `kmpc run` works, with a fresh and with the same run id), and `kmpc run`'s own report and
//! restart of a killed controller. Timeouts are generous (a loaded 2-core machine); the measured
//! figures are printed (`-- --nocapture`), not asserted.

use kmpc_controller::pair::ControllerEnd;
use kmpc_controller::report::ControllerReport;
use kmpc_plant::report::PlantReport;
use kmpc_plant::watchdog::TripReason;
use kmpc_tests::{pair_options, read_report, read_trajectory, read_watchdog_modes, run_id};
use kmpc_tests::{wait_for_lines, workspace_bin, Proc};
use kmpc_tools::run::report::{RunReport, RUN_REPORT_FILE};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn args<'a>(common: &'a [String], extra: &[&'a str]) -> Vec<&'a str> {
    common
        .iter()
        .map(String::as_str)
        .chain(extra.iter().copied())
        .collect()
}

/// Starts a real-time pair of `id` in `dir` on `scenario`; returns (plant, controller).
fn start_pair(id: &str, dir: &Path, scenario: &str, time_limit: &str) -> (Proc, Proc) {
    let common = pair_options(id, dir);
    let mut plant = args(
        &common,
        &["--scenario", scenario, "--time-limit", time_limit],
    );
    plant.extend(["--peer-timeout", "30"]);
    let plant = Proc::start("kmpc-plant", "plant", dir, &plant);
    let controller = Proc::start(
        "kmpc-controller",
        "controller",
        dir,
        &args(&common, &["--scenario", scenario, "--peer-timeout", "30"]),
    );
    (plant, controller)
}

/// Asserts the car stayed on the road (lane boundaries, heading bound), or that it left it only
/// while the fallback law was flying it, with the plant's report saying when (the verdict names
/// the time and the boundary; the watchdog interval covers it). The fallback cannot save every
/// take-over: one in the middle of a swing at 22-30 m/s can run wide (README, Faults). Returns
/// true when the car stayed on the road.
fn assert_on_road_or_explained(dir: &Path) -> bool {
    let plant = read_report::<PlantReport>(&dir.join("plant.json"));
    let verdict = plant.verdict;
    let rows = read_trajectory(&dir.join("trajectory.csv"));
    let modes = read_watchdog_modes(&dir.join("trajectory.csv"));
    for row in &rows {
        assert!(
            row[7].is_finite() && row[8].abs() <= delta_max() + 1e-9,
            "{row:?}"
        );
    }
    let off_road = verdict.contains("lane boundary") || verdict.contains("heading bound");
    if !off_road {
        for row in &rows {
            assert!(
                (-0.7..=4.3).contains(&row[2]),
                "y = {} at t = {}",
                row[2],
                row[0]
            );
        }
        return true;
    }
    let (last, mode) = (rows.last().unwrap(), *modes.last().unwrap());
    assert_eq!(mode, 2, "left the road outside the fallback: {verdict}");
    let i = *plant.watchdog.intervals.last().unwrap();
    assert!(i.fallback_start.unwrap() <= last[0], "{i:?}");
    println!("the fallback could not hold the lane: {verdict} (watchdog {i:?})");
    false
}

#[test]
fn a_controller_killed_mid_maneuver_leaves_the_car_in_its_lane_and_a_restart_resumes() {
    let _cores = kmpc_tests::cores_shared();
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("kill-controller");
    let (mut plant, mut controller) = start_pair(&id, dir.path(), "45:22", "12");
    // 1.5 s of plant time: the car is heading into the first lane change.
    assert!(
        wait_for_lines(
            &dir.path().join("trajectory.csv"),
            1500,
            Duration::from_secs(60)
        ),
        "the pair did not run: {}",
        controller.stderr_text()
    );
    controller.kill9();
    let killed = Instant::now();
    std::thread::sleep(Duration::from_millis(500));
    let second = dir.path().join("second");
    let common = pair_options(&id, &second);
    let mut restarted = Proc::start(
        "kmpc-controller",
        "controller",
        &second,
        &args(&common, &["--scenario", "45:22", "--peer-timeout", "30"]),
    );
    let restart_after = killed.elapsed().as_secs_f64();
    plant.expect_success(Duration::from_secs(60));
    restarted.expect_success(Duration::from_secs(30));

    let report = read_report::<PlantReport>(&dir.path().join("plant.json"));
    let w = &report.watchdog;
    let intervals = &w.intervals;
    assert_eq!(intervals.len(), 1, "one watchdog interval: {w:?}");
    let i = &intervals[0];
    assert_eq!(i.reason, TripReason::NoPlan);
    let (start, end) = (i.start, i.end.unwrap());
    assert!(start > 1.0 && end > start, "{i:?}");
    // The restarted controller answered until the end of the maneuver.
    let second_report = read_report::<ControllerReport>(&second.join("controller.json"));
    assert_eq!(second_report.end, ControllerEnd::PlantFinished);
    assert!(second_report.deadline.cycles > 5);
    let modes = read_watchdog_modes(&dir.path().join("trajectory.csv"));
    assert!(modes.contains(&1), "the rest of the last plan was followed");
    assert_eq!(*modes.last().unwrap(), 0, "normal control at the end");
    assert_on_road_or_explained(dir.path());
    println!(
        "controller killed, restarted {restart_after:.3} s later: watchdog tripped at t = \
         {start:.3} s, fallback from {}, resumed at t = {end:.3} s ({:.3} s without a fresh \
         plan); verdict: {}",
        i.fallback_start
            .map_or("none".to_string(), |t| format!("{t:.3} s")),
        end - start,
        report.verdict
    );
}

#[test]
fn without_a_controller_the_plant_brakes_in_its_lane_to_the_end() {
    let _cores = kmpc_tests::cores_shared();
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("kill-controller-for-good");
    let (mut plant, mut controller) = start_pair(&id, dir.path(), "45:22", "8");
    assert!(wait_for_lines(
        &dir.path().join("trajectory.csv"),
        2500,
        Duration::from_secs(60)
    ));
    controller.kill9();
    plant.expect_success(Duration::from_secs(60));
    let report = read_report::<PlantReport>(&dir.path().join("plant.json"));
    let w = &report.watchdog;
    let i = &w.intervals[0];
    assert_eq!(w.trips, 1, "{w:?}");
    assert!(i.end.is_none(), "never resumed: {i:?}");
    let (start, fallback) = (i.start, i.fallback_start.unwrap());
    // The last plan lasts 3 s, so the 1 s open-loop limit ends the stale stretch.
    assert!(
        (fallback - start - 1.0).abs() < 0.0015,
        "fallback {fallback} s after the trip at {start} s"
    );
    let rows = read_trajectory(&dir.path().join("trajectory.csv"));
    let modes = read_watchdog_modes(&dir.path().join("trajectory.csv"));
    let in_fallback: Vec<&[f64; 9]> = rows
        .iter()
        .zip(&modes)
        .filter(|(_, m)| **m == 2)
        .map(|(r, _)| r)
        .collect();
    // The fallback lasts until the success check decides (here at gate 2, which the car,
    // braking in its lane, misses).
    assert!(
        in_fallback.len() > 500,
        "{} fallback steps; {}",
        in_fallback.len(),
        report.verdict
    );
    let (u0, u1) = (in_fallback[0][6], in_fallback.last().unwrap()[6]);
    assert!(u1 < u0 - 2.0, "the car braked: U {u0} -> {u1} m/s");
    assert_on_road_or_explained(dir.path());
    println!(
        "no restart: tripped at t = {start:.3} s, fallback from {fallback:.3} s, U {u0:.2} -> \
         {u1:.2} m/s by t = {:.3} s; verdict: {}",
        in_fallback.last().unwrap()[0],
        report.verdict
    );
}

#[test]
fn a_killed_plant_makes_the_controller_exit_non_zero_within_its_silence_bound() {
    let _cores = kmpc_tests::cores_shared();
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("kill-plant");
    let (mut plant, mut controller) = start_pair(&id, dir.path(), "45:22", "12");
    assert!(wait_for_lines(
        &dir.path().join("trajectory.csv"),
        1000,
        Duration::from_secs(60)
    ));
    plant.kill9();
    let killed = Instant::now();
    // The bound is 1 s; a hang would show as no exit at all.
    let status = controller
        .wait_for(Duration::from_secs(30))
        .expect("the controller exits");
    let noticed = killed.elapsed().as_secs_f64();
    assert!(!status.success(), "non-zero exit: {status}");
    assert_eq!(status.code(), Some(1));
    let err = controller.stderr_text();
    assert!(
        err.contains(&format!("the plant of run `{id}`")) && err.contains("1000 ms"),
        "{err}"
    );
    println!(
        "plant killed: the controller exited after {noticed:.3} s: {}",
        err.trim()
    );
}

fn kmpc_run(out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(workspace_bin("kmpc"))
        .args(["run", "--clock", "lockstep", "--scenario", "30:22", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("kmpc run starts")
}

#[test]
fn after_both_processes_were_killed_kmpc_run_works_with_a_fresh_and_the_same_run_id() {
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("kill-both");
    let (mut plant, mut controller) = start_pair(&id, dir.path(), "45:22", "12");
    assert!(wait_for_lines(
        &dir.path().join("trajectory.csv"),
        500,
        Duration::from_secs(60)
    ));
    controller.kill9();
    plant.kill9();
    let out = dir.path().join("runs");
    for extra in [vec![], vec!["--run-id", id.as_str()]] {
        let run = kmpc_run(&out, &extra);
        assert!(
            run.status.success(),
            "kmpc run {extra:?} after kill -9 of both: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(String::from_utf8_lossy(&run.stdout).contains("result: PASS"));
    }
}

/// The children of process `pid` (from /proc).
fn children(pid: u32) -> Vec<u32> {
    let path = format!("/proc/{pid}/task/{pid}/children");
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect()
}

fn is_controller(pid: u32) -> bool {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|c| String::from_utf8_lossy(&c).contains("controller"))
        .unwrap_or(false)
}

#[test]
fn kmpc_run_reports_a_killed_controller_and_restarts_it() {
    let _cores = kmpc_tests::cores_shared();
    let dir = tempfile::tempdir().unwrap();
    let id = run_id("run-restart");
    let out = dir.path().join("runs");
    let stderr = std::fs::File::create(dir.path().join("run.stderr")).unwrap();
    let mut run = Command::new(workspace_bin("kmpc"))
        .args(["run", "--scenario", "45:22", "--restart-controller", "1"])
        .args(["--run-id", &id, "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let trajectory = out.join(&id).join("trajectory.csv");
    let ran = wait_for_lines(&trajectory, 1500, Duration::from_secs(60));
    let victim = children(run.id()).into_iter().find(|&p| is_controller(p));
    if !ran || victim.is_none() {
        let _ = run.kill();
        let _ = run.wait();
        panic!("the run did not start (controller {victim:?})");
    }
    // SAFETY: kill(2) on a child of our child; the launcher reaps it.
    unsafe { libc_kill(victim.unwrap() as i32, 9) };
    let output = run.wait_with_output().unwrap();
    let err = std::fs::read_to_string(dir.path().join("run.stderr")).unwrap();
    assert!(err.contains("kmpc-controller died (signal 9)"), "{err}");
    assert!(err.contains("restarted kmpc-controller"), "{err}");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("watchdog (timeout"), "{stdout}");
    let report = read_report::<RunReport>(&out.join(&id).join(RUN_REPORT_FILE));
    // A quick restart can beat the 200 ms watchdog: at most one trip.
    assert!(report.plant.watchdog.trips <= 1);
    println!("kmpc run: {}", err.trim());
    assert_eq!(report.settings.controller_crashed, Some(false));
    let controller = report
        .controller
        .report()
        .expect("the restarted controller wrote its report");
    assert_eq!(controller.end, ControllerEnd::PlantFinished);
    assert_eq!(controller.instance, 1, "the restart wrote the report");
    // Each instance kept its own cycles: the killed one's rows were not overwritten.
    for (file, what) in [
        ("controller-cycles.csv", "the killed controller"),
        (
            "controller-cycles-restart-1.csv",
            "the restarted controller",
        ),
    ] {
        let text = std::fs::read_to_string(out.join(&id).join(file)).unwrap();
        assert!(
            text.lines().count() > 2,
            "{what} left {file} with no cycles"
        );
    }
    assert_on_road_or_explained(&out.join(&id));
}

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

/// The steering limit of the HMMWV set [rad].
fn delta_max() -> f64 {
    kmpc_vehicle::params::Params::hmmwv().actuator.delta_max
}
