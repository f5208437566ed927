//! The bad samples of a burst, and the thread that sends them from outside both processes
//! through a [`kmpc_link::ipc::Injector`]. Four variants in turn, each with the rejection kind
//! the receiver must name:
//!
//! | variant | what | rejected as |
//! | --- | --- | --- |
//! | `nonfinite` | a NaN control (plans) or position (states) | `nonfinite` |
//! | `range` | a_x = 50 m/s^2 (plans) or U = 500 m/s (states) | `range` |
//! | `replay` | a well-formed sample with sequence number 0, long used | `sequence` |
//! | `forged` | a well-formed sample with a sequence number far ahead | `gap` (checked against the stream, not followed) or `foreign` |
//!
//! Well-formed injected states carry the plant time [`INJECTED_STATE_TIME`], which is on no
//! control period's grid, so a controller that answered one is found in its cycle records.

use kmpc_link::ipc::{InjectInto, Injector};
use kmpc_link::sample::{PlanSample, StateSample};
use kmpc_vehicle::plan::{Plan, MAX_PLAN_LEN};
use kmpc_vehicle::vehicle::{Control, State};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Plant time of every injected state [s]: off the grid of any control period in use.
pub const INJECTED_STATE_TIME: f64 = 0.0371;

/// Sequence number of a forged sample: far ahead of any real stream.
pub const FORGED_SEQUENCE: u64 = 1 << 40;

/// The variants of a burst, sent in turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Variant {
    NonFinite,
    Range,
    Replay,
    Forged,
}

const VARIANTS: [Variant; 4] = [
    Variant::NonFinite,
    Variant::Range,
    Variant::Replay,
    Variant::Forged,
];

/// Samples sent in one burst, by variant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Injected {
    /// NaN values.
    pub nonfinite: u64,
    /// Values out of range.
    pub range: u64,
    /// Sequence number 0.
    pub replay: u64,
    /// Sequence number far ahead.
    pub forged: u64,
}

impl Injected {
    /// All samples sent.
    pub fn total(&self) -> u64 {
        self.nonfinite + self.range + self.replay + self.forged
    }

    fn count(&mut self, v: Variant) {
        match v {
            Variant::NonFinite => self.nonfinite += 1,
            Variant::Range => self.range += 1,
            Variant::Replay => self.replay += 1,
            Variant::Forged => self.forged += 1,
        }
    }
}

/// Which side a burst targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// Plans to the plant.
    Plant,
    /// States to the controller.
    Controller,
}

/// A well-formed plan of ten zero controls from `t_start`.
fn still_plan(t_start: f64) -> Plan {
    Plan {
        t_start,
        dt: 0.1,
        len: 10,
        controls: [[0.0; 2]; MAX_PLAN_LEN],
    }
}

/// A plan of variant `v`.
fn bad_plan(v: Variant, i: u64) -> PlanSample {
    let mut plan = still_plan(0.0);
    match v {
        Variant::NonFinite => plan.controls[3][1] = f64::NAN,
        Variant::Range => plan.controls[0][0] = 50.0,
        _ => {}
    }
    let sequence = match v {
        Variant::Replay => 0,
        Variant::Forged => FORGED_SEQUENCE + i,
        _ => i,
    };
    PlanSample::new(sequence, 0, &plan, 0, 1e-3)
}

/// A state of variant `v`.
fn bad_state(v: Variant, i: u64) -> StateSample {
    let mut state = State::zeros();
    state[5] = 20.0;
    match v {
        Variant::NonFinite => state[0] = f64::NAN,
        Variant::Range => state[5] = 500.0,
        _ => {}
    }
    let sequence = match v {
        Variant::Replay => 0,
        Variant::Forged => FORGED_SEQUENCE + i,
        _ => i,
    };
    StateSample::new(sequence, INJECTED_STATE_TIME, &state, &Control::zeros(), 0)
}

/// Sends a burst at `target` of run `run_id`: one sample every `period` until `until`, then
/// waits `linger` so the receiver drains the last ones before the injector's port goes away.
pub fn burst(
    run_id: &str,
    target: Target,
    period: Duration,
    until: Instant,
    linger: Duration,
) -> Result<Injected, String> {
    let into = match target {
        Target::Plant => InjectInto::Plans,
        Target::Controller => InjectInto::States,
    };
    let injector = Injector::connect(run_id, into).map_err(|e| e.to_string())?;
    let mut sent = Injected::default();
    let mut i = 0u64;
    let mut next = Instant::now();
    while Instant::now() < until {
        let v = VARIANTS[i as usize % VARIANTS.len()];
        let result = match target {
            Target::Plant => injector.send_plan(bad_plan(v, i)),
            Target::Controller => injector.send_state(bad_state(v, i)),
        };
        result.map_err(|e| e.to_string())?;
        sent.count(v);
        i += 1;
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    std::thread::sleep(linger);
    Ok(sent)
}

#[cfg(test)]
mod tests {
    use super::*;
    use kmpc_link::sample_check::{PlanSampleCheck, Rejection, StateSampleCheck};
    use kmpc_vehicle::params::Params;

    #[test]
    fn each_variant_is_rejected_for_its_own_reason_by_the_real_checks() {
        // A stream that has accepted samples 0..=5.
        let mut plans = PlanSampleCheck::new(Params::hmmwv().actuator);
        let mut states = StateSampleCheck::new();
        for seq in 0..=5 {
            let plan = PlanSample::new(seq, seq, &still_plan(0.1 * seq as f64), 0, 1e-3);
            plans.accept(&plan, 10).unwrap();
            let mut s = State::zeros();
            s[5] = 20.0;
            states
                .accept(&StateSample::new(
                    seq,
                    0.1 * seq as f64,
                    &s,
                    &Control::zeros(),
                    0,
                ))
                .unwrap();
        }
        use kmpc_link::sample_check::Origin::Foreign;
        let want = ["nonfinite", "range", "sequence", "gap"];
        for (v, want) in VARIANTS.into_iter().zip(want) {
            let p = plans.accept_from(&bad_plan(v, 6), 10, Foreign).unwrap_err();
            let s = states.accept_from(&bad_state(v, 6), Foreign).unwrap_err();
            assert_eq!((p.tag(), s.tag()), (want, want), "{v:?}");
        }
        // Nothing the injector sent moved the stream: its next sample is still accepted.
        let next = PlanSample::new(6, 6, &still_plan(0.6), 0, 1e-3);
        plans.accept(&next, 10).unwrap();
        assert_eq!(plans.order.foreign, 4);
        assert_eq!(plans.order.lost, 0);
        // A well-formed foreign sample in order is still refused.
        let in_order = PlanSample::new(7, 6, &still_plan(0.7), 0, 1e-3);
        assert_eq!(
            plans.accept_from(&in_order, 10, Foreign),
            Err(Rejection::ForeignPublisher { sequence: 7 })
        );
        plans.accept(&in_order, 10).unwrap();
    }
}
