//! kmpc plant: integrates the vehicle and applies plans (the process pair arrives with the
//! process-pair issue; open-loop replay lives in [`replay`]).
#![warn(missing_docs)]

pub mod control_csv;
pub mod replay;
