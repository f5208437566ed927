//! The linear MPCs' QP behind the configured backend (`solver.backend`): Clarabel on the
//! semi-condensed QP, or the dual active-set solver on the condensed QP. The formulations see one
//! type: write the data, solve, read the plan.

use super::active_set::ActiveSetBackend;
use super::condensed::CondensedQp;
use super::{LtrRows, QpData, QpOutcome, SemiCondensedQp};
use crate::config::{MpcConfig, QpBackend};
use std::time::{Duration, Instant};

/// The condensed QP with the active-set solver and its solution.
pub struct ActiveSetQp {
    qp: CondensedQp,
    backend: ActiveSetBackend,
    /// The unscaled solution of the last solve.
    x: Vec<f64>,
    budget: Option<Duration>,
}

/// The linear MPCs' QP on one backend; everything is sized in [`LinearQp::new`].
pub enum LinearQp {
    /// Clarabel on the semi-condensed QP.
    Clarabel(Box<SemiCondensedQp>),
    /// The dual active-set solver on the condensed QP.
    ActiveSet(Box<ActiveSetQp>),
}

impl LinearQp {
    /// The QP of `config` (with the LTR rows as `ltr` says) on `config.solver.backend`.
    pub fn new(config: &MpcConfig, ltr: LtrRows) -> Self {
        Self::with_backend(config, config.solver.backend, ltr)
    }

    /// The QP of `config` on `backend`.
    pub fn with_backend(config: &MpcConfig, backend: QpBackend, ltr: LtrRows) -> Self {
        match backend {
            QpBackend::Clarabel => LinearQp::Clarabel(Box::new(SemiCondensedQp::new(config, ltr))),
            QpBackend::ActiveSet => {
                let qp = CondensedQp::new(config, ltr);
                let backend =
                    ActiveSetBackend::new(qp.rows(), config.steps_per_update(), &config.active_set);
                let n = qp.data().n;
                LinearQp::ActiveSet(Box::new(ActiveSetQp {
                    qp,
                    backend,
                    x: vec![0.0; n],
                    budget: None,
                }))
            }
        }
    }

    /// The backend in use.
    pub fn backend(&self) -> QpBackend {
        match self {
            LinearQp::Clarabel(_) => QpBackend::Clarabel,
            LinearQp::ActiveSet(_) => QpBackend::ActiveSet,
        }
    }

    /// Limits every following solve to `budget`, counted from the `start` given to
    /// [`Self::solve`] (`None`: unbounded).
    pub fn set_budget(&mut self, budget: Option<Duration>) {
        match self {
            LinearQp::Clarabel(qp) => qp.set_budget(budget),
            LinearQp::ActiveSet(a) => a.budget = budget,
        }
    }

    /// Forgets any warm start (a new maneuver).
    pub fn reset_warm_start(&mut self) {
        if let LinearQp::ActiveSet(a) = self {
            a.backend.reset();
        }
    }

    /// Writes `data` into the QP in place; no allocation.
    pub fn update(&mut self, data: &QpData) {
        match self {
            LinearQp::Clarabel(qp) => qp.update(data),
            LinearQp::ActiveSet(a) => a.qp.write(data),
        }
    }

    /// Solves the data of the last [`Self::update`]; `start` is when the controller's solve began
    /// (the budget counts from it). No allocation.
    pub fn solve(&mut self, start: Instant) -> QpOutcome {
        match self {
            LinearQp::Clarabel(qp) => qp.solve_updated(),
            LinearQp::ActiveSet(a) => {
                let deadline = a.budget.and_then(|b| start.checked_add(b));
                a.backend.set_deadline(deadline);
                a.qp.solve(&mut a.backend, &mut a.x)
            }
        }
    }

    /// The optimal control of step `k` (k = 0..N-1) of the last solve, `[a_x, delta_f]`.
    pub fn control(&self, k: usize) -> [f64; 2] {
        match self {
            LinearQp::Clarabel(qp) => qp.control(k),
            LinearQp::ActiveSet(a) => a.qp.control(&a.x, k),
        }
    }

    /// The predicted outputs `o_k = [y_k, psi_k]` (k = 1..N) of the last solve; `data` is what
    /// the QP was written from.
    pub fn output(&self, data: &QpData, k: usize) -> [f64; 2] {
        match self {
            LinearQp::Clarabel(qp) => qp.output(k),
            LinearQp::ActiveSet(a) => a.qp.output(data, &a.x, k),
        }
    }

    /// The predicted LTR outputs `l_k` (k = 1..N) of the last solve; `None` without the
    /// load-transfer bound. `data` is what the QP was written from.
    pub fn ltr_output(&self, data: &QpData, k: usize) -> Option<[f64; super::LTR_OUTPUTS]> {
        match self {
            LinearQp::Clarabel(qp) => qp.ltr_output(k),
            LinearQp::ActiveSet(a) => a.qp.ltr_output(data, &a.x, k),
        }
    }

    /// The tube slack and the heading slack of the last solve.
    pub fn slacks(&self) -> [f64; 2] {
        match self {
            LinearQp::Clarabel(qp) => [qp.slack(), qp.heading_slack()],
            LinearQp::ActiveSet(a) => {
                let s = a.qp.s();
                [a.x[s], a.x[s + 1]]
            }
        }
    }

    /// The LTR slack of the last solve (0 without the load-transfer bound).
    pub fn ltr_slack(&self) -> f64 {
        match self {
            LinearQp::Clarabel(qp) => qp.ltr_slack(),
            LinearQp::ActiveSet(a) => a.qp.ltr_slack(&a.x),
        }
    }

    /// The semi-condensed QP, when Clarabel is the backend (for tests and diagnostics).
    pub fn semi(&self) -> Option<&SemiCondensedQp> {
        match self {
            LinearQp::Clarabel(qp) => Some(qp),
            LinearQp::ActiveSet(_) => None,
        }
    }

    /// The condensed QP and its active-set solver, when that is the backend.
    pub fn active_set(&self) -> Option<(&CondensedQp, &ActiveSetBackend)> {
        match self {
            LinearQp::Clarabel(_) => None,
            LinearQp::ActiveSet(a) => Some((&a.qp, &a.backend)),
        }
    }
}
