//! The dual active-set backend of the condensed QP: [`kmpc_active_set::Solver`] behind
//! [`DenseBackend`], warm-started from the previous solve's working set shifted by the execution
//! horizon.
//!
//! Warm start (the paper's KMPC used warm-started active-set QP): the plan of the previous solve,
//! shifted by `s` whole prediction steps (`s = floor(T_update / dt)`), is the natural guess for
//! this one, and so is its working set shifted the same way: a bound on move `m` becomes a bound
//! on move `m - s`, a row of step `k` (heading (26), load transfer, tube (27), speed bound) the
//! same block's row of step `k - s` (an LTR block has four rows per step); entries that fall off
//! the front are dropped, the slack signs are kept. With `T_update < dt`, `s = 0` and the working set is reused as it is. With move blocking the moves
//! do not shift by whole steps, so the previous working set is reused unshifted. The solver
//! drops entries that have become dependent or sit at an infinite side (a row outside every
//! gate window) and lets dual-infeasible ones leave, so any guess gives the optimum.

use super::condensed::{DenseBackend, DenseQp};
use super::rows::OcpRows;
use super::QpOutcome;
use crate::config::ActiveSetConfig;
use clarabel::solver::SolverStatus;
use kmpc_active_set::{Active, ConstraintId, Settings, Solver, Start, Status};
use std::ops::Range;
use std::time::Instant;

/// The dense dual active-set solver with its warm-start bookkeeping; sized once.
pub struct ActiveSetBackend {
    solver: Solver,
    /// The shifted working set handed to the next solve (capacity n + m, never grown).
    warm: Vec<Active>,
    warm_start: bool,
    /// Whether a previous solve left a working set to start from.
    has_previous: bool,
    /// Moves of the QP (its first `2 moves` variables are the controls).
    moves: usize,
    /// Whole steps the working set shifts by; `None` with move blocking (reused unshifted).
    shift: Option<usize>,
    /// The row ranges of the per-step blocks (heading, LTR, tube, speed), in row order, with
    /// their rows per step.
    step_blocks: Vec<(Range<usize>, usize)>,
    /// Deadline of the next solve (the controller's budget), if any.
    deadline: Option<Instant>,
}

impl ActiveSetBackend {
    /// A solver for the condensed QP described by `rows`, shifting warm starts by
    /// `steps_per_update` whole steps (see the module doc).
    pub fn new(rows: &OcpRows, steps_per_update: usize, config: &ActiveSetConfig) -> Self {
        let n = 2 * rows.moves() + rows.slacks();
        let m = rows.len();
        let settings = Settings {
            max_iter: config.max_iter,
            primal_tol: config.primal_tol,
            proximal_eps: config.proximal_eps,
            ..Settings::default()
        };
        let solver = Solver::new(n, m, settings).expect("the [active_set] settings are validated");
        let blocked = rows.moves() != rows.steps();
        Self {
            solver,
            warm: Vec::with_capacity(n + m),
            warm_start: config.warm_start,
            has_previous: false,
            moves: rows.moves(),
            shift: (!blocked).then_some(steps_per_update),
            step_blocks: rows
                .inequality_blocks()
                .map(|(b, r)| (r, b.rows_per_step()))
                .collect(),
            deadline: None,
        }
    }

    /// Forgets the warm start (a new maneuver).
    pub fn reset(&mut self) {
        self.has_previous = false;
    }

    /// The next solve stops with a time-limit status at `deadline` (`None`: no limit).
    pub fn set_deadline(&mut self, deadline: Option<Instant>) {
        self.deadline = deadline;
    }

    /// The solver (its working set, multipliers and counters after a solve).
    pub fn solver(&self) -> &Solver {
        &self.solver
    }

    /// Fills `warm` with the previous working set shifted by `shift` steps (module doc).
    fn shift_working_set(&mut self, shift: usize) {
        self.warm.clear();
        let controls = 2 * self.moves;
        for &entry in self.solver.working_set() {
            let id = match entry.id {
                ConstraintId::Bound(i) if i < controls => {
                    (i >= 2 * shift).then(|| ConstraintId::Bound(i - 2 * shift))
                }
                ConstraintId::Bound(i) => Some(ConstraintId::Bound(i)),
                ConstraintId::Row(r) => self
                    .step_blocks
                    .iter()
                    .find(|(b, _)| b.contains(&r))
                    .and_then(|(b, per_step)| {
                        let by = shift * per_step;
                        (r - b.start >= by).then(|| ConstraintId::Row(r - by))
                    }),
            };
            if let Some(id) = id {
                self.warm.push(Active {
                    id,
                    side: entry.side,
                });
            }
        }
    }

    /// Loads `qp` into the solver; `false` when the data were refused (a NaN from the model).
    fn load(&mut self, qp: &DenseQp) -> bool {
        // H is symmetric: its column-major storage is also row-major.
        self.solver.set_hessian(&qp.h).is_ok()
            && self.solver.set_linear(&qp.f).is_ok()
            && self.solver.set_bounds(&qp.lb, &qp.ub).is_ok()
            && self.solver.set_rows(&qp.a, &qp.bl, &qp.bu).is_ok()
    }
}

/// The active-set status in the terms the controllers read (Clarabel's status names, which
/// every QP outcome carries): a solution whose set-aside, rounding-consistent constraint stays
/// violated beyond the tolerance is `AlmostSolved` (its plan is used, clamped to the bounds, as
/// with Clarabel's reduced accuracy); a cap or a budget is never a plan.
pub fn outcome_status(status: Status) -> SolverStatus {
    match status {
        Status::Solved => SolverStatus::Solved,
        Status::Inaccurate => SolverStatus::AlmostSolved,
        Status::PrimalInfeasible => SolverStatus::PrimalInfeasible,
        Status::MaxIterations => SolverStatus::MaxIterations,
        Status::TimeLimit => SolverStatus::MaxTime,
        Status::NumericalError | Status::Unsolved => SolverStatus::NumericalError,
    }
}

impl DenseBackend for ActiveSetBackend {
    fn solve(&mut self, qp: &DenseQp, x: &mut [f64]) -> QpOutcome {
        if !self.load(qp) {
            self.has_previous = false;
            return QpOutcome {
                status: SolverStatus::NumericalError,
                iterations: 0,
                objective: f64::NAN,
                residual: f64::INFINITY,
            };
        }
        let start = match (self.warm_start && self.has_previous, self.shift) {
            (false, _) => Start::Cold,
            (true, None) | (true, Some(0)) => Start::Previous,
            (true, Some(shift)) => {
                self.shift_working_set(shift);
                Start::Given(&self.warm)
            }
        };
        let status = self
            .solver
            .solve_with_deadline(start, self.deadline)
            .unwrap_or(Status::NumericalError);
        self.has_previous = status == Status::Solved;
        x.copy_from_slice(self.solver.x());
        QpOutcome {
            status: outcome_status(status),
            iterations: self.solver.iterations(),
            objective: self.solver.objective(),
            residual: self.solver.max_violation(),
        }
    }
}
