//! kmpc plant: the vehicle integrated at the plant step under a zero-order-hold plan.
//!
//! [`maneuver`] (one double lane change stepped like the in-process harness) -> [`pair`] (the
//! plant's control loop in the process pair, lockstep or real-time clock) -> [`process`] (the
//! `kmpc-plant` process: [`args`], set-up, and its report [`report`]); [`sequence`] flies many maneuvers back to back on
//! one link (the soak); [`watchdog`] (no valid plan in time: the rest of the last plan, then the
//! safe fallback law). Open-loop replay of control schedules lives in
//! [`replay`].
#![warn(missing_docs)]

pub mod args;
pub mod control_csv;
pub mod maneuver;
pub mod pair;
pub mod process;
pub mod replay;
pub mod report;
pub mod sequence;
pub mod watchdog;
