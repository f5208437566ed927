//! Fixed-step explicit Runge-Kutta 4 integration of the vehicle dynamics under a zero-order-hold
//! control (the plant integrates at 1 ms by default).

use crate::vehicle::{Control, State, Vehicle};

/// Default plant integration step [s].
pub const DEFAULT_PLANT_DT: f64 = 1e-3;

/// One classical RK4 step of length `h` with the control held constant over the step.
pub fn rk4_step(vehicle: &Vehicle, xi: &State, zeta: &Control, h: f64) -> State {
    let k1 = vehicle.derivative(xi, zeta);
    let k2 = vehicle.derivative(&(xi + k1 * (0.5 * h)), zeta);
    let k3 = vehicle.derivative(&(xi + k2 * (0.5 * h)), zeta);
    let k4 = vehicle.derivative(&(xi + k3 * h), zeta);
    xi + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// Integrates from `xi` over `duration` with constant `zeta` in `ceil(duration / h)` equal steps
/// of at most `h`, so that the end time is hit exactly.
pub fn rk4_span(vehicle: &Vehicle, xi: &State, zeta: &Control, duration: f64, h: f64) -> State {
    let steps = (duration / h - 1e-9).ceil().max(1.0) as usize;
    let step = duration / steps as f64;
    let mut x = *xi;
    for _ in 0..steps {
        x = rk4_step(vehicle, &x, zeta, step);
    }
    x
}
