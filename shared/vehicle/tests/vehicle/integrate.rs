//! RK4 order of convergence on a 3 s open-loop trajectory with steering and braking.

use kmpc_vehicle::integrate::{rk4_span, rk4_step};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle};

/// Piecewise-constant control over [0, 3] s, switching on whole 0.5 s marks so that every step
/// size used below lands on the switches: steer left and brake, steer right and brake harder,
/// then straighten and coast.
const SEGMENTS: [(f64, f64, f64); 3] = [(1.0, -1.0, 0.06), (1.0, -3.0, -0.06), (1.0, 0.0, 0.0)];

fn trajectory_end(vehicle: &Vehicle, h: f64) -> State {
    let mut xi = State::from([0.0, 0.0, 0.0, 0.0, 0.0, 25.0]);
    for (duration, a_x, delta) in SEGMENTS {
        let n = (duration / h).round() as usize;
        for _ in 0..n {
            xi = rk4_step(vehicle, &xi, &Control::new(a_x, delta), h);
        }
    }
    xi
}

/// Error of the end state: max over components, each relative to its own scale (x is ~70 m,
/// the others O(1)), so no component dominates just by its unit.
fn error(a: &State, b: &State) -> f64 {
    (a - b)
        .iter()
        .zip(b.iter())
        .map(|(d, s)| d.abs() / (1.0 + s.abs()))
        .fold(0.0, f64::max)
}

fn ratios(tire: TireKind) -> Vec<(f64, f64, f64)> {
    let vehicle = Vehicle::new(Params::hmmwv(), tire);
    let reference = trajectory_end(&vehicle, 1e-4);
    let steps = [0.04, 0.02, 0.01, 0.005];
    let errors: Vec<f64> = steps
        .iter()
        .map(|&h| error(&trajectory_end(&vehicle, h), &reference))
        .collect();
    (1..steps.len())
        .map(|i| (steps[i], errors[i], errors[i - 1] / errors[i]))
        .collect()
}

#[test]
fn rk4_is_fourth_order_ntf() {
    for (h, e, ratio) in ratios(TireKind::Ntf) {
        eprintln!("ntf: h = {h}: error {e:.3e}, ratio e(2h)/e(h) = {ratio:.2}");
        assert!((12.0..=20.0).contains(&ratio), "h = {h}: ratio {ratio}");
    }
}

#[test]
fn rk4_is_fourth_order_ltf() {
    for (h, e, ratio) in ratios(TireKind::Ltf) {
        eprintln!("ltf: h = {h}: error {e:.3e}, ratio e(2h)/e(h) = {ratio:.2}");
        assert!((12.0..=20.0).contains(&ratio), "h = {h}: ratio {ratio}");
    }
}

/// `rk4_span` hits the end time exactly with equal sub-steps no longer than `h`.
#[test]
fn rk4_span_equals_equal_substeps() {
    let vehicle = Vehicle::new(Params::hmmwv(), TireKind::Ntf);
    let xi = State::from([0.0, 0.0, 0.1, 0.2, 0.0, 20.0]);
    let zeta = Control::new(-1.0, 0.03);
    // 0.0105 s in steps of at most 0.001 s: 11 steps of 0.0105/11 s.
    let mut manual = xi;
    for _ in 0..11 {
        manual = rk4_step(&vehicle, &manual, &zeta, 0.0105 / 11.0);
    }
    let spanned = rk4_span(&vehicle, &xi, &zeta, 0.0105, 0.001);
    assert!(
        error(&spanned, &manual) < 1e-14,
        "{spanned:?} vs {manual:?}"
    );
    // A whole number of steps is not rounded up to one more.
    let mut manual = xi;
    for _ in 0..10 {
        manual = rk4_step(&vehicle, &manual, &zeta, 0.001);
    }
    let spanned = rk4_span(&vehicle, &xi, &zeta, 0.01, 0.001);
    assert!(error(&spanned, &manual) < 1e-14);
}
