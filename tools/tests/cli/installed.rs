//! An installed `kmpc` works from any directory: the standard models, the parameter set and the
//! default configuration travel inside the binary, and the binary names no directory of the
//! machine it was built on.

use crate::common::expect_success;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Copies this build's `kmpc` alone into a fresh directory, as `cargo install` would, and returns
/// the directory with the copy's path.
fn installed_copy() -> (tempfile::TempDir, PathBuf) {
    let bin = tempfile::tempdir().unwrap();
    let copy = bin.path().join("kmpc");
    std::fs::copy(env!("CARGO_BIN_EXE_kmpc"), &copy).unwrap();
    (bin, copy)
}

/// The copy run with `args` in the empty directory `cwd`, without `KMPC_MODELS`.
fn run_in(cwd: &Path, kmpc: &Path, args: &[&str]) -> String {
    let out = Command::new(kmpc)
        .args(args)
        .current_dir(cwd)
        .env_remove("KMPC_MODELS")
        .output()
        .expect("the installed kmpc runs");
    expect_success(&out)
}

#[test]
fn an_installed_kmpc_runs_a_lockstep_pair_and_a_sweep_in_an_empty_directory() {
    let (_bin, kmpc) = installed_copy();
    let cwd = tempfile::tempdir().unwrap();
    let id = format!("installed-{}", std::process::id());
    let stdout = run_in(
        cwd.path(),
        &kmpc,
        &["run", "--clock", "lockstep", "--run-id", &id],
    );
    assert!(stdout.contains("result: PASS"), "{stdout}");
    assert!(cwd
        .path()
        .join("runs")
        .join(&id)
        .join("report.json")
        .is_file());

    run_in(
        cwd.path(),
        &kmpc,
        &["sweep", "--methods", "lhs-cr70,ltf", "--resolution", "2x2"],
    );
    let runs = std::fs::read_to_string(cwd.path().join("sweep-out/runs.csv")).unwrap();
    // A header and 2 methods x 4 points.
    assert_eq!(runs.lines().count(), 1 + 8, "{runs}");
}

/// Every occurrence of `needle` in `haystack`.
fn occurrences(haystack: &[u8], needle: &[u8]) -> usize {
    haystack
        .windows(needle.len())
        .filter(|w| *w == needle)
        .count()
}

#[test]
fn the_binary_names_no_directory_of_the_build_machine() {
    let binary = std::fs::read(env!("CARGO_BIN_EXE_kmpc")).unwrap();
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut paths = vec![workspace.to_path_buf()];
    if let Some(home) = std::env::var_os("CARGO_HOME") {
        paths.push(PathBuf::from(home));
    } else if let Some(home) = std::env::var_os("HOME") {
        paths.push(Path::new(&home).join(".cargo"));
    }
    for path in paths {
        let text = path.to_string_lossy();
        let found = occurrences(&binary, text.as_bytes());
        assert_eq!(found, 0, "the kmpc binary names {text} {found} times");
    }
}
