//! The KMPC prediction (Markov parameters and free response from one precomputed map) against a
//! direct simulation of the discretised linearised Koopman model (17): `z_{k+1} = A_d z_k +
//! Gamma B_lin u_k` with `B_lin = B + sum_j z0_j N_j`, outputs read off the lifted state.

use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::QpData;
use kmpc_koopman::{standard_model, PHI0};
use kmpc_vehicle::vehicle::{Control, State, NU, PSI, R, U, V, Y};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn prediction_matches_a_direct_simulation_of_the_linearised_model() {
    let (dt, steps) = (0.1, 30);
    let model = standard_model("lhs-cr100").expect("shipped model");
    let mut predictor = KoopmanPredictor::new("LHS", model.clone(), dt, steps);
    let (a_d, gamma) = model.discretize(dt);
    let nz = model.nz();
    let psi_row = PHI0 + model.basis.linear_term(2); // psi is lifted coordinate 2 of (r, V, psi, U)
    let (psi_scale, psi_center) = (
        model.basis.scaling.half_width(2),
        model.basis.scaling.center(2),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut data = QpData::new(steps);
    for _ in 0..20 {
        let mut xi = State::zeros();
        xi[Y] = rng.random_range(-2.0..2.0);
        xi[R] = rng.random_range(-0.5..0.5);
        xi[V] = rng.random_range(-1.0..1.0);
        xi[PSI] = rng.random_range(-0.3..0.3);
        xi[U] = rng.random_range(10.0..30.0);
        predictor.predict(&xi.into(), &Control::zeros(), &mut data);

        let mut z0 = vec![0.0; nz];
        model.basis.lift_into(&xi, &mut z0);
        let mut b_lin = DMatrix::zeros(nz, NU);
        model.b_lin_into(&z0, &mut b_lin);
        let b_d = &gamma * &b_lin;
        let controls: Vec<DVector<f64>> = (0..steps)
            .map(|_| {
                DVector::from_vec(vec![
                    rng.random_range(-5.0..2.0),
                    rng.random_range(-0.3..0.3),
                ])
            })
            .collect();
        let mut z = DVector::from_vec(z0);
        for k in 1..=steps {
            z = &a_d * &z + &b_d * &controls[k - 1];
            let direct = [z[Y], psi_scale * z[psi_row] + psi_center];
            let mut predicted = data.free[k - 1];
            for (j, u) in controls.iter().enumerate().take(k) {
                let e = data.markov[k - 1 - j];
                for (c, p) in predicted.iter_mut().enumerate() {
                    *p += e[(c, 0)] * u[0] + e[(c, 1)] * u[1];
                }
            }
            for c in 0..2 {
                let err = (predicted[c] - direct[c]).abs();
                assert!(
                    err <= 1e-9 * (1.0 + direct[c].abs()),
                    "step {k} output {c}: predicted {} direct {} (state {xi:?})",
                    predicted[c],
                    direct[c]
                );
            }
        }
    }
}
