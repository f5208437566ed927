//! The CI soak: `kmpc soak --duration 60s` (one plant and one controller process flying the grid
//! back to back, real-time clock, LHS-KMPC at T_update 0.1 s) must end with no lost sample, no
//! deadline miss at the default deadline and no resident-memory growth over 1 MiB after the
//! warm-up; a deliberately slow controller must make the soak FAIL with a non-zero exit; Ctrl-C
//! stops it and still leaves the report of what was done.
//!
//! Its own test binary: cargo runs test binaries one after the other, so the soak does not share
//! the two cores with the other process-pair tests; its two tests take a lock so they do not
//! share them with each other either.

use kmpc_controller::pair::ControllerEnd;
use kmpc_controller::report::{ControllerReport, CONTROLLER_REPORT_FILE};
use kmpc_plant::report::{PlantReport, PLANT_REPORT_FILE};
use kmpc_tests::{read_report, run_id, workspace_bin};
use kmpc_tools::soak::summary::{SoakSummary, SoakVerdict, SOAK_REPORT_FILE};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

static CORES: Mutex<()> = Mutex::new(());

fn soak(out: &Path, id: &str, extra: &[&str]) -> (Output, SoakSummary) {
    let output = Command::new(workspace_bin("kmpc"))
        .args(["soak", "--out"])
        .arg(out)
        .args(["--run-id", id])
        .args(extra)
        .output()
        .expect("kmpc soak starts");
    let dir = out.join(id);
    let summary = read_report(&dir.join(SOAK_REPORT_FILE));
    (output, summary)
}

#[test]
fn a_one_minute_soak_loses_nothing_misses_nothing_and_does_not_grow() {
    let _cores = CORES.lock().unwrap_or_else(|e| e.into_inner());
    let out = tempfile::tempdir().unwrap();
    let id = run_id("soak");
    // A one-minute soak has one full minute, so its p99 drift is 1 by construction; the verdict
    // would still refuse to judge it when the host stole more than 1 % of a pinned core in that
    // minute (which this shared VM does in some minutes: 18.5 % in a CI run of 2026-12-17), and
    // the test would measure the host. Losses, misses and memory are what it judges.
    let (output, report) = soak(
        out.path(),
        &id,
        &[
            "--duration",
            "60s",
            "--warmup",
            "20s",
            "--max-host-steal-pct",
            "100",
        ],
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "soak failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(report.verdict, SoakVerdict::Pass, "{stdout}");
    assert!(stdout.contains("kmpc soak: PASS"), "{stdout}");
    assert_eq!(report.lost_samples, 0);
    assert_eq!(report.deadline_misses, 0);
    assert_eq!(report.settings.run.method, "lhs-cr100");
    assert_eq!(report.settings.run.deadline_ms, 100.0);
    for (who, rss) in [
        ("plant", report.rss.plant),
        ("controller", report.rss.controller),
    ] {
        assert!(rss.baseline_kib.is_some_and(|b| b > 0), "{who}: {rss:?}");
        assert!(rss.growth_kib <= 1024, "{who}: {rss:?}");
    }
    // One long-lived pair flew every maneuver: both processes saw all of them.
    let dir = out.path().join(&id);
    let maneuvers = report.maneuvers;
    assert!(maneuvers >= 5, "{maneuvers} maneuvers in a minute");
    let plant = read_report::<PlantReport>(&dir.join(PLANT_REPORT_FILE));
    let controller = read_report::<ControllerReport>(&dir.join(CONTROLLER_REPORT_FILE));
    assert_eq!(plant.maneuvers, maneuvers);
    assert_eq!(controller.maneuvers, maneuvers);
    assert_eq!(controller.deadline.misses, 0);
    // Per-maneuver results and the per-minute table are there.
    let results = std::fs::read_to_string(dir.join("maneuver-results.csv")).unwrap();
    assert_eq!(results.lines().count() as u64, maneuvers + 1);
    let minutes = std::fs::read_to_string(dir.join("soak.csv")).unwrap();
    assert!(minutes.lines().count() >= 2, "{minutes}");
    assert!(dir.join("soak.svg").is_file());
    // The plant's step overruns, per minute and per maneuver, add up to its own total.
    let total = plant.counters.step_overruns;
    assert_eq!(report.plant_step_overruns, Some(total));
    assert_eq!(
        column_sum(&minutes, "plant_step_overruns"),
        total,
        "{minutes}"
    );
    assert_eq!(column_sum(&results, "step_overruns"), total, "{results}");
}

/// The sum of column `name` of a CSV text with a header line.
fn column_sum(csv: &str, name: &str) -> u64 {
    let mut lines = csv.lines();
    let header = lines.next().expect("a header");
    let at = header
        .split(',')
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name} in {header}"));
    lines
        .map(|l| l.split(',').nth(at).unwrap().parse::<u64>().unwrap())
        .sum()
}

#[test]
fn a_slow_controller_fails_the_soak_with_its_deadline_misses() {
    let _cores = CORES.lock().unwrap_or_else(|e| e.into_inner());
    let out = tempfile::tempdir().unwrap();
    let id = run_id("soak-slow");
    // Every 10th solve takes 150 ms longer: past the 100 ms deadline.
    let slow = [
        "--duration",
        "8s",
        "--warmup",
        "2s",
        "--inject-delay-ms",
        "150",
        "--inject-every",
        "10",
    ];
    let (output, report) = soak(out.path(), &id, &slow);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(!output.status.success(), "a FAIL exits non-zero:\n{stdout}");
    assert_eq!(report.verdict, SoakVerdict::Fail);
    let misses = report.deadline_misses;
    assert!(misses >= 1, "{report:?}");
    let expected = format!("{misses} deadline misses");
    assert!(
        report.reasons.iter().any(|r| r.contains(&expected)),
        "{:?}",
        report.reasons
    );
    assert!(stdout.contains("kmpc soak: FAIL"), "{stdout}");
}

#[test]
fn ctrl_c_stops_the_soak_and_still_writes_its_report() {
    let _cores = CORES.lock().unwrap_or_else(|e| e.into_inner());
    let out = tempfile::tempdir().unwrap();
    let id = run_id("soak-ctrlc");
    let mut soak = Command::new(workspace_bin("kmpc"))
        .args([
            "soak",
            "--duration",
            "10m",
            "--warmup",
            "2s",
            "--run-id",
            &id,
            "--out",
        ])
        .arg(out.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let dir = out.path().join(&id);
    // Wait until the plant runs (it creates its files), then give the first maneuver (6.7 s of
    // plant time) 12 s; the files are buffered, so their lines do not show progress.
    let start = Instant::now();
    while !dir.join("maneuvers.csv").is_file() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the plant did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(12));
    let kill = Command::new("kill")
        .args(["-INT", &soak.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let stopped = Instant::now();
    let status = soak.wait().unwrap();
    assert!(stopped.elapsed() < Duration::from_secs(10), "slow to stop");
    assert_eq!(status.code(), Some(130));
    let report = read_report::<SoakSummary>(&dir.join(SOAK_REPORT_FILE));
    assert!(report.interrupted);
    assert!(report.maneuvers >= 1, "{report:?}");
    assert!(report.cycles >= 60, "{report:?}");
    assert_eq!(report.lost_samples, 0);
    assert!(read_report::<PlantReport>(&dir.join(PLANT_REPORT_FILE)).interrupted);
    assert_eq!(
        read_report::<ControllerReport>(&dir.join(CONTROLLER_REPORT_FILE)).end,
        ControllerEnd::Interrupted
    );
    let minutes = std::fs::read_to_string(dir.join("soak.csv")).unwrap();
    assert_eq!(
        minutes.lines().count(),
        2,
        "one (partial) minute: {minutes}"
    );
}
