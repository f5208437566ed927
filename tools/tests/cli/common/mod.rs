//! What the `kmpc` command-line tests share: running the binary and reading its result.
// Each test binary uses a part of this module.
#![allow(dead_code)]

use std::process::{Command, Output};
use std::sync::{Mutex, MutexGuard};

/// The two cores, for the tests that need them to themselves: a real-time pair whose timing
/// they assert, a latency benchmark, or a browser beside a pair.
static CORES: Mutex<()> = Mutex::new(());

/// Holds the two cores until the guard drops (see [`CORES`]).
pub fn cores() -> MutexGuard<'static, ()> {
    CORES.lock().unwrap_or_else(|e| e.into_inner())
}

/// A run id no other test run on this machine uses at the same time (iceoryx2's services are
/// named after it and are global to the machine).
pub fn unique_run_id(tag: &str) -> String {
    format!("{tag}-{}", std::process::id())
}

/// The `kmpc` binary of this build, ready for arguments.
pub fn kmpc_command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kmpc"))
}

/// Runs `kmpc` with `args` to the end.
pub fn kmpc(args: &[&str]) -> Output {
    kmpc_command().args(args).output().expect("kmpc runs")
}

/// A finished run's stderr as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Asserts that the run succeeded (the panic shows its stdout and stderr) and returns its stdout.
pub fn expect_success(out: &Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{stdout}\n{}", stderr(out));
    stdout
}

/// The rows of a CSV file with a header, each as column name -> value.
pub fn csv_rows(path: &std::path::Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let mut reader = csv::Reader::from_path(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let header = reader.headers().unwrap().clone();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .zip(r.iter())
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}
