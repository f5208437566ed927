//! The SQP's QP subproblem condensed: the shooting states eliminated, solved by the dense dual
//! active-set solver (`kmpc-active-set`), with the full-space step and multipliers recovered, so
//! that the SQP ([`super::sqp`]) uses it exactly like the multiple-shooting QP on Clarabel
//! ([`super::subproblem`]).
//!
//! Full QP (the subproblem's data as [`ShootingQp`] holds it, `z_0` fixed): minimise
//! `sum_k [1/2 z_k'Q_k z_k + u_k'S_k z_k + 1/2 u_k'R_k u_k + q_k'z_k + r_k'u_k]
//! + 1/2 z_N'Q_N z_N + q_N'z_N` + slack terms, subject to `z_{k+1} = A_k z_k + B_k u_k + c_k`,
//! with `[[Q_k, S_k'], [S_k, R_k]]` the SQP's stage Hessian block over `(z_k, u_k)` (none on
//! `z_0`: it is not a variable, so `z_0 := 0` here and `c_0` holds `F(z_0, ub_0) - B_0 ub_0`),
//! `Q_N` the cost diagonal and `q, r` the QP's linear term.
//!
//! Condensing (Andersson's O(N^2) algorithm): `z_k = sum_{j<k} G_{k,j} u_j + g_k` with
//! `G_{j+1,j} = B_j`, `G_{k+1,j} = A_k G_{k,j}`, `g_{k+1} = A_k g_k + c_k`. Per column j, a
//! backward recursion `W_{N,j} = Q_N G_{N,j}`, `W_{k,j} = Q_k G_{k,j} + A_k' W_{k+1,j}` gives
//! `H_{k,j} = S_k G_{k,j} + B_k' W_{k+1,j}` (k > j) and `H_{j,j} = R_j + B_j' W_{j+1,j}`; the
//! linear term is `f_i = r_i + S_i g_i + B_i' v_{i+1}` with `v_N = Q_N g_N + q_N`,
//! `v_k = Q_k g_k + q_k + A_k' v_{k+1}`. The state rows (heading on psi, tube on y, speed on U)
//! become dense rows in the controls, `coef G_{k,.}[i] u - s <= b - coef g_k[i]`; the control
//! bounds and the slack signs stay simple bounds. Variables are scaled, `x = D x~` with
//! `D_i = 1/sqrt(H_ii)`, so the scaled Hessian has a unit diagonal.
//!
//! With the load-transfer bound (NL-MPC on a roll model, issue #21) the LTR
//! variables are eliminated too: from their linearised definitions, `l_k,c = d_k,c + C z_j +
//! D u_{k-1}` (`z_j` the step's start or end state, `d` the definition row's right-hand side;
//! no `C` term at `z_0`), so each bound row `+-l - s_L <= ltr_max` becomes a dense row in the
//! controls and the third slack `s_L`.
//!
//! Recovery ([`super::condensed_recover`]): states by forward simulation of the linearised
//! dynamics, the inequality multipliers 1:1 from the condensed rows and bounds, and the
//! shooting multipliers by the backward recursion from stationarity in `z_k`. Everything is
//! sized in [`CondensedQp::new`]; a solve allocates nothing.

use super::shooting::{
    LtrLinearisation, ShootControlJacobian, ShootState, ShootStateJacobian, StageHessian,
    NZU_PLANAR, NZ_PLANAR,
};
use super::subproblem::{ltr_state, Layout, ShootingQp};
use crate::config::MpcConfig;
use crate::qp::active_set::outcome_status;
use crate::qp::rows::{Block, Form, OcpRows, Var};
use crate::qp::{QpOutcome, OUT_Y};
use clarabel::solver::SolverStatus;
use kmpc_active_set::{Active, Settings, Solver, Start, Status};
use kmpc_vehicle::vehicle::NU;
use nalgebra::SMatrix;
use std::time::Instant;

/// Sensitivity block `G_{k,j} = dz_k / du_j` (NZ x 2).
pub(super) type Sensitivity<const NZ: usize> = SMatrix<f64, NZ, NU>;

/// Which working set the next active-set solve starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum NextStart {
    /// Empty.
    Cold,
    /// The previous solve's final working set (the previous SQP iteration).
    Previous,
    /// The previous NL-MPC solve's last working set, shifted (kept in `shifted`).
    Shifted,
}

/// The condensed subproblem and its active-set solver; every buffer sized in [`Self::new`].
pub struct CondensedQp<const NZ: usize = NZ_PLANAR, const NZU: usize = NZU_PLANAR> {
    pub(super) layout: Layout<NZ>,
    /// Rows of the full QP (form [`Form::Shooting`]) and of the condensed one
    /// ([`Form::Condensed`]: heading, LTR with the bound, tube, speed).
    pub(super) full_rows: OcpRows,
    pub(super) rows: OcpRows,
    /// `G_{k,j}` at `N (k - 1) + j`, `k = 1..N`, `j < k`.
    pub(super) sens: Vec<Sensitivity<NZ>>,
    /// `g_k` (states at zero controls), `k = 0..N` (`g_0 = 0`).
    pub(super) free: Vec<ShootState<NZ>>,
    /// Dense Hessian (row-major, `nx * nx`), linear term, rows (`m * nx`) and sides, bounds:
    /// first unscaled, then scaled in place.
    pub(super) h: Vec<f64>,
    pub(super) f: Vec<f64>,
    pub(super) a: Vec<f64>,
    pub(super) bl: Vec<f64>,
    pub(super) bu: Vec<f64>,
    pub(super) lb: Vec<f64>,
    pub(super) ub: Vec<f64>,
    /// The scaling `D` (`x = D x~`).
    pub(super) scale: Vec<f64>,
    pub(super) solver: Solver,
    /// Recovered full-space primal (layout [`Layout`]) and dual (rows of the full QP).
    pub(super) w: Vec<f64>,
    pub(super) y: Vec<f64>,
    /// Gradient of the QP Lagrangian's terms other than the shooting rows in each `z_k`.
    pub(super) grad: Vec<ShootState<NZ>>,
    pub(super) next: NextStart,
    pub(super) shifted: Vec<Active>,
    pub(super) deadline: Option<Instant>,
}

/// The stage Hessian's blocks: `Q` (z z), `S` (u z), `R` (u u).
fn blocks<const NZ: usize, const NZU: usize>(
    h: &StageHessian<NZU>,
) -> (
    SMatrix<f64, NZ, NZ>,
    SMatrix<f64, NU, NZ>,
    SMatrix<f64, NU, NU>,
) {
    (
        h.fixed_view::<NZ, NZ>(0, 0).into_owned(),
        h.fixed_view::<NU, NZ>(NZ, 0).into_owned(),
        h.fixed_view::<NU, NU>(NZ, NZ).into_owned(),
    )
}

/// The linearised LTR definition of output `c` of step `k` (1..N): the state sample `j` it reads
/// (`None` at `z_0`), `C` (the LTR's gradient in that state), `D` (in `u_{k-1}`) and the row's
/// right-hand side `d`, so that `l_k,c = d + C z_j + D u_{k-1}`.
pub(super) fn ltr_definition<const NZ: usize, const NZU: usize>(
    full: &ShootingQp<NZ, NZU>,
    ltr: &[[LtrLinearisation<NZ>; 2]],
    k: usize,
    c: usize,
) -> (Option<usize>, [f64; NZ], [f64; NU], f64) {
    let (_, jz, ju) = &ltr[k - 1][c / 2];
    let axle = c % 2;
    let first = full.rows().rows(Block::LtrDefinition).start;
    let d = full.rhs()[first + crate::qp::LTR_OUTPUTS * (k - 1) + c];
    let cz = std::array::from_fn(|i| jz[(axle, i)]);
    let du = std::array::from_fn(|i| ju[(axle, i)]);
    (ltr_state(k, c), cz, du, d)
}

/// The shooting state `(k, i)` a state row's first term bounds.
pub(super) fn state_of(var: Var) -> (usize, usize) {
    use super::shooting::{Z_PSI, Z_U, Z_Y};
    match var {
        Var::Output(k, OUT_Y) => (k, Z_Y),
        Var::Output(k, _) => (k, Z_PSI),
        Var::Speed(k) => (k, Z_U),
        _ => unreachable!("the condensed rows bound states"),
    }
}

impl<const NZ: usize, const NZU: usize> CondensedQp<NZ, NZU> {
    /// Sizes everything for the OCP of `config` (N steps: `2N + 2` variables, `5N` rows; with
    /// the load-transfer bound, `ltr`, `2N + 3` and `13N`). The active-set solver has its
    /// default settings (`max_iter` 1000, primal tolerance 1e-9 in the scaled variables).
    pub fn new(config: &MpcConfig, ltr: bool) -> Self {
        const { assert!(NZU == NZ + NU, "NZU is the stage's inputs, NZ + NU") };
        let n = config.steps();
        let layout = Layout::<NZ> { n, ltr };
        let ocp = if ltr {
            config.ocp
        } else {
            config.ocp.without_ltr()
        };
        let full_rows = OcpRows::new(Layout::<NZ>::FORM, n, n, &ocp);
        let rows = OcpRows::new(Form::Condensed, n, n, &ocp);
        let (nx, m) = (NU * n + layout.slacks().len(), rows.len());
        let settings = Settings {
            max_iter: 1000,
            ..Settings::default()
        };
        Self {
            layout,
            sens: vec![Sensitivity::<NZ>::zeros(); n * n],
            free: vec![ShootState::<NZ>::zeros(); n + 1],
            h: vec![0.0; nx * nx],
            f: vec![0.0; nx],
            a: vec![0.0; m * nx],
            bl: vec![f64::NEG_INFINITY; m],
            bu: vec![0.0; m],
            lb: vec![0.0; nx],
            ub: vec![0.0; nx],
            scale: vec![1.0; nx],
            solver: Solver::new(nx, m, settings).expect("the default settings are valid"),
            w: vec![0.0; layout.vars()],
            y: vec![0.0; full_rows.len()],
            grad: vec![ShootState::<NZ>::zeros(); n + 1],
            next: NextStart::Cold,
            shifted: Vec::with_capacity(nx),
            deadline: None,
            full_rows,
            rows,
        }
    }

    /// Number of condensed variables: `2N + 2` (controls, then `s`, `s_psi`), `2N + 3` with the
    /// load-transfer bound (and `s_L`).
    pub fn variables(&self) -> usize {
        self.f.len()
    }

    /// Every following solve stops (status `MaxTime`) once `deadline` has passed.
    pub fn set_deadline(&mut self, deadline: Option<Instant>) {
        self.deadline = deadline;
    }

    /// Index of `G_{k,j}`.
    fn at(&self, k: usize, j: usize) -> usize {
        self.layout.n * (k - 1) + j
    }

    /// Condenses the subproblem last written into `full` (its b and linear term) with the
    /// Jacobians `a_k`, `b_k` and stage Hessians `h_k` it was built from, solves it from the
    /// planned working set and recovers the full-space step and multipliers ([`Self::primal`],
    /// [`Self::dual`]); `ltr` holds the LTR linearisations the subproblem's definitions were
    /// written from (read with the load-transfer bound only). No allocation.
    pub fn solve(
        &mut self,
        full: &ShootingQp<NZ, NZU>,
        (a, b): (&[ShootStateJacobian<NZ>], &[ShootControlJacobian<NZ>]),
        h: &[StageHessian<NZU>],
        ltr: &[[LtrLinearisation<NZ>; 2]],
    ) -> QpOutcome {
        self.sensitivities(full.rhs(), a, b);
        self.hessian(full.cost_diagonal(), a, b, h);
        self.linear_term(full, a, b, h);
        self.constraints(full);
        if self.layout.ltr {
            self.ltr_constraints(full, ltr);
        }
        self.scale();
        let status = self.run();
        let outcome = QpOutcome {
            status,
            iterations: self.solver.iterations(),
            objective: f64::NAN,
            residual: 0.0,
        };
        if !outcome.usable() {
            self.next = NextStart::Cold;
            return outcome;
        }
        self.next = NextStart::Previous;
        self.recover(full, (a, b), h, ltr);
        QpOutcome {
            objective: self.objective(full, h),
            ..outcome
        }
    }

    /// Sets the data into the solver and solves; Clarabel's status for the outcome.
    fn run(&mut self) -> SolverStatus {
        let data = self
            .solver
            .set_hessian(&self.h)
            .and_then(|()| self.solver.set_linear(&self.f))
            .and_then(|()| self.solver.set_bounds(&self.lb, &self.ub))
            .and_then(|()| self.solver.set_rows(&self.a, &self.bl, &self.bu));
        if data.is_err() {
            return SolverStatus::NumericalError;
        }
        let start = match self.next {
            NextStart::Cold => Start::Cold,
            NextStart::Previous => Start::Previous,
            NextStart::Shifted => Start::Given(&self.shifted),
        };
        let status = self
            .solver
            .solve_with_deadline(start, self.deadline)
            .unwrap_or(Status::NumericalError);
        outcome_status(status)
    }

    /// `G_{k,j}` forward: `G_{j+1,j} = B_j`, `G_{k+1,j} = A_k G_{k,j}`; `g_{k+1} = A_k g_k + c_k`
    /// (`g_0 = 0`, `c_k` the shooting rows' right-hand side).
    fn sensitivities(
        &mut self,
        rhs: &[f64],
        a: &[ShootStateJacobian<NZ>],
        b: &[ShootControlJacobian<NZ>],
    ) {
        let n = self.layout.n;
        for k in 0..n {
            let c = ShootState::<NZ>::from_fn(|i, _| rhs[NZ * k + i]);
            self.free[k + 1] = if k == 0 { c } else { a[k] * self.free[k] + c };
            let next = self.at(k + 1, k);
            self.sens[next] = b[k];
            for j in 0..k {
                let (from, to) = (self.at(k, j), self.at(k + 1, j));
                self.sens[to] = a[k] * self.sens[from];
            }
        }
    }

    /// The condensed Hessian by the backward recursion per column (module doc), plus the
    /// slacks' diagonal; the full symmetric matrix, row-major.
    fn hessian(
        &mut self,
        p_diag: &[f64],
        a: &[ShootStateJacobian<NZ>],
        b: &[ShootControlJacobian<NZ>],
        h: &[StageHessian<NZU>],
    ) {
        let (n, l) = (self.layout.n, self.layout);
        let nx = self.f.len();
        let q_n =
            SMatrix::<f64, NZ, NZ>::from_fn(|i, j| if i == j { p_diag[l.z(n, i)] } else { 0.0 });
        self.h.fill(0.0);
        for j in 0..n {
            // W_{N,j} = Q_N G_{N,j}
            let mut w = q_n * self.sens[self.at(n, j)];
            for k in (j + 1..n).rev() {
                let (q, s, _) = blocks::<NZ, NZU>(&h[k]);
                let g = self.sens[self.at(k, j)];
                // H_{k,j} = S_k G_{k,j} + B_k' W_{k+1,j}
                let hkj = s * g + b[k].transpose() * w;
                for r in 0..NU {
                    for c in 0..NU {
                        self.h[(NU * k + r) * nx + NU * j + c] = hkj[(r, c)];
                        self.h[(NU * j + c) * nx + NU * k + r] = hkj[(r, c)];
                    }
                }
                // W_{k,j} = Q_k G_{k,j} + A_k' W_{k+1,j}
                w = q * g + a[k].transpose() * w;
            }
            // H_{j,j} = R_j + B_j' W_{j+1,j}
            let (_, _, r_j) = blocks::<NZ, NZU>(&h[j]);
            let hjj = r_j + b[j].transpose() * w;
            for r in 0..NU {
                for c in 0..NU {
                    self.h[(NU * j + r) * nx + NU * j + c] = 0.5 * (hjj[(r, c)] + hjj[(c, r)]);
                }
            }
        }
        for (i, v) in l.slacks().enumerate() {
            self.h[(NU * n + i) * nx + NU * n + i] = p_diag[v];
        }
    }

    /// The condensed linear term (module doc): `f_i = r_i + S_i g_i + B_i' v_{i+1}`.
    fn linear_term(
        &mut self,
        full: &ShootingQp<NZ, NZU>,
        a: &[ShootStateJacobian<NZ>],
        b: &[ShootControlJacobian<NZ>],
        h: &[StageHessian<NZU>],
    ) {
        let (n, l) = (self.layout.n, self.layout);
        let (p_diag, q_qp) = (full.cost_diagonal(), full.linear());
        let zq = |k: usize| ShootState::<NZ>::from_fn(|i, _| q_qp[l.z(k, i)]);
        // v_N = Q_N g_N + q_N
        let mut v = ShootState::<NZ>::from_fn(|i, _| p_diag[l.z(n, i)] * self.free[n][i]) + zq(n);
        for i in (0..n).rev() {
            let (q, s, _) = blocks::<NZ, NZU>(&h[i]);
            // (g_0 = 0: stage 0's S_0 does not enter.)
            let fi = s * self.free[i] + b[i].transpose() * v;
            for c in 0..NU {
                self.f[NU * i + c] = q_qp[l.u(i, c)] + fi[c];
            }
            if i > 0 {
                // v_i = Q_i g_i + q_i + A_i' v_{i+1}
                v = q * self.free[i] + zq(i) + a[i].transpose() * v;
            }
        }
        for (i, v) in l.slacks().enumerate() {
            self.f[NU * n + i] = q_qp[v];
        }
    }

    /// Rows `coef G_{k,.}[i] u - s <= b - coef g_k[i]` and the simple bounds (controls from the
    /// control rows' b, slacks `>= 0`), unscaled; the LTR rows come from
    /// [`Self::ltr_constraints`].
    fn constraints(&mut self, full: &ShootingQp<NZ, NZU>) {
        let (n, l) = (self.layout.n, self.layout);
        let rhs = full.rhs();
        let nx = self.f.len();
        self.a.fill(0.0);
        for (block, range) in self.rows.blocks() {
            if matches!(block, Block::LtrUpper | Block::LtrLower) {
                continue;
            }
            let first = self.full_rows.rows(block).start;
            for (i, r) in range.enumerate() {
                let row = self.full_rows.row(block, i);
                let (k, zi) = state_of(row.first.var);
                let coef = row.first.coef;
                for j in 0..k {
                    let g = self.sens[self.at(k, j)];
                    for c in 0..NU {
                        self.a[r * nx + NU * j + c] = coef * g[(zi, c)];
                    }
                }
                if let Some(t) = row.second {
                    let v = if t.var == Var::Slack {
                        l.s()
                    } else {
                        l.s_psi()
                    };
                    self.a[r * nx + NU * n + v - l.s()] = t.coef;
                }
                self.bu[r] = rhs[first + i] - coef * self.free[k][zi];
            }
        }
        let upper = self.full_rows.rows(Block::ControlUpper).start;
        let lower = self.full_rows.rows(Block::ControlLower).start;
        for i in 0..NU * n {
            self.ub[i] = rhs[upper + i];
            self.lb[i] = -rhs[lower + i];
        }
        let signs = self.full_rows.rows(Block::SlackSigns).start;
        for i in 0..l.slacks().len() {
            self.lb[NU * n + i] = -rhs[signs + i];
            self.ub[NU * n + i] = f64::INFINITY;
        }
    }

    /// The LTR bound rows `coef (d + C z_j + D u_{k-1}) - s_L <= ltr_max` with `z_j` condensed,
    /// `z_j = sum_i G_{j,i} u_i + g_j` (module doc), unscaled.
    fn ltr_constraints(&mut self, full: &ShootingQp<NZ, NZU>, ltr: &[[LtrLinearisation<NZ>; 2]]) {
        let (n, nx) = (self.layout.n, self.f.len());
        let rhs = full.rhs();
        let slack = NU * n + 2;
        for block in [Block::LtrUpper, Block::LtrLower] {
            let (first, range) = (self.full_rows.rows(block).start, self.rows.rows(block));
            for (i, r) in range.enumerate() {
                let row = self.full_rows.row(block, i);
                let Var::Ltr(k, c) = row.first.var else {
                    unreachable!("the LTR rows bound LTR outputs")
                };
                // NL-MPC bounds the LTRs themselves: its rows have no axle-load term.
                debug_assert!(row.load.is_none(), "NL-MPC's LTR rows have no load term");
                let coef = row.first.coef;
                let (j, cz, du, d) = ltr_definition(full, ltr, k, c);
                let mut constant = d;
                if let Some(j) = j {
                    for i in 0..j {
                        let g = self.sens[self.at(j, i)];
                        for col in 0..NU {
                            let cg: f64 = (0..NZ).map(|z| cz[z] * g[(z, col)]).sum();
                            self.a[r * nx + NU * i + col] = coef * cg;
                        }
                    }
                    constant += (0..NZ).map(|z| cz[z] * self.free[j][z]).sum::<f64>();
                }
                for (col, d) in du.iter().enumerate() {
                    self.a[r * nx + NU * (k - 1) + col] += coef * d;
                }
                let second = row.second.expect("an LTR row has its slack");
                self.a[r * nx + slack] = second.coef;
                self.bu[r] = rhs[first + i] - coef * constant;
            }
        }
    }

    /// Scales in place: `D_i = 1/sqrt(H_ii)`, `H~ = D H D`, `f~ = D f`, `A~ = A D`, bounds `/ D`.
    fn scale(&mut self) {
        let nx = self.f.len();
        for i in 0..nx {
            let d = self.h[i * nx + i];
            self.scale[i] = if d > 0.0 && d.is_finite() {
                1.0 / d.sqrt()
            } else {
                1.0
            };
        }
        for i in 0..nx {
            let di = self.scale[i];
            for j in 0..nx {
                self.h[i * nx + j] *= di * self.scale[j];
            }
            self.f[i] *= di;
            self.lb[i] /= di;
            self.ub[i] /= di;
        }
        for row in self.a.chunks_exact_mut(nx) {
            for (v, d) in row.iter_mut().zip(&self.scale) {
                *v *= d;
            }
        }
    }

    /// Full-space primal solution `w` of the last usable solve (layout [`Layout`]).
    pub fn primal(&self) -> &[f64] {
        &self.w
    }

    /// Full-space multipliers of the last usable solve, one per row of the full QP, in
    /// [`ShootingQp::dual`]'s convention (`Pw + q + A'y = 0`, `y >= 0` on the inequalities).
    pub fn dual(&self) -> &[f64] {
        &self.y
    }

    /// The active-set solver (working set, iterations of the last solve).
    pub fn solver(&self) -> &Solver {
        &self.solver
    }
}
