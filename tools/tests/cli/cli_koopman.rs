//! `kmpc train` and `kmpc analyze` from the command line: outputs, reproducibility, refusals.

use crate::common::{kmpc, stderr};
use std::path::Path;
use std::process::Output;

fn train_small(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "train",
        "--method",
        "lhs",
        "--cr",
        "70",
        "--samples",
        "600",
        "--seed",
        "3",
    ];
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    args.extend_from_slice(extra);
    kmpc(&args)
}

#[test]
fn train_writes_a_loadable_model_and_the_snapshot_csv_reproducibly() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, csv) = (
        dir.path().join("a.kmodel"),
        dir.path().join("b.kmodel"),
        dir.path().join("a.csv"),
    );
    let o = train_small(&a, &["--export-data", csv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = String::from_utf8_lossy(&o.stdout);
    assert!(
        summary.contains("600 snapshots") && summary.contains("cond"),
        "{summary}"
    );
    let model = kmpc_koopman::file::load(&a).unwrap();
    assert_eq!(model.meta.samples, 600);
    assert_eq!(model.meta.cr, 70.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "x,y,r,V,psi,U,a_x,delta_f,dx,dy,dr,dV,dpsi,dU,alpha_f"
    );
    assert_eq!(lines.count(), 600);
    assert!(train_small(&b, &[]).status.success());
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn bad_options_fail_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.kmodel");
    let o = kmpc(&[
        "train",
        "--cr",
        "0",
        "--samples",
        "600",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("CR = 0"), "{}", stderr(&o));
    let o = kmpc(&["train", "--samples", "10", "--out", out.to_str().unwrap()]);
    assert!(
        !o.status.success() && stderr(&o).contains("10 samples"),
        "{}",
        stderr(&o)
    );
    let o = kmpc(&["train", "--method", "ol3", "--out", out.to_str().unwrap()]);
    assert!(
        !o.status.success() && stderr(&o).contains("unknown method `ol3`"),
        "{}",
        stderr(&o)
    );
    let o = kmpc(&["train", "--all", "--method", "lhs"]);
    assert!(
        !o.status.success() && stderr(&o).contains("cannot be used with"),
        "{}",
        stderr(&o)
    );
    let o = kmpc(&["train", "--samples", "600"]);
    assert!(
        !o.status.success() && stderr(&o).contains("--out"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "no temporary left behind"
    );
}

#[test]
fn analyze_refuses_a_damaged_model_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    std::fs::create_dir(&models).unwrap();
    for name in kmpc_koopman::STANDARD_NAMES {
        std::fs::write(
            models.join(format!("{name}.kmodel")),
            "kmpc-koopman-model 1 bytes=3 sha256=00\nabc",
        )
        .unwrap();
    }
    let out = dir.path().join("out");
    let o = kmpc(&[
        "analyze",
        "--models-dir",
        models.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("ol1-cr40.kmodel") && err.contains("SHA-256"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn train_on_the_roll_plant_writes_roll_models_from_lhs_and_open_loop_data() {
    let dir = tempfile::tempdir().unwrap();
    let (out, csv) = (dir.path().join("roll.kmodel"), dir.path().join("roll.csv"));
    let o = train_small(
        &out,
        &["--plant", "roll", "--export-data", csv.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = String::from_utf8_lossy(&o.stdout);
    assert!(
        summary.contains("-roll-dynamic") && summary.contains("dynamic roll plant: p'"),
        "{summary}"
    );
    let model = kmpc_koopman::file::load(&out).unwrap();
    assert!(model.basis.has_roll() && model.ltr.is_some());
    assert_eq!(model.meta.roll_plant.as_deref(), Some("dynamic"));
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(
        header.ends_with(",alpha_f,phi,p,dphi,dp,ltr_front,ltr_rear,kappa_front,kappa_rear"),
        "{header}"
    );
    // Every row has the header's columns; the sensitivities are the nominal set's.
    let columns = header.split(',').count();
    assert_eq!(columns, 23);
    for line in text.lines().skip(1) {
        assert_eq!(line.split(',').count(), columns, "{line}");
    }
    let row: Vec<f64> = text
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let kappa = kmpc_vehicle::params::Params::hmmwv()
        .vehicle
        .axle_load_sensitivity();
    assert_eq!([row[21], row[22]], kappa);
    // The worst case's quasi-static plant: no roll coordinates, but the read-out.
    let worst = dir.path().join("worst.kmodel");
    let params = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/vehicle/params/hmmwv-roll-worst.toml"
    );
    let o = train_small(&worst, &["--plant", "roll", "--params", params]);
    assert!(o.status.success(), "{}", stderr(&o));
    let model = kmpc_koopman::file::load(&worst).unwrap();
    assert!(!model.basis.has_roll() && model.ltr.is_some());
    // Open-loop data of the roll plant: an OL2 model with the roll coordinates and read-out.
    let ol2 = dir.path().join("ol2.kmodel");
    let o = kmpc(&[
        "train",
        "--method",
        "ol2",
        "--plant",
        "roll",
        "--samples",
        "600",
        "--out",
        ol2.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let model = kmpc_koopman::file::load(&ol2).unwrap();
    assert!(model.basis.has_roll() && model.ltr.is_some());
    assert_eq!(model.meta.roll_plant.as_deref(), Some("dynamic"));
    // `kmpc train` calibrates the read-out: with the standard spec of `lhs-cr70` on the nominal
    // roll plant it writes the shipped model's read-out, factors (about 2.4) and all.
    let lhs = dir.path().join("lhs-cr70-roll.kmodel");
    let o = kmpc(&[
        "train",
        "--method",
        "lhs",
        "--cr",
        "70",
        "--plant",
        "roll",
        "--out",
        lhs.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let trained = kmpc_koopman::file::load(&lhs).unwrap().ltr.unwrap();
    let shipped = kmpc_koopman::standard_model("lhs-cr70-roll")
        .unwrap()
        .ltr
        .unwrap();
    assert!(
        trained.calibration.iter().all(|g| *g > 2.0),
        "{:?}",
        trained.calibration
    );
    assert_eq!(trained, shipped);
}

#[test]
fn analyze_roll_only_writes_the_roll_models_ltr_and_roll_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = kmpc(&[
        "analyze",
        "--roll-only",
        "--starts",
        "4",
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(out.join("roll_multistep.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2 * kmpc_koopman::ROLL_MODELS.len());
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    // OL1 at CR 70 and 100 % diverge over the horizon, as their planar models do (their LTR
    // errors grow to 5-3000; docs/rollover.md): finite rows only.
    let diverging = ["ol1-cr70", "ol1-cr100"];
    for row in &rows {
        assert_eq!(row.len(), header.len());
        let v = |name: &str| row[col(name)].parse::<f64>().unwrap();
        let model = row[col("model")];
        // The read-out's calibration only ever tightens: at least 1, above 1.5 for the LHS
        // models, which underpredict the transfer over the horizon (docs/rollover.md).
        for axle in ["ltr_calibration_front", "ltr_calibration_rear"] {
            let calibration = v(axle);
            assert!((1.0..=10.0).contains(&calibration), "{row:?}");
            if model.starts_with("lhs-") {
                assert!(calibration > 1.5, "{row:?}");
            }
        }
        if diverging
            .iter()
            .any(|d| model.starts_with(&format!("{d}-roll")))
        {
            assert!(v("ltr_rms_rear_median").is_finite() && v("ltr_gain_rear").is_finite());
            continue;
        }
        assert!(
            v("ltr_rms_rear_median") > 0.0 && v("ltr_rms_rear_median") < 1.0,
            "{row:?}"
        );
        assert!(
            v("ltr_gain_rear") > 0.0 && v("ltr_gain_rear") < 2.0,
            "{row:?}"
        );
        // The quasi-static plant and its models stay upright; the dynamic set's body rolls.
        let upright = row[col("plant")] == "quasi-static";
        assert_eq!(v("phi_err_1s_median") == 0.0, upright, "{row:?}");
    }
    // A missing roll model is named, and nothing is written.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let out2 = dir.path().join("out2");
    let o = kmpc(&[
        "analyze",
        "--roll-only",
        "--models-dir",
        empty.to_str().unwrap(),
        "--out-dir",
        out2.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success()
            && stderr(&o).contains(&format!("{}.kmodel", kmpc_koopman::ROLL_MODELS[0].name)),
        "{}",
        stderr(&o)
    );
    assert!(!out2.exists());
}
