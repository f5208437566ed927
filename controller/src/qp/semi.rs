//! The semi-condensed QP of the shared optimal control problem, built once from the row
//! description ([`super::rows`], form [`Form::SemiCondensed`]) and solved by a Clarabel solver
//! that is updated in place.
//!
//! Variables `w = [u_0, .., u_{M-1}, o_1, .., o_N, s, s_psi, U_1, .., U_N]` with control moves
//! `u_m = [a_x, delta_f]` (`M = N` by default: one free control per prediction step; with move
//! blocking, [`crate::moves`], a move holds several steps and `M < N`), predicted outputs
//! `o_k = [y_k, psi_k]`, one tube slack `s` (27), one
//! heading slack `s_psi` and the predicted speeds `U_k` (exact for every model, since U' = a_x).
//! The heading bound (26) is meant hard; it is softened with an exact penalty (linear plus
//! quadratic) so that the QP stays feasible when a prediction model cannot keep it, while the
//! slack is zero whenever the bound can be met. The prediction enters only as
//! the equality `o = G u + h`, with `G` block lower-triangular Toeplitz built from the Markov
//! parameters `E_m` (`o_k = h_k + sum_{j<k} E_{k-1-j} u_{move(j)}`). Keeping `o` as variables leaves `P`
//! diagonal and `A` sparse (semi-condensed); condensing `o` out would make `P` a dense 60 x 60
//! matrix and the tube rows dense, which measured about twice as slow with Clarabel.
//!
//! Clarabel's form: minimise `1/2 w'Pw + q'w` subject to `A w + z = b`, `z` in the cones.
//! Rows, in order:
//! - `2N` equalities `G u - o = -h` (zero cone);
//! - `N` equalities `U_k - U_{k-1} - dt a_x,k-1 = 0` with `U_0 = U_c` (zero cone; a sparse chain
//!   instead of dense rows `U_c + dt sum a_x`, which cost about 30% more time per solve);
//! - `2M` upper and `2M` lower control bounds (24)-(25);
//! - `2N` heading bounds (26): `psi_k - s_psi <= psi_max`, `-psi_k - s_psi <= psi_max`;
//! - `2N` tube rows (27): `y_k - s <= y_hi,k` and `-y_k - s <= -y_lo,k` inside a gate window;
//!   outside every window (band [`TUBE_OFF`] wide) the row's `y_k` coefficient is set to 0 and its
//!   bound to [`DROPPED_ROW_BOUND`], i.e. `-s <= 1`, implied by `s >= 0`: the sparsity stays fixed, the
//!   row has no effect, and its slack stays of order 1 (a bound of 1000 on `y_k` instead, never
//!   active either, cost 11% more iterations);
//! - `2` rows `s >= 0`, `s_psi >= 0`;
//! - `N` speed bounds `U_k >= u_min`; a row the control bounds already imply
//!   (`U_c + k dt a_x,min >= u_min`, since `U_k >= U_c + k dt a_x,min`) is dropped the same way
//!   (`0 <= 1`), which saves iterations too.
//!
//! With the load-transfer bound (issue #21; [`OcpRows::has_ltr`]) the predicted load transfer
//! ratios `l_k` ([`super::LTR_OUTPUTS`] per step) are variables too, after the outputs, with their
//! own `4N` prediction equalities `G_L u - l = -h_L` (after `G u - o = -h`), `8N` bounds
//! `+-l_k,a - s_L <= ltr_max` (relative to the axle loads with the term
//! `-ltr_max kappa a_x` of the step's move, [`super::LtrRows::FromConfig`]) and an LTR slack
//! `s_L` after `s_psi`.

use super::cost::CostDiagonal;
use super::csc::{CscBuilder, Slots};
use super::rows::{Block, Form, OcpRows, Var, VarIndex, SLACKS};
use super::{LtrRows, QpData, QpOutcome, LTR_OUTPUTS, OUT_PSI, OUT_Y};
use crate::config::MpcConfig;
use crate::moves::MoveBlocking;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultInfo, DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT,
};
use nalgebra::SMatrix;

/// The semi-condensed variable layout `[u_0..u_{M-1}, o_1..o_N, (l_1..l_N,) s, s_psi, (s_L,)
/// U_1..U_N]` (the LTR variables with the bound only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct SemiVars {
    moves: usize,
    n: usize,
    ltr: bool,
}

impl SemiVars {
    /// Control component `c` of move `m`.
    fn u(&self, m: usize, c: usize) -> usize {
        2 * m + c
    }
    /// Output `c` of step `k = 1..N`.
    fn o(&self, k: usize, c: usize) -> usize {
        2 * self.moves + 2 * (k - 1) + c
    }
    /// LTR output `c` of step `k = 1..N` (with the bound only).
    fn l(&self, k: usize, c: usize) -> usize {
        2 * self.moves + 2 * self.n + LTR_OUTPUTS * (k - 1) + c
    }
    /// Number of slacks: tube, heading (and LTR).
    fn slacks(&self) -> usize {
        2 + usize::from(self.ltr)
    }
    /// The tube slack (the heading slack and the LTR slack follow).
    fn s(&self) -> usize {
        2 * self.moves + 2 * self.n + if self.ltr { LTR_OUTPUTS * self.n } else { 0 }
    }
    /// The speed `U_k`, `k = 1..N`.
    fn speed(&self, k: usize) -> usize {
        self.s() + self.slacks() + (k - 1)
    }
    /// Number of variables.
    fn count(&self) -> usize {
        self.speed(self.n + 1)
    }
}

impl VarIndex for SemiVars {
    fn index(&self, var: Var) -> usize {
        match var {
            Var::Control(m, c) => self.u(m, c),
            Var::Output(k, c) => self.o(k, c),
            Var::Speed(k) => self.speed(k),
            Var::Slack => self.s(),
            Var::HeadingSlack => self.s() + 1,
            Var::Ltr(k, a) => self.l(k, a),
            Var::LtrSlack => self.s() + 2,
        }
    }
}

/// The QP with its Clarabel solver; all buffers are sized in [`SemiCondensedQp::new`].
pub struct SemiCondensedQp {
    /// The configured per-solve time limit [s] (infinite for none).
    configured_time_limit: f64,
    dt: f64,
    arrays: QpArrays,
    solver: DefaultSolver<f64>,
}

/// Our copies of the changing problem data (A's values, b), written from [`QpData`].
struct QpArrays {
    /// Which step applies which control move.
    blocking: MoveBlocking,
    rows: OcpRows,
    vars: SemiVars,
    /// Non-zero values of A in CSC order (updated in place).
    a_values: Vec<f64>,
    /// Slot keys: `G[(k, c_out), (m, c_in)]` at `g_row_start[k - 1] + 4 m + 2 c_out + c_in`;
    /// with the LTR bound `G_L`'s (four outputs) at `g_row_start[N] + 2 g_row_start[k - 1] +
    /// 8 m + 2 c_out + c_in`; then the droppable coefficient of row `r` at
    /// [`QpArrays::drop_base`] `+ r`.
    slots: Slots,
    /// First G slot of output row block `k` (k = 1..N at `k - 1`), and the slot count at `N`.
    g_row_start: Vec<usize>,
    b: Vec<f64>,
}

/// P (diagonal, cost (23), [`CostDiagonal`]) and q of the semi-condensed QP.
fn cost_matrices(
    vars: &SemiVars,
    blocking: &MoveBlocking,
    cost: &CostDiagonal,
) -> (CscMatrix<f64>, Vec<f64>) {
    let nvar = vars.count();
    let mut p_diag = vec![0.0; nvar];
    for m in 0..vars.moves {
        let held = blocking.steps_of(m).len();
        for c in 0..2 {
            p_diag[vars.u(m, c)] = cost.control_held(c, held);
        }
    }
    for k in 1..=vars.n {
        for c in [OUT_Y, OUT_PSI] {
            p_diag[vars.o(k, c)] = cost.output[c];
        }
    }
    let mut q = vec![0.0; nvar];
    for (i, &v) in SLACKS[..vars.slacks()].iter().enumerate() {
        p_diag[vars.index(v)] = cost.slack[i];
        q[vars.index(v)] = cost.slack_linear[i];
    }
    let p = CscMatrix::new(
        nvar,
        nvar,
        (0..=nvar).collect(),
        (0..nvar).collect(),
        p_diag,
    );
    (p, q)
}

/// First G slot of each output row block: block `k` depends on the moves that start before
/// step `k` (4 entries each); the total at `N`.
fn g_row_starts(blocking: &MoveBlocking) -> Vec<usize> {
    let n = blocking.steps();
    let mut g_row_start = vec![0; n + 1];
    for k in 1..=n {
        g_row_start[k] = g_row_start[k - 1] + 4 * blocking.moves_before(k);
    }
    g_row_start
}

/// The equality rows' entries: prediction `G u - o = -h` and, with the LTR bound,
/// `G_L u - l = -h_L` (G slotted, values written per solve) and the speed chain
/// `U_k - U_{k-1} - dt a_x,move(k-1) = 0`.
fn push_equalities(a: &mut CscBuilder, arrays: &QpArrays, dt: f64) {
    let (vars, blocking) = (arrays.vars, arrays.blocking);
    for (block, width) in arrays.prediction_blocks() {
        let first = arrays.rows.rows(block).start;
        for k in 1..=vars.n {
            for c_out in 0..width {
                let row = first + width * (k - 1) + c_out;
                for m in 0..blocking.moves_before(k) {
                    for c_in in 0..2 {
                        let key = arrays.g_slot(block, k, m) + 2 * c_out + c_in;
                        a.push_slot(row, vars.u(m, c_in), 0.0, key);
                    }
                }
                let output = match block {
                    Block::Prediction => vars.o(k, c_out),
                    _ => vars.l(k, c_out),
                };
                a.push(row, output, -1.0);
            }
        }
    }
    let chain = arrays.rows.rows(Block::SpeedChain).start;
    for k in 1..=vars.n {
        let row = chain + k - 1;
        a.push(row, vars.speed(k), 1.0);
        if k > 1 {
            a.push(row, vars.speed(k - 1), -1.0);
        }
        a.push(row, vars.u(blocking.move_of(k - 1), 0), -dt);
    }
}

impl SemiCondensedQp {
    /// Builds P, q, A, b and the cones for `config` (with the LTR rows as `ltr` says) and
    /// creates the solver (presolve off, so that data updates are accepted).
    pub fn new(config: &MpcConfig, ltr: LtrRows) -> Self {
        Self::with_settings(config, Self::settings(config), ltr)
    }

    /// As [`Self::new`] with explicit Clarabel settings (for solver experiments; presolve must
    /// stay off so that data updates are accepted).
    pub fn with_settings(config: &MpcConfig, settings: DefaultSettings<f64>, ltr: LtrRows) -> Self {
        let config = &ltr.apply(config);
        let ocp = &config.ocp;
        let n = config.steps();
        let blocking = MoveBlocking::new(ocp, n);
        let vars = SemiVars {
            moves: blocking.moves(),
            n,
            ltr: ocp.ltr_bound().is_some(),
        };
        let rows =
            OcpRows::new(Form::SemiCondensed, n, vars.moves, ocp).with_ltr_load(ltr, &blocking);
        let (p, q) = cost_matrices(&vars, &blocking, &CostDiagonal::new(ocp));
        let g_row_start = g_row_starts(&blocking);
        let mut arrays = QpArrays {
            blocking,
            vars,
            a_values: Vec::new(),
            slots: CscBuilder::new(0, 0, 0).build().1,
            b: vec![0.0; rows.len()],
            g_row_start,
            rows,
        };
        let drop_base = arrays.drop_base();
        let mut builder = CscBuilder::new(
            arrays.rows.len(),
            vars.count(),
            drop_base + arrays.rows.len(),
        );
        push_equalities(&mut builder, &arrays, ocp.dt);
        arrays
            .rows
            .push_inequalities(&vars, &mut builder, Some(drop_base));
        let (a, slots) = builder.build();
        arrays.a_values = a.nzval.clone();
        arrays.slots = slots;
        let n_eq = arrays.rows.equalities();
        let cones = [
            SupportedConeT::ZeroConeT(n_eq),
            SupportedConeT::NonnegativeConeT(arrays.rows.len() - n_eq),
        ];
        let solver = DefaultSolver::new(&p, &q, &a, &arrays.b, &cones, settings)
            .expect("the QP structure is valid");
        Self {
            configured_time_limit: solver.settings().time_limit,
            dt: ocp.dt,
            arrays,
            solver,
        }
    }

    /// The Clarabel settings of `config` (presolve off, so that data updates are accepted).
    pub fn settings(config: &MpcConfig) -> DefaultSettings<f64> {
        let s = &config.solver;
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .iterative_refinement_enable(s.iterative_refinement)
            .equilibrate_enable(s.equilibrate)
            .input_sparse_dropzeros(false)
            .max_iter(s.max_iter)
            .time_limit(if s.time_limit > 0.0 {
                s.time_limit
            } else {
                f64::INFINITY
            })
            .tol_gap_abs(s.tol_gap)
            .tol_gap_rel(s.tol_gap)
            .tol_feas(s.tol_feas)
            .build()
            .expect("validated solver settings")
    }

    /// Limits each solve to `budget` of wall-clock time (`None`: only the configured
    /// `time_limit`), the tighter of the two winning. A solve stopped by it ends with Clarabel's
    /// `MaxTime` status. Call it at set-up, not per solve (the settings are copied).
    pub fn set_budget(&mut self, budget: Option<std::time::Duration>) {
        let limit = budget.map_or(f64::INFINITY, |b| b.as_secs_f64());
        let mut settings = self.solver.settings().clone();
        settings.time_limit = limit.min(self.configured_time_limit);
        self.solver
            .update_settings(settings)
            .expect("a time limit is a valid settings update");
    }

    /// Number of prediction steps N.
    pub fn steps(&self) -> usize {
        self.arrays.vars.n
    }

    /// The row description this QP is built from.
    pub fn rows(&self) -> &OcpRows {
        &self.arrays.rows
    }

    /// Writes `data` into A and b and solves (see [`Self::update`] and [`Self::solve_updated`]).
    pub fn solve(&mut self, data: &QpData) -> QpOutcome {
        self.update(data);
        self.solve_updated()
    }

    /// Writes `data` into the solver's A and b in place; no allocation.
    pub fn update(&mut self, data: &QpData) {
        self.arrays.write(data);
        self.solver
            .update_A(&self.arrays.a_values)
            .expect("A keeps its sparsity");
        self.solver
            .update_b(&self.arrays.b)
            .expect("b keeps its length");
    }

    /// Runs Clarabel on the data of the last [`Self::update`].
    pub fn solve_updated(&mut self) -> QpOutcome {
        self.solver.solve();
        QpOutcome::of(&self.solver)
    }

    /// The optimal control of step `k` (k = 0..N-1) of the last solve, `[a_x, delta_f]`.
    pub fn control(&self, k: usize) -> [f64; 2] {
        let x = &self.solver.solution.x;
        let (v, m) = (self.arrays.vars, self.arrays.blocking.move_of(k));
        [x[v.u(m, 0)], x[v.u(m, 1)]]
    }

    /// The predicted outputs `o_k = [y_k, psi_k]` (k = 1..N) of the last solve.
    pub fn output(&self, k: usize) -> [f64; 2] {
        let x = &self.solver.solution.x;
        let v = self.arrays.vars;
        [x[v.o(k, OUT_Y)], x[v.o(k, OUT_PSI)]]
    }

    /// The tube slack of the last solve.
    pub fn slack(&self) -> f64 {
        self.solver.solution.x[self.arrays.vars.s()]
    }

    /// The heading slack of the last solve [rad].
    pub fn heading_slack(&self) -> f64 {
        self.solver.solution.x[self.arrays.vars.s() + 1]
    }

    /// The LTR slack of the last solve (0 without the LTR bound).
    pub fn ltr_slack(&self) -> f64 {
        let v = self.arrays.vars;
        if v.ltr {
            self.solver.solution.x[v.s() + 2]
        } else {
            0.0
        }
    }

    /// The predicted LTR outputs `l_k` (k = 1..N; [`super::LTR_OUTPUTS`], `Var::Ltr`) of the
    /// last solve; `None` without the LTR bound.
    pub fn ltr_output(&self, k: usize) -> Option<[f64; LTR_OUTPUTS]> {
        let (x, v) = (&self.solver.solution.x, self.arrays.vars);
        v.ltr.then(|| std::array::from_fn(|c| x[v.l(k, c)]))
    }

    /// Clarabel's information on the last solve (iterations, residuals, the KKT factor's size).
    pub fn solver_info(&self) -> &DefaultInfo<f64> {
        &self.solver.info
    }

    /// Prediction step [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }
}

impl QpArrays {
    /// The prediction blocks with their outputs per step: the outputs' and, with the LTR
    /// bound, the load transfer ratios'.
    fn prediction_blocks(&self) -> impl Iterator<Item = (Block, usize)> {
        let ltr = self.vars.ltr.then_some((Block::LtrPrediction, LTR_OUTPUTS));
        std::iter::once((Block::Prediction, 2)).chain(ltr)
    }

    /// The first G slot of move `m` in step `k`'s rows of the prediction `block` (module doc of
    /// [`QpArrays::slots`]).
    fn g_slot(&self, block: Block, k: usize, m: usize) -> usize {
        match block {
            Block::Prediction => self.g_row_start[k - 1] + 4 * m,
            _ => self.g_row_start[self.vars.n] + 2 * self.g_row_start[k - 1] + 8 * m,
        }
    }

    /// First slot key of the droppable coefficients (after every G slot).
    fn drop_base(&self) -> usize {
        self.g_row_start[self.vars.n] * if self.vars.ltr { 3 } else { 1 }
    }

    /// Writes `data` into A's values and b; no allocation.
    fn write(&mut self, data: &QpData) {
        self.write_g(Block::Prediction, &data.markov);
        self.write_free(Block::Prediction, &data.free);
        if self.vars.ltr {
            self.write_g(Block::LtrPrediction, &data.ltr_markov);
            self.write_free(Block::LtrPrediction, &data.ltr_free);
        }
        let chain = self.rows.rows(Block::SpeedChain);
        for (k, row) in chain.enumerate() {
            self.b[row] = if k == 0 { data.speed } else { 0.0 };
        }
        let base = self.drop_base();
        let (slots, a_values) = (&self.slots, &mut self.a_values);
        self.rows
            .write_bounds_dropping(data, &mut self.b, |row, coef| {
                slots.set(a_values, base + row, coef)
            });
    }

    /// Writes `-h` of the prediction `block` into b.
    fn write_free<const R: usize>(&mut self, block: Block, free: &[[f64; R]]) {
        let first = self.rows.rows(block).start;
        for (i, h) in free.iter().flatten().enumerate() {
            self.b[first + i] = -h;
        }
    }

    /// Writes the prediction `block`'s G (block lower-triangular Toeplitz in the Markov
    /// parameters `markov` of `R` outputs, columns summed over the steps each move holds) into
    /// A's values.
    fn write_g<const R: usize>(&mut self, block: Block, markov: &[SMatrix<f64, R, 2>]) {
        let blocking = self.blocking;
        for k in 1..=self.vars.n {
            for m in 0..blocking.moves_before(k) {
                // Steps j < k held by move m act on o_k through E_{k-1-j}.
                let mut e = SMatrix::<f64, R, 2>::zeros();
                for j in blocking.steps_of(m).take_while(|&j| j < k) {
                    e += markov[k - 1 - j];
                }
                let start = self.g_slot(block, k, m);
                for c_out in 0..R {
                    for c_in in 0..2 {
                        self.slots.set(
                            &mut self.a_values,
                            start + 2 * c_out + c_in,
                            e[(c_out, c_in)],
                        );
                    }
                }
            }
        }
    }
}
