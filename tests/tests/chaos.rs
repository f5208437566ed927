//! The chaos soak in CI's short version: `kmpc soak --chaos` with a fault every 7 s for 75 s
//! (each kind twice: kill -9 with a restart, bad plans, bad states, a SCHED_FIFO hog, SIGSTOP)
//! must PASS with every fault explained and survived; the same soak of a deliberately broken
//! controller (one that solves on the states it rejects) must FAIL and say why; bad chaos
//! options are refused before anything runs.
//!
//! Its own test binary (cargo runs test binaries one after the other, so the soaks do not share
//! the two cores with the other process-pair tests); the two soaks take a lock.

use kmpc_tests::{read_report, run_id, workspace_bin};
use kmpc_tools::soak::chaos::schedule::read_schedule;
use kmpc_tools::soak::chaos::FaultKind;
use kmpc_tools::soak::summary::{SoakSummary, SoakVerdict, SOAK_REPORT_FILE};
use std::path::Path;
use std::process::{Command, Output};
use std::sync::Mutex;

static CORES: Mutex<()> = Mutex::new(());

fn soak(out: &Path, id: &str, extra: &[&str]) -> Output {
    Command::new(workspace_bin("kmpc"))
        .args(["soak", "--chaos", "--out"])
        .arg(out)
        .args([
            "--run-id",
            id,
            "--warmup",
            "5s",
            "--max-host-steal-pct",
            "100",
        ])
        .args(extra)
        .output()
        .expect("kmpc soak starts")
}

fn text(output: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

#[test]
fn a_short_chaos_soak_survives_every_kind_of_fault_and_explains_all_it_caused() {
    let _cores = CORES.lock().unwrap_or_else(|e| e.into_inner());
    let out = tempfile::tempdir().unwrap();
    let id = run_id("chaos");
    let args = [
        "--duration",
        "75s",
        "--chaos-every",
        "7s",
        "--chaos-after",
        "5s",
    ];
    let output = soak(out.path(), &id, &args);
    let printed = text(&output);
    let dir = out.path().join(&id);
    let report: SoakSummary = read_report(&dir.join(SOAK_REPORT_FILE));
    assert!(output.status.success(), "{printed}\n{:?}", report.reasons);
    assert_eq!(report.verdict, SoakVerdict::Pass, "{:?}", report.reasons);
    assert!(printed.contains("kmpc soak: PASS"), "{printed}");
    let chaos = report.chaos.expect("a chaos part");
    // Slots [5 + 7 i, 12 + 7 i) up to 75 s: ten faults, each kind twice.
    assert_eq!(chaos.faults.len(), 10);
    for kind in FaultKind::ALL {
        let n = chaos
            .faults
            .iter()
            .filter(|f| f.kind == kind.name())
            .count();
        assert_eq!(n, 2, "{kind:?}");
    }
    assert!(chaos.faults.iter().all(|f| f.ok), "{:?}", chaos.faults);
    assert_eq!(chaos.restarts, 2);
    assert!(chaos.worst_rejoin_ms.is_some_and(|ms| ms <= 1000.0));
    // Every injected sample was rejected by its target and counted.
    assert!(chaos.injected[0] >= 8, "{:?}", chaos.injected);
    assert_eq!(chaos.injected[0], chaos.injected[1]);
    assert_eq!(chaos.unexplained, Default::default());
    assert!(chaos.shared_memory.left_behind.is_empty());
    // Three controller instances; the plant flew every maneuver on one link.
    assert_eq!(chaos.controller_instances.len(), 3);
    assert!(report.rss.plant.growth_kib <= 1024, "{:?}", report.rss);
    // The kills and stops cost the plant plans: the watchdog tripped in their windows.
    let tripped = chaos.faults.iter().filter(|f| f.watchdog_trips > 0).count();
    assert!(tripped >= 2, "{:?}", chaos.faults);
    for file in [
        "faults.csv",
        "chaos-schedule.csv",
        "chaos-faults.csv",
        "chaos-timeline.svg",
        "plant-rejections.csv",
        "plant-watchdog.csv",
        "controller-rejections.csv",
        "controller-cycles-restart-2.csv",
    ] {
        assert!(dir.join(file).is_file(), "{file}");
    }
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("Each fault and what it caused"));
    // The schedule it wrote reads back as the faults it carried out.
    let schedule = read_schedule(&dir.join("chaos-schedule.csv"), 75.0).unwrap();
    assert_eq!(schedule.len(), chaos.faults.len());
    for (planned, done) in schedule.iter().zip(&chaos.faults) {
        assert_eq!(planned.kind.name(), done.kind);
        assert!(
            (planned.at_s - done.at_s).abs() < 0.1,
            "{planned:?} {done:?}"
        );
    }
}

#[test]
fn a_controller_that_ignores_validation_fails_the_chaos_soak() {
    let _cores = CORES.lock().unwrap_or_else(|e| e.into_inner());
    let out = tempfile::tempdir().unwrap();
    let id = run_id("chaos-broken");
    let broken = workspace_bin("kmpc-controller-ignoring-validation");
    let broken = broken.display().to_string();
    let args = [
        "--duration",
        "25s",
        "--chaos-faults",
        "bad-states",
        "--chaos-every",
        "6s",
        "--chaos-after",
        "4s",
        "--controller-program",
        &broken,
    ];
    let output = soak(out.path(), &id, &args);
    let printed = text(&output);
    assert!(
        !output.status.success(),
        "a FAIL exits non-zero:\n{printed}"
    );
    let report: SoakSummary = read_report(&out.path().join(&id).join(SOAK_REPORT_FILE));
    assert_eq!(report.verdict, SoakVerdict::Fail);
    let reasons = report.reasons.join("\n");
    assert!(
        reasons.contains("injected samples acted on"),
        "the broken controller must be caught solving on injected states:\n{reasons}"
    );
    assert!(printed.contains("kmpc soak: FAIL"), "{printed}");
}

#[test]
fn bad_chaos_options_are_refused_before_anything_runs() {
    let out = tempfile::tempdir().unwrap();
    let schedule = out.path().join("schedule.csv");
    std::fs::write(&schedule, "at_s,kind,duration_s\n5,nap,1\n").unwrap();
    let schedule = schedule.display().to_string();
    let cases: [(&[&str], &str); 4] = [
        (&["--chaos-every", "3s"], "at least 7 s"),
        (&["--chaos-schedule", &schedule], "unknown fault kind `nap`"),
        (&["--chaos-faults", "kill,nap"], "invalid value 'nap'"),
        (
            &["--max-rejoin-ms", "0"],
            "--max-rejoin-ms must be positive",
        ),
    ];
    for (i, (extra, want)) in cases.iter().enumerate() {
        let id = format!("{}-{i}", run_id("chaos-bad"));
        let output = soak(out.path(), &id, extra);
        let printed = text(&output);
        assert!(!output.status.success(), "{extra:?}: {printed}");
        assert!(printed.contains(want), "{extra:?}: {printed}");
        assert!(
            !out.path().join(&id).exists(),
            "{extra:?} left a run directory"
        );
    }
}
