//! The MPC formulations by name, as users select them (`lhs-cr100`, `ol1-cr70`, `ltf`,
//! `lhs-sched`, `ll`, `ll-u`, `nl`), and their construction on the shared OCP.

use crate::config::{MpcConfig, ScheduleVariable};
use crate::mpc::{Controller, LinearMpc};
use crate::nlmpc;
use crate::predict::koopman::KoopmanPredictor;
use crate::predict::local::{LinearisationPoint, LocalLinearModel};
use crate::predict::scheduled::ScheduledPredictor;
use kmpc_koopman::{
    lhs_name, roll_model_name, standard_model, KoopmanModel, ModelFileError, TrainSpec, LHS_CRS,
    STANDARD_NAMES,
};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::{PlantKind, PlantModel};
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use std::fmt;
use std::str::FromStr;
use std::sync::Mutex;

mod roll;
pub use roll::{RollFamilies, RollVersions};

/// One MPC formulation of Sec. IV / V-B.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Formulation {
    /// KMPC on a standard Koopman model: `ol1-cr40` .. `lhs-cr100` (OL1-, OL2-, LHS-MPC) or `ltf`
    /// (LTF-MPC, the model trained on the linear-tire vehicle, ref. [11]).
    Koopman(String),
    /// Scheduled KMPC: the LHS family interpolated by front slip, eq. (29) (docs/scheduled-kmpc.md):
    /// `lhs-sched` (the variable of the configuration's `[schedule]`), `lhs-sched-now` (the
    /// current |alpha_f|) or `lhs-sched-max` (the largest |alpha_f| the previous plan predicts).
    Scheduled(Option<ScheduleVariable>),
    /// LL-MPC: Jacobian linearisation of (3) at the current state (and zero control), `ll`.
    LocalLinear,
    /// LL-MPC linearised at the current state and the control in force, `ll-u` (a variant:
    /// see [`LinearisationPoint::AppliedControl`]).
    LocalLinearApplied,
    /// NL-MPC: the full nonlinear model (3) by multiple shooting and SQP, `nl`.
    Nonlinear,
}

impl Formulation {
    /// The name used on the command line and in files.
    pub fn name(&self) -> &str {
        match self {
            Formulation::Koopman(name) => name,
            Formulation::Scheduled(None) => "lhs-sched",
            Formulation::Scheduled(Some(ScheduleVariable::Current)) => "lhs-sched-now",
            Formulation::Scheduled(Some(ScheduleVariable::HorizonMax)) => "lhs-sched-max",
            Formulation::LocalLinear => "ll",
            Formulation::LocalLinearApplied => "ll-u",
            Formulation::Nonlinear => "nl",
        }
    }

    /// The name the paper uses, e.g. `LHS-MPC (CR 100%)`, `LTF-MPC`, `LL-MPC`.
    pub fn label(&self) -> String {
        match self {
            Formulation::LocalLinear => "LL-MPC".to_string(),
            Formulation::LocalLinearApplied => "LL-MPC (at u applied)".to_string(),
            Formulation::Nonlinear => "NL-MPC".to_string(),
            Formulation::Scheduled(None) => "LHS-MPC (scheduled)".to_string(),
            Formulation::Scheduled(Some(ScheduleVariable::Current)) => {
                "LHS-MPC (scheduled, |alpha_f| now)".to_string()
            }
            Formulation::Scheduled(Some(ScheduleVariable::HorizonMax)) => {
                "LHS-MPC (scheduled, horizon max)".to_string()
            }
            Formulation::Koopman(name) => match TrainSpec::standard(name) {
                Some(spec) if spec.tire == TireKind::Ltf => "LTF-MPC".to_string(),
                Some(spec) => format!(
                    "{}-MPC (CR {}%)",
                    spec.method.name().to_uppercase(),
                    spec.cr
                ),
                None => name.clone(),
            },
        }
    }

    /// The CR of the training data in percent (100 for LL- and NL-MPC, which have none, and for
    /// the scheduled KMPC, whose family reaches up to it).
    pub fn cr(&self) -> f64 {
        match self {
            Formulation::Koopman(name) => TrainSpec::standard(name).map_or(100.0, |spec| spec.cr),
            Formulation::Scheduled(_)
            | Formulation::LocalLinear
            | Formulation::LocalLinearApplied
            | Formulation::Nonlinear => 100.0,
        }
    }

    /// Loads what the formulation needs once (the Koopman model file), to build many controllers.
    pub fn prepare(&self) -> Result<Prepared, ModelFileError> {
        Ok(match self {
            Formulation::Koopman(name) => Prepared::Koopman {
                label: self.label(),
                planar: KoopmanVersion::load(name)?,
                roll: RollVersions::new(name),
            },
            Formulation::Scheduled(variable) => Prepared::Scheduled {
                label: self.label(),
                variable: *variable,
                family: lhs_family()?,
                roll: RollFamilies::default(),
                offline: Box::default(),
            },
            Formulation::LocalLinear => Prepared::LocalLinear,
            Formulation::LocalLinearApplied => Prepared::LocalLinearApplied,
            Formulation::Nonlinear => Prepared::Nonlinear,
        })
    }
}

impl fmt::Display for Formulation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Formulation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "ll" | "ll-mpc" => Ok(Formulation::LocalLinear),
            "ll-u" => Ok(Formulation::LocalLinearApplied),
            "nl" | "nl-mpc" => Ok(Formulation::Nonlinear),
            "lhs-sched" => Ok(Formulation::Scheduled(None)),
            "lhs-sched-now" => Ok(Formulation::Scheduled(Some(ScheduleVariable::Current))),
            "lhs-sched-max" => Ok(Formulation::Scheduled(Some(ScheduleVariable::HorizonMax))),
            name if STANDARD_NAMES.contains(&name) => Ok(Formulation::Koopman(name.to_string())),
            other => Err(format!(
                "unknown method `{other}` (expected `ll`, `ll-u`, `nl`, `lhs-sched`, `lhs-sched-now`, \
                 `lhs-sched-max` or a standard model: {})",
                STANDARD_NAMES.join(", ")
            )),
        }
    }
}

/// A formulation with its data loaded, ready to build controllers for any scenario.
pub enum Prepared {
    /// A KMPC formulation.
    Koopman {
        /// Its name in reports.
        label: String,
        /// The model of the 3-DOF plant's data.
        planar: KoopmanVersion,
        /// Its versions trained on the roll plant (one per roll set), which it predicts with on a
        /// roll plant of the same transfer kind (issue #21).
        roll: RollVersions,
    },
    /// The scheduled KMPC.
    Scheduled {
        /// Its name in reports.
        label: String,
        /// The scheduling variable it fixes (`None`: the configuration's).
        variable: Option<ScheduleVariable>,
        /// Every shipped LHS model (CR [%], model), ascending in CR; the configuration's
        /// `[schedule]` picks the family from them.
        family: Vec<(f64, KoopmanModel)>,
        /// The same models trained on each roll plant, which it interpolates on `--plant roll`
        /// (issue #21).
        roll: RollFamilies,
        /// The predictor with its exact maps per step, horizon and schedule law (one per
        /// T_update with a law of its own).
        offline: Box<OfflineCache<ScheduledPredictor>>,
    },
    /// LL-MPC (at zero control).
    LocalLinear,
    /// LL-MPC at the applied control.
    LocalLinearApplied,
    /// NL-MPC.
    Nonlinear,
}

impl Prepared {
    /// Builds a controller for `scenario` on the planar plant (setup allocates everything; the
    /// solves do not).
    pub fn build(
        &self,
        config: &MpcConfig,
        scenario: &DoubleLaneChange,
        params: &Params,
    ) -> Box<dyn Controller> {
        self.build_on(PlantKind::Planar, config, scenario, params)
            .expect("the planar plant needs no [roll] section")
    }

    /// Builds a controller for `scenario` flown on `plant`. On the roll plant a roll-aware
    /// formulation predicts with the rollover-aware model and its OCP has the load-transfer
    /// bound `ocp.ltr_max` (issue #21): LL-MPC, the KMPCs with roll models (all shipped ones),
    /// the scheduled KMPC and NL-MPC on both roll models ([`Prepared::is_roll_aware`]); a
    /// formulation without one would plan with its planar model, unbounded. Fails when `plant`
    /// needs a `[roll]` section that `params` lacks, or when a KMPC's roll model does not load.
    pub fn build_on(
        &self,
        plant: PlantKind,
        config: &MpcConfig,
        scenario: &DoubleLaneChange,
        params: &Params,
    ) -> Result<Box<dyn Controller>, String> {
        let actuator = params.actuator;
        let predicted = plant.model(params)?;
        match self {
            Prepared::Koopman {
                label,
                planar,
                roll,
            } => {
                let (dt, steps) = (config.ocp.dt, config.steps());
                let version = roll.for_plant(&predicted)?.unwrap_or(planar);
                let predictor = version.offline.get(
                    |p| p.fits(dt, steps),
                    || KoopmanPredictor::new(label, (*version.model).clone(), dt, steps),
                );
                Ok(Box::new(LinearMpc::new(
                    predictor, config, scenario, actuator,
                )))
            }
            Prepared::Scheduled {
                label,
                variable,
                family,
                roll,
                offline,
            } => {
                let family = roll.for_plant(&predicted)?.unwrap_or(family);
                let predictor =
                    scheduled_predictor(label, *variable, family, offline, config, params);
                Ok(Box::new(LinearMpc::new(
                    predictor, config, scenario, actuator,
                )))
            }
            Prepared::LocalLinear | Prepared::LocalLinearApplied => {
                let point = match self {
                    Prepared::LocalLinearApplied => LinearisationPoint::AppliedControl,
                    _ => LinearisationPoint::ZeroControl,
                };
                let model = LocalLinearModel::with_point(predicted, config.ocp.dt, point);
                Ok(Box::new(LinearMpc::new(model, config, scenario, actuator)))
            }
            Prepared::Nonlinear => nlmpc::for_plant(config, scenario, predicted),
        }
    }

    /// True when the formulation predicts with the rollover-aware model (and has the
    /// load-transfer bound) on `plant`: LL-MPC and NL-MPC on either roll model (NL-MPC shoots
    /// with the roll states on the dynamic one), a KMPC with a shipped roll model of the plant's
    /// transfer kind (today every standard model has one per roll set) and the scheduled KMPC,
    /// which then interpolates the LHS family's roll models.
    pub fn is_roll_aware(&self, plant: &PlantModel) -> bool {
        match (self, plant) {
            (Prepared::LocalLinear | Prepared::LocalLinearApplied, PlantModel::Roll(_)) => true,
            (Prepared::Nonlinear, PlantModel::Roll(_)) => true,
            (Prepared::Scheduled { .. }, PlantModel::Roll(r)) => RollFamilies::covers(&r.roll),
            (Prepared::Koopman { roll, .. }, PlantModel::Roll(r)) => {
                roll_model_name(&roll.base, &r.roll).is_some()
            }
            _ => false,
        }
    }

    /// True when a controller built with `config` on `plant` has the load-transfer bound: a
    /// roll-aware formulation ([`Self::is_roll_aware`]) with `ocp.ltr_max` > 0.
    pub fn bounds_ltr(&self, plant: &PlantModel, config: &MpcConfig) -> bool {
        self.is_roll_aware(plant) && config.ocp.ltr_bound().is_some()
    }
}

/// A Koopman model with its offline cache.
pub struct KoopmanVersion {
    /// The model.
    pub model: Box<KoopmanModel>,
    /// The predictor with its offline maps (A_d, Gamma, output maps) per prediction step and
    /// horizon.
    offline: Box<OfflineCache<KoopmanPredictor>>,
}

impl KoopmanVersion {
    /// Standard model `name`, with an empty cache.
    fn load(name: &str) -> Result<Self, ModelFileError> {
        Ok(Self::of(standard_model(name)?))
    }

    /// `model`, with an empty cache.
    fn of(model: KoopmanModel) -> Self {
        Self {
            model: Box::new(model),
            offline: Box::default(),
        }
    }
}

/// Every shipped LHS model (CR [%], model), ascending in CR; `Err` when one does not load or the
/// bases differ.
fn lhs_family() -> Result<Vec<(f64, KoopmanModel)>, ModelFileError> {
    let mut family = Vec::with_capacity(LHS_CRS.len());
    for cr in LHS_CRS {
        let name = lhs_name(cr).expect("a shipped CR");
        family.push((cr, standard_model(name)?));
    }
    check_one_basis(&family).map_err(|(cr, reason)| ModelFileError::Invalid {
        path: format!("<LHS family, CR {cr} %>"),
        reason,
    })?;
    Ok(family)
}

/// `Err((cr, reason))` when a member's lifting differs from the first one's (the scheduled
/// KMPC interpolates the matrices of one basis).
fn check_one_basis(family: &[(f64, KoopmanModel)]) -> Result<(), (f64, String)> {
    match family.iter().find(|(_, m)| m.basis != family[0].1.basis) {
        Some((cr, _)) => Err((
            *cr,
            format!(
                "its lifting differs from the CR {} % model's: the scheduled KMPC needs one basis",
                family[0].0
            ),
        )),
        None => Ok(()),
    }
}

/// The scheduled predictor for `config` (its `[schedule]` law at its T_update, with `variable`
/// when the formulation fixes it): the cached one when it fits, else computed afresh.
fn scheduled_predictor(
    label: &str,
    variable: Option<ScheduleVariable>,
    family: &[(f64, KoopmanModel)],
    offline: &OfflineCache<ScheduledPredictor>,
    config: &MpcConfig,
    params: &Params,
) -> ScheduledPredictor {
    let mut schedule = config.schedule.law_for(config.ocp.t_update);
    if let Some(v) = variable {
        schedule.variable = v;
    }
    let (dt, steps, la) = (config.ocp.dt, config.steps(), params.vehicle.la);
    let fresh = || {
        let members = family
            .iter()
            .filter(|(cr, _)| schedule.family().contains(cr))
            .cloned()
            .collect();
        ScheduledPredictor::new(label, members, schedule, la, config.ocp.u_min, dt, steps)
            .expect("the family is checked when prepared and the schedule when validated")
    };
    // The family's plant is part of the setting: the planar and each roll family have their own
    // maps.
    let plant = family[0].1.meta.roll_plant.as_deref();
    offline.get(
        |p| p.fits(dt, steps, &schedule, (la, config.ocp.u_min)) && p.trained_on() == plant,
        fresh,
    )
}

/// Predictors with their offline maps, computed once per setting and cloned for every
/// controller built with the same one (a sweep builds a controller per run, and its T_updates
/// may need different maps). Locked only while a controller is built, never in a solve.
pub struct OfflineCache<P>(Mutex<Vec<P>>);

impl<P> Default for OfflineCache<P> {
    fn default() -> Self {
        Self(Mutex::new(Vec::new()))
    }
}

impl<P: Clone> OfflineCache<P> {
    /// A clone of the cached predictor that `fits`, or `fresh()` computed, cached and cloned.
    fn get(&self, fits: impl Fn(&P) -> bool, fresh: impl FnOnce() -> P) -> P {
        let mut cached = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = cached.iter().find(|p| fits(p)) {
            return p.clone();
        }
        let p = fresh();
        cached.push(p.clone());
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_standard_model_parses_with_the_papers_label_and_cr() {
        let expect = |name: &str, label: &str, cr: f64| {
            let f: Formulation = name.parse().unwrap();
            assert_eq!((f.name(), f.label().as_str(), f.cr()), (name, label, cr));
        };
        expect("lhs-cr100", "LHS-MPC (CR 100%)", 100.0);
        expect("ol1-cr40", "OL1-MPC (CR 40%)", 40.0);
        expect("ol2-cr70", "OL2-MPC (CR 70%)", 70.0);
        expect("ltf", "LTF-MPC", 100.0);
        expect("ll", "LL-MPC", 100.0);
        expect("nl", "NL-MPC", 100.0);
        for name in STANDARD_NAMES {
            let f: Formulation = name.parse().unwrap();
            assert!(
                f.label().ends_with("MPC") || f.label().ends_with("%)"),
                "{name}"
            );
        }
        let err = "lhs-cr55".parse::<Formulation>().unwrap_err();
        assert!(err.contains("unknown method `lhs-cr55`"), "{err}");
        for name in ["lhs-sched", "lhs-sched-now", "lhs-sched-max"] {
            let f: Formulation = name.parse().unwrap();
            assert_eq!(f.name(), name);
            assert!(f.label().starts_with("LHS-MPC (scheduled"), "{}", f.label());
        }
        expect("lhs-cr50", "LHS-MPC (CR 50%)", 50.0);
    }
}
