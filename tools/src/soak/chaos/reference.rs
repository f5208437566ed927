//! The reference a failed maneuver is judged against: each grid point flown once in the
//! deterministic in-process closed loop (no IPC, no clock, no fault) with the soak's formulation
//! and vehicle. A maneuver that fails in the soak where its point fails in the reference too is
//! the formulation's own limit (the 20:30 point of the paper grid misses gate 2 by 2 mm in every
//! soak), not something a fault must explain.

use anyhow::{anyhow, Context, Result};
use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::methods::Formulation;
use kmpc_link::pair_config::PairConfig;
use kmpc_vehicle::scenario::DoubleLaneChange;

/// The plant's integration step (the pair's default) [s].
const PLANT_DT: f64 = kmpc_vehicle::integrate::DEFAULT_PLANT_DT;

/// Whether each of `points` (`[L_OBS1, U0]`) passes in the reference closed loop of `method`
/// with `config`, on the pair's plant (planar or roll), vehicle and scenario criteria.
pub fn reference_passes(
    method: &Formulation,
    config: &MpcConfig,
    pair: &PairConfig,
    points: &[(f64, f64)],
) -> Result<Vec<([f64; 2], bool)>> {
    let params = pair.params()?;
    let prepared = method
        .prepare()
        .with_context(|| format!("the reference closed loop of `{method}`"))?;
    let plant = pair.plant.model(&params).map_err(|e| anyhow!(e))?;
    let opts = ClosedLoopOptions {
        plant_dt: PLANT_DT,
        t_update: config.ocp.t_update,
        record_every: usize::MAX,
    };
    Ok(points
        .iter()
        .map(|&(l, u0)| {
            let scenario = DoubleLaneChange::with_config(l, u0, pair.scenario_config());
            let mut controller = prepared
                .build_on(pair.plant, config, &scenario, &params)
                .expect("the plant was built on these parameters");
            let run = run_closed_loop(plant, controller.as_mut(), &scenario, opts);
            ([l, u0], run.verdict.passed())
        })
        .collect())
}
