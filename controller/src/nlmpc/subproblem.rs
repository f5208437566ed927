//! The QP subproblem of one SQP iteration: the shared OCP (Sec. IV) in multiple-shooting form
//! with the shooting map linearised at the current iterate, solved by a Clarabel solver built
//! once and updated in place.
//!
//! Variables (absolute, not steps) `w = [u_0, .., u_{N-1}, z_1, .., z_N, s, s_psi]` with controls
//! `u_k = [a_x, delta_f]`, shooting states `z_k = [y, r, V, psi, U]` and the tube and heading
//! slacks. The cost (23) and every inequality are the same as in the linear MPCs' QP
//! ([`crate::qp`]): `1/2 w'Dw + q'w` with `D` diagonal (`2 dt w` on a_x, delta_f, y, psi;
//! `2 T_p w_sy` and `2 T_p w_spsi` on the slacks; zero on r, V, U) and `q` the linear
//! exact-penalty weights of the slacks. The QP's `P` is the Hessian model of the SQP
//! ([`super::sqp`]): block diagonal over the stages' inputs `(z_k, u_k)` (fixed sparsity, values
//! updated each iteration); with Gauss-Newton it is `D`. Its linear term `q + (D - P) wb` centres
//! the model at the iterate `wb`, so the QP's objective has the cost's gradient there.
//!
//! Rows (`A w + s = b`, `s` in the cones), in order:
//! - `5N` equalities (zero cone), the linearised shooting constraints
//!   `z_{k+1} - A_k z_k - B_k u_k = F(zb_k, ub_k) - A_k zb_k - B_k ub_k` (with `z_0` the current
//!   state, fixed), `(zb, ub)` the current iterate and `A_k, B_k` the exact Jacobians there;
//! - `2N` upper and `2N` lower control bounds (24)-(25);
//! - `2N` heading bounds (26): `+-psi_k - s_psi <= psi_max`;
//! - `2N` tube rows (27): `y_k - s <= y_hi,k` and `-y_k - s <= -y_lo,k`;
//! - `2` rows `s >= 0`, `s_psi >= 0`;
//! - `N` speed bounds `U_k >= u_min`.
//!
//! These rows are also the Jacobian of the NLP's constraints at the iterate, so the same matrix
//! gives the NLP's KKT residual ([`ShootingQp::stationarity`], [`ShootingQp::inequality_residual`]).

use super::shooting::{
    ShootControlJacobian, ShootState, ShootStateJacobian, StageHessian, NZ, NZU, Z_PSI, Z_U, Z_Y,
};
use crate::config::MpcConfig;
use crate::qp::{QpData, SemiCondensedQp};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use kmpc_vehicle::vehicle::NU;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Positions of the variables in `w` for `n` prediction steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Number of prediction steps N.
    pub n: usize,
}

impl Layout {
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

    /// The tube slack `s`.
    pub fn s(&self) -> usize {
        (NU + NZ) * self.n
    }

    /// The heading slack `s_psi`.
    pub fn s_psi(&self) -> usize {
        self.s() + 1
    }

    /// Number of variables.
    pub fn vars(&self) -> usize {
        self.s() + 2
    }

    /// Number of equality rows (the shooting constraints).
    pub fn equalities(&self) -> usize {
        NZ * self.n
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.equalities() + 9 * self.n + 2
    }
}

/// Result of one QP subproblem solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubproblemOutcome {
    /// Clarabel's status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

impl SubproblemOutcome {
    /// True when the QP solution can be used as the next SQP direction.
    pub fn usable(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
    }
}

/// The multiple-shooting QP and its solver; all buffers are sized in [`ShootingQp::new`].
pub struct ShootingQp {
    layout: Layout,
    psi_max: f64,
    u_min: f64,
    /// Diagonal of the cost Hessian, dense over the variables (the cost is `1/2 w' diag w + q'w`).
    p_diag: Vec<f64>,
    /// Linear cost term.
    q: Vec<f64>,
    /// Non-zero values of the QP's P (the Lagrangian Hessian) in CSC order.
    p_values: Vec<f64>,
    /// Position in `p_values` of stage `k`'s block entry `(a, c)`, `a <= c`, at
    /// `NZU * NZU * k + NZU * a + c`.
    p_slot: Vec<usize>,
    /// The QP's linear term `q + (diag - H) wb` (the Hessian model is centred at the iterate).
    q_qp: Vec<f64>,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    /// Non-zero values of A in CSC order (updated in place).
    a_values: Vec<f64>,
    /// Position in `a_values` of `-A_k[i, j]` at `NZ * NZ * k + NZ * i + j` (k >= 1).
    a_slot: Vec<usize>,
    /// Position in `a_values` of `-B_k[i, c]` at `NZ * NU * k + NU * i + c`.
    b_slot: Vec<usize>,
    b: Vec<f64>,
    solver: DefaultSolver<f64>,
    /// Deadline of the running solve in nanoseconds after `clock`, read by Clarabel's termination
    /// callback at every interior-point iteration (`u64::MAX`: none).
    deadline: Arc<AtomicU64>,
    clock: Instant,
}

impl ShootingQp {
    /// Builds P, q, A, b and the cones and creates the solver (presolve off, so that data updates
    /// are accepted). `a0`, `b0` are stage Jacobians the solver's equilibration is computed from
    /// (a representative linearisation, e.g. of a rollout from the scenario's initial state).
    pub fn new(config: &MpcConfig, a0: &[ShootStateJacobian], b0: &[ShootControlJacobian]) -> Self {
        let n = config.steps();
        let layout = Layout { n };
        let ocp = &config.ocp;
        let w = &ocp.weights;
        let nvar = layout.vars();
        let mut p_diag = vec![0.0; nvar];
        for k in 0..n {
            p_diag[layout.u(k, 0)] = 2.0 * ocp.dt * w.ax;
            p_diag[layout.u(k, 1)] = 2.0 * ocp.dt * w.delta;
            p_diag[layout.z(k + 1, Z_Y)] = 2.0 * ocp.dt * w.y;
            p_diag[layout.z(k + 1, Z_PSI)] = 2.0 * ocp.dt * w.psi;
        }
        p_diag[layout.s()] = 2.0 * ocp.horizon * w.slack;
        p_diag[layout.s_psi()] = 2.0 * ocp.horizon * w.heading_slack;
        // P: the Lagrangian Hessian, block diagonal over the stages' inputs (z_k, u_k) (7 x 7
        // for k >= 1, the 2 x 2 u_0 block for k = 0), the diagonal of z_N and of the slacks.
        // Upper triangle, as Clarabel takes it; values start at the cost Hessian.
        let mut p_triplets: Vec<(usize, usize, Option<usize>)> = Vec::new();
        for k in 0..n {
            let first = if k == 0 { NZ } else { 0 };
            for a in first..NZU {
                for c in a..NZU {
                    let (va, vc) = (layout.stage_var(k, a), layout.stage_var(k, c));
                    p_triplets.push((va.min(vc), va.max(vc), Some(NZU * NZU * k + NZU * a + c)));
                }
            }
        }
        for i in 0..NZ {
            let v = layout.z(n, i);
            p_triplets.push((v, v, None));
        }
        for v in [layout.s(), layout.s_psi()] {
            p_triplets.push((v, v, None));
        }
        p_triplets.sort_by_key(|t| (t.1, t.0));
        let mut p_colptr = vec![0; nvar + 1];
        let mut p_rowval = Vec::with_capacity(p_triplets.len());
        let mut p_values = Vec::with_capacity(p_triplets.len());
        let mut p_slot = vec![usize::MAX; NZU * NZU * n];
        for (nz, &(r, c, slot)) in p_triplets.iter().enumerate() {
            p_colptr[c + 1] += 1;
            p_rowval.push(r);
            p_values.push(if r == c { p_diag[r] } else { 0.0 });
            if let Some(s) = slot {
                p_slot[s] = nz;
            }
        }
        for c in 0..nvar {
            p_colptr[c + 1] += p_colptr[c];
        }
        let p = CscMatrix::new(nvar, nvar, p_colptr, p_rowval, p_values.clone());
        let mut q = vec![0.0; nvar];
        q[layout.s()] = w.slack_linear;
        q[layout.s_psi()] = w.heading_slack_linear;

        // A as triplets (row, col, value, slot): slot Some((true, i)) is a_slot[i], (false, i)
        // b_slot[i].
        type Triplet = (usize, usize, f64, Option<(bool, usize)>);
        let mut triplets: Vec<Triplet> = Vec::new();
        let mut row = 0;
        for k in 0..n {
            for i in 0..NZ {
                triplets.push((row, layout.z(k + 1, i), 1.0, None));
                if k > 0 {
                    for j in 0..NZ {
                        let slot = NZ * NZ * k + NZ * i + j;
                        triplets.push((row, layout.z(k, j), -a0[k][(i, j)], Some((true, slot))));
                    }
                }
                for c in 0..NU {
                    let slot = NZ * NU * k + NU * i + c;
                    triplets.push((row, layout.u(k, c), -b0[k][(i, c)], Some((false, slot))));
                }
                row += 1;
            }
        }
        let n_eq = row;
        for sign in [1.0, -1.0] {
            for k in 0..n {
                for c in 0..NU {
                    triplets.push((row, layout.u(k, c), sign, None));
                    row += 1;
                }
            }
        }
        for (component, slack) in [(Z_PSI, layout.s_psi()), (Z_Y, layout.s())] {
            for sign in [1.0, -1.0] {
                for k in 1..=n {
                    triplets.push((row, layout.z(k, component), sign, None));
                    triplets.push((row, slack, -1.0, None));
                    row += 1;
                }
            }
        }
        for slack in [layout.s(), layout.s_psi()] {
            triplets.push((row, slack, -1.0, None));
            row += 1;
        }
        for k in 1..=n {
            triplets.push((row, layout.z(k, Z_U), -1.0, None));
            row += 1;
        }
        let m = row;
        debug_assert_eq!(m, layout.rows());
        triplets.sort_by_key(|t| (t.1, t.0));
        let mut colptr = vec![0; nvar + 1];
        let mut rowval = Vec::with_capacity(triplets.len());
        let mut a_values = Vec::with_capacity(triplets.len());
        let mut a_slot = vec![usize::MAX; NZ * NZ * n];
        let mut b_slot = vec![usize::MAX; NZ * NU * n];
        for (nz, &(r, c, v, slot)) in triplets.iter().enumerate() {
            colptr[c + 1] += 1;
            rowval.push(r);
            a_values.push(v);
            match slot {
                Some((true, s)) => a_slot[s] = nz,
                Some((false, s)) => b_slot[s] = nz,
                None => {}
            }
        }
        for c in 0..nvar {
            colptr[c + 1] += colptr[c];
        }
        let a = CscMatrix::new(m, nvar, colptr.clone(), rowval.clone(), a_values.clone());
        let cones = [
            SupportedConeT::ZeroConeT(n_eq),
            SupportedConeT::NonnegativeConeT(m - n_eq),
        ];
        let b = vec![0.0; m];
        let mut settings = SemiCondensedQp::settings(config);
        let qp_tol = config.sqp.qp_tol;
        settings.tol_gap_abs = qp_tol;
        settings.tol_gap_rel = qp_tol;
        settings.tol_feas = qp_tol;
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .expect("the QP structure is valid");
        let deadline = Arc::new(AtomicU64::new(u64::MAX));
        let clock = Instant::now();
        let shared = Arc::clone(&deadline);
        solver.set_termination_callback(move |_info| {
            clock.elapsed().as_nanos() as u64 >= shared.load(Ordering::Relaxed)
        });
        Self {
            layout,
            psi_max: ocp.psi_max,
            u_min: ocp.u_min,
            p_diag,
            q_qp: q.clone(),
            q,
            p_values,
            p_slot,
            colptr,
            rowval,
            a_values,
            a_slot,
            b_slot,
            b,
            solver,
            deadline,
            clock,
        }
    }

    /// The variable layout.
    pub fn layout(&self) -> Layout {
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
        let n = self.layout.n;
        let b = &mut self.b;
        let mut row = self.layout.equalities();
        for bound in [data.u_hi, data.u_lo.map(|v| -v)] {
            for _ in 0..n {
                b[row..row + NU].copy_from_slice(&bound);
                row += NU;
            }
        }
        for _ in 0..2 * n {
            b[row] = self.psi_max;
            row += 1;
        }
        for side in 0..2 {
            for band in &data.tube {
                b[row] = if side == 0 { band[1] } else { -band[0] };
                row += 1;
            }
        }
        b[row] = 0.0;
        b[row + 1] = 0.0;
        row += 2;
        for _ in 0..n {
            b[row] = -self.u_min;
            row += 1;
        }
        debug_assert_eq!(row, b.len());
    }

    /// Writes the shooting constraints linearised at the iterate `w` into A and b:
    /// `f[k] = F(zb_k, ub_k)` (with `zb_0` the fixed current state), `a[k]`, `b[k]` its
    /// Jacobians (`a[0]` unused: `z_0` is not a variable). Pushes A and b to Clarabel.
    pub fn update_dynamics(
        &mut self,
        w: &[f64],
        f: &[ShootState],
        a: &[ShootStateJacobian],
        b: &[ShootControlJacobian],
    ) {
        let l = self.layout;
        for k in 0..l.n {
            let u = [w[l.u(k, 0)], w[l.u(k, 1)]];
            for i in 0..NZ {
                let mut rhs = f[k][i];
                for (c, &uc) in u.iter().enumerate() {
                    self.a_values[self.b_slot[NZ * NU * k + NU * i + c]] = -b[k][(i, c)];
                    rhs -= b[k][(i, c)] * uc;
                }
                if k > 0 {
                    for j in 0..NZ {
                        self.a_values[self.a_slot[NZ * NZ * k + NZ * i + j]] = -a[k][(i, j)];
                        rhs -= a[k][(i, j)] * w[l.z(k, j)];
                    }
                }
                self.b[NZ * k + i] = rhs;
            }
        }
        self.solver
            .update_A(&self.a_values)
            .expect("A keeps its sparsity");
        self.solver.update_b(&self.b).expect("b keeps its length");
    }

    /// Writes the stage blocks `h[k]` of the QP's Hessian (over `(z_k, u_k)`, including the cost
    /// Hessian; only the `u` block is read for `k = 0`) into P, and the linear term that centres
    /// the model at the iterate `w`: `q + (diag - H) w`, so that the QP's objective is the cost's
    /// value and gradient at `w` plus the curvature `H`. Pushes P and q to Clarabel.
    pub fn update_hessian(&mut self, w: &[f64], h: &[StageHessian]) {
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
                        self.p_values[self.p_slot[NZU * NZU * k + NZU * a + c]] = block[(a, c)];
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
        for v in [l.s(), l.s_psi()] {
            self.q_qp[v] -= self.p_diag[v] * w[v];
        }
        self.solver
            .update_P(&self.p_values)
            .expect("P keeps its sparsity");
        self.solver
            .update_q(&self.q_qp)
            .expect("q keeps its length");
    }

    /// The cost Hessian's entry for stage `k`'s inputs `a`, `c` (diagonal).
    pub fn cost_hessian(&self, k: usize, a: usize, c: usize) -> f64 {
        if a == c {
            self.p_diag[self.layout.stage_var(k, a)]
        } else {
            0.0
        }
    }

    /// Solves the QP last written.
    pub fn solve(&mut self) -> SubproblemOutcome {
        self.solver.solve();
        let sol = &self.solver.solution;
        SubproblemOutcome {
            status: sol.status,
            iterations: sol.iterations,
        }
    }

    /// Primal solution of the last solve.
    pub fn primal(&self) -> &[f64] {
        &self.solver.solution.x
    }

    /// Dual solution of the last solve (Clarabel's sign convention: `Pw + q + A'y = 0`).
    pub fn dual(&self) -> &[f64] {
        &self.solver.solution.z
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

    /// Over the inequality rows (which do not depend on the linearisation): the largest bound
    /// violation, the largest negative part of a multiplier and the largest complementarity
    /// product `|y_i (b - Aw)_i|`.
    pub fn inequality_residual(&self, w: &[f64], y: &[f64]) -> (f64, f64, f64) {
        // The inequality rows have fixed +-1 entries (module doc), evaluated row by row.
        let (mut violation, mut dual, mut complementarity): (f64, f64, f64) = (0.0, 0.0, 0.0);
        let l = self.layout;
        let mut row = l.equalities();
        let mut check = |value: f64, row: usize| {
            let slack = self.b[row] - value;
            violation = violation.max(-slack);
            dual = dual.max(-y[row]);
            complementarity = complementarity.max((y[row] * slack).abs());
        };
        for sign in [1.0, -1.0] {
            for k in 0..l.n {
                for c in 0..NU {
                    check(sign * w[l.u(k, c)], row);
                    row += 1;
                }
            }
        }
        for (component, slack) in [(Z_PSI, l.s_psi()), (Z_Y, l.s())] {
            for sign in [1.0, -1.0] {
                for k in 1..=l.n {
                    check(sign * w[l.z(k, component)] - w[slack], row);
                    row += 1;
                }
            }
        }
        for slack in [l.s(), l.s_psi()] {
            check(-w[slack], row);
            row += 1;
        }
        for k in 1..=l.n {
            check(-w[l.z(k, Z_U)], row);
            row += 1;
        }
        debug_assert_eq!(row, l.rows());
        (violation, dual, complementarity)
    }
}
