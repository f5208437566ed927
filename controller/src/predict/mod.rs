//! Prediction models: each turns the current state into the linear output prediction
//! `o = G u + h` of the QP (Markov parameters and free response), the only place where the MPC
//! formulations differ.

pub mod koopman;
pub mod local;
pub mod schedule;
pub mod scheduled;

use crate::qp::QpData;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::vehicle::Control;
pub use schedule::SchedulePoint;

/// A linear prediction of the outputs `[y, psi]` over the horizon, re-derived at every solve.
pub trait PredictionModel {
    /// Short name for reports, e.g. `LL-MPC`.
    fn name(&self) -> &str;

    /// Fills `data.markov` and `data.free` (and, when it [`Self::predicts_ltr`],
    /// `data.ltr_markov` and `data.ltr_free`) for a solve from `measured`, with `u_applied` the
    /// control in force when the state was measured. Must not allocate.
    fn predict(&mut self, measured: &Measurement, u_applied: &Control, data: &mut QpData);

    /// True when the model predicts the load transfer ratios (`QpData::ltr_markov`,
    /// `ltr_free`; the roll-aware formulations, issue #21): only then does the OCP get the
    /// load-transfer bound. The default is false.
    fn predicts_ltr(&self) -> bool {
        false
    }

    /// `[kappa_f, kappa_r]` when the LTR outputs are transfers relative to the axle loads
    /// `1 + kappa_i a_x` (a Koopman roll model's read-out, [`kmpc_koopman::LtrReadout`]): the
    /// bound then reads `|l| <= ltr_max (1 + kappa_i a_x)`. The default, zero, is for a model
    /// that predicts the LTRs themselves.
    fn ltr_load_sensitivity(&self) -> [f64; 2] {
        [0.0; 2]
    }

    /// Sees the plan a solve made from the last prediction (a scheduled model reads the slip it
    /// predicts from it). Must not allocate. The default does nothing.
    fn observe_plan(&mut self, _plan: &Plan) {}

    /// A new maneuver starts: anything carried from solve to solve is forgotten. The default
    /// does nothing.
    fn start_maneuver(&mut self) {}

    /// The scheduling variable and the point chosen in the last prediction, for a scheduled
    /// model (`None`, the default, for the others).
    fn schedule_point(&self) -> Option<SchedulePoint> {
        None
    }
}
