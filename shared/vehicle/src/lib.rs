//! The vehicle side of kmpc: everything about the car and the maneuver, no I/O and no solver.
//!
//! Data path: [`params`] (the HMMWV parameter set) -> [`tire`] (eq. (8)) -> [`vehicle`]
//! (eqs. (3)-(7)) -> [`integrate`] (RK4) -> [`scenario`] (Table III and the success check) ->
//! [`stepper`] (one maneuver at the plant step, shared by the in-process harness and the plant
//! process); [`plan`] is what a controller hands the plant (a zero-order hold of future controls);
//! [`mismatch`] makes the plant differ from the nominal vehicle (friction, mass, CG, actuators,
//! measurement noise); [`roll`] is the rollover-aware plant (per-wheel loads, roll states, the
//! load transfer ratio; issue #21).
#![warn(missing_docs)]

pub mod config_file;
pub mod integrate;
pub mod mismatch;
pub mod params;
pub mod plan;
pub mod plant;
pub mod roll;
pub mod scenario;
pub mod stepper;
pub mod tire;
pub mod vehicle;

/// A scalar the dynamics can be evaluated in: `f64` for values, forward-mode dual numbers for
/// exact Jacobians.
pub trait Real: num_dual::DualNum<Primitive = f64> + Copy {}

impl<T: num_dual::DualNum<Primitive = f64> + Copy> Real for T {}
