//! Bilinear Koopman models (Sec. III): lifting ([`basis`]), the model of eq. (15) and its
//! linearisation (17) and discretisation ([`model`]) and the model file format ([`file`]); with
//! the `training` feature also the training data of Table II (`data`), the EDMD fit (`edmd`) and
//! the prediction-error study (`validate`).
//!
//! Online use by the controller (all allocation-free after construction):
//! [`basis::MonomialBasis::lift_into`], [`model::KoopmanModel::b_lin_into`]; offline:
//! [`model::KoopmanModel::discretize`], [`standard_model`], `train` (feature `training`).
#![warn(missing_docs)]

pub mod basis;
#[cfg(feature = "training")]
pub mod calibrate;
#[cfg(feature = "training")]
pub mod data;
#[cfg(feature = "training")]
pub mod edmd;
pub mod file;
pub mod model;
#[cfg(feature = "training")]
pub mod validate;

pub use basis::{MonomialBasis, RollRange, TrainingBox, NPHI, NZ, NZ_ROLL, PHI0};
#[cfg(feature = "training")]
pub use edmd::{FitError, RollSnapshot, Snapshot};
pub use file::ModelFileError;
pub use model::{KoopmanModel, LtrReadout, Method, TrainingMeta};

use kmpc_vehicle::params::Params;
#[cfg(feature = "training")]
use kmpc_vehicle::plant::PlantModel;
use kmpc_vehicle::roll::params::RollParams;
#[cfg(feature = "training")]
use kmpc_vehicle::roll::RollVehicle;
use kmpc_vehicle::tire::TireKind;
#[cfg(feature = "training")]
use kmpc_vehicle::vehicle::Vehicle;
use std::path::PathBuf;

/// Environment variable that overrides the directory of the standard models.
pub const MODELS_DIR_ENV: &str = "KMPC_MODELS";
/// File extension of model files.
pub const MODEL_EXT: &str = "kmodel";
/// Seed of every shipped model.
pub const STANDARD_SEED: u64 = 1;
/// Snapshot count of every shipped model.
pub const STANDARD_SAMPLES: usize = 100_000;
/// Ridge term of every shipped model (on the unit-diagonal normal equations).
pub const STANDARD_RIDGE: f64 = 1e-10;

/// What to train: Table II method, CR of eq. (18), library size, seed, vehicle tire model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainSpec {
    /// Data generation method (OL1, OL2 or LHS).
    pub method: Method,
    /// Control range in percent (eq. (18)), in (0, 100].
    pub cr: f64,
    /// Number of snapshots.
    pub samples: usize,
    /// Seed of the data generator.
    pub seed: u64,
    /// Tire model of the vehicle that generates the data.
    pub tire: TireKind,
    /// Ridge term on the scaled normal equations.
    pub ridge: f64,
    /// The box of (r, V, psi, U) the data covers and the basis is scaled over (with the roll
    /// range for the dynamic roll plant).
    pub training_box: TrainingBox,
    /// The roll plant's transfer model when the data come from the rollover-aware plant (issue
    /// #21); `None` for the 3-DOF plant.
    pub roll: Option<RollParams>,
}

impl TrainSpec {
    /// The spec of standard model `name` (see [`STANDARD_NAMES`] and [`ROLL_MODELS`]).
    pub fn standard(name: &str) -> Option<Self> {
        if let Some(m) = ROLL_MODELS.iter().find(|m| m.name == name) {
            return Some(Self::standard(m.base)?.on_roll_plant(m.roll()));
        }
        let (method, cr, tire) = match name {
            "ltf" => (Method::Lhs, 100.0, TireKind::Ltf),
            _ => {
                let (m, cr) = name.split_once("-cr")?;
                let method = match m {
                    "ol1" => Method::Ol1,
                    "ol2" => Method::Ol2,
                    "lhs" => Method::Lhs,
                    _ => return None,
                };
                let cr: f64 = cr.parse().ok()?;
                let shipped = match method {
                    Method::Lhs => LHS_CRS.contains(&cr),
                    _ => [40.0, 70.0, 100.0].contains(&cr),
                };
                if !shipped {
                    return None;
                }
                (method, cr, TireKind::Ntf)
            }
        };
        Some(Self {
            method,
            cr,
            samples: STANDARD_SAMPLES,
            seed: STANDARD_SEED,
            tire,
            ridge: STANDARD_RIDGE,
            training_box: TrainingBox::standard(),
            roll: None,
        })
    }

    /// This spec with its data from the roll plant of transfer `roll`, with the standard roll
    /// range in the box when that plant has roll states.
    pub fn on_roll_plant(self, roll: RollParams) -> Self {
        let training_box = TrainingBox {
            roll: matches!(roll, RollParams::Dynamic(_)).then(RollRange::standard),
            ..self.training_box
        };
        Self {
            roll: Some(roll),
            training_box,
            ..self
        }
    }

    #[cfg(feature = "training")]
    /// `Err(reason)` unless the spec can be trained.
    pub fn validate(&self) -> Result<(), String> {
        if !matches!(self.method, Method::Ol1 | Method::Ol2 | Method::Lhs) {
            return Err(format!("method {} cannot generate data", self.method));
        }
        if !(self.cr > 0.0 && self.cr <= 100.0) {
            return Err(format!("CR = {} %: must be in (0, 100]", self.cr));
        }
        if self.samples < edmd::NP {
            return Err(format!(
                "{} samples: need at least {} (the number of regressors)",
                self.samples,
                edmd::NP
            ));
        }
        if !(self.ridge >= 0.0 && self.ridge.is_finite()) {
            return Err(format!("ridge = {}: must be finite and >= 0", self.ridge));
        }
        if let Some(roll) = &self.roll {
            let dynamic = matches!(roll, RollParams::Dynamic(_));
            data::roll_range(dynamic, &self.training_box)?;
        }
        self.training_box.validate()
    }

    #[cfg(feature = "training")]
    /// Generates the snapshot library of this spec (which must pass [`Self::validate`]) with the
    /// HMMWV parameters `params` (on the roll plant with the spec's transfer model).
    pub fn snapshots(&self, params: &Params) -> Vec<Snapshot> {
        let (cr, bx, n, seed) = (self.cr / 100.0, &self.training_box, self.samples, self.seed);
        let plant = self.plant(params);
        let snapshots = match (self.method, &plant) {
            (Method::Lhs, PlantModel::Planar(v)) => Ok(data::lhs(v, cr, bx, n, seed)),
            (Method::Lhs, PlantModel::Roll(r)) => data::lhs_roll(r, cr, bx, n, seed),
            (Method::Ol1, _) => data::open_loop(&plant, data::OpenLoop::Knots, cr, bx, n, seed),
            _ => data::open_loop(&plant, data::OpenLoop::EveryStep, cr, bx, n, seed),
        };
        snapshots.unwrap_or_else(|e| panic!("TrainSpec::validate checks the roll range: {e}"))
    }

    #[cfg(feature = "training")]
    /// The plant this spec's data come from: the vehicle of `params` with the spec's tire, on
    /// the roll plant of the spec's transfer model when it has one.
    pub fn plant(&self, params: &Params) -> PlantModel {
        let vehicle = Vehicle::new(*params, self.tire);
        match self.roll {
            Some(roll) => PlantModel::Roll(RollVehicle::new(vehicle, roll)),
            None => PlantModel::Planar(vehicle),
        }
    }

    /// The `kmpc train` command that trains this spec (stored as the model's note).
    pub fn command(&self) -> String {
        let shipped = |set: Params| set.roll == self.roll;
        let params = match self.roll {
            None => None,
            Some(_) if shipped(Params::hmmwv()) => None,
            Some(_) if shipped(Params::hmmwv_roll_worst()) => Some(ROLL_WORST_FILE),
            Some(_) => Some("<a parameter file with this [roll] section>"),
        };
        self.command_with(params)
    }

    /// [`Self::command`] with the parameter file `params` (`None`: the built-in set).
    pub fn command_with(&self, params: Option<&str>) -> String {
        let plant = if self.roll.is_some() {
            " --plant roll"
        } else {
            ""
        };
        let params = params.map_or(String::new(), |p| format!(" --params {p}"));
        format!(
            "kmpc train --method {} --cr {} --samples {} --seed {} --tire {} --ridge {:e}{plant}{params}",
            self.method, self.cr, self.samples, self.seed, self.tire, self.ridge
        )
    }

    /// Metadata of a model trained from this spec (report fields filled in by the fit).
    pub fn meta(&self) -> TrainingMeta {
        TrainingMeta {
            method: self.method,
            cr: self.cr,
            samples: self.samples,
            seed: self.seed,
            tire: self.tire,
            ridge: self.ridge,
            fit_residual: [0.0; 6],
            condition: 0.0,
            training_box: self.training_box,
            note: self.command(),
            roll_plant: self.roll.map(|r| r.transfer_name().to_string()),
            roll_fit_residual: None,
        }
    }
}

#[cfg(feature = "training")]
/// Fits a model to `snapshots` generated by `spec` (progress reports the snapshots folded in).
pub fn fit_spec(
    spec: &TrainSpec,
    snapshots: &[Snapshot],
    progress: &mut dyn FnMut(usize),
) -> Result<KoopmanModel, FitError> {
    let basis = MonomialBasis::new(spec.training_box);
    edmd::fit(&basis, snapshots, spec.ridge, spec.meta(), progress)
}

#[cfg(feature = "training")]
/// Generates the data of `spec` and fits the model (eqs. (10)-(16)); a roll model's LTR
/// read-out is then calibrated on the spec's plant ([`calibrate::calibrate`]).
pub fn train(spec: &TrainSpec, params: &Params) -> Result<KoopmanModel, FitError> {
    let mut model = fit_spec(spec, &spec.snapshots(params), &mut |_| {})?;
    calibrate::calibrate(&mut model, &spec.plant(params));
    Ok(model)
}

/// The control ranges CR [%] (eq. (18)) of the shipped LHS models, ascending: the family the
/// scheduled KMPC interpolates over by front slip (eq. (29)) and the CR study's axis.
pub const LHS_CRS: [f64; 7] = [40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0];

/// The standard name of the shipped LHS model at control range `cr` [%] (one of [`LHS_CRS`]),
/// e.g. `lhs-cr70`; `None` for a CR that is not shipped.
pub fn lhs_name(cr: f64) -> Option<&'static str> {
    let i = LHS_CRS.iter().position(|c| *c == cr)?;
    Some(LHS_NAMES[i])
}

/// The names of the shipped LHS models, in the order of [`LHS_CRS`].
const LHS_NAMES: [&str; 7] = [
    "lhs-cr40",
    "lhs-cr50",
    "lhs-cr60",
    "lhs-cr70",
    "lhs-cr80",
    "lhs-cr90",
    "lhs-cr100",
];

/// Names of the shipped models: OL1/OL2 x CR 40/70/100 % and LHS x CR 40..100 % in steps of 10
/// ([`LHS_CRS`]) on the ntf vehicle, and `ltf` (LHS, CR 100 %, trained on the linear-tire vehicle
/// for the LTF-MPC of ref. [11]).
pub const STANDARD_NAMES: [&str; 14] = [
    "ol1-cr40",
    "ol1-cr70",
    "ol1-cr100",
    "ol2-cr40",
    "ol2-cr70",
    "ol2-cr100",
    "lhs-cr40",
    "lhs-cr50",
    "lhs-cr60",
    "lhs-cr70",
    "lhs-cr80",
    "lhs-cr90",
    "lhs-cr100",
    "ltf",
];

/// `[(name, text of models/<name>.kmodel)]`, compiled in.
macro_rules! embedded {
    ($($name:literal),* $(,)?) => {
        [$(($name, include_str!(concat!("../models/", $name, ".kmodel")))),*]
    };
}

/// The shipped model files, compiled in (`models/<name>.kmodel` of this crate), so that an
/// installed binary finds them from any directory: the standard models, then their roll
/// versions.
const EMBEDDED_MODELS: [(&str, &str); 42] = embedded![
    "ol1-cr40",
    "ol1-cr70",
    "ol1-cr100",
    "ol2-cr40",
    "ol2-cr70",
    "ol2-cr100",
    "lhs-cr40",
    "lhs-cr50",
    "lhs-cr60",
    "lhs-cr70",
    "lhs-cr80",
    "lhs-cr90",
    "lhs-cr100",
    "ltf",
    "ol1-cr40-roll",
    "ol1-cr40-roll-worst",
    "ol1-cr70-roll",
    "ol1-cr70-roll-worst",
    "ol1-cr100-roll",
    "ol1-cr100-roll-worst",
    "ol2-cr40-roll",
    "ol2-cr40-roll-worst",
    "ol2-cr70-roll",
    "ol2-cr70-roll-worst",
    "ol2-cr100-roll",
    "ol2-cr100-roll-worst",
    "lhs-cr40-roll",
    "lhs-cr40-roll-worst",
    "lhs-cr50-roll",
    "lhs-cr50-roll-worst",
    "lhs-cr60-roll",
    "lhs-cr60-roll-worst",
    "lhs-cr70-roll",
    "lhs-cr70-roll-worst",
    "lhs-cr80-roll",
    "lhs-cr80-roll-worst",
    "lhs-cr90-roll",
    "lhs-cr90-roll-worst",
    "lhs-cr100-roll",
    "lhs-cr100-roll-worst",
    "ltf-roll",
    "ltf-roll-worst",
];

/// The worst-case roll set's parameter file, from the repository root.
pub const ROLL_WORST_FILE: &str = "shared/vehicle/params/hmmwv-roll-worst.toml";

/// A shipped model of the roll plant (issue #21): an LHS-MPC model retrained with the same spec on
/// the rollover-aware plant of one parameter set, which that LHS-MPC (e.g. `lhs-cr70`) predicts
/// with on `--plant roll`.
#[derive(Debug, Clone, Copy)]
pub struct RollModel {
    /// The model's name, e.g. `lhs-cr100-roll`.
    pub name: &'static str,
    /// The standard model it is the roll version of.
    pub base: &'static str,
    /// The parameter set its data come from.
    pub params: fn() -> Params,
    /// That set's transfer kind ([`RollParams::transfer_name`]), which a plant's roll model is
    /// matched by without parsing the set.
    pub transfer: &'static str,
}

impl RollModel {
    /// `name`, the roll version of `base` on the nominal set (built-in `hmmwv.toml`, dynamic).
    const fn nominal(name: &'static str, base: &'static str) -> Self {
        Self {
            name,
            base,
            params: Params::hmmwv,
            transfer: "dynamic",
        }
    }

    /// `name`, the roll version of `base` on the worst case ([`ROLL_WORST_FILE`], quasi-static).
    const fn worst(name: &'static str, base: &'static str) -> Self {
        Self {
            name,
            base,
            params: Params::hmmwv_roll_worst,
            transfer: "quasi-static",
        }
    }

    /// The transfer model of its parameter set.
    pub fn roll(&self) -> RollParams {
        (self.params)()
            .roll
            .expect("the shipped roll sets have a [roll] section")
    }
}

/// The shipped roll models: every standard model ([`STANDARD_NAMES`]) retrained with its own
/// spec on the roll plant, on the nominal (Chrono-calibrated, dynamic) set and on the worst case
/// (VehicleModels.jl's quasi-static transfer). The scheduled KMPC (`lhs-sched`) interpolates the
/// LHS family's of one set.
pub const ROLL_MODELS: [RollModel; 28] = [
    RollModel::nominal("ol1-cr40-roll", "ol1-cr40"),
    RollModel::worst("ol1-cr40-roll-worst", "ol1-cr40"),
    RollModel::nominal("ol1-cr70-roll", "ol1-cr70"),
    RollModel::worst("ol1-cr70-roll-worst", "ol1-cr70"),
    RollModel::nominal("ol1-cr100-roll", "ol1-cr100"),
    RollModel::worst("ol1-cr100-roll-worst", "ol1-cr100"),
    RollModel::nominal("ol2-cr40-roll", "ol2-cr40"),
    RollModel::worst("ol2-cr40-roll-worst", "ol2-cr40"),
    RollModel::nominal("ol2-cr70-roll", "ol2-cr70"),
    RollModel::worst("ol2-cr70-roll-worst", "ol2-cr70"),
    RollModel::nominal("ol2-cr100-roll", "ol2-cr100"),
    RollModel::worst("ol2-cr100-roll-worst", "ol2-cr100"),
    RollModel::nominal("lhs-cr40-roll", "lhs-cr40"),
    RollModel::worst("lhs-cr40-roll-worst", "lhs-cr40"),
    RollModel::nominal("lhs-cr50-roll", "lhs-cr50"),
    RollModel::worst("lhs-cr50-roll-worst", "lhs-cr50"),
    RollModel::nominal("lhs-cr60-roll", "lhs-cr60"),
    RollModel::worst("lhs-cr60-roll-worst", "lhs-cr60"),
    RollModel::nominal("lhs-cr70-roll", "lhs-cr70"),
    RollModel::worst("lhs-cr70-roll-worst", "lhs-cr70"),
    RollModel::nominal("lhs-cr80-roll", "lhs-cr80"),
    RollModel::worst("lhs-cr80-roll-worst", "lhs-cr80"),
    RollModel::nominal("lhs-cr90-roll", "lhs-cr90"),
    RollModel::worst("lhs-cr90-roll-worst", "lhs-cr90"),
    RollModel::nominal("lhs-cr100-roll", "lhs-cr100"),
    RollModel::worst("lhs-cr100-roll-worst", "lhs-cr100"),
    RollModel::nominal("ltf-roll", "ltf"),
    RollModel::worst("ltf-roll-worst", "ltf"),
];

/// The name of the shipped roll model of standard model `base` for a roll plant of transfer
/// `roll` (matched by transfer kind: dynamic or quasi-static); `None` when none is shipped.
pub fn roll_model_name(base: &str, roll: &RollParams) -> Option<&'static str> {
    ROLL_MODELS
        .iter()
        .find(|m| m.base == base && m.transfer == roll.transfer_name())
        .map(|m| m.name)
}

/// The directory `$KMPC_MODELS` names, if it is set: standard models are then read from there
/// instead of the compiled-in copies.
pub fn models_dir_override() -> Option<PathBuf> {
    std::env::var_os(MODELS_DIR_ENV).map(PathBuf::from)
}

/// The compiled-in text of standard model `name` (one of [`STANDARD_NAMES`]).
pub fn embedded_model_text(name: &str) -> Option<&'static str> {
    EMBEDDED_MODELS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

/// Loads standard model `name` (one of [`STANDARD_NAMES`] or [`ROLL_MODELS`], e.g. `lhs-cr100`):
/// from
/// `$KMPC_MODELS/<name>.kmodel` when `KMPC_MODELS` is set, else the compiled-in copy.
pub fn standard_model(name: &str) -> Result<KoopmanModel, ModelFileError> {
    if let Some(dir) = models_dir_override() {
        return file::load(&dir.join(format!("{name}.{MODEL_EXT}")));
    }
    match embedded_model_text(name) {
        Some(text) => file::from_text(text, &format!("<built-in {name}.{MODEL_EXT}>")),
        None => Err(ModelFileError::UnknownStandard(name.to_string())),
    }
}
