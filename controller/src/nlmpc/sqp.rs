//! Sequential quadratic programming on the multiple-shooting NLP, in the structure acados uses
//! with an external QP solver: linearise the shooting constraints at the iterate (exact
//! Jacobians) and build the Hessian, solve the QP subproblem ([`super::subproblem`], Clarabel),
//! then a backtracking line search, until the KKT residual is small.
//!
//! Hessian (`sqp.hessian`): by default the exact Hessian of the Lagrangian, i.e. the cost
//! Hessian minus, per stage, the Hessian of `y_k' F(z_k, u_k)` over `(z_k, u_k)` (second-order
//! dual numbers through the RK4 step, with the multiplier estimates `y_k` of the shooting
//! constraints). It is block diagonal over the stages; each NZU x NZU block is projected onto the
//! positive semidefinite matrices (negative eigenvalues clipped to zero) so that the QP stays
//! convex for Clarabel. Why not Gauss-Newton (the cost Hessian alone, constant, since the cost
//! is quadratic): measured on this OCP, its full steps diverge near the solution (the neglected
//! curvature of the tire forces weighted by the multipliers of the active tube is larger than
//! the cost's, in particular the tiny `2 dt w_ax` on a_x), and damped by a merit line search it
//! needed 20-50 iterations per solve. With the exact Hessian the iterations converge fast until
//! the projection matters (the blocks have small negative eigenvalues in the uncosted
//! yaw-rate / lateral-speed / speed directions), after which the rate is linear, about 0.5; the
//! default `kkt_tol` of 1e-5 stops there. The Gauss-Newton variant is kept as an option.
//!
//! Globalisation (`sqp.globalisation`, [`super::globalisation`]): a filter line search (default)
//! or an l1 merit line search, on the cost and the l1 norm of the shooting defects `c`. The
//! inequalities are linear and every iterate keeps them: the start is made to satisfy them, every
//! QP solution does, and the line search moves on segments between the two. Measured on a 6 x 6
//! sample of the paper grid: filter 36/36 passed, merit 35/36 (it backtracks to steps of 1/64 for
//! tens of iterations on the hardest points).
//!
//! Termination: the KKT residual of the NLP at the iterate, with the multipliers of the QPs
//! (updated with the accepted step length), is the largest of the stationarity residual
//! `||Pw + q + J(w)'y||_inf`, the largest shooting defect, the largest bound violation and the
//! largest complementarity product. The solve is converged when it is at most `sqp.kkt_tol`
//! (after at least one QP, so that the multipliers are the QP's); it stops otherwise at the
//! iteration cap, a deadline, a failed QP or a failed line search, and says which. A solve
//! that stops unconverged plans its last usable iterate: one that keeps the linear bounds with
//! small defects and, with the load-transfer bound, whose LTRs exceed the bound by no more than
//! its start's did (none when no iterate does: the previous plan goes on) (issue #21: an unconverged iterate is not allowed to trade a wheel lift for the
//! tube; the slack's exact penalty decides that only at a converged solution).

use super::condensed::CondensedQp;
use super::globalisation::{Filter, LineSearchPoint, Merit};
use super::hessian::psd_projection;
use super::shooting::{
    LtrLinearisation, ShootControlJacobian, ShootState, ShootStateJacobian, ShootingMap,
    StageHessian, NZU_PLANAR, NZ_PLANAR,
};
use super::subproblem::{Layout, ShootingQp};
use crate::config::{Globalisation, HessianKind, MpcConfig, QpBackend, SqpConfig};
use crate::qp::{QpData, QpOutcome, LTR_OUTPUTS};
use clarabel::solver::SolverStatus;
use kmpc_vehicle::vehicle::Control;
use nalgebra::SMatrix;
use std::time::Instant;

/// Smallest step length tried before the line search gives up.
const MIN_STEP: f64 = 1e-8;

/// Why an SQP solve stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SqpExit {
    /// The KKT residual reached `sqp.kkt_tol`.
    Converged,
    /// `sqp.max_iterations` QPs were solved without convergence.
    IterationCap,
    /// The deadline passed (between iterations or inside a QP).
    Budget,
    /// A QP subproblem had no usable solution (e.g. `PrimalInfeasible`: the linearised
    /// constraints cannot be met, as from a state below the speed bound that cannot accelerate
    /// back above it in one step).
    QpFailed(SolverStatus),
    /// No step length down to 1e-8 was accepted by the line search.
    LineSearch,
}

/// What one SQP solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpSummary {
    /// Why it stopped.
    pub exit: SqpExit,
    /// SQP iterations (QP subproblems solved).
    pub iterations: u32,
    /// Interior-point iterations over all QPs.
    pub qp_iterations: u32,
    /// KKT residual of the final iterate.
    pub kkt_residual: f64,
    /// Largest shooting defect of the final iterate.
    pub defect: f64,
    /// Largest bound violation of the final iterate.
    pub bound_violation: f64,
    /// Cost (23) of the final iterate.
    pub objective: f64,
    /// Status of the last QP solved (`Unsolved` when none was).
    pub last_qp_status: SolverStatus,
    /// The final iterate can be used as a plan: converged, or keeps every bound with shooting
    /// defects at most `sqp.usable_defect` and, with the load-transfer bound, predicts no larger
    /// LTR excess over it than the solve's start did (within `sqp.usable_defect`).
    pub usable: bool,
}

/// One entry of the iteration history: the KKT residual at an iterate and the step length that
/// led to it (0 for the start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationRecord {
    /// KKT residual at the iterate (the largest of the four parts below).
    pub kkt_residual: f64,
    /// Stationarity residual `||Pw + q + J'y||_inf`.
    pub stationarity: f64,
    /// Largest shooting defect.
    pub defect: f64,
    /// Largest bound violation or negative inequality multiplier.
    pub violation: f64,
    /// Largest complementarity product.
    pub complementarity: f64,
    /// Step length of the line search that produced it.
    pub step: f64,
}

/// The solver of the QP subproblems (`sqp.qp_solver`): Clarabel inside [`ShootingQp`], or the
/// condensed subproblem on the active-set solver (which reads the [`ShootingQp`]'s data).
enum SubproblemSolver<const NZ: usize, const NZU: usize> {
    /// Clarabel on the multiple-shooting QP.
    Clarabel,
    /// The dense dual active-set solver on the condensed QP.
    ActiveSet(Box<CondensedQp<NZ, NZU>>),
}

/// The SQP solver with its iterate and every buffer, sized at construction.
pub struct Sqp<const NZ: usize = NZ_PLANAR, const NZU: usize = NZU_PLANAR> {
    map: ShootingMap<NZ, NZU>,
    qp: ShootingQp<NZ, NZU>,
    solver: SubproblemSolver<NZ, NZU>,
    settings: SqpConfig,
    /// The iterate `w` (layout of [`Layout`]).
    w: Vec<f64>,
    /// Multiplier estimates, one per QP row.
    y: Vec<f64>,
    trial: Vec<f64>,
    direction: Vec<f64>,
    f: Vec<ShootState<NZ>>,
    /// Per step, the LTRs linearised at its start and end (with the bound only).
    ltr: Vec<[LtrLinearisation<NZ>; 2]>,
    /// The load-transfer bound, when the subproblem has it.
    ltr_max: Option<f64>,
    jac_z: Vec<ShootStateJacobian<NZ>>,
    jac_u: Vec<ShootControlJacobian<NZ>>,
    hess: Vec<StageHessian<NZU>>,
    history: Vec<IterationRecord>,
    filter: Filter,
    merit: Merit,
    /// The last iterate of the running solve that keeps the bounds with small defects.
    usable: Vec<f64>,
}

impl<const NZ: usize, const NZU: usize> Sqp<NZ, NZU> {
    /// Builds the solver for `config` on `map`; `z_ref` is a representative state (the
    /// scenario's start), whose zero-control rollout provides the Jacobians Clarabel's
    /// equilibration is computed from and the first iterate.
    pub fn new(config: &MpcConfig, map: ShootingMap<NZ, NZU>, z_ref: &ShootState<NZ>) -> Self {
        let n = config.steps();
        // The LTR rows need a map that predicts them.
        let ltr_max = config.ocp.ltr_bound().filter(|_| map.predicts_ltr());
        let layout = Layout::<NZ> {
            n,
            ltr: ltr_max.is_some(),
        };
        let mut w = vec![0.0; layout.vars()];
        let mut f = vec![ShootState::<NZ>::zeros(); n];
        let mut jac_z = vec![ShootStateJacobian::<NZ>::zeros(); n];
        let mut jac_u = vec![ShootControlJacobian::<NZ>::zeros(); n];
        let mut z = *z_ref;
        for k in 0..n {
            (f[k], jac_z[k], jac_u[k]) = map.step_with_jacobians(&z, &Control::zeros());
            z = f[k];
            for i in 0..NZ {
                w[layout.z(k + 1, i)] = z[i];
            }
        }
        let qp = ShootingQp::<NZ, NZU>::new(config, &jac_z, &jac_u, layout.ltr);
        let solver = match config.sqp.qp_solver {
            QpBackend::Clarabel => SubproblemSolver::Clarabel,
            QpBackend::ActiveSet => SubproblemSolver::ActiveSet(Box::new(
                CondensedQp::<NZ, NZU>::new(config, layout.ltr),
            )),
        };
        Self {
            map,
            qp,
            solver,
            settings: config.sqp,
            trial: vec![0.0; w.len()],
            direction: vec![0.0; w.len()],
            w,
            y: vec![0.0; layout.rows()],
            f,
            ltr: vec![[(Default::default(), SMatrix::zeros(), SMatrix::zeros()); 2]; n],
            ltr_max,
            jac_z,
            jac_u,
            hess: vec![StageHessian::<NZU>::zeros(); n],
            history: Vec::with_capacity(config.sqp.max_iterations as usize + 1),
            filter: Filter::with_capacity(config.sqp.max_iterations as usize + 1),
            merit: Merit::new(),
            usable: vec![0.0; layout.vars()],
        }
    }

    /// The variable layout.
    pub fn layout(&self) -> Layout<NZ> {
        self.qp.layout()
    }

    /// The shooting map.
    pub fn map(&self) -> &ShootingMap<NZ, NZU> {
        &self.map
    }

    /// The current iterate (the solution after a converged [`Self::solve`]).
    pub fn iterate(&self) -> &[f64] {
        &self.w
    }

    /// The iterate, to set a starting point before [`Self::solve`].
    pub fn iterate_mut(&mut self) -> &mut [f64] {
        &mut self.w
    }

    /// Sets the multiplier estimates for the next solve: the previous solve's shooting
    /// multipliers shifted by `shift` stages (the tail repeats the last stage's), or zero when
    /// `shift` is `None` (cold start: the first QP then has the Gauss-Newton Hessian). The
    /// inequality multipliers start at zero. The active-set subproblem's working set is shifted
    /// likewise (cold with `None`).
    pub fn start_multipliers(&mut self, shift: Option<usize>) {
        let n = self.layout().n;
        if let SubproblemSolver::ActiveSet(c) = &mut self.solver {
            c.start(shift.filter(|&s| s < n));
        }
        let n_eq = self.layout().equalities();
        match shift {
            Some(s) if s < n => {
                // Per equality block (the shooting rows, then any LTR definitions): shift by
                // its rows per stage, the tail repeating the last stage's.
                let mut start = 0;
                for per in [NZ, LTR_OUTPUTS] {
                    let end = (start + per * n).min(n_eq);
                    if end > start {
                        self.y.copy_within(start + per * s..end, start);
                        for k in n - s..n {
                            let last = start + per * (n - s - 1);
                            self.y.copy_within(last..last + per, start + per * k);
                        }
                    }
                    start = end;
                }
                self.y[n_eq..].fill(0.0);
            }
            _ => self.y.fill(0.0),
        }
    }

    /// KKT residual and step length of every iterate of the last solve (the start first).
    pub fn history(&self) -> &[IterationRecord] {
        &self.history
    }

    /// The cost (23) of `w`.
    pub fn cost(&self, w: &[f64]) -> f64 {
        self.qp.cost(w)
    }

    /// Shooting defects `z_{k+1} - F(z_k, u_k)` of `w` from state `z0`: returns the largest
    /// absolute value and the l1 norm.
    pub fn defects(&self, z0: &ShootState<NZ>, w: &[f64]) -> (f64, f64) {
        let l = self.layout();
        let (mut worst, mut sum): (f64, f64) = (0.0, 0.0);
        let mut z = *z0;
        for k in 0..l.n {
            let u = Control::new(w[l.u(k, 0)], w[l.u(k, 1)]);
            let next = self.map.step(&z, &u);
            let start = z;
            for i in 0..NZ {
                z[i] = w[l.z(k + 1, i)];
                let c = (z[i] - next[i]).abs();
                worst = worst.max(c);
                sum += c;
            }
            if l.ltr {
                let ltr = |z: &ShootState<NZ>| {
                    let (v, _, _) = self.map.ltr_with_jacobians(z, &u).expect("a roll map");
                    [v[0], v[1]]
                };
                l.add_ltr_defects(w, k + 1, [ltr(&start), ltr(&z)], (&mut worst, &mut sum));
            }
        }
        (worst, sum)
    }

    /// Sets the iterate's LTR outputs to the LTRs of its states and controls, and the LTR slack
    /// to their largest excess over the bound, so that the iterate keeps the (linear) LTR rows.
    /// No effect without the bound.
    pub fn fill_ltr(&mut self, z0: &ShootState<NZ>) {
        let (l, Some(ltr_max)) = (self.layout(), self.ltr_max) else {
            return;
        };
        let mut excess: f64 = 0.0;
        for k in 1..=l.n {
            let u = l.control(&self.w, k - 1);
            for (sample, j) in [k - 1, k].into_iter().enumerate() {
                let z = l.state(&self.w, z0, j);
                let (value, _, _) = self.map.ltr_with_jacobians(&z, &u).expect("a roll map");
                for (axle, &v) in value.iter().enumerate() {
                    self.w[l.l(k, 2 * sample + axle)] = v;
                    excess = excess.max(v.abs() - ltr_max);
                }
            }
        }
        self.w[l.s_ltr()] = excess.max(0.0);
    }

    /// Linearises at the iterate and pushes the QP data; returns the largest defect and the l1
    /// norm of the defects.
    fn linearise(&mut self, z0: &ShootState<NZ>) -> (f64, f64) {
        let l = self.layout();
        let (mut worst, mut sum): (f64, f64) = (0.0, 0.0);
        for k in 0..l.n {
            let z = l.state(&self.w, z0, k);
            let u = l.control(&self.w, k);
            (self.f[k], self.jac_z[k], self.jac_u[k]) = self.map.step_with_jacobians(&z, &u);
            for i in 0..NZ {
                let c = (self.w[l.z(k + 1, i)] - self.f[k][i]).abs();
                worst = worst.max(c);
                sum += c;
            }
            if l.ltr {
                let end = l.state(&self.w, z0, k + 1);
                for (sample, at) in [z, end].iter().enumerate() {
                    self.ltr[k][sample] = self.map.ltr_with_jacobians(at, &u).expect("a roll map");
                }
                let [start, end] = self.ltr[k].map(|(v, _, _)| [v[0], v[1]]);
                l.add_ltr_defects(&self.w, k + 1, [start, end], (&mut worst, &mut sum));
            }
        }
        self.qp.update_ltr(&self.w, &self.ltr);
        self.qp
            .update_dynamics(&self.w, &self.f, &self.jac_z, &self.jac_u);
        (worst, sum)
    }

    /// Writes the QP's Hessian at the iterate and multipliers: per stage, the cost Hessian minus
    /// the Hessian of `y_k' F(z_k, u_k)` (the Lagrangian's, with Clarabel's sign convention),
    /// projected onto the positive semidefinite matrices by clipping negative eigenvalues to zero
    /// (exact when the block is already semidefinite); the cost Hessian alone for Gauss-Newton.
    fn update_hessian(&mut self, z0: &ShootState<NZ>) {
        let l = self.layout();
        let exact = self.settings.hessian == HessianKind::Exact;
        for k in 0..l.n {
            let mut h = StageHessian::<NZU>::from_fn(|a, c| self.qp.cost_hessian(k, a, c));
            if exact {
                let z = l.state(&self.w, z0, k);
                let u = l.control(&self.w, k);
                let lambda = ShootState::<NZ>::from_fn(|i, _| self.y[NZ * k + i]);
                if lambda != ShootState::<NZ>::zeros() {
                    h -= self.map.weighted_hessian(&z, &u, &lambda);
                }
                if k == 0 {
                    // z_0 is the fixed current state, not a variable: only the u_0 block counts.
                    for a in 0..NZ {
                        for c in 0..NZU {
                            h[(a, c)] = 0.0;
                            h[(c, a)] = 0.0;
                        }
                    }
                }
                h = psd_projection(&h);
            }
            self.hess[k] = h;
        }
        self.qp.update_hessian(&self.w, &self.hess);
    }

    /// Solves the NLP from state `z0` with the bounds and tube of `data`, starting from the
    /// current iterate (which should keep the linear bounds, and with the load-transfer bound
    /// hold the model's LTRs in its outputs, as [`Self::fill_ltr`] sets them: see
    /// [`super::NonlinearMpc`]); stops
    /// at `deadline` if given. Ends with the final iterate in [`Self::iterate`], or, when that is
    /// not usable but an earlier one was, with the last usable one. No allocation.
    pub fn solve(
        &mut self,
        z0: &ShootState<NZ>,
        data: &QpData,
        deadline: Option<Instant>,
    ) -> SqpSummary {
        self.qp.set_bounds(data);
        self.qp.set_deadline(deadline);
        if let SubproblemSolver::ActiveSet(c) = &mut self.solver {
            c.set_deadline(deadline);
        }
        self.history.clear();
        let (mut defect, mut theta) = self.linearise(z0);
        let mut run = Run {
            iterations: 0,
            qp_iterations: 0,
            last_qp_status: SolverStatus::Unsolved,
            saved: None,
            ltr_allowance: self.ltr_excess(&self.w) + self.settings.usable_defect,
        };
        self.filter.reset(theta);
        self.merit.reset();
        let mut step = 0.0;
        let exit = loop {
            let kkt = self.record(defect, step, &mut run);
            if let Some(exit) = self.should_stop(kkt, deadline, &run) {
                break exit;
            }
            if let Err(exit) = self.qp_direction(z0, &mut run) {
                break exit;
            }
            let Some((accepted, augment, current)) = self.line_search(z0, theta) else {
                break SqpExit::LineSearch;
            };
            step = accepted;
            if augment {
                self.filter.augment(&current);
            }
            std::mem::swap(&mut self.w, &mut self.trial);
            for (yi, &yq) in self.y.iter_mut().zip(qp_dual(&self.qp, &self.solver)) {
                *yi += step * (yq - *yi);
            }
            (defect, theta) = self.linearise(z0);
        };
        self.summary(exit, defect, &run)
    }

    /// The KKT residual of the iterate (module doc): records it in the history and, when the
    /// iterate keeps the bounds with small defects and its LTRs within the run's allowance,
    /// saves it as the last usable one.
    fn record(&mut self, defect: f64, step: f64, run: &mut Run) -> f64 {
        let (violation, dual_violation, complementarity) =
            self.qp.inequality_residual(&self.w, &self.y);
        let stationarity = self.qp.stationarity(&self.w, &self.y);
        let kkt = stationarity
            .max(defect)
            .max(violation)
            .max(dual_violation)
            .max(complementarity);
        self.history.push(IterationRecord {
            kkt_residual: kkt,
            stationarity,
            defect,
            violation: violation.max(dual_violation),
            complementarity,
            step,
        });
        if violation <= self.settings.kkt_tol
            && defect <= self.settings.usable_defect
            && self.ltr_excess(&self.w) <= run.ltr_allowance
        {
            self.usable.copy_from_slice(&self.w);
            run.saved = Some((kkt, defect, violation));
        }
        kkt
    }

    /// The largest excess of the LTR outputs of `w` over the load-transfer bound, 0 when none
    /// exceeds it or without the bound. With defects at most `sqp.usable_defect` the outputs are
    /// the model's LTRs within that.
    pub fn ltr_excess(&self, w: &[f64]) -> f64 {
        let (l, Some(ltr_max)) = (self.layout(), self.ltr_max) else {
            return 0.0;
        };
        (1..=l.n)
            .flat_map(|k| (0..LTR_OUTPUTS).map(move |c| l.l(k, c)))
            .fold(0.0f64, |m, i| m.max(w[i].abs() - ltr_max))
    }

    /// Why the solve stops before the next QP, if it does: converged (after at least one QP),
    /// the iteration cap, or the deadline.
    fn should_stop(&self, kkt: f64, deadline: Option<Instant>, run: &Run) -> Option<SqpExit> {
        if run.iterations > 0 && kkt <= self.settings.kkt_tol {
            return Some(SqpExit::Converged);
        }
        if run.iterations >= self.settings.max_iterations {
            return Some(SqpExit::IterationCap);
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            return Some(SqpExit::Budget);
        }
        None
    }

    /// Builds the Hessian, solves the QP subproblem and sets the direction `x_qp - w` and the
    /// merit penalty from the QP's equality multipliers; the exit when the QP is not usable.
    fn qp_direction(&mut self, z0: &ShootState<NZ>, run: &mut Run) -> Result<(), SqpExit> {
        self.update_hessian(z0);
        let outcome = self.solve_qp();
        run.qp_iterations += outcome.iterations;
        run.last_qp_status = outcome.status;
        if !outcome.usable() {
            return Err(match outcome.status {
                SolverStatus::CallbackTerminated | SolverStatus::MaxTime => SqpExit::Budget,
                status => SqpExit::QpFailed(status),
            });
        }
        run.iterations += 1;
        for (d, (&xq, &wi)) in self
            .direction
            .iter_mut()
            .zip(qp_primal(&self.qp, &self.solver).iter().zip(&self.w))
        {
            *d = xq - wi;
        }
        let n_eq = self.layout().equalities();
        let y_eq_max = qp_dual(&self.qp, &self.solver)[..n_eq]
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        self.merit.update_penalty(y_eq_max);
        Ok(())
    }

    /// Backtracking from the full step, halving down to [`MIN_STEP`], with the filter or the
    /// merit function; the accepted trial is left in `trial`. Returns the step length, whether
    /// the filter is to be augmented with the current point, and the current point.
    fn line_search(
        &mut self,
        z0: &ShootState<NZ>,
        theta: f64,
    ) -> Option<(f64, bool, LineSearchPoint)> {
        let use_filter = self.settings.globalisation == Globalisation::Filter;
        let current = LineSearchPoint {
            theta,
            f: self.qp.cost(&self.w),
            slope: self.qp.cost_slope(&self.w, &self.direction),
        };
        let mut step = 1.0;
        loop {
            for ((t, &wi), &d) in self.trial.iter_mut().zip(&self.w).zip(&self.direction) {
                *t = wi + step * d;
            }
            let (_, trial_theta) = self.defects(z0, &self.trial);
            let trial_f = self.qp.cost(&self.trial);
            if use_filter {
                if let Some(augment) = self.filter.accept(&current, step, trial_theta, trial_f) {
                    return Some((step, augment, current));
                }
            } else if self.merit.accept(&current, step, trial_theta, trial_f) {
                return Some((step, false, current));
            }
            step *= 0.5;
            if step < MIN_STEP {
                return None;
            }
        }
    }

    /// The summary of a solve that stopped with `exit`; falls back to the last usable iterate
    /// when the final one is not usable.
    fn summary(&mut self, exit: SqpExit, mut defect: f64, run: &Run) -> SqpSummary {
        let (mut bound_violation, _, _) = self.qp.inequality_residual(&self.w, &self.y);
        let mut kkt_residual = self
            .history
            .last()
            .map_or(f64::INFINITY, |r| r.kkt_residual);
        let usable = match run.saved {
            _ if exit == SqpExit::Converged => true,
            Some((kkt, saved_defect, violation)) => {
                if self.usable != self.w {
                    self.w.copy_from_slice(&self.usable);
                    (kkt_residual, defect, bound_violation) = (kkt, saved_defect, violation);
                }
                true
            }
            None => false,
        };
        SqpSummary {
            exit,
            iterations: run.iterations,
            qp_iterations: run.qp_iterations,
            kkt_residual,
            defect,
            bound_violation,
            objective: self.qp.cost(&self.w),
            last_qp_status: run.last_qp_status,
            usable,
        }
    }
}

impl<const NZ: usize, const NZU: usize> Sqp<NZ, NZU> {
    /// Solves the QP subproblem last written with the configured solver.
    fn solve_qp(&mut self) -> QpOutcome {
        match &mut self.solver {
            SubproblemSolver::Clarabel => self.qp.solve(),
            SubproblemSolver::ActiveSet(c) => {
                c.solve(&self.qp, (&self.jac_z, &self.jac_u), &self.hess, &self.ltr)
            }
        }
    }

    /// One QP subproblem at the current iterate and multipliers, for tests and diagnostics:
    /// bounds from `data`, the linearisation from `z0`, the Hessian, one solve with the
    /// configured solver (its solution in [`Self::subproblem_primal`] and
    /// [`Self::subproblem_dual`], the data in [`Self::subproblem`]); the iterate is unchanged.
    pub fn solve_subproblem(&mut self, z0: &ShootState<NZ>, data: &QpData) -> QpOutcome {
        self.qp.set_bounds(data);
        self.linearise(z0);
        self.update_hessian(z0);
        self.solve_qp()
    }

    /// The QP subproblem's data as last written.
    pub fn subproblem(&self) -> &ShootingQp<NZ, NZU> {
        &self.qp
    }

    /// Primal solution `w` of the last QP subproblem (layout [`Layout`]).
    pub fn subproblem_primal(&self) -> &[f64] {
        qp_primal(&self.qp, &self.solver)
    }

    /// Multipliers of the last QP subproblem (Clarabel's convention, [`ShootingQp::dual`]).
    pub fn subproblem_dual(&self) -> &[f64] {
        qp_dual(&self.qp, &self.solver)
    }

    /// The multiplier estimates (one per QP row), as the next solve's first Hessian reads them.
    pub fn multipliers_mut(&mut self) -> &mut [f64] {
        &mut self.y
    }

    /// The multiplier estimates of the current iterate.
    pub fn multipliers(&self) -> &[f64] {
        &self.y
    }
}

/// Primal solution of the last QP subproblem, from whichever solver solved it.
fn qp_primal<'a, const NZ: usize, const NZU: usize>(
    qp: &'a ShootingQp<NZ, NZU>,
    solver: &'a SubproblemSolver<NZ, NZU>,
) -> &'a [f64] {
    match solver {
        SubproblemSolver::Clarabel => qp.primal(),
        SubproblemSolver::ActiveSet(c) => c.primal(),
    }
}

/// Multipliers of the last QP subproblem (Clarabel's convention), from whichever solver.
fn qp_dual<'a, const NZ: usize, const NZU: usize>(
    qp: &'a ShootingQp<NZ, NZU>,
    solver: &'a SubproblemSolver<NZ, NZU>,
) -> &'a [f64] {
    match solver {
        SubproblemSolver::Clarabel => qp.dual(),
        SubproblemSolver::ActiveSet(c) => c.dual(),
    }
}

/// Bookkeeping of one running solve.
struct Run {
    /// SQP iterations (QPs solved and usable).
    iterations: u32,
    /// Interior-point iterations over all QPs.
    qp_iterations: u32,
    /// Status of the last QP solved.
    last_qp_status: SolverStatus,
    /// KKT residual, defect and bound violation of the last usable iterate (kept in `usable`).
    saved: Option<(f64, f64, f64)>,
    /// The largest LTR excess over the bound a usable iterate may have: the start's, plus
    /// `sqp.usable_defect`. A solve that stops unconverged (cap, deadline, failed QP or line
    /// search) thus never plans a larger predicted excess over `ocp.ltr_max` than its start
    /// held (issue #21); a converged one plans whatever the exact penalty makes optimal. One
    /// maximum over the horizon: an excess the start held late may move earlier, and warm
    /// solves that all stop early may each add up to `sqp.usable_defect`.
    ltr_allowance: f64,
}
