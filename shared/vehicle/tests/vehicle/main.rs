//! The integration tests of kmpc-vehicle: parameters, tires, the vehicle model, its Jacobian,
//! integration and the scenario.
//!
//! One test binary for the crate (each binary is linked with thin LTO in the release test
//! build): one module per former test file.

mod integrate;
mod jacobian;
mod params;
mod physics;
mod roll;
mod scenario;
mod tire;
