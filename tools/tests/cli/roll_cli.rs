//! `kmpc sweep --plant roll` (issue #21): the wheel-lift verdicts and the roll columns on both
//! shipped roll sets, LL-MPC's load-transfer bound (on by default, `--ltr-max 0` switches it
//! off), and the refusals of a set without a `[roll]` section and of a bad threshold or bound.

use crate::common::{csv_rows, expect_success, kmpc, stderr};
use std::path::{Path, PathBuf};

/// The shipped worst-case roll set.
fn worst_case() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/vehicle/params/hmmwv-roll-worst.toml")
}

/// Runs LL-MPC over the frontier grid's four corners on `plant` with `extra` options; returns
/// the rows and the summary.
fn corners(
    dir: &Path,
    plant: &str,
    extra: &[&str],
) -> (Vec<std::collections::BTreeMap<String, String>>, String) {
    let out = dir.join(format!(
        "{plant}{}",
        extra.join("").replace(['/', '.', '-'], "")
    ));
    let mut args = vec![
        "sweep",
        "--plant",
        plant,
        "--methods",
        "ll",
        "--grid",
        "frontier",
        "--resolution",
        "2x2",
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    expect_success(&kmpc(&args));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    (csv_rows(&out.join("runs.csv")), summary)
}

#[test]
fn the_roll_plant_fails_runs_on_wheel_lift_and_reports_ltr_and_roll() {
    let dir = tempfile::tempdir().unwrap();
    let worst = worst_case();
    let (rows, summary) = corners(dir.path(), "roll", &["--params", worst.to_str().unwrap()]);
    assert_eq!(rows.len(), 4);
    for r in &rows {
        for column in ["ltr_front_max", "ltr_rear_max", "roll_max"] {
            assert!(!r[column].is_empty(), "{column} in {r:?}");
        }
        // The quasi-static model has no roll states.
        assert_eq!(r["roll_max"], "0.0000");
    }
    // At 40 m/s with 10 m to the gate the worst-case HMMWV lifts its rear inner wheel.
    let hard = rows
        .iter()
        .find(|r| r["l_obs1"] == "10" && r["u0"] == "40")
        .unwrap();
    assert_eq!(hard["failure"], "wheel-lift", "{hard:?}");
    assert!(hard["failure_detail"].contains("axle LTR"), "{hard:?}");
    assert!(hard["ltr_rear_max"].parse::<f64>().unwrap() >= 1.0);
    assert!(
        summary.contains("\"wheel_lifts\"") && summary.contains("\"ltr_max\""),
        "{summary}"
    );

    // The nominal (dynamic) set: a gentle corner keeps every wheel down and the body rolls.
    let (rows, _) = corners(dir.path(), "roll", &[]);
    let easy = rows
        .iter()
        .find(|r| r["l_obs1"] == "45" && r["u0"] == "15")
        .unwrap();
    assert_eq!(easy["pass"], "true", "{easy:?}");
    let ltr: f64 = easy["ltr_rear_max"].parse().unwrap();
    let roll: f64 = easy["roll_max"].parse().unwrap();
    assert!(ltr > 0.05 && ltr < 1.0 && roll > 0.0, "{easy:?}");
    // A threshold of 0.05 turns that pass into a wheel lift.
    let (rows, _) = corners(dir.path(), "roll", &["--wheel-lift-ltr", "0.05"]);
    assert!(
        rows.iter().all(|r| r["failure"] == "wheel-lift"),
        "{rows:?}"
    );

    // The planar plant leaves the columns empty and its summary has no wheel lifts.
    let (rows, summary) = corners(dir.path(), "planar", &[]);
    assert!(rows.iter().all(|r| r["ltr_rear_max"].is_empty()));
    assert!(!summary.contains("wheel_lifts"), "{summary}");
}

#[test]
fn a_roll_sweep_refuses_parameters_without_a_roll_section_and_a_bad_threshold() {
    let dir = tempfile::tempdir().unwrap();
    let planar = dir.path().join("planar.toml");
    let text = std::fs::read_to_string(worst_case()).unwrap();
    std::fs::write(&planar, text.split("\n[roll]\n").next().unwrap()).unwrap();
    let never = dir.path().join("never");
    let base = [
        "sweep",
        "--methods",
        "ll",
        "--resolution",
        "1x1",
        "--out",
        never.to_str().unwrap(),
    ];
    let cases: [(&[&str], &str); 4] = [
        (
            &["--plant", "roll", "--params", planar.to_str().unwrap()],
            "no [roll] section",
        ),
        (
            &["--plant", "roll", "--wheel-lift-ltr", "0"],
            "--wheel-lift-ltr 0: must be in (0, 1]",
        ),
        (
            &["--plant", "roll", "--wheel-lift-ltr", "1.5"],
            "--wheel-lift-ltr 1.5: must be in (0, 1]",
        ),
        (
            &["--plant", "roll", "--ltr-max", "1.5"],
            "--ltr-max: key `ocp.ltr_max` = 1.5: must be at most 1",
        ),
    ];
    for (extra, want) in cases {
        let out = kmpc(&[&base[..], extra].concat());
        assert!(!out.status.success(), "{extra:?} was accepted");
        assert!(stderr(&out).contains(want), "{extra:?}: {}", stderr(&out));
    }
    assert!(!never.exists(), "a refused sweep wrote its directory");
    // A threshold needs the roll plant.
    let out = kmpc(&[&base[..], &["--wheel-lift-ltr", "0.9"]].concat());
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("needs --plant roll"),
        "{}",
        stderr(&out)
    );
}

/// On the worst case the roll-aware LL-MPC keeps the wheels down at both 45 m corners with its
/// default bound, and lifts one at both without it (`--ltr-max 0`, the "without the bound" study)
/// and with its planar model (`--planar-models`, which the sweep's settings record); that flag
/// is refused on the planar plant.
#[test]
fn ll_mpc_has_the_ltr_bound_by_default_and_ltr_max_0_switches_it_off() {
    let dir = tempfile::tempdir().unwrap();
    let worst = worst_case();
    let params = ["--params", worst.to_str().unwrap()];
    let (bounded, _) = corners(dir.path(), "roll", &params);
    let (free, _) = corners(
        dir.path(),
        "roll",
        &[&params[..], &["--ltr-max", "0"]].concat(),
    );
    let at = |rows: &[std::collections::BTreeMap<String, String>], u0: &str| {
        rows.iter()
            .find(|r| r["l_obs1"] == "45" && r["u0"] == u0)
            .unwrap()
            .clone()
    };
    let planar_args = [&params[..], &["--planar-models"]].concat();
    let (planar, _) = corners(dir.path(), "roll", &planar_args);
    for u0 in ["15", "40"] {
        let (b, f, p) = (at(&bounded, u0), at(&free, u0), at(&planar, u0));
        assert_eq!(b["pass"], "true", "bounded: {b:?}");
        assert!(b["ltr_rear_max"].parse::<f64>().unwrap() < 1.0, "{b:?}");
        assert_eq!(f["failure"], "wheel-lift", "unbounded: {f:?}");
        assert_eq!(p["failure"], "wheel-lift", "planar model: {p:?}");
    }
    let manifest = dir
        .path()
        .join(format!(
            "roll{}",
            planar_args.join("").replace(['/', '.', '-'], "")
        ))
        .join("sweep.json");
    let text = std::fs::read_to_string(&manifest).unwrap_or_else(|e| panic!("{manifest:?}: {e}"));
    assert!(text.contains("quasi-static), planar models"), "{text}");
    let refused = dir.path().join("refused");
    let o = kmpc(&[
        "sweep",
        "--planar-models",
        "--methods",
        "ll",
        "--resolution",
        "2x2",
        "--out",
        refused.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("--planar-models: needs --plant roll"),
        "{}",
        stderr(&o)
    );
    assert!(!refused.exists());
}

/// A `KMPC_MODELS` directory with only the 14 planar models serves a planar KMPC sweep (the roll
/// models are loaded only for the roll plant); on `--plant roll` the missing roll model is named
/// and nothing is written.
#[test]
fn a_kmpc_loads_its_roll_model_only_on_the_roll_plant() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    std::fs::create_dir(&models).unwrap();
    for name in kmpc_koopman::STANDARD_NAMES {
        let text = kmpc_koopman::embedded_model_text(name).unwrap();
        std::fs::write(models.join(format!("{name}.kmodel")), text).unwrap();
    }
    let sweep = |plant: &str, out: &Path| {
        crate::common::kmpc_command()
            .env("KMPC_MODELS", &models)
            .args([
                "sweep",
                "--plant",
                plant,
                "--methods",
                "lhs-cr70",
                "--grid",
                "paper",
            ])
            .args([
                "--resolution",
                "2x2",
                "--jobs",
                "2",
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap()
    };
    let planar = dir.path().join("planar");
    expect_success(&sweep("planar", &planar));
    assert_eq!(csv_rows(&planar.join("runs.csv")).len(), 4);
    let roll = dir.path().join("roll");
    let o = sweep("roll", &roll);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("lhs-cr70-roll.kmodel"),
        "{}",
        stderr(&o)
    );
    assert!(!roll.join("runs.csv").exists());
    // With its planar model it needs no roll model.
    let planar_models = dir.path().join("planar-models");
    let o = crate::common::kmpc_command()
        .env("KMPC_MODELS", &models)
        .args([
            "sweep",
            "--plant",
            "roll",
            "--planar-models",
            "--methods",
            "lhs-cr70",
        ])
        .args(["--resolution", "2x2", "--jobs", "2", "--out"])
        .arg(&planar_models)
        .output()
        .unwrap();
    expect_success(&o);
    assert_eq!(csv_rows(&planar_models.join("runs.csv")).len(), 4);
}
