//! One pair configuration: a process given a value that disagrees with `pair.toml` refuses to
//! start, naming both values, before it touches the link.

use kmpc_tests::workspace_bin;
use std::process::Command;

const PAIR_TOML: &str = "run_id = \"test-pair-config\"\nscenario = \"30:22\"\nt_update = 0.1\n\
                         wake = \"event\"\npeer_timeout = 10.0\n";

fn stderr_of(bin: &str, args: &[&str]) -> String {
    let out = Command::new(workspace_bin(bin))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{bin} starts: {e}"));
    assert!(!out.status.success(), "{bin} must refuse to start");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_plant_given_another_t_update_than_the_pair_configuration_refuses_to_start() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("pair.toml"), PAIR_TOML).unwrap();
    let run_dir = dir.path().display().to_string();
    let err = stderr_of("kmpc-plant", &["--run-dir", &run_dir, "--t-update", "0.05"]);
    for part in ["t_update", "pair.toml", "says 0.1", "--t-update says 0.05"] {
        assert!(err.contains(part), "`{part}` in: {err}");
    }
    assert!(
        !dir.path().join("trajectory.csv").exists(),
        "refused before any file"
    );
}

#[test]
fn a_controller_whose_configuration_has_another_t_update_refuses_to_start() {
    let dir = tempfile::tempdir().unwrap();
    let pair = dir.path().join("pair.toml");
    std::fs::write(&pair, PAIR_TOML).unwrap();
    let config = dir.path().join("controller.toml");
    let text = toml_with_t_update(0.2);
    std::fs::write(&config, text).unwrap();
    let err = stderr_of(
        "kmpc-controller",
        &[
            "--run-dir",
            &dir.path().display().to_string(),
            "--pair-config",
            &pair.display().to_string(),
            "--config",
            &config.display().to_string(),
        ],
    );
    for part in [
        "t_update",
        "says 0.1",
        "controller.toml's ocp.t_update says 0.2",
    ] {
        assert!(err.contains(part), "`{part}` in: {err}");
    }
}

/// The default controller configuration with `ocp.t_update` set.
fn toml_with_t_update(t_update: f64) -> String {
    let mut config = kmpc_controller::config::MpcConfig::default();
    config.ocp.t_update = t_update;
    toml::to_string(&config).expect("the configuration serialises")
}
