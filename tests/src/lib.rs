//! Integration tests of the kmpc workspace live in `tests/`; this library holds what they share:
//! finding the workspace binaries and running the process pair.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace binary `name` (`kmpc`, `kmpc-plant`, `kmpc-controller`) of the profile this test
/// was built with: `target/<profile>/<name>`, next to the `deps/` directory of the running test.
/// `cargo test --workspace` builds all three (their packages have integration tests); after
/// `cargo test -p kmpc-tests` alone, run `cargo build` with the same profile first.
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its executable");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("tests run from target/<profile>/deps");
    let bin = profile_dir.join(name);
    assert!(
        bin.is_file(),
        "{} is missing: build the workspace binaries with this profile first \
         (`cargo build --release`, or `cargo test --workspace --release`)",
        bin.display()
    );
    bin
}

/// A run id unique to this test process and `tag`, so tests can run in parallel.
pub fn run_id(tag: &str) -> String {
    format!("test-{tag}-{}", std::process::id())
}

/// Runs `kmpc-plant` and `kmpc-controller` of run `run_id` in `dir` with their extra options;
/// returns both outputs (plant, controller) after both exited.
pub fn run_pair(run_id: &str, dir: &Path, plant: &[&str], controller: &[&str]) -> (Output, Output) {
    let common = |cmd: &mut Command| {
        cmd.arg("--run-id")
            .arg(run_id)
            .arg("--run-dir")
            .arg(dir)
            .arg("--peer-timeout")
            .arg("20");
    };
    let mut p = Command::new(workspace_bin("kmpc-plant"));
    common(&mut p);
    p.args(plant);
    let mut c = Command::new(workspace_bin("kmpc-controller"));
    common(&mut c);
    c.args(controller);
    let p = p
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("kmpc-plant starts");
    let c = c
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("kmpc-controller starts");
    let c = c.wait_with_output().expect("kmpc-controller ends");
    let p = p.wait_with_output().expect("kmpc-plant ends");
    for (name, out) in [("plant", &p), ("controller", &c)] {
        assert!(
            out.status.success(),
            "{name} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    (p, c)
}

/// The rows of a `trajectory.csv` (header `t,x,y,r,V,psi,U,a_x,delta_f,watchdog`) as numbers:
/// the first nine columns (the watchdog mode: [`read_watchdog_modes`]).
pub fn read_trajectory(path: &Path) -> Vec<[f64; 9]> {
    read_rows(path)
        .into_iter()
        .map(|v| v[..9].try_into().expect("9 columns"))
        .collect()
}

/// The `watchdog` column of a `trajectory.csv` (0 normal, 1 stale plan, 2 fallback).
pub fn read_watchdog_modes(path: &Path) -> Vec<u8> {
    read_rows(path).into_iter().map(|v| v[9] as u8).collect()
}

fn read_rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).expect("the trajectory exists");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x,y,r,V,psi,U,a_x,delta_f,watchdog"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("a number")).collect();
            assert_eq!(v.len(), 10, "10 columns: {l}");
            v
        })
        .collect()
}

/// Reads a JSON report.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("valid JSON")
}
