//! The roll plant's Koopman models (issue #21): the roll basis's lifting, an exactly
//! representable roll system with its LTR read-out recovered by EDMD, the refusals of data that
//! do not fit the basis, the spec's checks, and the file round trip of a roll model.

use kmpc_koopman::basis::{LIFTED_STATES, NROLL, PHI0};
use kmpc_koopman::edmd::{self, FitError, RollSnapshot, Snapshot};
use kmpc_koopman::file::{self, ModelFileError};
use kmpc_koopman::{
    standard_model, train, Method, MonomialBasis, TrainSpec, TrainingBox, NZ_ROLL, ROLL_MODELS,
};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::vehicle::{Control, State, PSI, R, U, V};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random state in the box, roll states in its roll range, and a control.
fn draw(bx: &TrainingBox, rng: &mut ChaCha8Rng) -> (State, [f64; NROLL], Control) {
    let mut xi = State::zeros();
    for (k, &i) in LIFTED_STATES.iter().enumerate() {
        xi[i] = rng.random_range(bx.lo[k]..bx.hi[k]);
    }
    let r = bx.roll.unwrap();
    let roll = std::array::from_fn(|c| rng.random_range(r.lo[c]..r.hi[c]));
    let u = Control::new(rng.random_range(-4.0..1.5), rng.random_range(-0.5..0.5));
    (xi, roll, u)
}

#[test]
fn the_roll_coordinates_lift_and_differentiate_linearly() {
    let basis = MonomialBasis::new(TrainingBox::standard_roll());
    assert!(basis.has_roll());
    assert_eq!(basis.nz(), NZ_ROLL);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..50 {
        let (xi, roll, _) = draw(&basis.scaling, &mut rng);
        let mut z = [0.0; NZ_ROLL];
        basis.lift_with_roll_into(&xi, roll, &mut z);
        let back = basis.roll_from_lifted(&z);
        assert!((back[0] - roll[0]).abs() < 1e-15 && (back[1] - roll[1]).abs() < 1e-15);
        assert!((basis.state_from_lifted(&z) - xi).norm() < 1e-12);
        // Along a roll rate the lift changes only in its roll coordinates, at the rate / h.
        let rate = [rng.random_range(-1.0..1.0), rng.random_range(-5.0..5.0)];
        let mut zdot = [0.0; NZ_ROLL];
        basis.roll_derivative_into(rate, &mut zdot);
        let h = 1e-6;
        let (mut zp, mut zm) = ([0.0; NZ_ROLL], [0.0; NZ_ROLL]);
        basis.lift_with_roll_into(&xi, [roll[0] + h * rate[0], roll[1] + h * rate[1]], &mut zp);
        basis.lift_with_roll_into(&xi, [roll[0] - h * rate[0], roll[1] - h * rate[1]], &mut zm);
        for i in 0..NZ_ROLL {
            let fd = (zp[i] - zm[i]) / (2.0 * h);
            let expected = if i >= NZ_ROLL - NROLL { zdot[i] } else { 0.0 };
            assert!(
                (fd - expected).abs() < 1e-6,
                "entry {i}: {fd} vs {expected}"
            );
        }
    }
    // A planar basis ignores the roll states.
    let planar = MonomialBasis::new(TrainingBox::standard());
    assert!(!planar.has_roll() && planar.roll_index(0).is_none());
}

/// A system exactly in the span of the roll basis's regressors: its outputs are
/// `g . w + (h_a . w) a_x + (h_d . w) delta` over the observables w (the constant, the monomials
/// and the roll coordinates), with random coefficients (`h_a` zero for the outputs
/// [`Self::without_acceleration`] names).
struct LinearInRegressors {
    rows: Vec<[Vec<f64>; 3]>,
}

impl LinearInRegressors {
    fn random(nw: usize, outputs: usize, rng: &mut ChaCha8Rng) -> Self {
        let mut vec = || {
            (0..nw)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect::<Vec<_>>()
        };
        Self {
            rows: (0..outputs).map(|_| [vec(), vec(), vec()]).collect(),
        }
    }

    /// The same system with the acceleration terms `h_a` of the `outputs` zero.
    fn without_acceleration(mut self, outputs: std::ops::Range<usize>) -> Self {
        for o in outputs {
            self.rows[o][1].fill(0.0);
        }
        self
    }

    fn eval(&self, w: &[f64], u: &Control) -> Vec<f64> {
        let dot = |c: &[f64]| c.iter().zip(w).map(|(a, b)| a * b).sum::<f64>();
        self.rows
            .iter()
            .map(|[g, ha, hd]| dot(g) + dot(ha) * u[0] + dot(hd) * u[1])
            .collect()
    }
}

/// An axle-load sensitivity `[kappa_f, kappa_r]` of the synthetic data (the HMMWV's is about
/// `[-0.059, 0.063]`).
const KAPPA: [f64; 2] = [-0.05, 0.07];

#[test]
fn edmd_recovers_roll_rates_and_the_ltr_read_out_of_an_exactly_representable_system() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let bx = TrainingBox::standard_roll();
    let basis = MonomialBasis::new(bx);
    let (nz, nw) = (basis.nz(), basis.observables());
    // Planar rates zero, roll rates (scaled) and transfers from the linear system; the
    // transfers without the acceleration (the read-out's regressors, `edmd::readout_columns`).
    let sys = LinearInRegressors::random(nw, 2 + 2, &mut rng).without_acceleration(2..4);
    let half = |c: usize| 0.5 * (bx.roll.unwrap().hi[c] - bx.roll.unwrap().lo[c]);
    let sample = |rng: &mut ChaCha8Rng| {
        let (xi, roll, u) = draw(&bx, rng);
        let mut z = [0.0; NZ_ROLL];
        basis.lift_with_roll_into(&xi, roll, &mut z);
        let out = sys.eval(&z[PHI0..nz], &u);
        let rate = [out[0] * half(0), out[1] * half(1)];
        // The transfers are linear in the regressors, the LTRs their ratio to the axle loads
        // `1 + kappa a_x`; small enough that nearly every wheel stays on the ground.
        let transfer = [0.02 * out[2], 0.02 * out[3]];
        let ltr = std::array::from_fn(|i| transfer[i] / (1.0 + KAPPA[i] * u[0]));
        (xi, roll, u, rate, ltr, z)
    };
    // Every fourth snapshot has a lifted wheel: its LTRs are capped at +-1, as the plant's are,
    // and must not enter the read-out (its rates still fit the dynamics).
    let snapshots: Vec<Snapshot> = (0..2000)
        .map(|i| {
            let (xi, state, u, rate, ltr, _) = sample(&mut rng);
            let ltr = if i % 4 == 3 { [1.0, -1.0] } else { ltr };
            let roll = Some(RollSnapshot {
                state,
                rate,
                ltr,
                load_sensitivity: KAPPA,
            });
            Snapshot {
                xi,
                u,
                xi_dot: State::zeros(),
                roll,
            }
        })
        .collect();
    let mut spec = TrainSpec::standard("lhs-cr100").unwrap();
    spec.method = Method::External;
    let model = edmd::fit(&basis, &snapshots, 0.0, spec.meta(), &mut |_| {}).unwrap();
    assert_eq!(model.meta.samples, 2000);
    let readout = model.ltr.as_ref().expect("roll data give a read-out");
    assert_eq!(readout.load_sensitivity, KAPPA);
    let r = model.meta.roll_fit_residual.unwrap();
    // The residual is computed from the normal equations (q.q - 2 k.c + k'Gk), whose
    // cancellation leaves about sqrt(eps); the pointwise checks below are the tight ones.
    assert!(r.iter().all(|v| *v < 1e-6), "{r:?}");
    for _ in 0..200 {
        let (_, _, u, rate, ltr, z) = sample(&mut rng);
        let zdot = model.derivative(&z[..nz], &[u[0], u[1]]);
        for c in 0..NROLL {
            let fitted = zdot[basis.roll_index(c).unwrap()] * half(c);
            assert!(
                (fitted - rate[c]).abs() < 1e-9 * (1.0 + rate[c].abs()),
                "rate {c}"
            );
        }
        let fitted = readout.ltr(&z[..nz], &[u[0], u[1]]);
        for c in 0..2 {
            assert!(
                (fitted[c] - ltr[c]).abs() < 1e-9 * (1.0 + ltr[c].abs()),
                "LTR {c}"
            );
        }
    }
    // x and y are not regressors; the constant's E is zero (its product duplicates u).
    for j in [0, 1, PHI0] {
        assert!(readout.e[j].iter().all(|v| *v == 0.0), "E[{j}]");
    }
    // The read-out has no acceleration terms.
    assert!(readout.d.column(0).iter().all(|v| *v == 0.0), "D_L");
    for (j, e) in readout.e.iter().enumerate() {
        assert!(e.column(0).iter().all(|v| *v == 0.0), "E[{j}]'s a_x column");
    }
    for j in [0, 1] {
        assert!(
            readout.c.column(j).iter().all(|v| *v == 0.0),
            "C_L column {j}"
        );
    }
}

#[test]
fn data_that_do_not_fit_the_basis_are_refused_with_the_reason() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let bx = TrainingBox::standard_roll();
    let spec = TrainSpec::standard("lhs-cr100").unwrap();
    let (xi, state, u) = draw(&bx, &mut rng);
    let planar = Snapshot {
        xi,
        u,
        xi_dot: State::zeros(),
        roll: None,
    };
    let rolling = Snapshot {
        roll: Some(RollSnapshot {
            state,
            rate: [0.1, 0.2],
            ltr: [0.3, 0.4],
            load_sensitivity: KAPPA,
        }),
        ..planar
    };
    let fit = |basis: &MonomialBasis, s: &[Snapshot]| {
        edmd::fit(basis, s, 1e-6, spec.meta(), &mut |_| {}).unwrap_err()
    };
    let roll_basis = MonomialBasis::new(bx);
    let planar_basis = MonomialBasis::new(TrainingBox::standard());
    let mut other_plant = rolling;
    other_plant.roll.as_mut().unwrap().load_sensitivity[1] *= 2.0;
    let cases = [
        (
            fit(&roll_basis, &[rolling, rolling, other_plant]),
            "snapshot 2: an axle-load sensitivity other than the first snapshot's",
        ),
        (
            fit(&roll_basis, &[planar; 3]),
            "snapshot 0: the basis has roll coordinates",
        ),
        (
            fit(&planar_basis, &[rolling; 3]),
            "snapshot 0: the body rolls but the basis has no roll coordinates",
        ),
        (
            fit(&roll_basis, &[rolling, planar]),
            "snapshot 1: no roll data in a library",
        ),
        (
            fit(&planar_basis, &[planar, rolling]),
            "snapshot 1: roll data in a library",
        ),
    ];
    for (err, expected) in cases {
        assert!(matches!(err, FitError::RollMismatch { .. }), "{err:?}");
        assert!(err.to_string().starts_with(expected), "{err}");
    }
    // Every wheel lifted: no data for the read-out.
    let lifted = Snapshot {
        roll: Some(RollSnapshot {
            state,
            rate: [0.1, 0.2],
            ltr: [1.0, 0.3],
            load_sensitivity: KAPPA,
        }),
        ..planar
    };
    let err = fit(&roll_basis, &[lifted; 3]);
    assert!(
        err.to_string()
            .contains("no snapshot keeps every wheel on the ground"),
        "{err}"
    );
    // A non-finite roll field.
    let mut bad = rolling;
    bad.roll.as_mut().unwrap().rate[1] = f64::NAN;
    let err = fit(&roll_basis, &[rolling, rolling, bad]);
    assert!(matches!(err, FitError::NonFinite { index: 2 }), "{err:?}");
}

/// The read-out is fitted on the snapshots with every wheel on the ground only, so a regressor
/// can be dead there and alive in the dynamics: when every steered snapshot has a lifted wheel,
/// the fit is refused naming the read-out, with the first steer regressor's column in the full
/// layout (`w[1] delta_f`, column `2 nw - 1`).
#[test]
fn a_read_out_regressor_without_data_on_the_ground_is_refused_naming_its_column() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let bx = TrainingBox::standard_roll();
    let basis = MonomialBasis::new(bx);
    let spec = TrainSpec::standard("lhs-cr100").unwrap();
    let snapshots: Vec<Snapshot> = (0..1000)
        .map(|i| {
            let (xi, state, mut u) = draw(&bx, &mut rng);
            let on_the_ground = i % 2 == 0;
            if on_the_ground {
                u[1] = 0.0;
            }
            let ltr = if on_the_ground {
                [0.2, -0.3]
            } else {
                [1.0, 0.4]
            };
            Snapshot {
                xi,
                u,
                xi_dot: State::zeros(),
                roll: Some(RollSnapshot {
                    state,
                    rate: [0.0; 2],
                    ltr,
                    load_sensitivity: KAPPA,
                }),
            }
        })
        .collect();
    let err = edmd::fit(&basis, &snapshots, 1e-6, spec.meta(), &mut |_| {}).unwrap_err();
    let nw = basis.observables();
    assert_eq!(err, FitError::DeadReadoutRegressor { index: 2 * nw - 1 });
    assert!(
        err.to_string().starts_with(&format!(
            "regressor {} is zero in every snapshot with every wheel on the ground",
            2 * nw - 1
        )),
        "{err}"
    );
}

#[test]
fn a_roll_spec_is_checked_and_names_its_command() {
    let nominal = TrainSpec::standard("lhs-cr100-roll").unwrap();
    assert!(nominal.validate().is_ok());
    assert!(nominal.training_box.roll.is_some());
    assert!(
        nominal.command().ends_with("--plant roll"),
        "{}",
        nominal.command()
    );
    let worst = TrainSpec::standard("lhs-cr100-roll-worst").unwrap();
    assert!(worst.validate().is_ok() && worst.training_box.roll.is_none());
    assert!(worst
        .command()
        .contains("--params shared/vehicle/params/hmmwv-roll-worst.toml"));
    let ol2 = TrainSpec::standard("ol2-cr70-roll").unwrap();
    assert!(ol2.validate().is_ok() && ol2.method == Method::Ol2);
    assert!(
        ol2.command().contains("--method ol2") && ol2.command().ends_with("--plant roll"),
        "{}",
        ol2.command()
    );
    let ltf = TrainSpec::standard("ltf-roll-worst").unwrap();
    assert!(ltf.validate().is_ok() && ltf.tire == kmpc_vehicle::tire::TireKind::Ltf);
    let no_range = TrainSpec {
        training_box: TrainingBox::standard(),
        ..nominal
    };
    let err = no_range.validate().unwrap_err();
    assert!(
        err.contains("dynamic roll plant needs a training box with a roll range"),
        "{err}"
    );
    let mut bad = TrainingBox::standard_roll();
    bad.roll.as_mut().unwrap().hi[1] = bad.roll.unwrap().lo[1];
    assert!(bad
        .validate()
        .unwrap_err()
        .contains("coordinate p (roll range)"));
}

#[test]
fn a_roll_model_file_round_trips_bit_exactly_and_a_read_out_without_its_plant_is_refused() {
    let mut spec = TrainSpec::standard("lhs-cr100-roll").unwrap();
    spec.samples = 800;
    let model = train(&spec, &Params::hmmwv()).unwrap();
    assert!(model.basis.has_roll() && model.ltr.is_some());
    let text = file::to_text(&model).unwrap();
    let back = file::from_text(&text, "roll.kmodel").unwrap();
    assert_eq!(back, model);
    let bits = |m: &kmpc_koopman::KoopmanModel| {
        let l = m.ltr.as_ref().unwrap();
        l.c.iter()
            .chain(l.d.iter())
            .chain(l.e.iter().flat_map(|e| e.iter()))
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&back), bits(&model));
    assert_eq!(file::to_text(&back).unwrap(), text);
    let payload = text.split_once('\n').unwrap().1;
    // Without the read-out's axle-load sensitivity (a file written before it existed) the
    // read-out is of the LTR itself; an out-of-range one is refused.
    let kappa = format!(
        ",\"load_sensitivity\":{}",
        serde_json::to_string(&model.ltr.as_ref().unwrap().load_sensitivity).unwrap()
    );
    let older = payload.replacen(&kappa, "", 1);
    assert_ne!(older, payload);
    let back = file::from_text(&file::seal(&older), "older.kmodel").unwrap();
    assert_eq!(back.ltr.unwrap().load_sensitivity, [0.0; 2]);
    let steep = payload.replacen(&kappa, ",\"load_sensitivity\":[-0.05,0.5]", 1);
    let err = file::from_text(&file::seal(&steep), "steep.kmodel").unwrap_err();
    assert!(
        err.to_string().starts_with(
            "steep.kmodel: invalid model: the LTR read-out's axle-load sensitivity [-0.05, 0.5]"
        ),
        "{err}"
    );
    // The same payload without the metadata's plant: refused, naming the file.
    let stripped = payload.replacen("\"roll_plant\":\"dynamic\",", "", 1);
    assert_ne!(stripped, payload);
    let err = file::from_text(&file::seal(&stripped), "edited.kmodel").unwrap_err();
    assert!(matches!(err, ModelFileError::Invalid { .. }), "{err:?}");
    assert!(
        err.to_string()
            .starts_with("edited.kmodel: invalid model: an LTR read-out needs"),
        "{err}"
    );
    // An unknown roll plant, and a quasi-static one with roll coordinates.
    for (from, to, expected) in [
        (
            "\"roll_plant\":\"dynamic\"",
            "\"roll_plant\":\"sideways\"",
            "unknown roll plant `sideways`",
        ),
        (
            "\"roll_plant\":\"dynamic\"",
            "\"roll_plant\":\"quasi-static\"",
            "must have no roll coordinates",
        ),
    ] {
        let edited = payload.replacen(from, to, 1);
        assert_ne!(edited, payload);
        let err = file::from_text(&file::seal(&edited), "edited.kmodel").unwrap_err();
        assert!(err.to_string().contains(expected), "{err}");
    }
    // A roll basis whose lifted states do not list phi and p.
    let renamed = payload.replacen("\"psi\",\"U\",\"phi\",\"p\"", "\"psi\",\"U\"", 1);
    assert_ne!(renamed, payload);
    let err = file::from_text(&file::seal(&renamed), "edited.kmodel").unwrap_err();
    assert!(err.to_string().contains("lifted states"), "{err}");
}

/// Open-loop data of the roll plant (OL1, OL2): every trajectory starts upright and straight,
/// each snapshot is the plant's own reading (derivative, roll rates, LTRs) at its state, and the
/// next snapshot of the same trajectory is the plant's RK4 over one sampling period from it; the
/// roll states stay in the box's roll range, and the quasi-static plant stays upright. (This
/// checks the generator's wiring to the plant; the plant's physics are the roll plant's own
/// tests.)
#[test]
fn open_loop_roll_data_are_the_roll_plants_trajectories() {
    use kmpc_koopman::data::{open_loop, OpenLoop, OL_SAMPLE_DT, OL_SUBSTEPS};
    use kmpc_vehicle::plant::PlantModel;
    use kmpc_vehicle::roll::{planar_part, with_roll, RollVehicle, P, PHI as PHI_STATE};
    use kmpc_vehicle::tire::TireKind;
    use kmpc_vehicle::vehicle::{Vehicle, U, V};

    let h = OL_SAMPLE_DT / OL_SUBSTEPS as f64;
    for (params, bx) in [
        (Params::hmmwv(), TrainingBox::standard_roll()),
        (Params::hmmwv_roll_worst(), TrainingBox::standard()),
    ] {
        let roll = params.roll.unwrap();
        let plant = RollVehicle::new(Vehicle::new(params, TireKind::Ntf), roll);
        let model = PlantModel::Roll(plant);
        for kind in [OpenLoop::Knots, OpenLoop::EveryStep] {
            let snaps = open_loop(&model, kind, 0.7, &bx, 3000, 4).unwrap();
            assert_eq!(snaps.len(), 3000);
            let (mut starts, mut continued, mut rolled) = (0, 0, 0.0f64);
            for (i, s) in snaps.iter().enumerate() {
                let r = s.roll.expect("a roll snapshot");
                let x = with_roll(&s.xi, r.state);
                let f = plant.derivative(&x, &s.u.data.0[0]);
                assert_eq!(s.xi_dot, planar_part(&f), "snapshot {i}");
                assert_eq!(r.rate, [f[PHI_STATE], f[P]], "snapshot {i}");
                let ltr = plant.wheel_loads(&x.data.0[0], &s.u.data.0[0]).ltr();
                assert_eq!(r.ltr, ltr, "snapshot {i}");
                if let Some(range) = bx.roll {
                    for c in 0..2 {
                        assert!(r.state[c] >= range.lo[c] && r.state[c] <= range.hi[c]);
                    }
                } else {
                    assert_eq!(r.state, [0.0; 2], "the quasi-static plant stays upright");
                }
                rolled = rolled.max(r.state[0].abs());
                let upright = s.xi[V] == 0.0
                    && r.state == [0.0; 2]
                    && s.xi.iter().enumerate().all(|(k, v)| k == U || *v == 0.0);
                if upright {
                    starts += 1;
                    continue;
                }
                // Not a start: the previous snapshot stepped by the plant.
                let prev = &snaps[i - 1];
                let (mut xi, mut roll_states) = (prev.xi, prev.roll.unwrap().state);
                for _ in 0..OL_SUBSTEPS {
                    (xi, roll_states) = model.rk4_step(&xi, roll_states, &prev.u, h);
                }
                assert_eq!((xi, roll_states), (s.xi, r.state), "snapshot {i}");
                continued += 1;
            }
            assert!(
                starts >= 2 && continued > 2000,
                "{starts} starts, {continued} steps"
            );
            if bx.roll.is_some() {
                assert!(
                    rolled > 0.01,
                    "the dynamic body rolls: largest |phi| {rolled}"
                );
            }
        }
    }
}

/// Every shipped roll model's read-out is relative to its plant's axle loads (the parameter
/// set's `axle_load_sensitivity`), and so follows braking: steering at 20 m/s straight ahead,
/// the plant's rear LTR grows by about 1.7 times under `a_x = -4` m/s^2 (the rear axle loses
/// a quarter of its load); the read-outs of the worst-case LHS CR 40 %, OL1 CR 40 % and LTF
/// models grow by at least 1.25 times (1.34: the read-out's transfer has no acceleration
/// terms, so all of it is the division by the axle load) and stay within 0.25 of the plant. That the fit's target is the transfer is pinned
/// by the exactly representable system above and by the byte-for-byte retraining of these
/// files (`koopman_standard.rs`).
#[test]
fn the_roll_models_read_out_follows_the_axle_loads_under_braking() {
    for m in ROLL_MODELS {
        let model = standard_model(m.name).unwrap();
        let params = (m.params)();
        let readout = model.ltr.as_ref().unwrap();
        assert_eq!(
            readout.load_sensitivity,
            params.vehicle.axle_load_sensitivity(),
            "{}",
            m.name
        );
    }
    for name in [
        "lhs-cr40-roll-worst",
        "ol1-cr40-roll-worst",
        "ltf-roll-worst",
    ] {
        let model = standard_model(name).unwrap();
        let plant = PlantKind::Roll.model(&Params::hmmwv_roll_worst()).unwrap();
        let xi = State::from_column_slice(&[0.0, 0.0, 0.0, 0.0, 0.0, 20.0]);
        let mut z = vec![0.0; model.nz()];
        model.basis.lift_with_roll_into(&xi, [0.0; 2], &mut z);
        let rear = |a_x: f64| {
            let u = Control::new(a_x, 0.05);
            let predicted = model.ltr.as_ref().unwrap().ltr(&z, &[a_x, 0.05])[1];
            let actual = plant.roll_reading(&xi, [0.0; 2], &u).unwrap().0.ltr[1];
            (predicted, actual)
        };
        let (coasting, braking) = (rear(0.0), rear(-4.0));
        assert!(
            braking.1 > 1.5 * coasting.1,
            "plant: {coasting:?} {braking:?}"
        );
        assert!(
            braking.0 > 1.25 * coasting.0,
            "{name}: {coasting:?} -> {braking:?} (predicted, plant)"
        );
        for (p, a) in [coasting, braking] {
            assert!((p - a).abs() < 0.25, "{name}: {p} vs the plant's {a}");
        }
    }
}

/// The read-outs have no acceleration terms (`edmd::readout_columns`): the acceleration's share
/// of the LTR is the axle-load term of the bound. Fitted with them, `lhs-cr40`'s worst-case
/// read-out extrapolated a braking that lowered the transfer: on the worst-case frontier at
/// (35 m, 40 m/s) (recorded at `9f21dcd`) its KMPC commanded full braking and steering at
/// t = 1.7 s and predicted a rear transfer of -0.35 where the plant's was -0.52, and the rear
/// wheel lifted: there the plant's transfer grows with braking (-0.23 coasting, -0.52 under full
/// braking: the front axle gains load and grip), the read-out's fell. At that state and steering
/// the shipped read-out predicts a rear transfer of -0.64, at least the plant's, coasting, at
/// -2.5 m/s^2 and under full braking.
#[test]
fn the_read_outs_have_no_acceleration_terms_and_braking_promises_no_lower_transfer() {
    for m in ROLL_MODELS {
        let readout = standard_model(m.name).unwrap().ltr.unwrap();
        assert!(readout.d.column(0).iter().all(|v| *v == 0.0), "{}", m.name);
        assert!(
            readout
                .e
                .iter()
                .all(|e| e.column(0).iter().all(|v| *v == 0.0)),
            "{}",
            m.name
        );
    }
    let model = standard_model("lhs-cr40-roll-worst").unwrap();
    let readout = model.ltr.as_ref().unwrap();
    let plant = PlantKind::Roll.model(&Params::hmmwv_roll_worst()).unwrap();
    let mut xi = State::zeros();
    (xi[R], xi[V], xi[PSI], xi[U]) = (0.102, -2.507, 0.151, 39.148);
    let mut z = vec![0.0; model.nz()];
    model.basis.lift_with_roll_into(&xi, [0.0; 2], &mut z);
    for a_x in [0.0, -2.5, -6.09] {
        let u = Control::new(a_x, -0.204);
        let predicted = readout.transfer(&z, &[a_x, -0.204])[1];
        let ltr = plant.roll_reading(&xi, [0.0; 2], &u).unwrap().0.ltr[1];
        let actual = ltr * (1.0 + readout.load_sensitivity[1] * a_x);
        println!("a_x {a_x}: predicted rear transfer {predicted:.3}, the plant's {actual:.3}");
        assert!(actual < -0.2, "the plant turns right: {actual}");
        assert!(
            predicted <= actual,
            "a_x {a_x}: {predicted} vs the plant's {actual}"
        );
    }
}
