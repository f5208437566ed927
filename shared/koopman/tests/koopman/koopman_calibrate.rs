//! The LTR read-out's multi-step calibration (issue #21): scaling the rows scales the transfer;
//! after calibration the model's transfer predicted over the horizon maps onto the plant's
//! with a least-squares factor of 1 (recomputed here with its own rollouts); a model that
//! overpredicts is never loosened; the factor round-trips through the model file, is 1 when
//! absent and refused out of range with the reason.

use kmpc_koopman::calibrate::{self, CR, DT, HORIZON_STEPS, SEED, STARTS};
use kmpc_koopman::data::open_loop_cases;
use kmpc_koopman::{file, standard_model, KoopmanModel, ROLL_MODELS};
use kmpc_vehicle::plant::{PlantKind, PlantModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The shipped roll model `name` and the plant of its parameter set.
fn shipped(name: &str) -> (KoopmanModel, PlantModel) {
    let m = ROLL_MODELS.iter().find(|m| m.name == name).unwrap();
    let plant = PlantKind::Roll.model(&(m.params)()).unwrap();
    (standard_model(name).unwrap(), plant)
}

/// `model` with its calibration undone (the rows divided by the recorded factors).
fn uncalibrated(model: &KoopmanModel) -> KoopmanModel {
    let raw = model.with_fitted_readout();
    assert_eq!(raw.ltr.as_ref().unwrap().calibration, [1.0; 2]);
    raw
}

/// The least-squares factor of the plant's transfer on `model`'s predicted one, per axle, over
/// the calibration's cases, by this test's own loop: the plant's RK4 step and the model's
/// discretisation are the crates', the prediction (linearised once at the start, as the KMPC's),
/// the read-out and the sums are computed here.
fn factor(model: &KoopmanModel, plant: &PlantModel) -> [f64; 2] {
    let l = model.ltr.as_ref().unwrap();
    let (ad, gamma) = model.discretize(DT);
    let nz = model.nz();
    let cases = open_loop_cases(plant.vehicle(), CR, STARTS, HORIZON_STEPS, DT, SEED);
    let (mut cross, mut sq) = ([0.0; 2], [0.0; 2]);
    for (xi0, controls) in &cases {
        let mut z = nalgebra::DVector::zeros(nz);
        model
            .basis
            .lift_with_roll_into(xi0, [0.0; 2], z.as_mut_slice());
        let mut b_lin = nalgebra::DMatrix::zeros(nz, 2);
        model.b_lin_into(z.as_slice(), &mut b_lin);
        let bd = &gamma * b_lin;
        let z0 = z.clone();
        let (mut xi, mut roll) = (*xi0, [0.0; 2]);
        for u in controls {
            let uv = nalgebra::DVector::from_column_slice(u.as_slice());
            z = &ad * &z + &bd * &uv;
            for _ in 0..100 {
                (xi, roll) = plant.rk4_step(&xi, roll, u, DT / 100.0);
            }
            let actual = plant.roll_reading(&xi, roll, u).unwrap().0.ltr;
            if actual.iter().any(|a| a.abs() >= 1.0) {
                continue;
            }
            for i in 0..2 {
                // The read-out linearised at the start, as the KMPC's: C_L z + D_lin(z0) u.
                let mut tau_hat = 0.0;
                for j in 0..nz {
                    tau_hat += l.c[(i, j)] * z[j];
                }
                for k in 0..2 {
                    let mut d = l.d[(i, k)];
                    for j in 0..nz {
                        d += z0[j] * l.e[j][(i, k)];
                    }
                    tau_hat += d * u[k];
                }
                let tau = actual[i] * (1.0 + l.load_sensitivity[i] * u[0]);
                cross[i] += tau * tau_hat;
                sq[i] += tau_hat * tau_hat;
            }
        }
    }
    std::array::from_fn(|i| cross[i] / sq[i])
}

#[test]
fn scaling_the_rows_scales_each_axles_transfer_and_records_the_factor() {
    let (model, _) = shipped("lhs-cr40-roll");
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for _ in 0..50 {
        let g = [rng.random_range(1.0..4.0), rng.random_range(1.0..4.0)];
        let mut scaled = model.ltr.clone().unwrap();
        scaled.scale_rows(g);
        let before = model.ltr.as_ref().unwrap();
        for ((after, was), g) in scaled.calibration.iter().zip(before.calibration).zip(g) {
            assert!((after - was * g).abs() < 1e-12);
        }
        let z: Vec<f64> = (0..model.nz())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let u = [rng.random_range(-5.0..2.0), rng.random_range(-0.3..0.3)];
        let (a, b) = (before.transfer(&z, &u), scaled.transfer(&z, &u));
        for i in 0..2 {
            assert!(
                (b[i] - g[i] * a[i]).abs() <= 1e-9 * (1.0 + a[i].abs()),
                "{a:?} {b:?} {g:?}"
            );
        }
    }
}

#[test]
fn a_calibrated_read_out_predicts_the_plants_transfer_without_shrinking_it() {
    // LHS CR 70 % on the worst case: the raw read-out underpredicts about 2.7-fold.
    let (model, plant) = shipped("lhs-cr70-roll-worst");
    let recorded = model.ltr.as_ref().unwrap().calibration;
    assert!(
        recorded.iter().all(|g| (2.0..3.5).contains(g)),
        "{recorded:?}"
    );
    let raw = uncalibrated(&model);
    let before = factor(&raw, &plant);
    let after = factor(&model, &plant);
    for i in 0..2 {
        assert!(
            (before[i] - recorded[i]).abs() < 1e-6 * recorded[i],
            "{before:?} {recorded:?}"
        );
        assert!((after[i] - 1.0).abs() < 1e-6, "{after:?}");
    }
    // Calibrating the raw model again gives the shipped factors and read-out.
    let mut again = raw.clone();
    let applied = calibrate::calibrate(&mut again, &plant).unwrap();
    for i in 0..2 {
        assert!((applied[i] - recorded[i]).abs() < 1e-9 * recorded[i]);
    }
    let (a, b) = (again.ltr.unwrap(), model.ltr.unwrap());
    assert!((&a.c - &b.c).abs().max() < 1e-9 * b.c.abs().max());
    assert!((&a.d - &b.d).abs().max() < 1e-9 * b.d.abs().max());
    for (ea, eb) in a.e.iter().zip(&b.e) {
        assert!((ea - eb).abs().max() <= 1e-9 * eb.abs().max());
    }
}

#[test]
fn a_read_out_that_overpredicts_is_not_loosened() {
    // LTF on the worst case overpredicts the rear transfer (factor below 1): the rear row
    // stays as fitted.
    let (model, plant) = shipped("ltf-roll-worst");
    let raw = uncalibrated(&model);
    let factor = calibrate::transfer_factor(&raw, &plant).unwrap();
    assert!(factor[1] < 1.0, "{factor:?}");
    assert_eq!(model.ltr.as_ref().unwrap().calibration[1], 1.0);
    let mut again = raw.clone();
    let applied = calibrate::calibrate(&mut again, &plant).unwrap();
    assert_eq!(applied[1], 1.0);
    let (fitted, kept) = (raw.ltr.unwrap(), again.ltr.unwrap());
    assert_eq!(kept.c.row(1), fitted.c.row(1));
    assert_eq!(kept.d.row(1), fitted.d.row(1));
    assert!(kept
        .e
        .iter()
        .zip(&fitted.e)
        .all(|(k, f)| k.row(1) == f.row(1)));
}

#[test]
fn the_calibration_round_trips_defaults_to_one_and_is_refused_out_of_range() {
    let (model, _) = shipped("lhs-cr70-roll");
    let text = file::to_text(&model).unwrap();
    assert_eq!(file::from_text(&text, "roll.kmodel").unwrap(), model);
    let payload = text.split_once('\n').unwrap().1;
    let field = format!(
        ",\"calibration\":{}",
        serde_json::to_string(&model.ltr.as_ref().unwrap().calibration).unwrap()
    );
    assert!(payload.contains(&field));
    let older = payload.replacen(&field, "", 1);
    let back = file::from_text(&file::seal(&older), "older.kmodel").unwrap();
    assert_eq!(back.ltr.unwrap().calibration, [1.0; 2]);
    for bad in ["[0.5,2.0]", "[2.0,11.0]", "[null,2.0]"] {
        let edited = payload.replacen(&field, &format!(",\"calibration\":{bad}"), 1);
        let err = file::from_text(&file::seal(&edited), "edited.kmodel")
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("edited.kmodel: "), "{err}");
        assert!(err.contains("calibration") || err.contains("null"), "{err}");
    }
}

/// The factor step by step: one per prediction step; the horizon's factor is their mean
/// weighted by the predicted transfers' squares, so it lies within their range; and the
/// shrinkage grows along the horizon: on the worst-case `lhs-cr70`'s fitted read-out the first
/// step's factor is below three quarters of the horizon's (measured 1.65 against 2.70).
#[test]
fn the_factor_by_step_brackets_the_horizons_and_grows_from_the_first_step() {
    let (model, plant) = shipped("lhs-cr70-roll-worst");
    let fitted = uncalibrated(&model);
    let overall = calibrate::transfer_factor(&fitted, &plant).unwrap();
    let by_step = calibrate::transfer_factor_by_step(&fitted, &plant).unwrap();
    assert_eq!(by_step.len(), HORIZON_STEPS);
    let by_step: Vec<[f64; 2]> = by_step.into_iter().map(Option::unwrap).collect();
    for i in 0..2 {
        let (lo, hi) = by_step.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), f| {
            (lo.min(f[i]), hi.max(f[i]))
        });
        assert!(
            lo <= overall[i] && overall[i] <= hi,
            "axle {i}: {lo} {} {hi}",
            overall[i]
        );
        assert!(
            by_step[0][i] < 0.75 * overall[i],
            "axle {i}: {:?}",
            by_step[0]
        );
    }
    assert_eq!(
        calibrate::transfer_factor(&model, &plant).map(|g| g.map(|g| (g - 1.0).abs() < 1e-6)),
        Some([true; 2]),
        "the shipped read-out is calibrated"
    );
}
