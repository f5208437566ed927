//! The controller configuration: the shipped file is the default, and bad values are refused with
//! a message that names the key.

use kmpc_controller::config::{MpcConfig, QpBackend, DEFAULT_CONFIG_TOML};

fn refused(edit: (&str, &str)) -> String {
    let text = DEFAULT_CONFIG_TOML.replacen(edit.0, edit.1, 1);
    assert_ne!(
        text, DEFAULT_CONFIG_TOML,
        "the edit {edit:?} must change the file"
    );
    MpcConfig::from_toml_str(&text, "test.toml")
        .expect_err("must be refused")
        .to_string()
}

#[test]
fn shipped_file_is_the_default_and_matches_design() {
    let on_disk =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/kmpc.toml")).unwrap();
    assert_eq!(
        MpcConfig::from_toml_str(&on_disk, "config/kmpc.toml").unwrap(),
        MpcConfig::default()
    );
    let c = MpcConfig::default();
    assert_eq!((c.steps(), c.steps_per_update()), (30, 1));
    let w = c.ocp.weights;
    assert_eq!(
        (w.delta, w.ax, w.y, w.psi, w.slack),
        (1.0, 0.01, 0.1, 1.0, 1e4)
    );
    assert_eq!(
        (
            c.ocp.psi_max,
            c.ocp.tube_margin,
            c.ocp.window_padding,
            c.ocp.move_block
        ),
        (0.5, 0.05, 3.0, 1)
    );
}

#[test]
fn bad_values_are_refused_with_the_key() {
    let cases = [
        (("dt = 0.1 ", "dt = 0.07 "), "key `ocp.horizon`"),
        (
            ("t_update = 0.1 ", "t_update = 0.15 "),
            "key `ocp.t_update`",
        ),
        (("t_update = 0.1 ", "t_update = 4.0 "), "key `ocp.t_update`"),
        (("psi_max = 0.5 ", "psi_max = 2.0 "), "key `ocp.psi_max`"),
        (("delta = 1.0 ", "delta = 0.0 "), "key `ocp.weights.delta`"),
        (("y = 0.1 ", "y = -0.1 "), "key `ocp.weights.y`"),
        (("horizon = 3.0 ", "horizon = nan "), "key `ocp.horizon`"),
        (("max_iter = 50 ", "max_iter = 0 "), "key `solver.max_iter`"),
        (
            ("move_block = 1 ", "move_block = 0 "),
            "key `ocp.move_block`",
        ),
        (
            ("move_block = 1 ", "move_block = 31 "),
            "key `ocp.move_block`",
        ),
        (
            ("free_moves = 0 ", "free_moves = 31 "),
            "key `ocp.free_moves`",
        ),
    ];
    for (edit, key) in cases {
        let message = refused(edit);
        assert!(
            message.starts_with("test.toml: ") && message.contains(key),
            "{edit:?}: {message}"
        );
    }
}

#[test]
fn unknown_and_missing_keys_are_refused() {
    let message = refused(("[solver]", "[solver]\nwarm_start = true"));
    assert!(message.contains("unknown field `warm_start`"), "{message}");
    let message = refused(("u_min = 1.0 ", "# u_min removed "));
    assert!(message.contains("missing field `u_min`"), "{message}");
}

#[test]
fn t_update_may_be_shorter_than_the_prediction_step() {
    for (t_update, steps) in [(0.02, 0), (0.05, 0), (0.1, 1), (0.3, 3)] {
        let text =
            DEFAULT_CONFIG_TOML.replace("t_update = 0.1 ", &format!("t_update = {t_update} "));
        let c = MpcConfig::from_toml_str(&text, "test").unwrap();
        assert_eq!(c.steps_per_update(), steps, "t_update {t_update}");
    }
}

#[test]
fn the_backend_is_active_set_or_clarabel_and_active_set_settings_are_checked() {
    let c = MpcConfig::default();
    assert_eq!(c.solver.backend, QpBackend::ActiveSet);
    let text = DEFAULT_CONFIG_TOML.replace("backend = \"active-set\"", "backend = \"clarabel\"");
    let c = MpcConfig::from_toml_str(&text, "test").unwrap();
    assert_eq!(c.solver.backend, QpBackend::Clarabel);
    let text = DEFAULT_CONFIG_TOML.replace("backend = \"active-set\"", "backend = \"qpoases\"");
    let err = MpcConfig::from_toml_str(&text, "test")
        .unwrap_err()
        .to_string();
    assert!(err.contains("qpoases") && err.contains("backend"), "{err}");
    let text = DEFAULT_CONFIG_TOML.replace("max_iter = 200 ", "max_iter = 0 ");
    let err = MpcConfig::from_toml_str(&text, "x.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("x.toml") && err.contains("active_set.max_iter"),
        "{err}"
    );
    assert_eq!("clarabel".parse::<QpBackend>(), Ok(QpBackend::Clarabel));
    assert!("x"
        .parse::<QpBackend>()
        .unwrap_err()
        .contains("unknown QP backend `x`"));
}

#[test]
fn the_schedule_section_is_optional_checked_and_its_defaults_are_the_shipped_ones() {
    use kmpc_controller::config::{ScheduleConfig, ScheduleVariable};
    assert_eq!(MpcConfig::default().schedule, ScheduleConfig::default());
    // A file written before the section existed loads with the defaults.
    let start = DEFAULT_CONFIG_TOML.find("\n[schedule]").unwrap() + 1;
    let old = &DEFAULT_CONFIG_TOML[..start];
    assert_eq!(
        MpcConfig::from_toml_str(old, "old.toml").unwrap(),
        MpcConfig::default()
    );
    assert_eq!(
        MpcConfig::default().schedule.variable,
        ScheduleVariable::HorizonMax
    );
    let text = DEFAULT_CONFIG_TOML.replace("variable = \"horizon-max\"", "variable = \"current\"");
    let c = MpcConfig::from_toml_str(&text, "test").unwrap();
    assert_eq!(c.schedule.variable, ScheduleVariable::Current);
    for (edit, key) in [
        (("cr_lo = 40.0 ", "cr_lo = 45.0 "), "key `schedule.cr_lo`"),
        (("cr_hi = 100.0 ", "cr_hi = 40.0 "), "key `schedule.cr_hi`"),
        (
            ("alpha_hi = 0.37 ", "alpha_hi = 0.1 "),
            "key `schedule.alpha_hi`",
        ),
        (
            ("alpha_lo = 0.19 ", "alpha_lo = -1.0 "),
            "key `schedule.alpha_lo`",
        ),
        (
            ("subdivisions = 8 ", "subdivisions = 0 "),
            "key `schedule.subdivisions`",
        ),
    ] {
        let message = refused(edit);
        assert!(message.contains(key), "{edit:?}: {message}");
    }
}
