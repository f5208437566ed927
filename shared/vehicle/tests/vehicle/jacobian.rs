//! `Vehicle::jacobians` (forward-mode AD) against central finite differences.
//!
//! Criterion, per entry: |J_ad - J_fd| <= 1e-6 (|J_ad| + 1), i.e. 1e-6 relative for entries
//! above 1 in magnitude and 1e-6 absolute below (the entries of interest are O(1)..O(100) in SI
//! units; a pure relative test would demand impossible accuracy from the finite difference
//! on entries that are exactly or nearly zero). The step is h_i = 1e-6 (1 + |z_i|): the central
//! difference truncation error is O(h^2 f''') ~ 1e-12 and its round-off O(eps |f| / h) ~ 1e-8,
//! both far below the tolerance.

use kmpc_vehicle::params::Params;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle, NU, NX};
use proptest::prelude::*;

const TOL: f64 = 1e-6;

/// Central finite-difference Jacobians of `vehicle.derivative` at `(xi, zeta)`.
fn finite_difference(vehicle: &Vehicle, xi: &State, zeta: &Control) -> (Vec<f64>, Vec<f64>) {
    let mut a = vec![0.0; NX * NX];
    let mut b = vec![0.0; NX * NU];
    for col in 0..NX {
        let h = 1e-6 * (1.0 + xi[col].abs());
        let (mut p, mut m) = (*xi, *xi);
        p[col] += h;
        m[col] -= h;
        let d = (vehicle.derivative(&p, zeta) - vehicle.derivative(&m, zeta)) / (2.0 * h);
        for row in 0..NX {
            a[row * NX + col] = d[row];
        }
    }
    for col in 0..NU {
        let h = 1e-6 * (1.0 + zeta[col].abs());
        let (mut p, mut m) = (*zeta, *zeta);
        p[col] += h;
        m[col] -= h;
        let d = (vehicle.derivative(xi, &p) - vehicle.derivative(xi, &m)) / (2.0 * h);
        for row in 0..NX {
            b[row * NU + col] = d[row];
        }
    }
    (a, b)
}

/// The worst entry of `|ad - fd| / (TOL (|ad| + 1))`; <= 1 means agreement.
fn worst_mismatch(reference: &Vehicle, ad: &Vehicle, xi: &State, zeta: &Control) -> f64 {
    let (f, a, b) = ad.jacobians(xi, zeta);
    let f_direct = ad.derivative(xi, zeta);
    // Dual arithmetic may order the operations differently: agree to a few ulps.
    for row in 0..NX {
        let (x, y) = (f[row], f_direct[row]);
        assert!(
            (x - y).abs() <= 1e-13 * (1.0 + y.abs()),
            "jacobians().0 = {f:?}, f = {f_direct:?}"
        );
    }
    let (fa, fb) = finite_difference(reference, xi, zeta);
    let mut worst: f64 = 0.0;
    for row in 0..NX {
        for col in 0..NX {
            let (x, y) = (a[(row, col)], fa[row * NX + col]);
            worst = worst.max((x - y).abs() / (TOL * (x.abs() + 1.0)));
        }
        for col in 0..NU {
            let (x, y) = (b[(row, col)], fb[row * NU + col]);
            worst = worst.max((x - y).abs() / (TOL * (x.abs() + 1.0)));
        }
    }
    worst
}

/// A realistic state/control box: U 5..40, |V| < 3, |r| < 1, |psi| < 0.6, |delta| < 0.5 and
/// a_x inside the actuator limits at that U (as a fraction of the way from a_x,min to a_x,max).
fn point() -> impl Strategy<Value = (State, Control)> {
    (
        (-100.0..100.0f64, -5.0..5.0f64, -1.0..1.0f64),
        (-3.0..3.0f64, -0.6..0.6f64, 5.0..40.0f64),
        (0.0..1.0f64, -0.5..0.5f64),
    )
        .prop_map(|((x, y, r), (v, psi, u), (s, delta))| {
            let act = Params::hmmwv().actuator;
            let a_x = act.ax_min(u) + s * (act.ax_max(u) - act.ax_min(u));
            (State::from([x, y, r, v, psi, u]), Control::new(a_x, delta))
        })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn ntf_jacobians_match_finite_differences((xi, zeta) in point()) {
        let vehicle = Vehicle::new(Params::hmmwv(), TireKind::Ntf);
        let worst = worst_mismatch(&vehicle, &vehicle, &xi, &zeta);
        prop_assert!(worst <= 1.0, "mismatch {worst} x tolerance at {xi:?} {zeta:?}");
    }

    #[test]
    fn ltf_jacobians_match_finite_differences((xi, zeta) in point()) {
        let vehicle = Vehicle::new(Params::hmmwv(), TireKind::Ltf);
        let worst = worst_mismatch(&vehicle, &vehicle, &xi, &zeta);
        prop_assert!(worst <= 1.0, "mismatch {worst} x tolerance at {xi:?} {zeta:?}");
    }
}

/// The criterion has teeth: the AD Jacobian of one tire model does not pass against the finite
/// differences of the other.
#[test]
fn criterion_rejects_the_wrong_model() {
    let ntf = Vehicle::new(Params::hmmwv(), TireKind::Ntf);
    let ltf = Vehicle::new(Params::hmmwv(), TireKind::Ltf);
    let xi = State::from([0.0, 0.0, 0.3, 0.5, 0.1, 20.0]);
    let zeta = Control::new(-1.0, 0.05);
    assert!(worst_mismatch(&ltf, &ntf, &xi, &zeta) > 10.0);
    assert!(worst_mismatch(&ntf, &ltf, &xi, &zeta) > 10.0);
}

/// The load transfer enters the Jacobian: d(r')/d(a_x) is nonzero under the Pacejka model (the
/// axle loads depend on a_x) and exactly zero under the linear model (forces ignore the load).
#[test]
fn load_transfer_shows_in_the_control_jacobian() {
    let xi = State::from([0.0, 0.0, 0.2, 0.3, 0.0, 20.0]);
    let zeta = Control::new(-2.0, 0.05);
    let (_, _, b_ntf) = Vehicle::new(Params::hmmwv(), TireKind::Ntf).jacobians(&xi, &zeta);
    let (_, _, b_ltf) = Vehicle::new(Params::hmmwv(), TireKind::Ltf).jacobians(&xi, &zeta);
    assert!(
        b_ntf[(2, 0)].abs() > 1e-3,
        "ntf d r'/d a_x = {}",
        b_ntf[(2, 0)]
    );
    assert_eq!(b_ltf[(2, 0)], 0.0);
    assert_eq!(b_ntf[(5, 0)], 1.0);
}
