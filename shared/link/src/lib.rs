//! The real-time link between the plant and the controller processes: the fixed-size samples
//! and their validation ([`sample`], [`sample_check`]), the iceoryx2 transport ([`ipc`]), the
//! real-time set-up of a process ([`rt`]), the log rings to a writer thread ([`ring`]), the
//! latency histograms ([`latency`]); and what both processes share around their loops: the pair
//! configuration ([`pair_config`]), the run directory ([`run_dir`]), the streamed records
//! ([`record`]) and the process shell ([`process`]).
#![warn(missing_docs)]

pub mod ipc;
pub mod latency;
pub mod pair_config;
pub mod process;
pub mod record;
pub mod ring;
pub mod rt;
pub mod run_dir;
pub mod sample;
pub mod sample_check;
