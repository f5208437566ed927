//! Exact discretisation (A_d = exp(A dt), Gamma = int_0^dt exp(A s) ds) against an independent
//! fine RK4 integration of the matrix ODEs X' = A X, X(0) = I and G' = X, G(0) = 0.

use kmpc_koopman::model::discretize;
use nalgebra::DMatrix;

#[test]
fn discretisation_matches_fine_rk4_of_the_matrix_ode() {
    // A stiff-ish, non-normal, partly singular 5x5 matrix (a zero column like x, y in the model).
    let a = DMatrix::from_row_slice(
        5,
        5,
        &[
            0.0, 0.0, 1.0, 0.0, 0.0, //
            0.0, 0.0, 0.0, 1.0, 0.0, //
            0.0, 0.0, -8.0, 3.0, 0.5, //
            0.0, 0.0, -2.0, -5.0, 1.0, //
            0.0, 0.0, 0.0, 0.0, 0.0,
        ],
    );
    let dt = 0.1;
    let (ad, gamma) = discretize(&a, dt);
    // RK4 of d/dt [X, G] = [A X, X].
    let n = 5;
    let steps = 2000;
    let h = dt / steps as f64;
    let (mut x, mut g) = (DMatrix::<f64>::identity(n, n), DMatrix::<f64>::zeros(n, n));
    for _ in 0..steps {
        let f = |x: &DMatrix<f64>| (&a * x, x.clone());
        let (k1x, k1g) = f(&x);
        let (k2x, k2g) = f(&(&x + &k1x * (h / 2.0)));
        let (k3x, k3g) = f(&(&x + &k2x * (h / 2.0)));
        let (k4x, k4g) = f(&(&x + &k3x * h));
        x += (&k1x + &k2x * 2.0 + &k3x * 2.0 + &k4x) * (h / 6.0);
        g += (&k1g + &k2g * 2.0 + &k3g * 2.0 + &k4g) * (h / 6.0);
    }
    assert!((&ad - &x).amax() < 1e-12, "A_d error {}", (&ad - &x).amax());
    assert!(
        (&gamma - &g).amax() < 1e-12,
        "Gamma error {}",
        (&gamma - &g).amax()
    );
    // Zero-matrix sanity: exp(0) = I, Gamma = dt I.
    let (ad0, g0) = discretize(&DMatrix::zeros(3, 3), 0.25);
    assert!((ad0 - DMatrix::<f64>::identity(3, 3)).amax() < 1e-15);
    assert!((g0 - DMatrix::<f64>::identity(3, 3) * 0.25).amax() < 1e-15);
}
