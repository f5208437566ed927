//! NL-MPC's shooting map on the quasi-static rollover-aware model (issue #21): the step equals
//! the roll plant's own RK4, and the LTRs' Jacobians match central differences; the dynamic roll
//! model (roll states) is refused.

use kmpc_controller::nlmpc::shooting::{expand, reduce, ShootState, ShootingMap, NZ};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::vehicle::{Control, NU};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn the_quasi_static_shooting_map_is_the_roll_plants_rk4_with_exact_ltr_jacobians() {
    let params = Params::hmmwv_roll_worst();
    let plant = PlantKind::Roll.model(&params).unwrap();
    let (dt, substeps) = (0.1, 4);
    let map = ShootingMap::on_plant(plant, dt, substeps).unwrap();
    assert!(map.predicts_ltr());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..50 {
        let z = ShootState::from([
            rng.random_range(-2.0..2.0),
            rng.random_range(-0.3..0.3),
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.3..0.3),
            rng.random_range(10.0..30.0),
        ]);
        let u = Control::new(rng.random_range(-2.0..2.0), rng.random_range(-0.1..0.1));
        // The roll plant's RK4 over the same substeps.
        let mut xi = expand(&z, 0.0);
        let mut roll = [0.0; 2];
        for _ in 0..substeps {
            (xi, roll) = plant.rk4_step(&xi, roll, &u, dt / f64::from(substeps));
        }
        let step = map.step(&z, &u);
        assert!(
            (step - reduce(&xi)).amax() < 1e-12,
            "{step} vs {}",
            reduce(&xi)
        );
        assert_eq!(roll, [0.0; 2], "the quasi-static model has no roll states");
        let (l, c, d) = map.ltr_with_jacobians(&z, &u).unwrap();
        let reading = plant
            .roll_reading(&expand(&z, 0.0), [0.0; 2], &u)
            .unwrap()
            .0;
        assert!((l[0] - reading.ltr[0]).abs() < 1e-12 && (l[1] - reading.ltr[1]).abs() < 1e-12);
        let ltr = |z: &ShootState, u: &Control| map.ltr_with_jacobians(z, u).unwrap().0;
        let h = 1e-6;
        for i in 0..NZ {
            let mut e = ShootState::zeros();
            e[i] = h;
            let fd = (ltr(&(z + e), &u) - ltr(&(z - e), &u)) / (2.0 * h);
            for a in 0..2 {
                assert!(
                    (fd[a] - c[(a, i)]).abs() < 1e-5 * (1.0 + c[(a, i)].abs()),
                    "dLTR_{a}/dz_{i}"
                );
            }
        }
        for j in 0..NU {
            let mut e = Control::zeros();
            e[j] = h;
            let fd = (ltr(&z, &(u + e)) - ltr(&z, &(u - e))) / (2.0 * h);
            for a in 0..2 {
                assert!(
                    (fd[a] - d[(a, j)]).abs() < 1e-5 * (1.0 + d[(a, j)].abs()),
                    "dLTR_{a}/du_{j}"
                );
            }
        }
    }
    let nominal = PlantKind::Roll.model(&Params::hmmwv()).unwrap();
    let err = ShootingMap::on_plant(nominal, dt, substeps).unwrap_err();
    assert!(err.contains("roll states"), "{err}");
}
