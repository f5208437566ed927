//! Prediction models: each turns the current state into the linear output prediction
//! `o = G u + h` of the QP (Markov parameters and free response), the only place where the MPC
//! formulations differ.

pub mod koopman;
pub mod local;

use crate::qp::QpData;
use kmpc_vehicle::vehicle::{Control, State};

/// A linear prediction of the outputs `[y, psi]` over the horizon, re-derived at every solve.
pub trait PredictionModel {
    /// Short name for reports, e.g. `LL-MPC`.
    fn name(&self) -> &str;

    /// Fills `data.markov` and `data.free` for a solve from state `xi`, with `u_applied` the
    /// control in force when the state was measured. Must not allocate.
    fn predict(&mut self, xi: &State, u_applied: &Control, data: &mut QpData);
}
