//! NL-MPC's shooting map on the nominal set's dynamic roll model (issue #21): its shooting state
//! carries the roll angle and rate (`NZ` = 7). The step equals the roll plant's own RK4, the
//! exact Jacobians, the weighted Hessian and the LTRs' Jacobians match central differences over
//! all nine inputs; the sizes are refused where they do not fit the plant. (The closed loop on
//! this model, with the bound and both subproblem solvers: `nl_roll`.)

use kmpc_controller::nlmpc::shooting::{shoot_state, ShootState, ShootingMap, NZU_ROLL, NZ_ROLL};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::{PlantKind, PlantModel};
use kmpc_vehicle::vehicle::{Control, State, PSI, R, U, V, Y};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type RollMap = ShootingMap<NZ_ROLL, NZU_ROLL>;
type RollShootState = ShootState<NZ_ROLL>;

/// Input `i` of `(z, u)` moved by `h`.
fn moved(z: RollShootState, u: Control, i: usize, h: f64) -> (RollShootState, Control) {
    let (mut z, mut u) = (z, u);
    if i < NZ_ROLL {
        z[i] += h;
    } else {
        u[i - NZ_ROLL] += h;
    }
    (z, u)
}

/// Largest relative mismatch `|a - b| / (1 + |b|)`.
fn mismatch(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + b.abs())
}

/// A random planar state, roll states and control.
fn draw(rng: &mut ChaCha8Rng) -> (State, [f64; 2], Control) {
    let mut xi = State::zeros();
    xi[Y] = rng.random_range(-2.0..2.0);
    xi[R] = rng.random_range(-0.4..0.4);
    xi[V] = rng.random_range(-1.5..1.5);
    xi[PSI] = rng.random_range(-0.3..0.3);
    xi[U] = rng.random_range(10.0..30.0);
    let roll = [rng.random_range(-0.1..0.1), rng.random_range(-0.5..0.5)];
    let u = Control::new(rng.random_range(-3.0..2.0), rng.random_range(-0.2..0.2));
    (xi, roll, u)
}

/// The largest mismatches of the map's Jacobians and of its weighted Hessian (for `lambda`)
/// against central differences at `(z, u)`.
fn derivative_mismatch(
    map: &RollMap,
    z: RollShootState,
    u: Control,
    lambda: RollShootState,
) -> (f64, f64) {
    let (_, a, b) = map.step_with_jacobians(&z, &u);
    let hess = map.weighted_hessian(&z, &u, &lambda);
    let gradient = |z: RollShootState, u: Control| {
        let (_, a, b) = map.step_with_jacobians(&z, &u);
        (a.transpose() * lambda, b.transpose() * lambda)
    };
    let (h, mut jac, mut hes) = (1e-6, 0.0f64, 0.0f64);
    for i in 0..NZU_ROLL {
        let (zp, up) = moved(z, u, i, h);
        let (zm, um) = moved(z, u, i, -h);
        let fd = (map.step(&zp, &up) - map.step(&zm, &um)) / (2.0 * h);
        for row in 0..NZ_ROLL {
            let exact = if i < NZ_ROLL {
                a[(row, i)]
            } else {
                b[(row, i - NZ_ROLL)]
            };
            jac = jac.max(mismatch(exact, fd[row]));
        }
        let (gp, gm) = (gradient(zp, up), gradient(zm, um));
        for j in 0..NZU_ROLL {
            let (p, m) = if j < NZ_ROLL {
                (gp.0[j], gm.0[j])
            } else {
                (gp.1[j - NZ_ROLL], gm.1[j - NZ_ROLL])
            };
            hes = hes.max(mismatch(hess[(i, j)], (p - m) / (2.0 * h)));
        }
    }
    assert!(
        hess.row(0).amax() == 0.0 && hess.column(0).amax() == 0.0,
        "F is linear in y"
    );
    (jac, hes)
}

#[test]
fn the_dynamic_shooting_map_is_the_roll_plants_rk4_with_exact_derivatives() {
    let plant = PlantKind::Roll.model(&Params::hmmwv()).unwrap();
    let (dt, substeps) = (0.1, 2);
    let map = RollMap::on_plant(plant, dt, substeps).unwrap();
    assert!(map.predicts_ltr());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut worst_jac, mut worst_hess, mut worst_ltr) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..25 {
        let (xi, roll, u) = draw(&mut rng);
        let z: RollShootState = shoot_state(&xi, roll);
        assert_eq!([z[5], z[6]], roll, "phi and p are the last two entries");
        // The roll plant's RK4 over the same substeps, roll states included.
        let (mut x, mut r) = (xi, roll);
        for _ in 0..substeps {
            (x, r) = plant.rk4_step(&x, r, &u, dt / f64::from(substeps));
        }
        let step = map.step(&z, &u);
        let plant_step: RollShootState = shoot_state(&x, r);
        assert!((step - plant_step).amax() < 1e-12, "{step} vs {plant_step}");

        let (f, _, _) = map.step_with_jacobians(&z, &u);
        assert!((f - step).amax() < 1e-12);
        let lambda = RollShootState::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let (jac, hess) = derivative_mismatch(&map, z, u, lambda);
        (worst_jac, worst_hess) = (worst_jac.max(jac), worst_hess.max(hess));

        let (l, c, d) = map.ltr_with_jacobians(&z, &u).unwrap();
        let reading = plant.roll_reading(&xi, roll, &u).unwrap().0;
        assert!((l[0] - reading.ltr[0]).abs() < 1e-12 && (l[1] - reading.ltr[1]).abs() < 1e-12);
        let ltr = |z: &RollShootState, u: &Control| map.ltr_with_jacobians(z, u).unwrap().0;
        let h = 1e-6;
        for i in 0..NZU_ROLL {
            let (zp, up) = moved(z, u, i, h);
            let (zm, um) = moved(z, u, i, -h);
            let fd = (ltr(&zp, &up) - ltr(&zm, &um)) / (2.0 * h);
            for axle in 0..2 {
                let exact = if i < NZ_ROLL {
                    c[(axle, i)]
                } else {
                    d[(axle, i - NZ_ROLL)]
                };
                worst_ltr = worst_ltr.max(mismatch(exact, fd[axle]));
            }
        }
        // The roll states move the LTR: the dynamic transfer is not algebraic in a_y alone.
        assert!(c[(0, 5)].abs() + c[(1, 5)].abs() > 0.0, "dLTR/dphi = 0");
    }
    assert!(
        worst_jac < 1e-5,
        "Jacobian vs central differences: {worst_jac:e}"
    );
    assert!(
        worst_hess < 1e-4,
        "Hessian vs central differences: {worst_hess:e}"
    );
    assert!(
        worst_ltr < 1e-5,
        "LTR Jacobian vs central differences: {worst_ltr:e}"
    );
}

#[test]
fn each_shooting_size_is_refused_on_the_plants_it_does_not_fit() {
    let (dt, substeps) = (0.1, 2);
    let nominal = PlantKind::Roll.model(&Params::hmmwv()).unwrap();
    let worst = PlantKind::Roll.model(&Params::hmmwv_roll_worst()).unwrap();
    let planar = PlantModel::Planar(*nominal.vehicle());
    for plant in [planar, worst] {
        let err = RollMap::on_plant(plant, dt, substeps).unwrap_err();
        assert!(err.contains("shoots on 5 states, not 7"), "{err}");
    }
    let err = ShootingMap::<5, 7>::on_plant(nominal, dt, substeps).unwrap_err();
    assert!(
        err.contains("dynamic roll model shoots on 7 states, not 5"),
        "{err}"
    );
}
