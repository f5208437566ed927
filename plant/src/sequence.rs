//! A sequence of maneuvers flown back to back by one [`PlantLoop`] on one link: a list of
//! scenarios, cycled until a wall-clock end (the soak) or flown once. Each maneuver's result goes
//! into a preallocated ring; the switch from one maneuver to the next allocates nothing.

use crate::maneuver::Maneuver;
use crate::pair::{PlantEnd, PlantLoop, PlantLoopError};
use kmpc_link::ring::Producer;
use kmpc_vehicle::plant::PlantModel;
use kmpc_vehicle::scenario::{DoubleLaneChange, Verdict};

/// The result of one maneuver of a sequence.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ManeuverResult {
    /// Index in the sequence (0 for the first).
    pub index: u64,
    /// Scenario L_OBS1 [m].
    pub l_obs1: f64,
    /// Scenario U0 [m/s].
    pub u0: f64,
    /// The verdict; `None` when the maneuver was interrupted.
    pub verdict: Option<Verdict>,
    /// Plant time at the end [s].
    pub t_end: f64,
    /// Wall-clock start and end (the loop's clock) [ns].
    pub wall_ns: [u64; 2],
    /// Real-time steps of this maneuver that woke more than a step late.
    pub step_overruns: u64,
}

impl From<&ManeuverResult> for kmpc_link::record::ManeuverRecord {
    /// The row of `maneuvers.csv` (written by the writer thread: the verdict's text allocates).
    fn from(r: &ManeuverResult) -> Self {
        let (passed, verdict) = match &r.verdict {
            Some(v) => (v.passed(), v.to_string()),
            None => (false, "interrupted".to_string()),
        };
        Self {
            maneuver: r.index,
            l_obs1: r.l_obs1,
            u0: r.u0,
            passed,
            t_end: r.t_end,
            start_ns: r.wall_ns[0],
            end_ns: r.wall_ns[1],
            step_overruns: r.step_overruns,
            verdict,
        }
    }
}

/// How a sequence ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceEnd {
    /// How the last maneuver ended.
    pub last: PlantEnd,
    /// Maneuvers flown (the last one included, also when interrupted).
    pub maneuvers: u64,
    /// Maneuvers that passed.
    pub passed: u64,
}

/// The scenarios to fly and when to stop.
#[derive(Debug, Clone)]
pub struct ManeuverSequence {
    /// The scenarios, in order (at least one).
    pub scenarios: Vec<DoubleLaneChange>,
    /// The plant (planar or roll) with its vehicle.
    pub plant: PlantModel,
    /// Plant integration step [s].
    pub plant_dt: f64,
    /// Control period T_update [s].
    pub t_update: f64,
    /// `Some(t)`: cycle through the scenarios and start no maneuver after the time `t` [ns] of
    /// the plant loop's clock (the one in progress finishes); `None`: fly each scenario once.
    pub until_ns: Option<u64>,
}

impl ManeuverSequence {
    /// The first maneuver, to build the [`PlantLoop`] with.
    pub fn first(&self) -> Maneuver {
        self.maneuver(0)
    }

    fn maneuver(&self, index: u64) -> Maneuver {
        let scenario = &self.scenarios[index as usize % self.scenarios.len()];
        Maneuver::new(self.plant, scenario, self.plant_dt, self.t_update)
    }

    /// Flies the sequence on `plant` (built with [`ManeuverSequence::first`]), pushing each
    /// result into `results`; does not publish the final sample ([`PlantLoop::finish`]).
    /// Allocation-free.
    pub fn run(
        &self,
        plant: &mut PlantLoop,
        results: &mut Producer<ManeuverResult>,
    ) -> Result<SequenceEnd, PlantLoopError> {
        let mut passed = 0;
        loop {
            let start = plant.clock().now_ns();
            let overruns_before = plant.stats().counters.step_overruns;
            let end = plant.run_maneuver()?;
            let [l_obs1, u0] = plant.maneuver().scenario_point();
            let (verdict, t_end) = match end {
                PlantEnd::Decided(v) => (Some(v), plant.maneuver().t()),
                PlantEnd::Interrupted { t } => (None, t),
            };
            passed += u64::from(verdict.is_some_and(|v| v.passed()));
            let index = plant.maneuver_index();
            results.push(ManeuverResult {
                index,
                l_obs1,
                u0,
                verdict,
                t_end,
                wall_ns: [start, plant.clock().now_ns()],
                step_overruns: plant.stats().counters.step_overruns - overruns_before,
            });
            let more = match self.until_ns {
                Some(until) => plant.clock().now_ns() < until,
                None => (index + 1) < self.scenarios.len() as u64,
            };
            if verdict.is_none() || !more {
                return Ok(SequenceEnd {
                    last: end,
                    maneuvers: index + 1,
                    passed,
                });
            }
            plant.start_maneuver(self.maneuver(index + 1));
        }
    }
}
