//! The integration tests of the kmpc command line, run as a user runs it.
//!
//! One test binary for the crate (each binary is linked with thin LTO in the release test
//! build): one module per former test file.

mod common;

mod bench_ipc_cli;
mod cli_koopman;
mod docs_links;
mod installed;
mod list_options;
mod lockstep_golden;
mod report_html;
mod roll_cli;
mod run_cli;
mod simulate_cli;
mod slurm;
mod sweep_cli;
mod sweep_shards;
