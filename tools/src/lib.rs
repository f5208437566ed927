//! The library of the `kmpc` command-line tool: one module per subcommand (its options and its
//! `run`), the report types it writes (`report.json`, `soak.json`, `ipc-latency.json`) so that
//! the tests read them back through the same types, and the helpers they share. The `kmpc`
//! binary (`src/main.rs`) only parses the command line and dispatches.

pub mod analyze;
pub mod bench;
pub mod bench_ipc;
pub mod formulation_args;
pub mod html;
pub mod machine;
pub mod output;
pub mod plot;
pub mod real_time_note;
pub mod run;
pub mod simulate;
pub mod soak;
pub mod stats;
pub mod sweep;
pub mod train;
