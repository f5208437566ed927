//! Dense dual active-set solver for strictly convex quadratic programs
//!
//! ```text
//! minimise 1/2 x'Hx + f'x   subject to   lb <= x <= ub,   bl <= A x <= bu
//! ```
//!
//! with `H` symmetric positive definite (or semidefinite with proximal iterations), dense
//! row-major storage, sides that may be `+-inf`, and `bl_i == bu_i` for an equality.
//!
//! The method is the dual active-set method of Goldfarb & Idnani (1983) in the form of DAQP
//! (Arnstrom, Bemporad & Axehill, "A dual active-set solver for embedded quadratic programming
//! using recursive LDL' updates", IEEE TAC 2022): `H = R'R` is factorised once per Hessian,
//! the working-set matrix `G = A_W H^{-1} A_W'` is held as an LDL' factor updated by appending
//! and downdating rows, simple bounds are never formed as rows, and a linearly dependent addition
//! either frees a working-set constraint or certifies primal infeasibility.
//!
//! Every buffer is allocated in [`Solver::new`]; [`Solver::solve`] allocates nothing.
//!
//! ```
//! use kmpc_active_set::{Settings, Solver, Start, Status};
//! // min 1/2 (x0^2 + x1^2) - x0 - x1  s.t.  x0 + x1 <= 1,  0 <= x <= 10
//! let mut qp = Solver::new(2, 1, Settings::default()).unwrap();
//! qp.set_hessian(&[1.0, 0.0, 0.0, 1.0]).unwrap();
//! qp.set_linear(&[-1.0, -1.0]).unwrap();
//! qp.set_bounds(&[0.0, 0.0], &[10.0, 10.0]).unwrap();
//! qp.set_rows(&[1.0, 1.0], &[f64::NEG_INFINITY], &[1.0]).unwrap();
//! assert_eq!(qp.solve(Start::Cold).unwrap(), Status::Solved);
//! assert!((qp.x()[0] - 0.5).abs() < 1e-12 && (qp.y_rows()[0] - 0.5).abs() < 1e-12);
//! // next solve: same H (factor reused), new f, warm start from the previous working set
//! qp.set_linear(&[-1.1, -1.0]).unwrap();
//! assert_eq!(qp.solve(Start::Previous).unwrap(), Status::Solved);
//! ```
#![warn(missing_docs)]
// Index loops follow the formulas (L_jc y_c, m_k lambda_k) more closely than iterator chains.
#![allow(clippy::needless_range_loop)]

mod add;
mod cholesky;
mod dot;
mod dual;
mod error;
mod ldl;
mod proximal;
mod settings;
mod solver;
mod types;

pub use error::{DataError, SettingsError, SolveError};
pub use settings::Settings;
pub use solver::Solver;
pub use types::{Active, ConstraintId, Side, Start, Status};
