//! The pair configuration: every value the plant and the controller process must agree on, in
//! one TOML file (`pair.toml` in the run directory, written by `kmpc run` and `kmpc soak`) that
//! both read. A process also given one of these values on its command line refuses to start
//! when the two differ ([`PairConfigError::Conflict`]); without a file, the command-line values
//! (or their defaults) make the configuration, as for a pair started by hand.

use crate::ipc::Wake;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::scenario::{DoubleLaneChange, ScenarioConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The pair configuration's file name in the run directory.
pub const PAIR_CONFIG_FILE: &str = "pair.toml";

/// The values both processes of a pair must agree on (`pair.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairConfig {
    /// Run id: part of every iceoryx2 service name (1 to 64 letters, digits, `-`, `_`).
    pub run_id: String,
    /// Scenario `L_OBS1:U0` [m:m/s] (the first maneuver's, when the plant flies a sequence).
    pub scenario: String,
    /// Control period T_update [s]: the plant publishes a state every T_update, the controller's
    /// OCP (`ocp.t_update`) plans with it.
    pub t_update: f64,
    /// How both processes wait for the peer's samples.
    pub wake: Wake,
    /// Override of the scenario's time limit [s] (default 12 s).
    pub time_limit: Option<f64>,
    /// Vehicle parameter file (TOML); the built-in HMMWV set when absent.
    pub params: Option<PathBuf>,
    /// How long each side waits for the peer at start-up and for each answer [s].
    pub peer_timeout: f64,
    /// Both services admit a second publisher, the chaos soak's injector
    /// ([`crate::ipc::Admit::Injector`]; `kmpc soak --chaos` sets it). Default false: one
    /// publisher each, as the product runs.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub admit_injector: bool,
    /// The plant the plant process flies: `planar` (the default, also when absent) or `roll`
    /// (the parameters' `[roll]` section; docs/rollover.md).
    #[serde(default, skip_serializing_if = "PlantKind::is_planar")]
    pub plant: PlantKind,
    /// On the roll plant, the wheel-lift threshold |LTR| in (0, 1] (1 when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_lift_ltr: Option<f64>,
}

/// The pair values a process was given on its command line, each optional (with the `cli`
/// feature, the `clap` arguments both processes share).
#[derive(Debug, Clone, Default, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct PairValues {
    /// Run id: part of every iceoryx2 service name (letters, digits, `-`, `_`).
    #[cfg_attr(feature = "cli", arg(long))]
    pub run_id: Option<String>,
    /// Scenario `L_OBS1:U0` [m:m/s] (default 30:22).
    #[cfg_attr(feature = "cli", arg(long))]
    pub scenario: Option<String>,
    /// Control period T_update [s] (default: the controller configuration's `ocp.t_update`,
    /// 0.1 for a plant started alone).
    #[cfg_attr(feature = "cli", arg(long))]
    pub t_update: Option<f64>,
    /// How the process waits for the peer's samples: `event` (default), `poll` or `hybrid`
    /// (sleeps on the event until shortly before the next state is due, then spins).
    #[cfg_attr(feature = "cli", arg(long))]
    pub wake: Option<Wake>,
    /// Override of the scenario's time limit [s] (default 12 s).
    #[cfg_attr(feature = "cli", arg(long))]
    pub time_limit: Option<f64>,
    /// Vehicle parameter file (TOML); the built-in HMMWV set when absent.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE.toml"))]
    pub params: Option<PathBuf>,
    /// How long to wait for the peer at start-up and for each answer [s] (default 10).
    #[cfg_attr(feature = "cli", arg(long))]
    pub peer_timeout: Option<f64>,
    /// The plant: `planar` (default) or `roll` (per-wheel loads, roll, wheel lift).
    #[cfg_attr(feature = "cli", arg(long))]
    pub plant: Option<PlantKind>,
    /// On the roll plant, the wheel-lift threshold |LTR| in (0, 1] (default 1).
    #[cfg_attr(feature = "cli", arg(long, value_name = "LTR"))]
    pub wheel_lift_ltr: Option<f64>,
}

/// A pair configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PairConfigError {
    /// The file could not be read or parsed.
    #[error("pair configuration {0}")]
    File(#[from] crate::run_dir::RunFileError),
    /// A value is out of range.
    #[error("--{key} `{value}`: {reason}")]
    Invalid {
        /// The option's name (the key's, with `-` for `_`).
        key: &'static str,
        /// Its value.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// A command-line value or a second file disagrees with the pair configuration.
    #[error(
        "{key}: the pair configuration {} says {file_value}, but {other} says {other_value}; \
         both processes must use one value, so this one refuses to start (drop the option or fix \
         the file)",
        file.display()
    )]
    Conflict {
        /// The key.
        key: &'static str,
        /// The pair configuration file.
        file: PathBuf,
        /// Its value.
        file_value: String,
        /// Where the other value came from (`--t-update`, `controller.toml`'s `ocp.t_update`).
        other: String,
        /// The other value.
        other_value: String,
    },
    /// No run id: neither a pair configuration nor `--run-id`.
    #[error(
        "no run id: give --run-id, or --pair-config / a run directory with {PAIR_CONFIG_FILE}"
    )]
    NoRunId,
}

/// Parses `L_OBS1:U0` (both positive and finite).
pub fn parse_scenario_point(text: &str) -> Result<(f64, f64), PairConfigError> {
    let bad = || PairConfigError::Invalid {
        key: "scenario",
        value: text.to_string(),
        reason: "expected L_OBS1:U0 with both positive, e.g. 30:22",
    };
    let (l, u) = text.split_once(':').ok_or_else(bad)?;
    let parse = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
    };
    match (parse(l), parse(u)) {
        (Some(l), Some(u)) => Ok((l, u)),
        _ => Err(bad()),
    }
}

impl PairConfig {
    /// The configuration of a pair from `file` (a pair configuration, if any) and the values
    /// given on the command line: with a file, every given value must equal the file's; without
    /// one, the given values or the defaults (scenario 30:22, `t_update_default`, hybrid
    /// wake-ups, 10 s peer timeout). Validated.
    pub fn resolve(
        file: Option<&Path>,
        given: &PairValues,
        t_update_default: f64,
    ) -> Result<Self, PairConfigError> {
        let config = match file {
            Some(path) => {
                let config: PairConfig = crate::run_dir::read_toml(path)?;
                config.check_given(path, given)?;
                config
            }
            None => PairConfig {
                run_id: given.run_id.clone().ok_or(PairConfigError::NoRunId)?,
                scenario: given
                    .scenario
                    .clone()
                    .unwrap_or_else(|| "30:22".to_string()),
                t_update: given.t_update.unwrap_or(t_update_default),
                wake: given.wake.unwrap_or(Wake::Hybrid),
                time_limit: given.time_limit,
                params: given.params.clone(),
                peer_timeout: given.peer_timeout.unwrap_or(10.0),
                admit_injector: false,
                plant: given.plant.unwrap_or_default(),
                wheel_lift_ltr: given.wheel_lift_ltr,
            },
        };
        config.validate()?;
        Ok(config)
    }

    /// Refuses any value in `given` that differs from this configuration, read from `path`.
    fn check_given(&self, path: &Path, given: &PairValues) -> Result<(), PairConfigError> {
        let conflict = |key: &'static str, mine: String, theirs: String| {
            Err(PairConfigError::Conflict {
                key,
                file: path.to_path_buf(),
                file_value: mine,
                other: format!("--{}", key.replace('_', "-")),
                other_value: theirs,
            })
        };
        if let Some(v) = given.run_id.as_ref().filter(|v| **v != self.run_id) {
            return conflict("run_id", self.run_id.clone(), v.clone());
        }
        if let Some(v) = &given.scenario {
            if parse_scenario_point(v)? != parse_scenario_point(&self.scenario)? {
                return conflict("scenario", self.scenario.clone(), v.clone());
            }
        }
        if let Some(v) = given.t_update.filter(|v| *v != self.t_update) {
            return conflict("t_update", self.t_update.to_string(), v.to_string());
        }
        if let Some(v) = given.wake.filter(|v| *v != self.wake) {
            return conflict("wake", self.wake.to_string(), v.to_string());
        }
        if given.time_limit.is_some() && given.time_limit != self.time_limit {
            let show = |t: Option<f64>| t.map_or("none".to_string(), |t| t.to_string());
            return conflict("time_limit", show(self.time_limit), show(given.time_limit));
        }
        if given.params.is_some() && given.params != self.params {
            let show = |p: &Option<PathBuf>| {
                p.as_ref()
                    .map_or("none".to_string(), |p| p.display().to_string())
            };
            return conflict("params", show(&self.params), show(&given.params));
        }
        if let Some(v) = given.peer_timeout.filter(|v| *v != self.peer_timeout) {
            return conflict("peer_timeout", self.peer_timeout.to_string(), v.to_string());
        }
        if let Some(v) = given.plant.filter(|v| *v != self.plant) {
            return conflict("plant", self.plant.to_string(), v.to_string());
        }
        if given.wheel_lift_ltr.is_some() && given.wheel_lift_ltr != self.wheel_lift_ltr {
            let show = |t: Option<f64>| t.map_or("none".to_string(), |t| t.to_string());
            return conflict(
                "wheel_lift_ltr",
                show(self.wheel_lift_ltr),
                show(given.wheel_lift_ltr),
            );
        }
        Ok(())
    }

    /// Refuses `other_value` of `key` from `other` (another file) when it differs from this
    /// configuration's `mine`, read from `file`.
    pub fn agree(
        file: &Path,
        key: &'static str,
        mine: f64,
        other: &str,
        other_value: f64,
    ) -> Result<(), PairConfigError> {
        if mine == other_value {
            return Ok(());
        }
        Err(PairConfigError::Conflict {
            key,
            file: file.to_path_buf(),
            file_value: mine.to_string(),
            other: other.to_string(),
            other_value: other_value.to_string(),
        })
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), PairConfigError> {
        let bad = |key, value: String, reason| Err(PairConfigError::Invalid { key, value, reason });
        let ok = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_';
        if self.run_id.is_empty() || self.run_id.len() > 64 || !self.run_id.chars().all(ok) {
            return bad(
                "run-id",
                self.run_id.clone(),
                "use 1 to 64 letters, digits, `-` or `_`",
            );
        }
        parse_scenario_point(&self.scenario)?;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.t_update) {
            return bad("t-update", self.t_update.to_string(), "must be positive");
        }
        if let Some(t) = self.time_limit.filter(|t| !positive(*t)) {
            return bad("time-limit", t.to_string(), "must be positive");
        }
        if let Some(l) = self.wheel_lift_ltr.filter(|l| !(*l > 0.0 && *l <= 1.0)) {
            return bad("wheel-lift-ltr", l.to_string(), "must be in (0, 1]");
        }
        if let Some(l) = self.wheel_lift_ltr.filter(|_| self.plant.is_planar()) {
            return bad(
                "wheel-lift-ltr",
                l.to_string(),
                "needs --plant roll (the planar plant has no wheel loads)",
            );
        }
        if !positive(self.peer_timeout) {
            return bad(
                "peer-timeout",
                self.peer_timeout.to_string(),
                "must be positive",
            );
        }
        Ok(())
    }

    /// Who may publish on the pair's services.
    pub fn admit(&self) -> crate::ipc::Admit {
        if self.admit_injector {
            crate::ipc::Admit::Injector
        } else {
            crate::ipc::Admit::PeerOnly
        }
    }

    /// The scenario (default geometry, the time limit overridden if set).
    pub fn scenario(&self) -> Result<DoubleLaneChange, PairConfigError> {
        let (l, u0) = parse_scenario_point(&self.scenario)?;
        Ok(DoubleLaneChange::with_config(l, u0, self.scenario_config()))
    }

    /// The scenario geometry, time limit and wheel-lift threshold.
    pub fn scenario_config(&self) -> ScenarioConfig {
        let mut config = ScenarioConfig::default();
        if let Some(t) = self.time_limit {
            config.time_limit = t;
        }
        if let Some(l) = self.wheel_lift_ltr {
            config.wheel_lift_ltr = l;
        }
        config
    }

    /// The vehicle parameters.
    pub fn params(&self) -> Result<Params, kmpc_vehicle::config_file::ConfigFileError> {
        Params::load_or_builtin(self.params.as_deref())
    }

    /// The peer timeout.
    pub fn peer_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.peer_timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> PairConfig {
        PairConfig {
            run_id: "r-1".to_string(),
            scenario: "30:22".to_string(),
            t_update: 0.1,
            wake: Wake::Hybrid,
            time_limit: Some(5.0),
            params: None,
            peer_timeout: 10.0,
            admit_injector: false,
            plant: PlantKind::Planar,
            wheel_lift_ltr: None,
        }
    }

    #[test]
    fn the_file_round_trips_and_agreeing_values_are_accepted() {
        let dir = tempfile::tempdir().unwrap();
        let run = crate::run_dir::RunDir::create(dir.path()).unwrap();
        run.write_toml(PAIR_CONFIG_FILE, &config()).unwrap();
        let path = run.file(PAIR_CONFIG_FILE);
        let given = PairValues {
            run_id: Some("r-1".to_string()),
            scenario: Some("30.0:22".to_string()),
            t_update: Some(0.1),
            ..PairValues::default()
        };
        assert_eq!(
            PairConfig::resolve(Some(&path), &given, 0.2).unwrap(),
            config()
        );
    }

    #[test]
    fn a_conflicting_value_names_both_values() {
        let dir = tempfile::tempdir().unwrap();
        let run = crate::run_dir::RunDir::create(dir.path()).unwrap();
        run.write_toml(PAIR_CONFIG_FILE, &config()).unwrap();
        let path = run.file(PAIR_CONFIG_FILE);
        let given = PairValues {
            t_update: Some(0.05),
            ..PairValues::default()
        };
        let err = PairConfig::resolve(Some(&path), &given, 0.1).unwrap_err();
        assert!(
            matches!(
                err,
                PairConfigError::Conflict {
                    key: "t_update",
                    ..
                }
            ),
            "{err:?}"
        );
        let text = err.to_string();
        for part in ["t_update", "pair.toml", "says 0.1", "--t-update says 0.05"] {
            assert!(text.contains(part), "`{part}` in: {text}");
        }
    }

    #[test]
    fn a_renamed_key_is_an_error_naming_the_file_and_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(PAIR_CONFIG_FILE);
        let text = toml::to_string(&config())
            .unwrap()
            .replace("t_update", "period");
        std::fs::write(&path, text).unwrap();
        let err = PairConfig::resolve(Some(&path), &PairValues::default(), 0.1)
            .unwrap_err()
            .to_string();
        assert!(err.contains("pair.toml") && err.contains("period"), "{err}");
    }
}
