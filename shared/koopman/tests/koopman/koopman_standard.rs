//! The shipped standard models load, describe themselves, predict sensibly, and (release build)
//! are reproduced byte for byte by retraining with the shipped seed.

use kmpc_koopman::validate::predict_lbk;
use kmpc_koopman::{
    embedded_model_text, file, roll_model_name, standard_model, train, Method, TrainSpec,
    ROLL_MODELS, STANDARD_NAMES, STANDARD_SAMPLES, STANDARD_SEED,
};
use kmpc_vehicle::integrate::rk4_span;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle, PSI, R, U, V, Y};

#[test]
fn every_standard_model_loads_with_its_metadata() {
    for name in STANDARD_NAMES {
        let m = standard_model(name).unwrap_or_else(|e| panic!("{e}"));
        let spec = TrainSpec::standard(name).unwrap();
        assert_eq!(
            (m.meta.method, m.meta.cr, m.meta.tire),
            (spec.method, spec.cr, spec.tire)
        );
        assert_eq!(
            (m.meta.samples, m.meta.seed),
            (STANDARD_SAMPLES, STANDARD_SEED)
        );
        assert!(m.meta.condition.is_finite() && m.meta.fit_residual.iter().all(|r| *r < 0.5));
    }
    assert_eq!(TrainSpec::standard("ltf").unwrap().tire, TireKind::Ltf);
    assert_eq!(
        TrainSpec::standard("lhs-cr100").unwrap().method,
        Method::Lhs
    );
    assert!(TrainSpec::standard("lhs-cr55").is_none());
}

#[test]
fn the_roll_models_carry_their_plant_their_roll_coordinates_and_the_ltr_read_out() {
    for m in ROLL_MODELS {
        let model = standard_model(m.name).unwrap_or_else(|e| panic!("{e}"));
        let roll = (m.params)().roll.unwrap();
        let dynamic = model.meta.roll_plant.as_deref() == Some("dynamic");
        assert_eq!(model.meta.roll_plant.as_deref(), Some(roll.transfer_name()));
        assert_eq!(m.transfer, roll.transfer_name(), "{}", m.name);
        assert_eq!(model.basis.has_roll(), dynamic, "{}", m.name);
        assert_eq!(model.nz(), if dynamic { 74 } else { 72 });
        assert!(model.ltr.is_some(), "{}", m.name);
        assert_eq!(roll_model_name(m.base, &roll), Some(m.name));
        let base = standard_model(m.base).unwrap();
        assert_eq!(
            (model.meta.method, model.meta.cr, model.meta.tire),
            (base.meta.method, base.meta.cr, base.meta.tire)
        );
        let r = model.meta.roll_fit_residual.unwrap();
        // phi' is p exactly (a linear term of the basis); the rest is a fit.
        if dynamic {
            assert!(r[0] < 1e-6, "{r:?}");
        }
        assert!(r.iter().all(|v| *v < 0.5), "{}: {r:?}", m.name);
    }
    // Every standard model has its roll version on both sets.
    for set in [Params::hmmwv(), Params::hmmwv_roll_worst()] {
        let roll = set.roll.unwrap();
        for name in STANDARD_NAMES {
            assert!(roll_model_name(name, &roll).is_some(), "{name}");
        }
    }
    assert_eq!(
        roll_model_name("ltf", &Params::hmmwv_roll_worst().roll.unwrap()),
        Some("ltf-roll-worst")
    );
    assert_eq!(
        roll_model_name("lhs-cr55", &Params::hmmwv().roll.unwrap()),
        None
    );
}

#[test]
fn lbk_prediction_follows_the_plant_in_a_gentle_maneuver() {
    let model = standard_model("lhs-cr40").unwrap();
    let vehicle = Vehicle::new(Params::hmmwv(), TireKind::Ntf);
    let (ad, gamma) = model.discretize(0.1);
    let mut xi0 = State::zeros();
    xi0[U] = 22.0;
    // Straight driving without steering: the model follows the plant (which drifts slightly
    // through the Pacejka offsets S_H, S_V) over 3 s.
    let coast = vec![Control::new(0.0, 0.0); 30];
    let pred = predict_lbk(&model, &ad, &gamma, &xi0, &coast);
    let mut xi = xi0;
    for u in &coast {
        xi = rk4_span(&vehicle, &xi, u, 0.1, 1e-3);
    }
    let last = pred.last().unwrap();
    assert!(
        (last[Y] - xi[Y]).abs() < 0.6 && (last[PSI] - xi[PSI]).abs() < 0.02,
        "{last}"
    );
    assert!(
        (last[V] - xi[V]).abs() < 0.05 && (last[R] - xi[R]).abs() < 0.01,
        "{last}"
    );
    assert!((last[U] - 22.0).abs() < 1e-6);
    // A small steering step: over 0.5 s the yaw rate has the plant's sign and is within 50 %,
    // lateral position within 5 cm, lateral speed within 0.1 m/s.
    let pulse: Vec<Control> = (0..5).map(|_| Control::new(0.0, 0.01)).collect();
    let pred = predict_lbk(&model, &ad, &gamma, &xi0, &pulse);
    let mut xi = xi0;
    for (u, p) in pulse.iter().zip(&pred) {
        xi = rk4_span(&vehicle, &xi, u, 0.1, 1e-3);
        assert!(
            (xi[Y] - p[Y]).abs() < 0.05
                && (xi[V] - p[V]).abs() < 0.1
                && (xi[R] - p[R]).abs() < 0.5 * xi[R].abs(),
            "plant {xi} model {p}"
        );
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "trains on 100 000 snapshots; run with --release"
)]
fn retraining_reproduces_the_shipped_files() {
    for name in ["lhs-cr40", "lhs-cr60", "ol1-cr40", "ol2-cr100"] {
        let spec = TrainSpec::standard(name).unwrap();
        let model = train(&spec, &Params::hmmwv()).unwrap();
        let fresh = file::to_text(&model).unwrap();
        let shipped = embedded_model_text(name).unwrap();
        assert!(
            fresh == shipped,
            "{name}: retrained file differs from the shipped one"
        );
    }
    for m in ROLL_MODELS {
        let spec = TrainSpec::standard(m.name).unwrap();
        let fresh = file::to_text(&train(&spec, &(m.params)()).unwrap()).unwrap();
        assert!(
            fresh == embedded_model_text(m.name).unwrap(),
            "{}: retrained file differs from the shipped one",
            m.name
        );
    }
}
