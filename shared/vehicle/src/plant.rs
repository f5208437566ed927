//! Which plant a maneuver flies (issue #21): the paper's 3-DOF vehicle or the rollover-aware one
//! ([`crate::roll`]), chosen by name ([`PlantKind`], `--plant`) and built on a parameter set
//! ([`PlantModel`]); what the roll plant reports per step ([`RollReading`]) and per maneuver
//! ([`RollPeaks`]).

use crate::integrate::{rk4_step, rk4_step_generic};
use crate::mismatch::PlantMismatch;
use crate::params::Params;
use crate::roll::{planar_part, with_roll, RollState, RollVehicle, WheelLoads, P, PHI};
use crate::tire::TireKind;
use crate::vehicle::{Control, State, TireState, Vehicle};
use serde::{Deserialize, Serialize};

/// The plant by name: `planar` (the default) or `roll`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// The paper's 3-DOF single-track vehicle.
    #[default]
    Planar,
    /// The rollover-aware plant: per-wheel loads, roll, wheel lift.
    Roll,
}

impl PlantKind {
    /// `planar` or `roll`.
    pub fn name(self) -> &'static str {
        match self {
            PlantKind::Planar => "planar",
            PlantKind::Roll => "roll",
        }
    }

    /// True for the default, the planar plant.
    pub fn is_planar(&self) -> bool {
        *self == PlantKind::Planar
    }

    /// This plant on `params` with the ntf tires; `roll` needs their `[roll]` section (the
    /// error says so).
    pub fn model(self, params: &Params) -> Result<PlantModel, String> {
        self.model_with_tire(params, TireKind::Ntf)
    }

    /// [`PlantKind::model`] with the tire model `tire`.
    pub fn model_with_tire(self, params: &Params, tire: TireKind) -> Result<PlantModel, String> {
        let planar = Vehicle::new(*params, tire);
        match (self, params.roll) {
            (PlantKind::Planar, _) => Ok(PlantModel::Planar(planar)),
            (PlantKind::Roll, Some(roll)) => Ok(PlantModel::Roll(RollVehicle::new(planar, roll))),
            (PlantKind::Roll, None) => Err("--plant roll: the vehicle parameters have no [roll] \
                 section (the built-in set and shared/vehicle/params/hmmwv-roll-worst.toml have \
                 one; docs/rollover.md)"
                .to_string()),
        }
    }
}

impl std::fmt::Display for PlantKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PlantKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "planar" => Ok(PlantKind::Planar),
            "roll" => Ok(PlantKind::Roll),
            other => Err(format!(
                "unknown plant `{other}` (expected `planar` or `roll`)"
            )),
        }
    }
}

/// The vehicle a maneuver is flown on: the 3-DOF plant of the paper, or the rollover-aware plant
/// with per-wheel loads (issue #21, [`crate::roll`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantModel {
    /// The 3-DOF single-track vehicle, eqs. (3)-(8).
    Planar(Vehicle),
    /// The 3-DOF vehicle with left/right loads per axle (and roll states for the dynamic model).
    Roll(RollVehicle),
}

impl PlantModel {
    /// The planar vehicle (parameters, tire model) of either plant.
    pub fn vehicle(&self) -> &Vehicle {
        match self {
            PlantModel::Planar(v) => v,
            PlantModel::Roll(r) => &r.planar,
        }
    }

    /// Which plant this is.
    pub fn kind(&self) -> PlantKind {
        match self {
            PlantModel::Planar(_) => PlantKind::Planar,
            PlantModel::Roll(_) => PlantKind::Roll,
        }
    }

    /// This plant differing by `mismatch` ([`PlantMismatch::plant_params`]: on the roll plant
    /// its roll section is scaled with the mass and validated against the perturbed vehicle).
    /// Fails on a mismatch the plant cannot take (the reason says which).
    pub fn perturbed(&self, mismatch: &PlantMismatch) -> Result<PlantModel, String> {
        Ok(match self {
            PlantModel::Planar(v) => PlantModel::Planar(Vehicle {
                params: mismatch.plant_params(&v.params)?,
                ..*v
            }),
            PlantModel::Roll(r) => {
                let with_roll = Params {
                    roll: Some(r.roll),
                    ..r.planar.params
                };
                let params = mismatch.plant_params(&with_roll)?;
                let roll = params.roll.expect("plant_params keeps the roll section");
                roll.validate(&params.vehicle, "the perturbed plant")
                    .map_err(|e| e.to_string())?;
                PlantModel::Roll(RollVehicle::new(Vehicle { params, ..r.planar }, roll))
            }
        })
    }

    /// One RK4 step of length `h` from the planar state `xi` and the roll states `roll`
    /// (`[phi, p]`, ignored and returned unchanged by the planar plant) under `u`.
    pub fn rk4_step(&self, xi: &State, roll: [f64; 2], u: &Control, h: f64) -> (State, [f64; 2]) {
        match self {
            PlantModel::Planar(v) => (rk4_step(v, xi, u, h), roll),
            PlantModel::Roll(r) => {
                let x = with_roll(xi, roll);
                let next = RollState::from(rk4_step_generic(
                    |x| r.derivative_generic(x, &u.data.0[0]),
                    &x.data.0[0],
                    h,
                ));
                (planar_part(&next), [next[PHI], next[P]])
            }
        }
    }

    /// The roll plant's reading and wheel loads at `(xi, roll)` under `u`; `None` on the planar
    /// plant.
    pub fn roll_reading(
        &self,
        xi: &State,
        roll: [f64; 2],
        u: &Control,
    ) -> Option<(RollReading, WheelLoads)> {
        let PlantModel::Roll(r) = self else {
            return None;
        };
        let loads = r.wheel_loads(&with_roll(xi, roll).data.0[0], &u.data.0[0]);
        let reading = RollReading {
            phi: roll[0],
            p: roll[1],
            ltr: loads.ltr(),
        };
        Some((reading, loads))
    }

    /// Slip angles, axle loads and axle lateral forces at `(xi, roll)` under `u` (the roll
    /// plant's per-wheel forces summed per axle, the planar plant's eqs. (6)-(8)), with the roll
    /// plant's reading and wheel loads: one evaluation of the loads for both.
    pub fn tire_state(
        &self,
        xi: &State,
        roll: [f64; 2],
        u: &Control,
    ) -> (TireState, Option<(RollReading, WheelLoads)>) {
        let planar = self.vehicle().tire_state(xi, u);
        let reading = self.roll_reading(xi, roll, u);
        let tire = match reading {
            None => planar,
            Some((_, loads)) => TireState {
                fyf: loads.fy[0],
                fyr: loads.fy[1],
                fzf: loads.axle[0],
                fzr: loads.axle[1],
                ..planar
            },
        };
        (tire, reading)
    }
}

impl From<Vehicle> for PlantModel {
    fn from(v: Vehicle) -> Self {
        PlantModel::Planar(v)
    }
}

impl From<&Vehicle> for PlantModel {
    fn from(v: &Vehicle) -> Self {
        PlantModel::Planar(*v)
    }
}

/// What a controller is given at a solve: the planar state `[x, y, r, V, psi, U]` and, on the
/// roll plant, the roll angle and rate `[phi, p]` (the roll-aware formulations predict from them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// The planar state.
    pub state: State,
    /// `[phi [rad], p [rad/s]]` on the roll plant; `None` on the planar one.
    pub roll: Option<[f64; 2]>,
}

impl Measurement {
    /// A measurement of the planar plant (no roll states).
    pub fn planar(state: State) -> Self {
        Self { state, roll: None }
    }

    /// The roll states, zero (upright) when the plant has none.
    pub fn roll_or_upright(&self) -> [f64; 2] {
        self.roll.unwrap_or([0.0; 2])
    }
}

impl From<State> for Measurement {
    fn from(state: State) -> Self {
        Self::planar(state)
    }
}

/// The roll plant's reading at one plant step: roll angle, rate and the load transfer ratios.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RollReading {
    /// Roll angle phi [rad] (positive: leaning right, out of a left turn; 0 for the quasi-static
    /// model).
    pub phi: f64,
    /// Roll rate p [rad/s].
    pub p: f64,
    /// Load transfer ratios `[front, rear]`, (Fz_R - Fz_L) / (Fz_R + Fz_L) [-].
    pub ltr: [f64; 2],
}

/// The largest magnitudes a roll-plant maneuver reached, over every checked step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RollPeaks {
    /// Largest |LTR| of the front and the rear axle [-].
    pub ltr: [f64; 2],
    /// Largest |phi| [rad].
    pub phi: f64,
}

impl RollPeaks {
    /// Takes `reading` into the peaks.
    pub fn take(&mut self, reading: &RollReading) {
        for (peak, ltr) in self.ltr.iter_mut().zip(reading.ltr) {
            *peak = peak.max(ltr.abs());
        }
        self.phi = self.phi.max(reading.phi.abs());
    }
}
