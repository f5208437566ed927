//! `kmpc bench-ipc` end to end: a short run of two wake-up modes writes its report with the
//! latency of every sample and, from the echoing child, which part of its wait found each state.

use crate::common::{expect_success, kmpc_command};
use kmpc_tools::bench_ipc::{IpcLatencyReport, IPC_LATENCY_FILE};

#[test]
fn a_short_bench_reports_latencies_and_what_found_each_state() {
    let _cores = crate::common::cores();
    let out = tempfile::tempdir().unwrap();
    let samples = 60u64;
    let run = kmpc_command()
        .args(["bench-ipc", "--wake", "poll,event", "--samples"])
        .arg(samples.to_string())
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = expect_success(&run);
    let report: IpcLatencyReport =
        kmpc_link::run_dir::read_json(&out.path().join(IPC_LATENCY_FILE))
            .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(report.results.len(), 2 * 3, "three summaries per mode");
    for result in &report.results {
        assert_eq!(result.summary.count, samples, "{result:?}");
    }
    let found = &report.found_by;
    let count = |wake: &str, by: &str| -> u64 {
        *found
            .get(wake)
            .and_then(|counts| counts.get(by))
            .unwrap_or_else(|| panic!("no found_by count {wake}.{by}: {found:?}"))
    };
    for wake in ["poll", "event"] {
        let total: u64 = ["pending", "spin", "approach", "event"]
            .iter()
            .map(|by| count(wake, by))
            .sum();
        assert_eq!(total, samples, "every state counted once: {found:?}");
        assert_eq!(
            count(wake, "approach"),
            0,
            "only hybrid approaches: {found:?}"
        );
    }
    // Poll never sleeps on the event; event never spins.
    assert_eq!(count("poll", "event"), 0, "{found:?}");
    assert_eq!(count("event", "spin"), 0, "{found:?}");
    assert!(
        stdout.contains("poll     states found by: ")
            && stdout.contains("event    states found by: "),
        "{stdout}"
    );
}
