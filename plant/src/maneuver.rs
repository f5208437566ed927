//! The maneuver the plant flies: the one stepper of `kmpc_vehicle` (RK4 at the plant step, the
//! plan applied by zero-order hold, update steps every T_update, the success check and the time
//! limit), the same code the in-process harness (`kmpc_controller::closed_loop`) steps, so a
//! plant that receives the same plans at the same steps produces the same trajectory bit for bit.

pub use kmpc_vehicle::stepper::ManeuverStepper as Maneuver;
