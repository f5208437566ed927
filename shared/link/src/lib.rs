//! The real-time link between the plant and the controller processes: the fixed-size samples
//! and their validation ([`sample`], [`sample_check`]), the iceoryx2 transport ([`ipc`]), the
//! real-time set-up of a process ([`rt`]), the log rings to a writer thread ([`ring`]) and the
//! latency histograms ([`latency`]).
#![warn(missing_docs)]

pub mod ipc;
pub mod latency;
pub mod pair_args;
pub mod ring;
pub mod rt;
pub mod sample;
pub mod sample_check;
