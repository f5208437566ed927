//! Fixed-step explicit Runge-Kutta 4 integration of the vehicle dynamics under a zero-order-hold
//! control (the plant integrates at 1 ms by default).

use crate::vehicle::{Control, State, Vehicle};
use crate::Real;

/// Default plant integration step [s].
pub const DEFAULT_PLANT_DT: f64 = 1e-3;

/// One classical RK4 step of length `h` with the control held constant over the step.
pub fn rk4_step(vehicle: &Vehicle, xi: &State, zeta: &Control, h: f64) -> State {
    let u = zeta.data.0[0];
    State::from(rk4_step_generic(
        |x| vehicle.derivative_generic(x, &u),
        &xi.data.0[0],
        h,
    ))
}

/// One classical RK4 step of length `h` of `x' = f(x)` in any [`Real`] (values in `f64`,
/// Jacobians and Hessians in dual numbers), the one RK4 of the plant and of NL-MPC's shooting
/// map: `k1 = f(x)`, `k2 = f(x + h/2 k1)`, `k3 = f(x + h/2 k2)`, `k4 = f(x + h k3)`,
/// `x+ = x + (k1 + 2 k2 + 2 k3 + k4) h/6` (summed left to right).
pub fn rk4_step_generic<T: Real, const N: usize>(
    f: impl Fn(&[T; N]) -> [T; N],
    x: &[T; N],
    h: f64,
) -> [T; N] {
    let axpy = |k: &[T; N], a: f64| -> [T; N] { std::array::from_fn(|i| x[i] + k[i] * a) };
    let k1 = f(x);
    let k2 = f(&axpy(&k1, 0.5 * h));
    let k3 = f(&axpy(&k2, 0.5 * h));
    let k4 = f(&axpy(&k3, h));
    std::array::from_fn(|i| x[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * (h / 6.0))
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
