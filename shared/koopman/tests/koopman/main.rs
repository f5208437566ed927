//! The integration tests of kmpc-koopman: discretisation, EDMD, model files, the standard models
//! and their reproduction.
//!
//! One test binary for the crate (each binary is linked with thin LTO in the release test
//! build): one module per former test file.

mod koopman_calibrate;
mod koopman_discretize;
mod koopman_edmd;
mod koopman_file;
mod koopman_repro;
mod koopman_roll;
mod koopman_standard;
