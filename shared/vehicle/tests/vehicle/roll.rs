//! The rollover-aware plant (issue #21): the shipped sets, validation, VehicleModels.jl's
//! quasi-static formula, the consistency of the loads, energy, symmetry, the small-roll limit
//! and a step steer against the analytic steady roll angle.

use kmpc_vehicle::integrate::{rk4_step, rk4_step_generic};
use kmpc_vehicle::params::{Params, HMMWV_TOML};
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::{PlantModel, RollPeaks};
use kmpc_vehicle::roll::params::{RollBody, RollParams, SprungGeometry, GRAVITY};
use kmpc_vehicle::roll::{planar_part, with_roll, RollState, RollVehicle, NXR, P, PHI};
use kmpc_vehicle::scenario::{DoubleLaneChange, FailureKind, ScenarioConfig, Verdict};
use kmpc_vehicle::stepper::ManeuverStepper;
use kmpc_vehicle::tire::{pacejka_fy, Axle, TireKind};
use kmpc_vehicle::vehicle::{Control, State, Vehicle, R, U, V};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn nominal() -> RollVehicle {
    let params = Params::hmmwv();
    RollVehicle::new(
        Vehicle::new(params, TireKind::Ntf),
        params.roll.expect("hmmwv.toml has a [roll] section"),
    )
}

fn worst() -> RollVehicle {
    let params = Params::hmmwv_roll_worst();
    RollVehicle::new(Vehicle::new(params, TireKind::Ntf), params.roll.unwrap())
}

fn body(v: &RollVehicle) -> RollBody {
    match v.roll {
        RollParams::Dynamic(b) => b,
        RollParams::QuasiStatic(_) => panic!("not the dynamic model"),
    }
}

/// A random state of a lane change at speed and a random control.
fn random_point(rng: &mut ChaCha8Rng, roll: bool) -> ([f64; NXR], [f64; 2]) {
    let mut xi = [0.0; NXR];
    xi[R] = rng.random_range(-0.6..0.6);
    xi[V] = rng.random_range(-1.5..1.5);
    xi[U] = rng.random_range(12.0..35.0);
    if roll {
        xi[PHI] = rng.random_range(-0.1..0.1);
        xi[P] = rng.random_range(-0.5..0.5);
    }
    (
        xi,
        [rng.random_range(-3.0..2.0), rng.random_range(-0.12..0.12)],
    )
}

#[test]
fn the_shipped_sets_are_the_nominal_dynamic_and_the_worst_case_quasi_static_model() {
    let n = Params::hmmwv();
    let w = Params::hmmwv_roll_worst();
    assert_eq!(n.roll.unwrap().transfer_name(), "dynamic");
    assert_eq!(w.roll.unwrap().transfer_name(), "quasi-static");
    // The worst-case file is a copy of hmmwv.toml but for [roll].
    assert_eq!(Params { roll: None, ..n }, Params { roll: None, ..w });
    let RollParams::QuasiStatic(q) = w.roll.unwrap() else {
        unreachable!()
    };
    assert_eq!(q.kzy, [675.0, 1076.0]);
    let b = body(&nominal());
    assert_eq!(
        (b.sprung_mass, b.cg_height, b.track),
        (2097.85, 0.713, 1.82)
    );
    // The sprung mass sits where the vehicle's centre of gravity must be with a quarter of the
    // unsprung mass at each wheel: its moments about the front axle add up to m la.
    let g = SprungGeometry::new(&b, &n.vehicle);
    let mu = 2688.7 - 2097.85;
    assert!((g.unsprung_mass - mu).abs() < 1e-9);
    assert!((g.sprung_share[0] + g.sprung_share[1] - 2097.85).abs() < 1e-9);
    let moment = g.sprung_share[1] * 3.302 + 0.5 * mu * 3.302;
    assert!((moment - 2688.7 * 1.5775).abs() < 1e-6);
    // Roll arm: the roll axis between the roll centres at the sprung station.
    let want = (g.sprung_share[0] * 0.379 + g.sprung_share[1] * 0.327) / 2097.85;
    assert!((g.roll_arm - want).abs() < 1e-12 && (g.roll_arm - 0.354).abs() < 0.002);
}

#[test]
fn a_bad_roll_section_is_refused_naming_the_key_and_the_reason() {
    let with = |from: &str, to: &str| {
        assert!(HMMWV_TOML.contains(from), "{from}");
        Params::from_toml_str(&HMMWV_TOML.replace(from, to), "f.toml")
            .unwrap_err()
            .to_string()
    };
    let cases = [
        (
            "sprung_mass = 2097.85",
            "sprung_mass = 2700.0",
            ["roll.sprung_mass", "below the vehicle mass"],
        ),
        (
            "[0.379, 0.327]",
            "[0.379, 0.8]",
            ["roll.roll_centre_depth[1]", "below the ground"],
        ),
        (
            "[31000.0, 31000.0]",
            "[3000.0, 3000.0]",
            ["roll.roll_stiffness", "falls over"],
        ),
        ("track = 1.82", "track = -1.82", ["roll.track", "positive"]),
        (
            "transfer = \"dynamic\"",
            "transfer = \"static\"",
            ["f.toml", "unknown variant `static`"],
        ),
        (
            "[3300.0, 3300.0]",
            "[3300.0, -1.0]",
            ["roll.roll_damping[1]", "not be negative"],
        ),
    ];
    for (from, to, needles) in cases {
        let e = with(from, to);
        assert!(needles.iter().all(|n| e.contains(n)), "{to}: {e}");
    }
    let e = with("ixx = 1289.0", "ixx = 1289.0\nizz = 1.0");
    assert!(e.contains("izz"), "unknown key: {e}");
    let worst = include_str!("../../params/hmmwv-roll-worst.toml");
    let e = Params::from_toml_str(&worst.replace("[675.0, 1076.0]", "[675.0, -1.0]"), "w.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("roll.kzy[1]") && e.contains("not negative"),
        "{e}"
    );
    // The section is optional: the planar file without it loads.
    let planar = HMMWV_TOML.split("\n[roll]\n").next().unwrap();
    assert_eq!(Params::from_toml_str(planar, "p.toml").unwrap().roll, None);
}

#[test]
fn the_quasi_static_loads_are_vehiclemodels_formula_at_the_models_own_forces() {
    // VehicleModels.jl, Three_DOF/FZ_*.jl: Fz = 0.5 (FzF0 - KZX (ax - V r)) -+ KZYF (Fyf + Fyr) / m
    // (front; + KZX for the rear), left with -, right with +.
    let v = worst();
    let p = &v.planar.params.vehicle;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for _ in 0..500 {
        let (xi, u) = random_point(&mut rng, false);
        let loads = v.wheel_loads(&xi, &u);
        let ay = (loads.fy[0] + loads.fy[1]) / p.m;
        let long = p.kzx * (u[0] - xi[V] * xi[R]);
        let want = [
            0.5 * (p.fzf0 - long) - 675.0 * ay,
            0.5 * (p.fzf0 - long) + 675.0 * ay,
            0.5 * (p.fzr0 + long) - 1076.0 * ay,
            0.5 * (p.fzr0 + long) + 1076.0 * ay,
        ];
        if want.iter().any(|w| *w < 0.0) {
            // Past lift the outer wheel carries the whole axle.
            let ltr = loads.ltr();
            assert!(ltr.iter().any(|l| l.abs() == 1.0), "{ltr:?} at {xi:?}");
            continue;
        }
        for (got, want) in loads.wheels().iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want} at {xi:?}");
        }
        let residual = v.load_residual(&xi, &u);
        assert!(residual < 1e-6, "residual {residual} N at {xi:?} {u:?}");
        assert_eq!(v.derivative(&RollState::from(xi), &u)[PHI], 0.0);
    }
    // The rear inner wheel lifts at a_y = FzR0 / (2 KZYR) = 5.9 m/s^2 = 0.60 g (issue #21).
    assert!((p.fzr0 / (2.0 * 1076.0) / GRAVITY - 0.601).abs() < 1e-3);
}

#[test]
fn the_dynamic_loads_are_consistent_with_the_forces_they_produce() {
    let v = nominal();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..500 {
        let (xi, u) = random_point(&mut rng, true);
        let residual = v.load_residual(&xi, &u);
        assert!(residual < 1e-6, "residual {residual} N at {xi:?} {u:?}");
        let ltr = v.wheel_loads(&xi, &u).ltr();
        assert!(ltr.iter().all(|l| l.abs() <= 1.0), "{ltr:?}");
    }
}

/// 3 s of sinusoidal steering at 25 m/s on `v` and on its planar vehicle: the largest difference
/// of the planar states, and the roll plant's final roll states.
fn against_the_planar_plant(v: &RollVehicle) -> (f64, [f64; 2]) {
    let mut planar = State::zeros();
    planar[U] = 25.0;
    let mut rolled = with_roll(&planar, [0.0, 0.0]);
    let mut diff: f64 = 0.0;
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        let u = Control::new(-0.5, 0.08 * (2.0 * t).sin());
        planar = rk4_step(&v.planar, &planar, &u, 1e-3);
        rolled = RollState::from(rk4_step_generic(
            |x| v.derivative_generic(x, &u.data.0[0]),
            &rolled.data.0[0],
            1e-3,
        ));
        diff = diff.max((planar_part(&rolled) - planar).abs().max());
    }
    (diff, [rolled[PHI], rolled[P]])
}

#[test]
fn the_roll_plant_tends_to_the_3dof_plant_as_the_body_stops_rolling_and_transferring() {
    // Stiffer suspension and a wider track: the roll and the transfer vanish, and with them the
    // difference to the 3-DOF plant.
    let base = nominal();
    let b = body(&base);
    let diffs: Vec<f64> = [1.0, 10.0, 100.0, 1000.0]
        .iter()
        .map(|&s| {
            let stiff = RollBody {
                roll_stiffness: b.roll_stiffness.map(|k| k * s),
                roll_damping: b.roll_damping.map(|c| c * s.sqrt()),
                track: b.track * s,
                ..b
            };
            against_the_planar_plant(&RollVehicle::new(base.planar, RollParams::Dynamic(stiff))).0
        })
        .collect();
    assert!(diffs.windows(2).all(|w| w[1] < 0.5 * w[0]), "{diffs:?}");
    assert!(diffs[0] > 1e-2 && diffs[3] < 1e-4, "{diffs:?}");
}

#[test]
fn with_no_roll_moment_and_no_transfer_the_roll_plant_is_the_3dof_plant_exactly() {
    // h = d = h_u = 0: no roll moment from a_y, no transfer, so every wheel carries half its axle
    // and the per-wheel tires give the axle force of eq. (8).
    let base = nominal();
    let flat = RollBody {
        cg_height: 0.0,
        roll_centre_depth: [0.0, 0.0],
        unsprung_cg_height: 0.0,
        ..body(&base)
    };
    let v = RollVehicle::new(base.planar, RollParams::Dynamic(flat));
    let (diff, roll) = against_the_planar_plant(&v);
    assert!(diff < 1e-9, "planar states differ by {diff}");
    assert_eq!(roll, [0.0, 0.0]);
}

/// The lateral-roll energy of the body with no tire forces and no yaw (module doc of `roll`).
fn energy(v: &RollVehicle, lat: f64, phi: f64, p: f64) -> f64 {
    let b = body(v);
    let g = SprungGeometry::new(&b, &v.planar.params.vehicle);
    let m = v.planar.params.vehicle.m;
    let mse = b.sprung_mass * g.roll_arm;
    let k = b.roll_stiffness[0] + b.roll_stiffness[1];
    0.5 * m * lat * lat - mse * phi.cos() * lat * p
        + 0.5 * g.roll_inertia * p * p
        + mse * GRAVITY * phi.cos()
        + 0.5 * k * phi * phi
}

#[test]
fn the_undamped_body_keeps_its_energy_and_the_damped_one_loses_it() {
    let base = nominal();
    let undamped = RollVehicle::new(
        base.planar,
        RollParams::Dynamic(RollBody {
            roll_damping: [0.0, 0.0],
            ..body(&base)
        }),
    );
    for (v, conserved) in [(undamped, true), (base, false)] {
        // [V, phi, p] with no tire force: V' = a_y (r = 0), phi' = p, p' = phi''.
        let f = |x: &[f64; 3]| {
            let (a_y, phi_ddot) = v.body_accelerations(x[1], x[2], 0.0);
            [a_y, x[2], phi_ddot]
        };
        let mut x = [0.0, 0.08, 0.0];
        let e0 = energy(&v, x[0], x[1], x[2]);
        let mut last = e0;
        for _ in 0..20_000 {
            x = rk4_step_generic(f, &x, 2.5e-4);
            let e = energy(&v, x[0], x[1], x[2]);
            if conserved {
                assert!((e - e0).abs() < 1e-8 * e0, "energy drifted: {e} vs {e0}");
            } else {
                assert!(e <= last + 1e-9, "damping added energy: {e} > {last}");
            }
            last = e;
        }
        if !conserved {
            assert!(last < e0 - 1.0, "the damped body kept its energy");
        }
    }
}

#[test]
fn a_mirrored_state_gives_the_mirrored_motion_and_the_opposite_transfer() {
    // The PAC2002 set has small offsets (S_H, S_V) and a curvature that depends on the sign of
    // the slip (PEY3) that break the symmetry; without them the plant is symmetric in y -> -y.
    let mut params = Params::hmmwv();
    params.pacejka.pey3 = 0.0;
    (params.pacejka.phy1, params.pacejka.phy2) = (0.0, 0.0);
    (params.pacejka.pvy1, params.pacejka.pvy2) = (0.0, 0.0);
    let mirror = [1.0, -1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0];
    for roll in [
        params.roll.unwrap(),
        Params::hmmwv_roll_worst().roll.unwrap(),
    ] {
        let v = RollVehicle::new(Vehicle::new(params, TireKind::Ntf), roll);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let (mut xi, u) = random_point(&mut rng, v.has_roll_states());
            xi[4] = rng.random_range(-0.4..0.4);
            let flipped: [f64; NXR] = std::array::from_fn(|i| xi[i] * mirror[i]);
            let uf = [u[0], -u[1]];
            let d = v.derivative(&RollState::from(xi), &u);
            let df = v.derivative(&RollState::from(flipped), &uf);
            for i in 0..NXR {
                assert!((d[i] * mirror[i] - df[i]).abs() < 1e-9 * (1.0 + d[i].abs()));
            }
            let (a, b) = (v.wheel_loads(&xi, &u), v.wheel_loads(&flipped, &uf));
            for axle in 0..2 {
                assert!((a.ltr()[axle] + b.ltr()[axle]).abs() < 1e-12);
            }
        }
    }
}

/// 8 s of the constant control `u` from 20 m/s straight ahead: the final state and its loads.
fn step_steer(v: &RollVehicle, u: [f64; 2]) -> (RollState, kmpc_vehicle::roll::WheelLoads) {
    let mut xi = RollState::zeros();
    xi[U] = 20.0;
    for _ in 0..8000 {
        xi = RollState::from(rk4_step_generic(
            |x| v.derivative_generic(x, &u),
            &xi.data.0[0],
            1e-3,
        ));
    }
    (xi, v.wheel_loads(&xi.data.0[0], &u))
}

#[test]
fn a_step_steer_settles_at_the_analytic_steady_roll_angle_and_moment_balance() {
    let v = nominal();
    let b = body(&v);
    let g = SprungGeometry::new(&b, &v.planar.params.vehicle);
    let m = v.planar.params.vehicle.m;
    let u = [0.0, 0.03];
    let (xi, loads) = step_steer(&v, u);
    let a_y = loads.a_y;
    assert!(a_y > 3.0, "a left turn of some severity: a_y = {a_y}");
    // Steady roll: m_s e (a_y cos phi + g sin phi) = K phi, solved by Newton.
    let (mse, k) = (
        b.sprung_mass * g.roll_arm,
        b.roll_stiffness[0] + b.roll_stiffness[1],
    );
    let mut phi: f64 = 0.0;
    for _ in 0..20 {
        let f = mse * (a_y * phi.cos() + GRAVITY * phi.sin()) - k * phi;
        let df = mse * (-a_y * phi.sin() + GRAVITY * phi.cos()) - k;
        phi -= f / df;
    }
    assert!(phi > 0.02, "the body leans out of the turn: {phi}");
    assert!((xi[PHI] - phi).abs() < 1e-6, "phi {} vs {phi}", xi[PHI]);
    assert!(xi[P].abs() < 1e-6);
    // In a steady turn the tires carry m a_y, and the load difference holds the overturning
    // moment of the rigid body: sprung mass at h - e + e cos phi, its weight offset e sin phi,
    // the unsprung masses at the wheel centre.
    assert!((loads.fy[0] + loads.fy[1] - m * a_y).abs() < 1e-3);
    let overturning = b.sprung_mass * a_y * (b.cg_height - g.roll_arm + g.roll_arm * phi.cos())
        + b.sprung_mass * GRAVITY * g.roll_arm * phi.sin()
        + g.unsprung_mass * a_y * b.unsprung_cg_height;
    let held = 0.5 * b.track * (loads.difference[0] + loads.difference[1]);
    assert!(
        (held - overturning).abs() < 1e-6 * overturning,
        "{held} vs {overturning}"
    );
    let ltr = loads.ltr();
    assert!(ltr[0] > 0.0 && ltr[1] > 0.0 && ltr[1] < 1.0, "{ltr:?}");
}

#[test]
fn transfer_costs_grip_an_axle_with_unequal_wheel_loads_pushes_less() {
    let p = Params::hmmwv().pacejka;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..2000 {
        let alpha: f64 = rng.random_range(-0.3..0.3);
        let fz: f64 = rng.random_range(8000.0..18000.0);
        let d = rng.random_range(0.0..0.95) * fz;
        let even = pacejka_fy(&p, alpha, fz) - pacejka_fy(&p, 0.0, fz);
        let split = 0.5 * (pacejka_fy(&p, alpha, fz - d) + pacejka_fy(&p, alpha, fz + d))
            - 0.5 * (pacejka_fy(&p, 0.0, fz - d) + pacejka_fy(&p, 0.0, fz + d));
        assert!(
            split.abs() <= even.abs() + 1e-6,
            "alpha {alpha} Fz {fz} D {d}: {split} vs {even}"
        );
    }
}

/// Flies `plant` under a constant steer of `delta` rad at 25 m/s until the check decides.
fn steady_turn(plant: PlantModel, delta: f64, wheel_lift_ltr: f64) -> (Verdict, RollPeaks) {
    let config = ScenarioConfig {
        wheel_lift_ltr,
        ..ScenarioConfig::default()
    };
    let scenario = DoubleLaneChange::with_config(150.0, 25.0, config);
    let mut m = ManeuverStepper::new(plant, &scenario, 1e-3, 0.1);
    m.adopt(Plan::constant(0.0, 12.0, Control::new(0.0, delta)));
    loop {
        if let Some(v) = m.apply().or_else(|| m.advance()) {
            return (v, m.roll_peaks().unwrap_or_default());
        }
    }
}

#[test]
fn a_hard_turn_fails_on_wheel_lift_with_the_axle_the_place_and_the_time() {
    let (verdict, peaks) = steady_turn(PlantModel::Roll(worst()), 0.08, 1.0);
    let Verdict::Fail(f) = verdict else {
        panic!("{verdict}")
    };
    assert_eq!(f.tag(), "wheel-lift", "{f}");
    let FailureKind::WheelLift { axle, ltr, limit } = f.kind else {
        unreachable!()
    };
    // The rear axle of the worst case lifts first (KZYR / FzR0 > KZYF / FzF0), the left wheel
    // inside the left turn, while the car is still in its lane.
    assert_eq!((axle, limit), (Axle::Rear, 1.0));
    assert!(
        ltr >= 1.0 && peaks.ltr[1] >= 1.0 && peaks.ltr[0] < 1.0,
        "{ltr} {peaks:?}"
    );
    assert!(f.t > 0.1 && f.t < 1.5 && f.y > 0.0 && f.y < 4.3, "{f}");
    let text = f.to_string();
    assert!(
        text.contains("rear axle") && text.contains("left wheel"),
        "{text}"
    );
    // The planar plant has no loads to lift: the same turn leaves the lane.
    let (verdict, peaks) = steady_turn(PlantModel::Planar(worst().planar), 0.08, 1.0);
    assert!(
        matches!(verdict, Verdict::Fail(f) if f.tag() == "lane"),
        "{verdict}"
    );
    assert_eq!(peaks, RollPeaks::default());
    // The nominal body keeps its wheels down in the same turn, up to a lower threshold.
    let (verdict, peaks) = steady_turn(PlantModel::Roll(nominal()), 0.08, 1.0);
    assert!(
        matches!(verdict, Verdict::Fail(f) if f.tag() == "lane"),
        "{verdict}"
    );
    assert!(
        peaks.ltr[1] > 0.3 && peaks.ltr[1] < 1.0 && peaks.phi > 0.01,
        "{peaks:?}"
    );
    let (verdict, _) = steady_turn(PlantModel::Roll(nominal()), 0.08, 0.3);
    assert!(
        matches!(verdict, Verdict::Fail(f) if f.tag() == "wheel-lift"),
        "{verdict}"
    );
}

#[test]
fn a_heavier_plant_has_a_heavier_body_and_rolls_at_least_as_much_per_g() {
    use kmpc_vehicle::mismatch::{Knob, PlantMismatch};
    // Steady LTR of the rear axle per unit lateral acceleration after a step steer.
    let ltr_per_ay = |v: &RollVehicle| {
        let (_, loads) = step_steer(v, [0.0, 0.02]);
        loads.ltr()[1] / loads.a_y
    };
    let mut heavy = PlantMismatch::nominal();
    heavy.set(Knob::Mass, 1.3).unwrap();
    for set in [Params::hmmwv(), Params::hmmwv_roll_worst()] {
        let perturbed = heavy.plant_params(&set).unwrap();
        let roll = perturbed.roll.unwrap();
        let before = RollVehicle::new(Vehicle::new(set, TireKind::Ntf), set.roll.unwrap());
        let after = RollVehicle::new(Vehicle::new(perturbed, TireKind::Ntf), roll);
        let ratio = ltr_per_ay(&after) / ltr_per_ay(&before);
        // The quasi-static transfer per g stays (the same centre of gravity height); the dynamic
        // body rolls more on the same springs.
        assert!(
            (0.999..1.2).contains(&ratio),
            "{}: {ratio}",
            roll.transfer_name()
        );
        if let RollParams::Dynamic(b) = roll {
            assert!((b.sprung_mass - 1.3 * 2097.85).abs() < 1e-9);
        }
    }
    // The stepper applies the same scaling to the plant it flies.
    let scenario = DoubleLaneChange::new(150.0, 25.0);
    let fly = |m: ManeuverStepper| {
        let mut m = m;
        m.adopt(Plan::constant(0.0, 12.0, Control::new(0.0, 0.03)));
        for _ in 0..1500 {
            assert!(m.apply().is_none() && m.advance().is_none());
        }
        (*m.state(), m.roll_reading().unwrap())
    };
    let perturbed = heavy.plant_params(&Params::hmmwv()).unwrap();
    let direct = RollVehicle::new(
        Vehicle::new(perturbed, TireKind::Ntf),
        perturbed.roll.unwrap(),
    );
    let by_stepper = ManeuverStepper::new(PlantModel::Roll(nominal()), &scenario, 1e-3, 0.1)
        .with_mismatch(&heavy, 0)
        .unwrap();
    let built = ManeuverStepper::new(PlantModel::Roll(direct), &scenario, 1e-3, 0.1);
    assert_eq!(fly(by_stepper), fly(built));
}

#[test]
fn the_jacobians_through_the_load_iteration_match_central_differences() {
    // Away from lift (where the transfer is capped and the tire load clamped, both kinks).
    for v in [nominal(), worst()] {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut checked = 0;
        while checked < 100 {
            let (x, u) = random_point(&mut rng, v.has_roll_states());
            let xi = RollState::from(x);
            if v.wheel_loads(&x, &u).ltr().iter().any(|l| l.abs() > 0.9) {
                continue;
            }
            checked += 1;
            let j = v.jacobians(&xi, &u);
            // The dual numbers' values are the plain evaluation's (to rounding).
            let f = v.derivative(&xi, &u);
            assert!((j.f - f).abs().max() < 1e-12 * (1.0 + f.abs().max()));
            let (ltr, c, d) = v.ltr_jacobians(&xi, &u);
            let plain = v.wheel_loads(&x, &u).ltr();
            assert!((ltr[0] - plain[0]).abs() < 1e-12 && (ltr[1] - plain[1]).abs() < 1e-12);
            let h = 1e-6;
            for k in 0..NXR + 2 {
                let (mut xp, mut xm, mut up, mut um) = (xi, xi, u, u);
                if k < NXR {
                    xp[k] += h;
                    xm[k] -= h;
                } else {
                    up[k - NXR] += h;
                    um[k - NXR] -= h;
                }
                let df = (v.derivative(&xp, &up) - v.derivative(&xm, &um)) / (2.0 * h);
                let lp = v.wheel_loads(&xp.data.0[0], &up).ltr();
                let lm = v.wheel_loads(&xm.data.0[0], &um).ltr();
                for row in 0..NXR {
                    let exact = if k < NXR {
                        j.a[(row, k)]
                    } else {
                        j.b[(row, k - NXR)]
                    };
                    let tol = 1e-4 * (1.0 + exact.abs());
                    assert!(
                        (df[row] - exact).abs() < tol,
                        "df{row}/d{k}: {} vs {exact}",
                        df[row]
                    );
                }
                for axle in 0..2 {
                    let exact = if k < NXR {
                        c[(axle, k)]
                    } else {
                        d[(axle, k - NXR)]
                    };
                    let fd = (lp[axle] - lm[axle]) / (2.0 * h);
                    assert!(
                        (fd - exact).abs() < 1e-5 * (1.0 + exact.abs()),
                        "dLTR{axle}/d{k}: {fd} vs {exact}"
                    );
                }
            }
        }
    }
}

/// `axle_load_sensitivity` gives the plant's axle loads at the commanded acceleration: at
/// random states with no lateral-yaw product (`V r = 0`, straight or with one of them zero)
/// and random controls, `Fz_i = Fz_i0 (1 + kappa_i a_x)` on both sets; braking unloads the rear
/// axle and loads the front one.
#[test]
fn the_axle_load_sensitivity_gives_the_plants_axle_loads_at_the_commanded_acceleration() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for (v, params) in [
        (nominal(), Params::hmmwv()),
        (worst(), Params::hmmwv_roll_worst()),
    ] {
        let kappa = params.vehicle.axle_load_sensitivity();
        assert!(kappa[1] > 0.0 && kappa[0] < 0.0, "{kappa:?}");
        let static_load = [params.vehicle.fzf0, params.vehicle.fzr0];
        for i in 0..200 {
            let dynamic = matches!(v.roll, RollParams::Dynamic(_));
            let (mut xi, u) = random_point(&mut rng, dynamic && i % 2 == 0);
            // Zero the product V r, which the commanded-acceleration load leaves out.
            if i % 3 == 0 {
                xi[V] = 0.0
            } else {
                xi[R] = 0.0
            }
            let loads = v.wheel_loads(&xi, &u);
            for a in 0..2 {
                let want = static_load[a] * (1.0 + kappa[a] * u[0]);
                assert!(
                    (loads.axle[a] - want).abs() < 1e-9 * want,
                    "axle {a} at a_x {}: {} vs {want}",
                    u[0],
                    loads.axle[a]
                );
            }
        }
    }
}
