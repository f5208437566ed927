//! The LTR read-out's multi-step calibration (issue #21, docs/rollover.md).
//!
//! The read-out is fitted on the plant's own lifted states, but the KMPC reads it off the lifted
//! state its linearised model (17) predicts, and over a horizon that prediction shrinks the
//! transfer: the LHS and OL2 models' multi-step gains are 0.25-0.7. Bounded on such a prediction, the
//! plant's transfer exceeds the bound, and the worst case's wheels lift. The calibration scales
//! each axle's read-out rows by the least-squares factor that maps the predicted transfer onto
//! the plant's over the horizon,
//!
//! `g_i = max(1, sum tau_i tau_hat_i / sum tau_hat_i^2)`,
//!
//! over every step of [`STARTS`] open-loop predictions of [`HORIZON_STEPS`] steps of [`DT`]
//! (the KMPC's default horizon, 3 s) from upright starts under smooth random controls at CR
//! [`CR`] (the scenario's lane-change steering), against the plant of the model's own training
//! set, taking only the steps with every wheel on the ground (the plant caps |LTR| at 1). A
//! factor below 1 (a model that overpredicts the transfer) is not applied: the calibration only
//! ever tightens the bound. One above the model file's limit (`MAX_CALIBRATION`, 10) is
//! clamped to it.

use super::data::open_loop_cases;
use super::model::{KoopmanModel, MAX_CALIBRATION};
use super::validate::{plant_roll_rollout, predict_lbk_roll};
use kmpc_vehicle::plant::PlantModel;

/// Prediction step [s] of the calibration (the KMPC's default `ocp.dt`).
pub const DT: f64 = 0.1;
/// Prediction steps of the calibration (the KMPC's default horizon of 3 s).
pub const HORIZON_STEPS: usize = 30;
/// Upright starts of the calibration.
pub const STARTS: usize = 200;
/// Control range (a fraction, eq. (18)) of the calibration's open-loop controls.
pub const CR: f64 = 0.05;
/// Seed of the calibration's starts and controls.
pub const SEED: u64 = 0xca1b;
/// Plant substeps per prediction step (RK4 at 1 ms).
pub const SUBSTEPS: usize = 100;

/// The least-squares factors `[g_f, g_r]` mapping `model`'s predicted transfer onto `plant`'s
/// (see the module docs; above 1 the model underpredicts), before the clamps; `None` for a
/// model without a read-out, a planar plant, or when no predicted step has a transfer.
pub fn transfer_factor(model: &KoopmanModel, plant: &PlantModel) -> Option<[f64; 2]> {
    step_sums(model, plant)?.0.factor()
}

/// [`transfer_factor`] step by step: the factor of each of the [`HORIZON_STEPS`] prediction
/// steps on its own (`None` for a step without a predicted transfer), to show how the
/// prediction's shrinkage grows along the horizon (`kmpc_tools`'s `step_factors` example).
pub fn transfer_factor_by_step(
    model: &KoopmanModel,
    plant: &PlantModel,
) -> Option<Vec<Option<[f64; 2]>>> {
    Some(
        step_sums(model, plant)?
            .1
            .iter()
            .map(StepSums::factor)
            .collect(),
    )
}

/// Per axle, `sum tau tau_hat` and `sum tau_hat^2` over some predicted steps.
#[derive(Debug, Clone, Copy, Default)]
struct StepSums {
    cross: [f64; 2],
    predicted_sq: [f64; 2],
}

impl StepSums {
    fn add(&mut self, tau: f64, tau_hat: f64, i: usize) {
        self.cross[i] += tau * tau_hat;
        self.predicted_sq[i] += tau_hat * tau_hat;
    }

    fn factor(&self) -> Option<[f64; 2]> {
        (self.predicted_sq.iter().all(|s| *s > 0.0) && self.cross.iter().all(|c| c.is_finite()))
            .then(|| std::array::from_fn(|i| self.cross[i] / self.predicted_sq[i]))
    }
}

/// The sums over every step of the calibration's cases with every wheel on the ground (added
/// case by case, step by step: the order fixes the factor's bits, and so the model files'), and
/// the sums of each prediction step on its own (index k: the step's end after k + 1 controls).
fn step_sums(model: &KoopmanModel, plant: &PlantModel) -> Option<(StepSums, Vec<StepSums>)> {
    let readout = model.ltr.as_ref()?;
    let (ad, gamma) = model.discretize(DT);
    let cases = open_loop_cases(plant.vehicle(), CR, STARTS, HORIZON_STEPS, DT, SEED);
    let mut total = StepSums::default();
    let mut sums = vec![StepSums::default(); HORIZON_STEPS];
    for (xi0, controls) in &cases {
        let predicted = predict_lbk_roll(model, &ad, &gamma, xi0, [0.0; 2], controls);
        let plant_steps = plant_roll_rollout(plant, xi0, controls, DT, SUBSTEPS)?;
        let steps = controls.iter().zip(&predicted).zip(plant_steps);
        for (sum, ((u, p), (_, actual))) in sums.iter_mut().zip(steps) {
            if actual.iter().any(|l| l.abs() >= 1.0) {
                continue;
            }
            let predicted = p.ltr?;
            for i in 0..2 {
                let load = 1.0 + readout.load_sensitivity[i] * u[0];
                let (tau, tau_hat) = (actual[i] * load, predicted[i] * load);
                total.add(tau, tau_hat, i);
                sum.add(tau, tau_hat, i);
            }
        }
    }
    Some((total, sums))
}

/// Calibrates `model`'s LTR read-out against `plant` (see the module docs): scales each axle's
/// rows by `g_i` of [`transfer_factor`], clamped to `[1, MAX_CALIBRATION]` (a factor above
/// the model file's limit is no calibration of a model, but the file stays loadable). Returns
/// the factors applied; a model without a read-out is left as it is (`None`).
pub fn calibrate(model: &mut KoopmanModel, plant: &PlantModel) -> Option<[f64; 2]> {
    let factor = transfer_factor(model, plant)?.map(|g| g.clamp(1.0, MAX_CALIBRATION));
    model.ltr.as_mut()?.scale_rows(factor);
    Some(factor)
}
