//! The integration tests of kmpc-plant: the control CSV and open-loop replay.
//!
//! One test binary for the crate (each binary is linked with thin LTO in the release test
//! build): one module per former test file.

mod control_csv;
mod replay;
