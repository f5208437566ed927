//! The integration tests of kmpc-link: samples and their validation, the IPC wake-up modes and
//! where received samples come from, the keep-awake spinner.
//!
//! One test binary for the crate (each binary is linked with thin LTO in the release test
//! build): one module per former test file.

mod ipc_origin;
mod ipc_wake;
mod keep_awake;
mod sample;
mod sample_check;
