//! The QP subproblem of one SQP iteration: the shared OCP (Sec. IV) in multiple-shooting form
//! with the shooting map linearised at the current iterate, solved by a Clarabel solver built
//! once and updated in place.
//!
//! Variables (absolute, not steps) `w = [u_0, .., u_{N-1}, z_1, .., z_N, s, s_psi]` with controls
//! `u_k = [a_x, delta_f]`, shooting states `z_k = [y, r, V, psi, U]` (with `[phi, p]` appended on
//! the dynamic roll model, `NZ` entries in all) and the tube and heading slacks; with the
//! load-transfer bound (issue #21, [`Layout`]) also the LTR outputs `l_k` after the states and
//! the LTR slack `s_L` after `s_psi`. The cost (23) and every inequality are the same as in the
//! linear MPCs' QP
//! ([`crate::qp`]): `1/2 w'Dw + q'w` with `D` diagonal (`2 dt w` on a_x, delta_f, y, psi;
//! `2 T_p w_sy` and `2 T_p w_spsi` on the slacks; zero on r, V, U) and `q` the linear
//! exact-penalty weights of the slacks. The QP's `P` is the Hessian model of the SQP
//! ([`super::sqp`]): block diagonal over the stages' inputs `(z_k, u_k)` (fixed sparsity, values
//! updated each iteration); with Gauss-Newton it is `D`. Its linear term `q + (D - P) wb` centres
//! the model at the iterate `wb`, so the QP's objective has the cost's gradient there.
//!
//! Rows (`A w + s = b`, `s` in the cones), in order (the row description [`crate::qp::rows`],
//! form [`Form::Shooting`]):
//! - `NZ N` equalities (zero cone), the linearised shooting constraints
//!   `z_{k+1} - A_k z_k - B_k u_k = F(zb_k, ub_k) - A_k zb_k - B_k ub_k` (with `z_0` the current
//!   state, fixed), `(zb, ub)` the current iterate and `A_k, B_k` the exact Jacobians there;
//! - with the bound, `4N` linearised LTR definitions `l - C z - D u = L - C zb - D ub`;
//! - `2N` upper and `2N` lower control bounds (24)-(25);
//! - `2N` heading bounds (26): `+-psi_k - s_psi <= psi_max`;
//! - with the bound, `8N` rows `+-l_k,c - s_L <= ltr_max`;
//! - `2N` tube rows (27): `y_k - s <= y_hi,k` and `-y_k - s <= -y_lo,k`;
//! - `2` rows `s >= 0`, `s_psi >= 0` (and `s_L >= 0`);
//! - `N` speed bounds `U_k >= u_min`.
//!
//! These rows are also the Jacobian of the NLP's constraints at the iterate, so the same matrix
//! gives the NLP's KKT residual ([`ShootingQp::stationarity`], [`ShootingQp::inequality_residual`]).

use super::shooting::{
    LtrLinearisation, ShootControlJacobian, ShootState, ShootStateJacobian, StageHessian,
    NZU_PLANAR, NZ_PLANAR, Z_PSI, Z_U, Z_Y,
};
pub(super) use super::subproblem_matrices::ltr_state;
use super::subproblem_matrices::{
    a_key, b_key, constraint_matrix, cost_terms, hessian_matrix, ltr_key, p_key,
};
use crate::config::{MpcConfig, QpBackend};
use crate::qp::cost::CostDiagonal;
use crate::qp::csc::Slots;
use crate::qp::rows::{Block, Form, OcpRows, Var, VarIndex};
use crate::qp::{QpData, QpOutcome, SemiCondensedQp, LTR_OUTPUTS, OUT_Y};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SupportedConeT};
use kmpc_vehicle::vehicle::NU;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Positions of the variables in `w` for `n` prediction steps: `[u, z, (l,) s, s_psi, (s_L)]`,
/// the LTR outputs `l_k` and their slack with the load-transfer bound only (`ltr`); `z_k` has
/// `NZ` entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout<const NZ: usize = NZ_PLANAR> {
    /// Number of prediction steps N.
    pub n: usize,
    /// True with the load-transfer bound (NL-MPC on a roll model).
    pub ltr: bool,
}

impl<const NZ: usize> Layout<NZ> {
    /// Control component `c` of `u_k`, `k = 0..N-1`.
    pub fn u(&self, k: usize, c: usize) -> usize {
        NU * k + c
    }

    /// Input `a` of stage `k` in the order of [`StageHessian`]: `a < NZ` is `z_k[a]`, the rest
    /// `u_k[a - NZ]`.
    pub fn stage_var(&self, k: usize, a: usize) -> usize {
        if a < NZ {
            self.z(k, a)
        } else {
            self.u(k, a - NZ)
        }
    }

    /// Component `i` of the shooting state `z_k`, `k = 1..N`.
    pub fn z(&self, k: usize, i: usize) -> usize {
        NU * self.n + NZ * (k - 1) + i
    }

    /// The shooting state `z_k` of the iterate `w` (`k = 0..N`): `z0`, the fixed current state,
    /// for `k = 0`.
    pub fn state(&self, w: &[f64], z0: &ShootState<NZ>, k: usize) -> ShootState<NZ> {
        if k == 0 {
            *z0
        } else {
            ShootState::<NZ>::from_fn(|i, _| w[self.z(k, i)])
        }
    }

    /// The control `u_k` of the iterate `w`, `k = 0..N-1`.
    pub fn control(&self, w: &[f64], k: usize) -> kmpc_vehicle::vehicle::Control {
        kmpc_vehicle::vehicle::Control::new(w[self.u(k, 0)], w[self.u(k, 1)])
    }

    /// Adds the LTR definition defects `|l - L|` of step `k = 1..N` to `(worst, sum)`, with
    /// `values` the model's LTRs at the step's start and end.
    pub fn add_ltr_defects(
        &self,
        w: &[f64],
        k: usize,
        values: [[f64; 2]; 2],
        (worst, sum): (&mut f64, &mut f64),
    ) {
        for (sample, value) in values.iter().enumerate() {
            for (axle, &v) in value.iter().enumerate() {
                let c = (w[self.l(k, 2 * sample + axle)] - v).abs();
                *worst = worst.max(c);
                *sum += c;
            }
        }
    }

    /// LTR output `c` of step `k = 1..N` (with the bound only; `c` as in [`Var::Ltr`]).
    pub fn l(&self, k: usize, c: usize) -> usize {
        (NU + NZ) * self.n + LTR_OUTPUTS * (k - 1) + c
    }

    /// The tube slack `s`.
    pub fn s(&self) -> usize {
        (NU + NZ) * self.n + if self.ltr { LTR_OUTPUTS * self.n } else { 0 }
    }

    /// The LTR slack `s_L` (with the bound only).
    pub fn s_ltr(&self) -> usize {
        self.s() + 2
    }

    /// The heading slack `s_psi`.
    pub fn s_psi(&self) -> usize {
        self.s() + 1
    }

    /// The slacks in their order ([`crate::qp::rows::SLACKS`]): `s`, `s_psi` (and `s_L`).
    pub fn slacks(&self) -> std::ops::Range<usize> {
        self.s()..self.s() + 2 + usize::from(self.ltr)
    }

    /// Number of variables.
    pub fn vars(&self) -> usize {
        self.s() + 2 + usize::from(self.ltr)
    }

    /// Number of equality rows (the shooting constraints and, with the bound, the LTR
    /// definitions).
    pub fn equalities(&self) -> usize {
        [Block::Dynamics, Block::LtrDefinition]
            .iter()
            .map(|b| b.count(Self::FORM, self.n, self.n, self.ltr))
            .sum()
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        Self::FORM
            .blocks()
            .iter()
            .map(|b| b.count(Self::FORM, self.n, self.n, self.ltr))
            .sum()
    }

    /// The row form of the subproblem: [`Form::Shooting`] on `NZ` states.
    pub const FORM: Form = Form::Shooting { states: NZ };
}

impl<const NZ: usize> VarIndex for Layout<NZ> {
    fn index(&self, var: Var) -> usize {
        match var {
            Var::Control(k, c) => self.u(k, c),
            Var::Output(k, OUT_Y) => self.z(k, Z_Y),
            Var::Output(k, _) => self.z(k, Z_PSI),
            Var::Speed(k) => self.z(k, Z_U),
            Var::Slack => self.s(),
            Var::HeadingSlack => self.s_psi(),
            Var::Ltr(k, c) => self.l(k, c),
            Var::LtrSlack => self.s_ltr(),
        }
    }
}

/// KKT residuals of a primal-dual pair for the QP subproblem ([`ShootingQp::qp_kkt`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpKkt {
    /// `||P w + q + A'y||_inf`.
    pub stationarity: f64,
    /// Largest shooting-row residual `|Aw - b|`.
    pub equality: f64,
    /// Largest inequality violation `max(Aw - b, 0)`.
    pub inequality: f64,
    /// Largest negative part of an inequality multiplier.
    pub dual: f64,
    /// Largest complementarity product `|y_i (b - Aw)_i|`.
    pub complementarity: f64,
}

/// The multiple-shooting QP and its solver; all buffers are sized in [`ShootingQp::new`].
pub struct ShootingQp<const NZ: usize = NZ_PLANAR, const NZU: usize = NZU_PLANAR> {
    layout: Layout<NZ>,
    rows: OcpRows,
    /// Diagonal of the cost Hessian, dense over the variables (the cost is `1/2 w' diag w + q'w`).
    p_diag: Vec<f64>,
    /// Linear cost term.
    q: Vec<f64>,
    /// Non-zero values of the QP's P (the Lagrangian Hessian, upper triangle) in CSC order.
    p_values: Vec<f64>,
    /// Column pointers and row indices of P.
    p_colptr: Vec<usize>,
    p_rowval: Vec<usize>,
    /// Slot of stage `k`'s block entry `(a, c)`, `a <= c`, at key `NZU * NZU * k + NZU * a + c`.
    p_slots: Slots,
    /// The QP's linear term `q + (diag - H) wb` (the Hessian model is centred at the iterate).
    q_qp: Vec<f64>,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    /// Non-zero values of A in CSC order (updated in place).
    a_values: Vec<f64>,
    /// Slots of A: `-A_k[i, j]` at key `NZ * NZ * k + NZ * i + j` (k >= 1), `-B_k[i, c]` at
    /// `b_key(k, i, c)`.
    a_slots: Slots,
    b: Vec<f64>,
    /// Clarabel, built only when it solves the subproblems (`sqp.qp_solver = "clarabel"`);
    /// otherwise this struct only holds the full-space data (for the residuals and the
    /// condensed subproblem, [`super::condensed`]).
    solver: Option<DefaultSolver<f64>>,
    /// Deadline of the running solve in nanoseconds after `clock`, read by Clarabel's termination
    /// callback at every interior-point iteration (`u64::MAX`: none).
    deadline: Arc<AtomicU64>,
    clock: Instant,
}

/// Message of the Clarabel-only methods called on a subproblem built without it.
const CLARABEL: &str = "the subproblem was built with Clarabel (sqp.qp_solver = \"clarabel\")";

impl<const NZ: usize, const NZU: usize> ShootingQp<NZ, NZU> {
    /// Builds P, q, A, b and the cones and, with `sqp.qp_solver = "clarabel"`, creates the solver
    /// (presolve off, so that data updates are accepted). `a0`, `b0` are stage Jacobians the solver's equilibration is computed from
    /// (a representative linearisation, e.g. of a rollout from the scenario's initial state).
    pub fn new(
        config: &MpcConfig,
        a0: &[ShootStateJacobian<NZ>],
        b0: &[ShootControlJacobian<NZ>],
        ltr: bool,
    ) -> Self {
        const { assert!(NZU == NZ + NU, "NZU is the stage's inputs, NZ + NU") };
        let n = config.steps();
        let layout = Layout::<NZ> { n, ltr };
        let ocp = if ltr {
            config.ocp
        } else {
            config.ocp.without_ltr()
        };
        let rows = OcpRows::new(Layout::<NZ>::FORM, n, n, &ocp);
        debug_assert_eq!(rows.len(), layout.rows());
        let (p_diag, q) = cost_terms(&layout, &CostDiagonal::new(&config.ocp));
        let (p, p_slots) = hessian_matrix::<NZ, NZU>(&layout, &p_diag);
        let (a, a_slots) = constraint_matrix::<NZ, NZU>(&rows, &layout, a0, b0);
        let b = vec![0.0; rows.len()];
        let solver = (config.sqp.qp_solver == QpBackend::Clarabel)
            .then(|| Self::solver(config, &rows, (&p, &q), (&a, &b)));
        let deadline = Arc::new(AtomicU64::new(u64::MAX));
        let clock = Instant::now();
        let mut qp = Self {
            layout,
            rows,
            p_diag,
            q_qp: q.clone(),
            q,
            p_values: p.nzval.clone(),
            p_colptr: p.colptr.clone(),
            p_rowval: p.rowval.clone(),
            p_slots,
            colptr: a.colptr.clone(),
            rowval: a.rowval.clone(),
            a_values: a.nzval.clone(),
            a_slots,
            b,
            solver,
            deadline,
            clock,
        };
        qp.install_deadline();
        qp
    }

    /// The Clarabel solver with the linear MPCs' settings at the tolerance `sqp.qp_tol`.
    fn solver(
        config: &MpcConfig,
        rows: &OcpRows,
        (p, q): (&CscMatrix<f64>, &[f64]),
        (a, b): (&CscMatrix<f64>, &[f64]),
    ) -> DefaultSolver<f64> {
        let n_eq = rows.equalities();
        let cones = [
            SupportedConeT::ZeroConeT(n_eq),
            SupportedConeT::NonnegativeConeT(rows.len() - n_eq),
        ];
        let mut settings = SemiCondensedQp::settings(config);
        let qp_tol = config.sqp.qp_tol;
        settings.tol_gap_abs = qp_tol;
        settings.tol_gap_rel = qp_tol;
        settings.tol_feas = qp_tol;
        DefaultSolver::new(p, q, a, b, &cones, settings).expect("the QP structure is valid")
    }

    /// Installs the termination callback that reads [`Self::set_deadline`]'s deadline.
    fn install_deadline(&mut self) {
        let clock = self.clock;
        let shared = Arc::clone(&self.deadline);
        let Some(solver) = self.solver.as_mut() else {
            return;
        };
        solver.set_termination_callback(move |_info| {
            clock.elapsed().as_nanos() as u64 >= shared.load(Ordering::Relaxed)
        });
    }

    /// The variable layout.
    pub fn layout(&self) -> Layout<NZ> {
        self.layout
    }

    /// Every following QP solve stops (status `CallbackTerminated`) once `deadline` has passed
    /// (`None`: never). One atomic store; no allocation.
    pub fn set_deadline(&self, deadline: Option<Instant>) {
        let nanos = deadline.map_or(u64::MAX, |d| {
            d.saturating_duration_since(self.clock).as_nanos() as u64
        });
        self.deadline.store(nanos, Ordering::Relaxed);
    }

    /// The cost (23) `1/2 w'Pw + q'w` of `w`.
    pub fn cost(&self, w: &[f64]) -> f64 {
        w.iter()
            .zip(&self.p_diag)
            .zip(&self.q)
            .map(|((&wi, &p), &q)| 0.5 * p * wi * wi + q * wi)
            .sum()
    }

    /// The cost gradient `Pw + q` applied to a direction: `(Pw + q)'d`.
    pub fn cost_slope(&self, w: &[f64], d: &[f64]) -> f64 {
        (0..w.len())
            .map(|i| (self.p_diag[i] * w[i] + self.q[i]) * d[i])
            .sum()
    }

    /// Writes the per-solve data (control bounds (24)-(25) and tube (27) from `data`, filled by
    /// [`crate::ocp::OcpBounds::fill`]) into b. Call before the first [`Self::update_dynamics`].
    pub fn set_bounds(&mut self, data: &QpData) {
        self.rows.write_bounds_kept(data, &mut self.b);
    }

    /// Writes the shooting constraints linearised at the iterate `w` into A and b:
    /// `f[k] = F(zb_k, ub_k)` (with `zb_0` the fixed current state), `a[k]`, `b[k]` its
    /// Jacobians (`a[0]` unused: `z_0` is not a variable). Pushes A and b to Clarabel.
    pub fn update_dynamics(
        &mut self,
        w: &[f64],
        f: &[ShootState<NZ>],
        a: &[ShootStateJacobian<NZ>],
        b: &[ShootControlJacobian<NZ>],
    ) {
        let l = self.layout;
        for k in 0..l.n {
            let u = [w[l.u(k, 0)], w[l.u(k, 1)]];
            for i in 0..NZ {
                let mut rhs = f[k][i];
                for (c, &uc) in u.iter().enumerate() {
                    self.a_slots
                        .set(&mut self.a_values, b_key::<NZ>(l.n, k, i, c), -b[k][(i, c)]);
                    rhs -= b[k][(i, c)] * uc;
                }
                if k > 0 {
                    for j in 0..NZ {
                        self.a_slots
                            .set(&mut self.a_values, a_key::<NZ>(k, i, j), -a[k][(i, j)]);
                        rhs -= a[k][(i, j)] * w[l.z(k, j)];
                    }
                }
                self.b[NZ * k + i] = rhs;
            }
        }
        if let Some(solver) = self.solver.as_mut() {
            solver
                .update_A(&self.a_values)
                .expect("A keeps its sparsity");
            solver.update_b(&self.b).expect("b keeps its length");
        }
    }

    /// Writes the LTR definitions linearised at the iterate `w` into A's slots and b, before
    /// [`Self::update_dynamics`] pushes them: `ltr[k - 1]` holds step `k`'s `[start, end]`
    /// linearisations. No effect without the bound.
    pub fn update_ltr(&mut self, w: &[f64], ltr: &[[LtrLinearisation<NZ>; 2]]) {
        let l = self.layout;
        if !l.ltr {
            return;
        }
        let first = self.rows.rows(Block::LtrDefinition).start;
        for k in 1..=l.n {
            for c in 0..LTR_OUTPUTS {
                let (value, jz, ju) = &ltr[k - 1][c / 2];
                let axle = c % 2;
                let mut rhs = value[axle];
                if let Some(j) = ltr_state(k, c) {
                    for i in 0..NZ {
                        let key = ltr_key::<NZ, NZU>(l.n, k, c, i);
                        self.a_slots.set(&mut self.a_values, key, -jz[(axle, i)]);
                        rhs -= jz[(axle, i)] * w[l.z(j, i)];
                    }
                }
                for i in 0..NU {
                    let key = ltr_key::<NZ, NZU>(l.n, k, c, NZ + i);
                    self.a_slots.set(&mut self.a_values, key, -ju[(axle, i)]);
                    rhs -= ju[(axle, i)] * w[l.u(k - 1, i)];
                }
                self.b[first + LTR_OUTPUTS * (k - 1) + c] = rhs;
            }
        }
    }

    /// Writes the stage blocks `h[k]` of the QP's Hessian (over `(z_k, u_k)`, including the cost
    /// Hessian; only the `u` block is read for `k = 0`) into P, and the linear term that centres
    /// the model at the iterate `w`: `q + (diag - H) w`, so that the QP's objective is the cost's
    /// value and gradient at `w` plus the curvature `H`. Pushes P and q to Clarabel.
    pub fn update_hessian(&mut self, w: &[f64], h: &[StageHessian<NZU>]) {
        let l = self.layout;
        for (i, (qq, &q)) in self.q_qp.iter_mut().zip(&self.q).enumerate() {
            *qq = q + self.p_diag[i] * w[i];
        }
        for (k, block) in h.iter().enumerate() {
            let first = if k == 0 { NZ } else { 0 };
            for a in first..NZU {
                let mut hw = 0.0;
                for c in first..NZU {
                    hw += block[(a, c)] * w[l.stage_var(k, c)];
                    if c >= a {
                        self.p_slots
                            .set(&mut self.p_values, p_key::<NZU>(k, a, c), block[(a, c)]);
                    }
                }
                self.q_qp[l.stage_var(k, a)] -= hw;
            }
        }
        // z_N and the slacks keep the cost Hessian: (diag - H) w vanishes there.
        for i in 0..NZ {
            let v = l.z(l.n, i);
            self.q_qp[v] -= self.p_diag[v] * w[v];
        }
        for v in l.slacks() {
            self.q_qp[v] -= self.p_diag[v] * w[v];
        }
        if let Some(solver) = self.solver.as_mut() {
            solver
                .update_P(&self.p_values)
                .expect("P keeps its sparsity");
            solver.update_q(&self.q_qp).expect("q keeps its length");
        }
    }

    /// The cost Hessian's entry for stage `k`'s inputs `a`, `c` (diagonal).
    pub fn cost_hessian(&self, k: usize, a: usize, c: usize) -> f64 {
        // z_0 is the fixed current state, not a variable: no cost curvature on it.
        if a == c && (k > 0 || a >= NZ) {
            self.p_diag[self.layout.stage_var(k, a)]
        } else {
            0.0
        }
    }

    /// Solves the QP last written with Clarabel.
    ///
    /// # Panics
    /// If built without Clarabel (`sqp.qp_solver = "active-set"`).
    pub fn solve(&mut self) -> QpOutcome {
        let solver = self.solver.as_mut().expect(CLARABEL);
        solver.solve();
        QpOutcome::of(solver)
    }

    /// Primal solution of Clarabel's last solve (panics without Clarabel).
    pub fn primal(&self) -> &[f64] {
        &self.solver.as_ref().expect(CLARABEL).solution.x
    }

    /// Dual solution of Clarabel's last solve (its sign convention: `Pw + q + A'y = 0`; panics
    /// without Clarabel).
    pub fn dual(&self) -> &[f64] {
        &self.solver.as_ref().expect(CLARABEL).solution.z
    }

    /// The right-hand side b as last written: `c_k` of the shooting rows (row `NZ k + i`),
    /// then the inequality bounds.
    pub fn rhs(&self) -> &[f64] {
        &self.b
    }

    /// The QP's linear term `q + (diag - H) wb` as last written by [`Self::update_hessian`].
    pub fn linear(&self) -> &[f64] {
        &self.q_qp
    }

    /// The cost diagonal (23) over `w` (the QP's Hessian on `z_N` and the slacks).
    pub fn cost_diagonal(&self) -> &[f64] {
        &self.p_diag
    }

    /// The row description (form [`Form::Shooting`]).
    pub fn rows(&self) -> &OcpRows {
        &self.rows
    }

    /// Stationarity residual `||Pw + q + A'y||_inf` with A as last written (the NLP constraint
    /// Jacobian at the iterate it was linearised at).
    pub fn stationarity(&self, w: &[f64], y: &[f64]) -> f64 {
        let mut worst: f64 = 0.0;
        for (col, &wc) in w.iter().enumerate() {
            let mut g = self.p_diag[col] * wc + self.q[col];
            for nz in self.colptr[col]..self.colptr[col + 1] {
                g += self.a_values[nz] * y[self.rowval[nz]];
            }
            worst = worst.max(g.abs());
        }
        worst
    }

    /// The KKT residuals of the QP subproblem as last written (not the NLP's) at a primal-dual
    /// pair `(w, y)` in Clarabel's convention, from the sparse P, A and b themselves: P
    /// symmetric from its upper triangle, `r = P w + q_qp + A'y` (stationarity), `Aw - b` on
    /// the shooting rows, `max(Aw - b, 0)`, `max(-y, 0)` and `|y (b - Aw)|` on the inequality
    /// rows (infinity norms). Independent of how the QP was solved: a check for the solvers
    /// (it allocates; not for the real-time loop).
    pub fn qp_kkt(&self, w: &[f64], y: &[f64]) -> QpKkt {
        let mut r = self.q_qp.clone();
        let mut aw = vec![0.0; self.b.len()];
        for col in 0..w.len() {
            for nz in self.p_colptr[col]..self.p_colptr[col + 1] {
                let (row, v) = (self.p_rowval[nz], self.p_values[nz]);
                r[row] += v * w[col];
                if row != col {
                    r[col] += v * w[row];
                }
            }
            for nz in self.colptr[col]..self.colptr[col + 1] {
                let (row, v) = (self.rowval[nz], self.a_values[nz]);
                r[col] += v * y[row];
                aw[row] += v * w[col];
            }
        }
        let n_eq = self.rows.equalities();
        let norm = |it: &mut dyn Iterator<Item = f64>| it.fold(0.0f64, |m, v| m.max(v.abs()));
        let slack = |i: usize| self.b[i] - aw[i];
        QpKkt {
            stationarity: norm(&mut r.iter().copied()),
            equality: norm(&mut (0..n_eq).map(slack)),
            inequality: norm(&mut (n_eq..aw.len()).map(|i| (-slack(i)).max(0.0))),
            dual: norm(&mut y[n_eq..].iter().map(|&v| (-v).max(0.0))),
            complementarity: norm(&mut (n_eq..aw.len()).map(|i| y[i] * slack(i))),
        }
    }

    /// Over the inequality rows (which do not depend on the linearisation): the largest bound
    /// violation, the largest negative part of a multiplier and the largest complementarity
    /// product `|y_i (b - Aw)_i|`.
    pub fn inequality_residual(&self, w: &[f64], y: &[f64]) -> (f64, f64, f64) {
        // The inequality rows have fixed +-1 entries (module doc), evaluated row by row.
        let (mut violation, mut dual, mut complementarity): (f64, f64, f64) = (0.0, 0.0, 0.0);
        let l = self.layout;
        for (block, range) in self.rows.inequality_blocks() {
            for (i, row) in range.enumerate() {
                let value = self.rows.row(block, i).value(|v| w[l.index(v)]);
                let slack = self.b[row] - value;
                violation = violation.max(-slack);
                dual = dual.max(-y[row]);
                complementarity = complementarity.max((y[row] * slack).abs());
            }
        }
        (violation, dual, complementarity)
    }
}
