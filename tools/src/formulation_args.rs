//! Command-line options shared by the subcommands that run in-process controllers (`sweep`,
//! `bench`): which formulations, with which configuration and parameters.

use anyhow::{anyhow, bail, Result};
use clap::Args;
use kmpc_controller::config::MpcConfig;
use kmpc_controller::methods::{Formulation, Prepared};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::scenario::DoubleLaneChange;
use std::path::PathBuf;

/// The formulations to run, the controller configuration and the vehicle parameters.
#[derive(Debug, Args)]
pub struct FormulationArgs {
    /// Comma-separated formulations: `ll` (LL-MPC), `ll-u` (LL-MPC at the applied control), `nl` (NL-MPC), `ltf`
    /// (LTF-MPC), a Koopman model `ol1|ol2-cr40|70|100` or `lhs-cr40|50|60|70|80|90|100`, or the
    /// scheduled KMPC `lhs-sched` (eq. (29) by front slip; `lhs-sched-now`, `lhs-sched-max` fix its
    /// scheduling variable: the current |alpha_f| or the previous plan's largest).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "lhs-cr100,ll,ltf,ol1-cr100,ol2-cr100"
    )]
    pub methods: Vec<Formulation>,
    /// Controller configuration (TOML); the built-in defaults (`config/kmpc.toml`) when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Vehicle parameter file (TOML); the built-in HMMWV set when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// Load-transfer bound of the roll-aware formulations on `--plant roll`, overriding the
    /// configuration's `ocp.ltr_max` (default 0.8): `0` switches it off (the "without the
    /// bound" study; docs/rollover.md).
    #[arg(long, value_name = "LTR")]
    pub ltr_max: Option<f64>,
}

impl FormulationArgs {
    /// Loads and validates the configuration and the parameters; refuses an empty method list.
    pub fn load(&self) -> Result<(MpcConfig, Params)> {
        if self.methods.is_empty() {
            bail!("--methods: name at least one formulation");
        }
        let mut config = match &self.config {
            Some(path) => MpcConfig::load(path)?,
            None => MpcConfig::default(),
        };
        if let Some(ltr_max) = self.ltr_max {
            config.ocp.ltr_max = ltr_max;
            config.validate("--ltr-max")?;
        }
        let params = Params::load_or_builtin(self.params.as_deref())?;
        Ok((config, params))
    }
}

/// Builds every prepared formulation once on `plant` for every configuration, at `scenario`,
/// before a command writes or times anything: a formulation that cannot be built there (a
/// KMPC's roll model that does not load) fails here, naming the method.
pub fn check_builds(
    (methods, prepared): (&[Formulation], &[Prepared]),
    plant: PlantKind,
    configs: &[MpcConfig],
    scenario: &DoubleLaneChange,
    params: &Params,
) -> Result<()> {
    for (method, p) in methods.iter().zip(prepared) {
        for config in configs {
            p.build_on(plant, config, scenario, params)
                .map_err(|e| anyhow!("method `{method}` on the {} plant: {e}", plant.name()))?;
        }
    }
    Ok(())
}
