//! kmpc shared crate: everything the plant, the controller and the tools agree on.
//!
//! The data path starts here: [`params`] (the HMMWV parameter set) -> [`tire`] (eq. (8)) ->
//! [`vehicle`] (eqs. (3)-(7)) -> [`integrate`] (RK4) -> [`scenario`] (Table III and the success
//! check).
#![warn(missing_docs)]

pub mod config_file;
pub mod integrate;
pub mod ipc;
pub mod koopman;
pub mod latency;
pub mod pair_args;
pub mod params;
pub mod plan;
pub mod ring;
pub mod rt;
pub mod sample;
pub mod sample_check;
pub mod scenario;
pub mod tire;
pub mod vehicle;

/// A scalar the dynamics can be evaluated in: `f64` for values, forward-mode dual numbers for
/// exact Jacobians.
pub trait Real: num_dual::DualNum<Primitive = f64> + Copy {}

impl<T: num_dual::DualNum<Primitive = f64> + Copy> Real for T {}
