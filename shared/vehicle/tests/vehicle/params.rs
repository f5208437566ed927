//! Parameter loading and validation: the shipped file equals the compiled-in set, and every
//! kind of bad value is refused with a message that names the key.

use kmpc_vehicle::params::{ParamError, Params, HMMWV_TOML};
use std::path::Path;

/// The shipped file with `from` (a whole line's text, unique in the file) replaced by `to`.
fn edited(from: &str, to: &str) -> String {
    let mut lines: Vec<String> = HMMWV_TOML.lines().map(str::to_string).collect();
    let hits: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].trim_start().starts_with(from))
        .collect();
    assert_eq!(hits.len(), 1, "`{from}` must start exactly one line");
    lines[hits[0]] = to.to_string();
    lines.join("\n")
}

fn refused(text: &str) -> String {
    match Params::from_toml_str(text, "test.toml") {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_file_equals_the_compiled_in_set() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("params/hmmwv.toml");
    let from_file = Params::load(&root).expect("the shipped file loads");
    assert_eq!(from_file, Params::hmmwv());
    // And both are the design's numbers.
    let p = Params::hmmwv();
    let v = p.vehicle;
    assert_eq!((v.m, v.izz, v.la, v.lb), (2688.7, 4110.1, 1.5775, 1.7245));
    assert_eq!((v.fzf0, v.fzr0, v.kzx), (13680.0, 12696.0, 806.0));
    assert_eq!(
        (p.pacejka.fz0, p.pacejka.pky1, p.pacejka.pvy2),
        (35000.0, -10.289, -0.010365)
    );
    assert_eq!((p.linear_tire.caf, p.linear_tire.car), (-84138.0, -78126.0));
    // The design gives the rounded value, not pi/6 itself.
    assert_eq!(p.actuator.delta_max.to_string(), "0.5236");
    assert_eq!(p.actuator.ax_min_coeffs[3], -3.55886697370079);
}

#[test]
fn actuator_limits_match_design_values() {
    let a = Params::hmmwv().actuator;
    // The design: about +1.2 / -4.3 m/s^2 at 15 m/s, +0.6 / -4.7 at 29 m/s.
    assert!((a.ax_max(15.0) - 1.2).abs() < 0.05 && (a.ax_min(15.0) - -4.3).abs() < 0.05);
    assert!((a.ax_max(29.0) - 0.6).abs() < 0.05 && (a.ax_min(29.0) - -4.7).abs() < 0.05);
    assert!(a.check(20.0, 0.0, 0.5).is_ok());
    assert!(a
        .check(20.0, 0.0, 0.53)
        .unwrap_err()
        .contains("steering limit"));
    assert!(a.check(20.0, -6.0, 0.0).unwrap_err().contains("a_x = -6"));
    assert!(a
        .check(20.0, f64::NAN, 0.0)
        .unwrap_err()
        .contains("not finite"));
}

#[test]
fn unknown_key_is_refused() {
    let msg = refused(&edited("kzx", "kzx = 806.0\nwheelbase = 3.3"));
    assert!(msg.starts_with("test.toml: "), "{msg}");
    assert!(msg.contains("unknown field `wheelbase`"), "{msg}");
    let msg = refused(&format!("{HMMWV_TOML}\n[aero]\ncd = 0.4\n"));
    assert!(msg.contains("unknown field `aero`"), "{msg}");
}

#[test]
fn missing_key_is_refused() {
    // The parser names the missing key and shows the table it is missing from.
    let msg = refused(&edited("izz", ""));
    assert!(msg.starts_with("test.toml: "), "{msg}");
    assert!(
        msg.contains("missing field `izz`") && msg.contains("[vehicle]"),
        "{msg}"
    );
    let msg = refused(&edited("pvy2", ""));
    assert!(
        msg.contains("missing field `pvy2`") && msg.contains("[pacejka]"),
        "{msg}"
    );
}

#[test]
fn wrong_type_is_refused() {
    // The parser quotes the offending line, which names the key.
    let msg = refused(&edited("m =", "m = \"heavy\""));
    assert!(msg.starts_with("test.toml: "), "{msg}");
    assert!(
        msg.contains("m = \"heavy\"") && msg.contains("invalid type: string"),
        "{msg}"
    );
    let msg = refused(&edited("delta_max", "delta_max = [0.5]"));
    assert!(
        msg.contains("delta_max = [0.5]") && msg.contains("invalid type"),
        "{msg}"
    );
}

#[test]
fn non_finite_value_is_refused() {
    let msg = refused(&edited("izz", "izz = nan"));
    assert!(
        msg.contains("test.toml: key `vehicle.izz` = NaN: must be a finite number"),
        "{msg}"
    );
    let msg = refused(&edited("pky2", "pky2 = inf"));
    assert!(msg.contains("key `pacejka.pky2` = inf"), "{msg}");
    let msg = refused(&edited(
        "ax_max_coeffs",
        "ax_max_coeffs = [0.0, 0.0, -inf, 1.0]",
    ));
    assert!(msg.contains("key `actuator.ax_max_coeffs[2]`"), "{msg}");
}

#[test]
fn negative_mass_is_refused() {
    let msg = refused(&edited("m =", "m = -2688.7"));
    assert!(
        msg.contains("key `vehicle.m` = -2688.7: must be positive"),
        "{msg}"
    );
}

#[test]
fn zero_wheelbase_is_refused() {
    let text = edited("la", "la = 0.0");
    let text = text.replace("lb = 1.7245", "lb = 0.0");
    let msg = refused(&text);
    assert!(
        msg.contains("key `vehicle.la` = 0: must be positive"),
        "{msg}"
    );
    // Either arm alone at zero is refused as well.
    let msg = refused(&edited("lb", "lb = 0.0"));
    assert!(msg.contains("key `vehicle.lb`"), "{msg}");
}

#[test]
fn impossible_signs_and_limits_are_refused() {
    for (line, key) in [
        ("izz", "vehicle.izz"),
        ("fzf0", "vehicle.fzf0"),
        ("kzx", "vehicle.kzx"),
        ("pky1", "pacejka.pky1"),
        ("caf", "linear_tire.caf"),
        ("delta_max", "actuator.delta_max"),
    ] {
        let bad = if line == "pky1" || line == "caf" {
            "10.0"
        } else {
            "-1.0"
        };
        let msg = refused(&edited(line, &format!("{line} = {bad}")));
        assert!(msg.contains(&format!("key `{key}`")), "{line}: {msg}");
    }
    let msg = refused(&edited("delta_max", "delta_max = 2.0"));
    assert!(
        msg.contains("actuator.delta_max") && msg.contains("pi/2"),
        "{msg}"
    );
    // Braking limit above the traction limit somewhere in the speed range.
    let msg = refused(&edited(
        "ax_min_coeffs",
        "ax_min_coeffs = [0.0, 0.0, 0.0, 5.0]",
    ));
    assert!(
        msg.contains("actuator.ax_min_coeffs") && msg.contains("a_x,min >= a_x,max"),
        "{msg}"
    );
    let msg = refused(&edited("speed_range", "speed_range = [10.0, 5.0]"));
    assert!(msg.contains("actuator.speed_range"), "{msg}");
}

#[test]
fn missing_file_names_the_path() {
    let err = Params::load(Path::new("/nonexistent/kmpc.toml")).unwrap_err();
    assert!(matches!(err, ParamError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/kmpc.toml"), "{err}");
}
