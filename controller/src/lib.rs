//! kmpc controller: the MPC formulations of Sec. IV on one shared optimal control problem.
//!
//! Data path: [`config`] (the OCP and solver settings) -> [`predict`] (a prediction model gives
//! the linear output prediction) + [`ocp`] (state-dependent bounds and tube) -> [`qp`] (the
//! semi-condensed QP, solved by Clarabel updated in place) -> [`mpc`] (the plan) ->
//! [`closed_loop`] (plant + controller in one process, for experiments) or [`pair`] and
//! [`process`] (the `kmpc-controller` process of the real-time pair: [`args`], [`report`]). NL-MPC ([`nlmpc`]) solves
//! the same OCP on the nonlinear model by SQP, its QP subproblems on Clarabel too.
#![warn(missing_docs)]

pub mod args;
pub mod closed_loop;
pub mod config;
pub mod methods;
pub mod moves;
pub mod mpc;
pub mod nlmpc;
pub mod ocp;
pub mod pair;
pub mod predict;
pub mod process;
pub mod qp;
pub mod report;
