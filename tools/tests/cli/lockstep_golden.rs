//! The lockstep pair reproduces, byte for byte, the trajectory recorded before the redesign of
//! issue #15 (`results/redesign-verdicts/`), on the Clarabel backend of that time.

use crate::common::{expect_success, kmpc_command};
use std::path::Path;

#[test]
fn the_lockstep_trajectory_on_clarabel_equals_the_one_recorded_before_the_redesign() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let golden =
        root.join("results/redesign-verdicts/lockstep-30-22-lhs-cr100-clarabel-trajectory.csv");
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("clarabel.toml");
    let shipped = kmpc_controller::config::DEFAULT_CONFIG_TOML;
    let text = shipped.replacen("backend = \"active-set\"", "backend = \"clarabel\"", 1);
    assert_ne!(text, shipped, "the shipped configuration names its backend");
    std::fs::write(&config, text).unwrap();
    let id = format!("golden-{}", std::process::id());
    let out = kmpc_command()
        .args(["run", "--clock", "lockstep", "--run-id", &id])
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    expect_success(&out);
    let fresh = std::fs::read(dir.path().join(&id).join("trajectory.csv")).unwrap();
    let recorded = std::fs::read(&golden).unwrap();
    assert!(
        fresh == recorded,
        "the lockstep trajectory differs from {}",
        golden.display()
    );
}
