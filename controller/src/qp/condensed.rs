//! The dense condensed QP of the linear MPCs (KMPC, LTF, LL), from the same row description
//! ([`super::rows`], form [`Form::Condensed`]) and cost ([`super::cost`]) as the semi-condensed
//! QP, for a dense solver.
//!
//! Elimination: outputs `o = G u + h` (`o_k = h_k + sum_m G_{k,m} u_m`,
//! [`super::toeplitz::move_column`]) and speeds `U_k = U_c + dt sum_{j<k} a_x,move(j)`.
//! Variables `x = [u_0, .., u_{M-1}, s, s_psi]` (`n = 2M + 2`; with the load-transfer bound of
//! issue #21 its slack `s_L` follows, `n = 2M + 3`, and the predicted LTRs
//! `l = G_L u + h_L` are eliminated like the outputs; a row relative to the axle loads keeps
//! its term in the step's acceleration, [`super::rows::Row::load`]). The cost (23) becomes
//! `1/2 x'Hx + f'x + c` with
//! - `H = diag(2 dt w_u held, 2 T_p w_s) + G'QG` (`Q = diag(2 dt w_y, 2 dt w_psi)` per step;
//!   `G'QG` by prefix sums over the Markov parameters, [`super::toeplitz`]);
//! - `f_u = G'Qh`, `f_s = [w_sy,1, w_spsi,1 (, w_sL,1)]`, `c = 1/2 h'Qh`
//!   ([`CondensedQp::constant`]).
//!
//! Constraints: the general rows (heading (26), load transfer, tube (27), speed bounds) are dense
//! rows `bl <= A x <= bu` (one-sided: `bl = -inf`); an inactive row (tube outside every gate
//! window, a speed bound the control bounds imply) gets `bu = +inf` and stays in place, so the
//! structure is fixed. Control bounds (24)-(25) and `s, s_psi (, s_L) >= 0` are simple bounds
//! `lb <= x <= ub`.
//!
//! Scaling: `H_ii` spans about 0.002 (a_x) to 6e4, so the stored problem is in `x = D x~` with
//! `D = diag(1/sqrt(H_ii))` (1 where `H_ii <= 0`): `H~ = D H D` (unit diagonal), `f~ = D f`,
//! `A~ = A D`, `lb~ = lb / D`, `ub~ = ub / D`, row bounds unchanged; the objective value is the
//! same. A backend solves the stored (scaled) problem; [`CondensedQp::unscale`] gives `x = D x~`.
//!
//! Layout ([`DenseQp`]): `h` n x n column-major (symmetric, both triangles stored), `f`, `lb`,
//! `ub` of length n, `a` m x n row-major (row `r` at `a[n r..n (r + 1)]`), `bl`, `bu` of length
//! m, infinities allowed. Preallocated in [`CondensedQp::new`]; [`CondensedQp::write`] fills them
//! without allocation. A solver plugs in behind [`DenseBackend`].

use super::cost::CostDiagonal;
use super::rows::{Block, Form, OcpRows, Row, Term, Var};
use super::toeplitz::{move_column, ToeplitzWork};
use super::{LtrMarkov, LtrRows, QpData, QpOutcome, LTR_OUTPUTS, OUT_PSI, OUT_Y};
use crate::config::MpcConfig;
use crate::moves::MoveBlocking;
use nalgebra::{Matrix2, SMatrix};

/// A dense QP `min 1/2 x'Hx + f'x` s.t. `lb <= x <= ub`, `bl <= A x <= bu` (layout in the
/// module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct DenseQp {
    /// Number of variables n.
    pub n: usize,
    /// Number of general rows m.
    pub m: usize,
    /// Hessian, n x n column-major (`h[i + n j] = H_ij`), symmetric.
    pub h: Vec<f64>,
    /// Linear term (n).
    pub f: Vec<f64>,
    /// Lower variable bounds (n, `-inf` allowed).
    pub lb: Vec<f64>,
    /// Upper variable bounds (n, `+inf` allowed).
    pub ub: Vec<f64>,
    /// Constraint matrix, m x n row-major (`a[n r + j] = A_rj`).
    pub a: Vec<f64>,
    /// Lower row bounds (m, `-inf` allowed).
    pub bl: Vec<f64>,
    /// Upper row bounds (m, `+inf` allowed).
    pub bu: Vec<f64>,
}

impl DenseQp {
    /// A zeroed problem of `n` variables and `m` rows, every bound infinite.
    pub fn zeros(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            h: vec![0.0; n * n],
            f: vec![0.0; n],
            lb: vec![f64::NEG_INFINITY; n],
            ub: vec![f64::INFINITY; n],
            a: vec![0.0; m * n],
            bl: vec![f64::NEG_INFINITY; m],
            bu: vec![f64::INFINITY; m],
        }
    }

    /// The objective `1/2 x'Hx + f'x`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let n = self.n;
        let mut v = 0.0;
        for j in 0..n {
            let hx: f64 = (0..n).map(|i| self.h[i + n * j] * x[i]).sum();
            v += x[j] * (0.5 * hx + self.f[j]);
        }
        v
    }
}

/// A dense QP solver: the backend behind the condensed QP (Clarabel today, a dual active-set
/// solver next), chosen without touching the formulation.
pub trait DenseBackend {
    /// Solves `qp`, writing the solution into `x` (length `qp.n`).
    fn solve(&mut self, qp: &DenseQp, x: &mut [f64]) -> QpOutcome;
}

/// The condensed QP of one OCP with its preallocated dense data.
pub struct CondensedQp {
    rows: OcpRows,
    blocking: MoveBlocking,
    cost: CostDiagonal,
    dt: f64,
    qp: DenseQp,
    /// The scaling `D` (`x = D x~`).
    d: Vec<f64>,
    /// `c = 1/2 h'Qh`.
    constant: f64,
    work: ToeplitzWork,
    /// `G_{k,m}` at `M (k - 1) + m`.
    g: Vec<Matrix2<f64>>,
    /// The LTR prediction's `G_L,{k,m}`, laid out as `g` (empty without the LTR bound).
    g_ltr: Vec<LtrMarkov>,
}

impl CondensedQp {
    /// Sizes everything for `config` (N steps, M moves of its blocking), with the LTR rows as
    /// `ltr` says.
    pub fn new(config: &MpcConfig, ltr: LtrRows) -> Self {
        let config = &ltr.apply(config);
        let n = config.steps();
        let blocking = MoveBlocking::new(&config.ocp, n);
        let moves = blocking.moves();
        let rows =
            OcpRows::new(Form::Condensed, n, moves, &config.ocp).with_ltr_load(ltr, &blocking);
        let nvar = 2 * moves + rows.slacks();
        let ltr_blocks = if rows.has_ltr() { n * moves } else { 0 };
        Self {
            qp: DenseQp::zeros(nvar, rows.len()),
            rows,
            blocking,
            cost: CostDiagonal::new(&config.ocp),
            dt: config.ocp.dt,
            d: vec![1.0; nvar],
            constant: 0.0,
            work: ToeplitzWork::new(n),
            g: vec![Matrix2::zeros(); n * moves],
            g_ltr: vec![LtrMarkov::zeros(); ltr_blocks],
        }
    }

    /// The stored (scaled) problem.
    pub fn data(&self) -> &DenseQp {
        &self.qp
    }

    /// The scaling `D` (`x = D x~`).
    pub fn scaling(&self) -> &[f64] {
        &self.d
    }

    /// The constant `c = 1/2 h'Qh` of the elimination: the OCP's cost is the QP's objective + c.
    pub fn constant(&self) -> f64 {
        self.constant
    }

    /// The row description (general rows only).
    pub fn rows(&self) -> &OcpRows {
        &self.rows
    }

    /// Index of control component `c` of move `m` in `x`.
    pub fn u(&self, m: usize, c: usize) -> usize {
        2 * m + c
    }

    /// Index of the tube slack `s` (`s_psi` and, with the LTR bound, `s_L` follow).
    pub fn s(&self) -> usize {
        2 * self.blocking.moves()
    }

    /// The LTR slack of the unscaled solution `x` (0 without the LTR bound).
    pub fn ltr_slack(&self, x: &[f64]) -> f64 {
        if self.rows.has_ltr() {
            x[self.s() + 2]
        } else {
            0.0
        }
    }

    /// `x = D x~`: the solution in the OCP's units from the stored problem's.
    pub fn unscale(&self, scaled: &[f64], x: &mut [f64]) {
        for ((xi, &si), &di) in x.iter_mut().zip(scaled).zip(&self.d) {
            *xi = di * si;
        }
    }

    /// The control of step `k` (k = 0..N-1) in the unscaled solution `x`.
    pub fn control(&self, x: &[f64], k: usize) -> [f64; 2] {
        let m = self.blocking.move_of(k);
        [x[self.u(m, 0)], x[self.u(m, 1)]]
    }

    /// The predicted outputs `o_k = h_k + sum_m G_{k,m} u_m = [y_k, psi_k]` (k = 1..N) of the
    /// unscaled solution `x`, with `data` the QP data the problem was written from.
    pub fn output(&self, data: &QpData, x: &[f64], k: usize) -> [f64; 2] {
        self.predicted(&self.g, data.free[k - 1], x, k)
    }

    /// The predicted load transfer ratios `l_k = h_L,k + sum_m G_L,{k,m} u_m` (k = 1..N) of the
    /// unscaled solution `x`; `None` without the LTR bound.
    pub fn ltr_output(&self, data: &QpData, x: &[f64], k: usize) -> Option<[f64; LTR_OUTPUTS]> {
        self.rows
            .has_ltr()
            .then(|| self.predicted(&self.g_ltr, data.ltr_free[k - 1], x, k))
    }

    /// `free + sum_m G_{k,m} u_m` over the moves of `x`, with `g` the outputs' or the LTRs'.
    fn predicted<const R: usize>(
        &self,
        g: &[SMatrix<f64, R, 2>],
        free: [f64; R],
        x: &[f64],
        k: usize,
    ) -> [f64; R] {
        let moves = self.blocking.moves();
        let mut o = free;
        for m in 0..moves {
            let g = &g[moves * (k - 1) + m];
            let u = [x[self.u(m, 0)], x[self.u(m, 1)]];
            for (row, o_row) in o.iter_mut().enumerate() {
                *o_row += g[(row, 0)] * u[0] + g[(row, 1)] * u[1];
            }
        }
        o
    }

    /// Solves the stored problem with `backend` and unscales: `x` (length n) gets the solution.
    pub fn solve(&self, backend: &mut impl DenseBackend, x: &mut [f64]) -> QpOutcome {
        let outcome = backend.solve(&self.qp, x);
        for (xi, &di) in x.iter_mut().zip(&self.d) {
            *xi *= di;
        }
        outcome
    }

    /// Fills H, f, A and every bound from `data`, then scales. No allocation.
    pub fn write(&mut self, data: &QpData) {
        self.write_g(data);
        self.write_cost(data);
        self.write_rows(data);
        self.write_bounds(data);
        self.scale();
    }

    /// `G_{k,m}` for all output rows and moves (and `G_L,{k,m}` with the LTR bound).
    fn write_g(&mut self, data: &QpData) {
        let (n, moves) = (self.blocking.steps(), self.blocking.moves());
        let ltr = self.rows.has_ltr();
        for k in 1..=n {
            for m in 0..moves {
                let i = moves * (k - 1) + m;
                self.g[i] = move_column(&data.markov, &self.blocking, k, m);
                if ltr {
                    self.g_ltr[i] = move_column(&data.ltr_markov, &self.blocking, k, m);
                }
            }
        }
    }

    /// H, f and the constant (module doc).
    fn write_cost(&mut self, data: &QpData) {
        let (nv, moves) = (self.qp.n, self.blocking.moves());
        let q = self.cost.output;
        self.work.step_products(&data.markov, q);
        self.qp.h.fill(0.0);
        for m in 0..moves {
            for m2 in 0..moves {
                let block = self.work.move_block(&self.blocking, m, m2);
                for (a, c) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    self.qp.h[2 * m + a + nv * (2 * m2 + c)] = block[(a, c)];
                }
            }
            let held = self.blocking.steps_of(m).len();
            for c in 0..2 {
                self.qp.h[(2 * m + c) * (nv + 1)] += self.cost.control_held(c, held);
            }
        }
        let s = self.s();
        for i in 0..self.rows.slacks() {
            self.qp.h[(s + i) * (nv + 1)] = self.cost.slack[i];
            self.qp.f[s + i] = self.cost.slack_linear[i];
        }
        // f_u = G'Qh, c = 1/2 h'Qh.
        self.qp.f[..s].fill(0.0);
        self.constant = 0.0;
        for (k, h) in data.free.iter().enumerate() {
            let qh = [q[OUT_Y] * h[OUT_Y], q[OUT_PSI] * h[OUT_PSI]];
            self.constant += 0.5 * (h[0] * qh[0] + h[1] * qh[1]);
            for m in 0..moves {
                let g = &self.g[moves * k + m];
                for c in 0..2 {
                    self.qp.f[2 * m + c] += g[(0, c)] * qh[0] + g[(1, c)] * qh[1];
                }
            }
        }
    }

    /// The general rows from the row description, outputs and speeds eliminated.
    fn write_rows(&mut self, data: &QpData) {
        let nv = self.qp.n;
        for (block, range) in self.rows.inequality_blocks() {
            for (i, r) in range.enumerate() {
                let row: Row = self.rows.row(block, i);
                let bound = self.rows.bound(block, i, data);
                let a = &mut self.qp.a[nv * r..nv * (r + 1)];
                a.fill(0.0);
                let mut rhs = bound.value;
                let g = Eliminated {
                    outputs: &self.g,
                    ltr: &self.g_ltr,
                    blocking: &self.blocking,
                    dt: self.dt,
                };
                for t in row.terms() {
                    rhs -= g.term(t, a, data);
                }
                self.qp.bl[r] = f64::NEG_INFINITY;
                self.qp.bu[r] = if bound.active { rhs } else { f64::INFINITY };
            }
        }
    }

    /// Control bounds (24)-(25) and the slack signs as simple bounds.
    fn write_bounds(&mut self, data: &QpData) {
        let moves = self.blocking.moves();
        for block in [Block::ControlUpper, Block::ControlLower, Block::SlackSigns] {
            for i in 0..self.rows.count(block) {
                let t = self.rows.row(block, i).first;
                let value = self.rows.bound(block, i, data).value;
                let v = match t.var {
                    Var::Control(m, c) => 2 * m + c,
                    slack => 2 * moves + slack.slack_index().expect("a simple bound"),
                };
                // coef * x_v <= value with coef = +-1.
                if t.coef > 0.0 {
                    self.qp.ub[v] = value / t.coef;
                } else {
                    self.qp.lb[v] = value / t.coef;
                }
            }
        }
    }

    /// `D = diag(1/sqrt(H_ii))` and the scaled problem (module doc).
    fn scale(&mut self) {
        let nv = self.qp.n;
        for (i, d) in self.d.iter_mut().enumerate() {
            let hii = self.qp.h[i * (nv + 1)];
            *d = if hii > 0.0 { 1.0 / hii.sqrt() } else { 1.0 };
        }
        let (qp, d) = (&mut self.qp, &self.d);
        for j in 0..nv {
            for i in 0..nv {
                qp.h[i + nv * j] *= d[i] * d[j];
            }
            qp.f[j] *= d[j];
            qp.lb[j] /= d[j];
            qp.ub[j] /= d[j];
        }
        for row in qp.a.chunks_exact_mut(nv) {
            for (a, &dj) in row.iter_mut().zip(d) {
                *a *= dj;
            }
        }
    }
}

/// The eliminated variables' maps: `G_{k,m}` of the outputs, `G_L,{k,m}` of the LTRs, the moves
/// and the step (for the speeds).
struct Eliminated<'a> {
    outputs: &'a [Matrix2<f64>],
    ltr: &'a [LtrMarkov],
    blocking: &'a MoveBlocking,
    dt: f64,
}

impl Eliminated<'_> {
    /// Adds term `t`'s linear part in `x` to the row `a` and returns its constant part: an
    /// output `o_k,c = h_k,c + sum_m G_{k,m}[c, :] u_m` (an LTR alike with `G_L`, `h_L`), a speed
    /// `U_k = U_c + dt sum_{j<k} a_x,move(j)`, a control or a slack itself.
    fn term(&self, t: Term, a: &mut [f64], data: &QpData) -> f64 {
        let moves = self.blocking.moves();
        match t.var {
            Var::Output(k, c) => {
                self.through(self.outputs, t.coef, a, k, c);
                t.coef * data.free[k - 1][c]
            }
            Var::Ltr(k, c) => {
                self.through(self.ltr, t.coef, a, k, c);
                t.coef * data.ltr_free[k - 1][c]
            }
            Var::Speed(k) => {
                for j in 0..k {
                    a[2 * self.blocking.move_of(j)] += t.coef * self.dt;
                }
                t.coef * data.speed
            }
            Var::Control(m, c) => {
                a[2 * m + c] += t.coef;
                0.0
            }
            Var::Slack | Var::HeadingSlack | Var::LtrSlack => {
                let i = t.var.slack_index().expect("a slack");
                a[2 * moves + i] += t.coef;
                0.0
            }
        }
    }

    /// Adds `coef` times row `c` of `sum_m G_{k,m} u_m` (`g` the outputs' or the LTRs') to `a`.
    fn through<const R: usize>(
        &self,
        g: &[SMatrix<f64, R, 2>],
        coef: f64,
        a: &mut [f64],
        k: usize,
        c: usize,
    ) {
        let moves = self.blocking.moves();
        for m in 0..self.blocking.moves_before(k) {
            for c_in in 0..2 {
                a[2 * m + c_in] += coef * g[moves * (k - 1) + m][(c, c_in)];
            }
        }
    }
}
