//! The plant side of a sweep's options: the wheel-lift criterion and the plant draws checked
//! against the plant before any run.

use anyhow::{anyhow, bail, Result};
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
use kmpc_vehicle::mismatch::{Actuators, PlantMismatch};
use kmpc_vehicle::plant::{PlantKind, PlantModel};
use kmpc_vehicle::scenario::ScenarioConfig;

/// The scenario criteria with the wheel-lift threshold `--wheel-lift-ltr`, checked (a threshold
/// other than 1 needs the roll plant, the only one with wheel loads).
pub fn scenario_config(plant: PlantKind, wheel_lift_ltr: f64) -> Result<ScenarioConfig> {
    if !(wheel_lift_ltr > 0.0 && wheel_lift_ltr <= 1.0) {
        bail!("--wheel-lift-ltr {wheel_lift_ltr}: must be in (0, 1] (1: a wheel carries nothing)");
    }
    if plant == PlantKind::Planar && wheel_lift_ltr != 1.0 {
        bail!("--wheel-lift-ltr {wheel_lift_ltr}: needs --plant roll (the planar plant has no wheel loads)");
    }
    Ok(ScenarioConfig {
        wheel_lift_ltr,
        ..ScenarioConfig::default()
    })
}

/// The plant the controllers are built for: `plant`, or with `planar_models` the planar one
/// (on the roll plant: every formulation with its planar model, unbounded); `Err` for
/// `--planar-models` on the planar plant, where it means nothing.
pub fn model_plant(plant: PlantKind, planar_models: bool) -> Result<PlantKind> {
    match (plant, planar_models) {
        (PlantKind::Planar, true) => {
            bail!("--planar-models: needs --plant roll (on the planar plant every model is planar)")
        }
        (_, true) => Ok(PlantKind::Planar),
        (plant, false) => Ok(plant),
    }
}

/// Refuses a plant draw the plant cannot take (a CG shift off the wheelbase, a delay longer
/// than the actuator holds, a roll section the perturbed vehicle cannot carry), naming the draw:
/// the same checks as the run's own ([`PlantModel::perturbed`], [`Actuators::new`]).
pub fn check_draws(draws: &[Vec<PlantMismatch>], plant: &PlantModel) -> Result<()> {
    for (point, mine) in draws.iter().enumerate() {
        for (draw, m) in mine.iter().enumerate() {
            plant
                .perturbed(m)
                .and_then(|_| Actuators::new(m, DEFAULT_PLANT_DT).map(|_| ()))
                .map_err(|e| anyhow!("--perturb: draw {draw} of scenario point {point}: {e}"))?;
        }
    }
    Ok(())
}
