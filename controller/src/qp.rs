//! The semi-condensed QP of the shared optimal control problem, built once and solved by a
//! Clarabel solver that is updated in place.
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

use crate::config::MpcConfig;
use crate::moves::MoveBlocking;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultInfo, DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT,
};
use nalgebra::Matrix2;

/// Output index of y in `o_k`.
pub const OUT_Y: usize = 0;
/// Output index of psi in `o_k`.
pub const OUT_PSI: usize = 1;

/// Everything that changes between solves: filled by the prediction model and the OCP.
#[derive(Debug, Clone)]
pub struct QpData {
    /// Markov parameters `E_m` (2 x 2: outputs x controls), `m = 0..N-1`.
    pub markov: Vec<Matrix2<f64>>,
    /// Free response `h_k` (outputs with zero control), `k = 1..N` stored at `k - 1`.
    pub free: Vec<[f64; 2]>,
    /// Control bounds `[a_x,min, delta_min]` and `[a_x,max, delta_max]` for the whole horizon.
    pub u_lo: [f64; 2],
    /// Upper control bounds.
    pub u_hi: [f64; 2],
    /// Tube band `[y_lo, y_hi]` at each step `k = 1..N` (an inactive step has a wide band).
    pub tube: Vec<[f64; 2]>,
    /// Current speed U_c [m/s].
    pub speed: f64,
}

impl QpData {
    /// Zeroed data for `n` steps.
    pub fn new(n: usize) -> Self {
        Self {
            markov: vec![Matrix2::zeros(); n],
            free: vec![[0.0; 2]; n],
            u_lo: [0.0; 2],
            u_hi: [0.0; 2],
            tube: vec![[-TUBE_OFF, TUBE_OFF]; n],
            speed: 0.0,
        }
    }
}

/// Half-width of the band that marks a step outside every gate window [m]: a band side at or
/// beyond it has no tube row in the QP (see [`DROPPED_ROW_BOUND`]).
pub const TUBE_OFF: f64 = 1.0e3;

/// Bound of a dropped row (its variable's coefficient set to zero): a tube row outside every
/// gate window becomes `-s <= 1`, an implied speed bound `0 <= 1`.
pub const DROPPED_ROW_BOUND: f64 = 1.0;

/// Result of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpOutcome {
    /// Clarabel's status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Objective value (without the constant terms).
    pub objective: f64,
    /// Largest of Clarabel's primal and dual residuals at the solution.
    pub residual: f64,
}

impl QpOutcome {
    /// True when the solution can be used (solved, possibly to reduced accuracy).
    pub fn usable(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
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
    /// Prediction steps N.
    n: usize,
    /// Which step applies which control move.
    blocking: MoveBlocking,
    /// Prediction step [s].
    dt: f64,
    u_min: f64,
    psi_max: f64,
    /// Non-zero values of A in CSC order (updated in place).
    a_values: Vec<f64>,
    /// Position in `a_values` of `G[(k, c_out), (m, c_in)]` (slot `g_row_start[k - 1] + 4 m +
    /// 2 c_out + c_in`), then of the tube rows' `y_k` coefficients (slot `tube_start + side N +
    /// k - 1`, `tube_start = g_row_start[N]`), then of the speed rows' (slot `tube_start + 2N +
    /// k - 1`).
    slot_index: Vec<usize>,
    /// First G slot of output row block `k` (k = 1..N at `k - 1`), and the slot count at `N`.
    g_row_start: Vec<usize>,
    b: Vec<f64>,
}

/// Index of control component `c` of move `m`.
fn u_var(m: usize, c: usize) -> usize {
    2 * m + c
}

impl SemiCondensedQp {
    /// Builds P, q, A, b and the cones for `config` and creates the solver (presolve off, so
    /// that data updates are accepted).
    pub fn new(config: &MpcConfig) -> Self {
        Self::with_settings(config, Self::settings(config))
    }

    /// As [`Self::new`] with explicit Clarabel settings (for solver experiments; presolve must
    /// stay off so that data updates are accepted).
    pub fn with_settings(config: &MpcConfig, settings: DefaultSettings<f64>) -> Self {
        let n = config.steps();
        let blocking = MoveBlocking::new(&config.ocp, n);
        let moves = blocking.moves();
        let ocp = &config.ocp;
        let w = &ocp.weights;
        let nu = 2 * moves;
        let o_var = |k: usize, c: usize| nu + 2 * (k - 1) + c; // k = 1..N
        let s_var = nu + 2 * n;
        let s_psi_var = s_var + 1;
        let speed_var = |k: usize| s_var + 2 + (k - 1); // k = 1..N
        let nvar = nu + 3 * n + 2;

        // P: diagonal, 1/2 w'Pw = dt sum_k (w_ax a_k^2 + w_delta delta_k^2 + w_y y_k^2
        //    + w_psi psi_k^2) + T_p w_sy s^2 (the slack is constant over the horizon); a move
        //    counts once per step it holds.
        let mut p_diag = vec![0.0; nvar];
        for m in 0..moves {
            let held = blocking.steps_of(m).len();
            p_diag[u_var(m, 0)] = 2.0 * ocp.dt * w.ax * held as f64;
            p_diag[u_var(m, 1)] = 2.0 * ocp.dt * w.delta * held as f64;
        }
        for k in 1..=n {
            p_diag[o_var(k, OUT_Y)] = 2.0 * ocp.dt * w.y;
            p_diag[o_var(k, OUT_PSI)] = 2.0 * ocp.dt * w.psi;
        }
        p_diag[s_var] = 2.0 * ocp.horizon * w.slack;
        p_diag[s_psi_var] = 2.0 * ocp.horizon * w.heading_slack;
        let p = CscMatrix::new(
            nvar,
            nvar,
            (0..=nvar).collect(),
            (0..nvar).collect(),
            p_diag,
        );
        let mut q = vec![0.0; nvar];
        q[s_var] = w.slack_linear;
        q[s_psi_var] = w.heading_slack_linear;

        // G slots: output row block k depends on the moves that start before step k.
        let mut g_row_start = vec![0; n + 1];
        for k in 1..=n {
            g_row_start[k] = g_row_start[k - 1] + 4 * blocking.moves_before(k);
        }
        let tube_start = g_row_start[n];

        // A as triplets (row, col, value, slot).
        let mut triplets: Vec<(usize, usize, f64, Option<usize>)> = Vec::new();
        let mut row = 0;
        for k in 1..=n {
            for c_out in 0..2 {
                for m in 0..blocking.moves_before(k) {
                    for c_in in 0..2 {
                        let slot = g_row_start[k - 1] + 4 * m + 2 * c_out + c_in;
                        triplets.push((row, u_var(m, c_in), 0.0, Some(slot)));
                    }
                }
                triplets.push((row, o_var(k, c_out), -1.0, None));
                row += 1;
            }
        }
        for k in 1..=n {
            triplets.push((row, speed_var(k), 1.0, None));
            if k > 1 {
                triplets.push((row, speed_var(k - 1), -1.0, None));
            }
            triplets.push((row, u_var(blocking.move_of(k - 1), 0), -ocp.dt, None));
            row += 1;
        }
        let n_eq = row;
        for sign in [1.0, -1.0] {
            for m in 0..moves {
                for c in 0..2 {
                    triplets.push((row, u_var(m, c), sign, None));
                    row += 1;
                }
            }
        }
        for sign in [1.0, -1.0] {
            for k in 1..=n {
                triplets.push((row, o_var(k, OUT_PSI), sign, None));
                triplets.push((row, s_psi_var, -1.0, None));
                row += 1;
            }
        }
        for (side, sign) in [1.0, -1.0].into_iter().enumerate() {
            for k in 1..=n {
                let slot = tube_start + side * n + (k - 1);
                triplets.push((row, o_var(k, OUT_Y), sign, Some(slot)));
                triplets.push((row, s_var, -1.0, None));
                row += 1;
            }
        }
        for slack in [s_var, s_psi_var] {
            triplets.push((row, slack, -1.0, None));
            row += 1;
        }
        let speed_start = tube_start + 2 * n;
        for k in 1..=n {
            triplets.push((row, speed_var(k), -1.0, Some(speed_start + k - 1)));
            row += 1;
        }
        let m = row;
        triplets.sort_by_key(|t| (t.1, t.0));
        let mut colptr = vec![0; nvar + 1];
        let mut rowval = Vec::with_capacity(triplets.len());
        let mut a_values = Vec::with_capacity(triplets.len());
        let mut slot_index = vec![usize::MAX; tube_start + 3 * n];
        for (nz, &(r, c, v, slot)) in triplets.iter().enumerate() {
            colptr[c + 1] += 1;
            rowval.push(r);
            a_values.push(v);
            if let Some(s) = slot {
                slot_index[s] = nz;
            }
        }
        for c in 0..nvar {
            colptr[c + 1] += colptr[c];
        }
        let a = CscMatrix::new(m, nvar, colptr, rowval, a_values.clone());
        let cones = [
            SupportedConeT::ZeroConeT(n_eq),
            SupportedConeT::NonnegativeConeT(m - n_eq),
        ];
        let b = vec![0.0; m];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .expect("the QP structure is valid");
        Self {
            configured_time_limit: solver.settings().time_limit,
            dt: ocp.dt,
            arrays: QpArrays {
                n,
                blocking,
                dt: ocp.dt,
                u_min: ocp.u_min,
                psi_max: ocp.psi_max,
                a_values,
                slot_index,
                g_row_start,
                b,
            },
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
        self.arrays.n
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
        let sol = &self.solver.solution;
        QpOutcome {
            status: sol.status,
            iterations: sol.iterations,
            objective: sol.obj_val,
            residual: sol.r_prim.max(sol.r_dual),
        }
    }

    /// The optimal control of step `k` (k = 0..N-1) of the last solve, `[a_x, delta_f]`.
    pub fn control(&self, k: usize) -> [f64; 2] {
        let x = &self.solver.solution.x;
        let m = self.arrays.blocking.move_of(k);
        [x[u_var(m, 0)], x[u_var(m, 1)]]
    }

    /// The predicted outputs `o_k = [y_k, psi_k]` (k = 1..N) of the last solve.
    pub fn output(&self, k: usize) -> [f64; 2] {
        let x = &self.solver.solution.x;
        let i = self.arrays.o_start() + 2 * (k - 1);
        [x[i], x[i + 1]]
    }

    /// The tube slack of the last solve.
    pub fn slack(&self) -> f64 {
        self.solver.solution.x[self.arrays.o_start() + 2 * self.arrays.n]
    }

    /// The heading slack of the last solve [rad].
    pub fn heading_slack(&self) -> f64 {
        self.solver.solution.x[self.arrays.o_start() + 2 * self.arrays.n + 1]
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
    /// Index of the first output variable (after the 2M move variables).
    fn o_start(&self) -> usize {
        2 * self.blocking.moves()
    }

    /// Writes `data` into A's values and b; no allocation.
    fn write(&mut self, data: &QpData) {
        let (n, blocking) = (self.n, self.blocking);
        for k in 1..=n {
            for m in 0..blocking.moves_before(k) {
                // Steps j < k held by move m act on o_k through E_{k-1-j}.
                let mut e = Matrix2::zeros();
                for j in blocking.steps_of(m).take_while(|&j| j < k) {
                    e += data.markov[k - 1 - j];
                }
                let start = self.g_row_start[k - 1] + 4 * m;
                for c_out in 0..2 {
                    for c_in in 0..2 {
                        self.a_values[self.slot_index[start + 2 * c_out + c_in]] = e[(c_out, c_in)];
                    }
                }
            }
        }
        let b = &mut self.b;
        let mut row = 0;
        for h in data.free.iter().flatten() {
            b[row] = -h;
            row += 1;
        }
        for k in 0..n {
            b[row] = if k == 0 { data.speed } else { 0.0 };
            row += 1;
        }
        for bound in [data.u_hi, data.u_lo.map(|v| -v)] {
            for _ in 0..blocking.moves() {
                b[row] = bound[0];
                b[row + 1] = bound[1];
                row += 2;
            }
        }
        for _ in 0..2 * n {
            b[row] = self.psi_max;
            row += 1;
        }
        let tube_start = self.g_row_start[n];
        for side in 0..2 {
            for (k, band) in data.tube.iter().enumerate() {
                let (coefficient, bound) = match side {
                    0 if band[1] >= TUBE_OFF => (0.0, DROPPED_ROW_BOUND),
                    0 => (1.0, band[1]),
                    _ if band[0] <= -TUBE_OFF => (0.0, DROPPED_ROW_BOUND),
                    _ => (-1.0, -band[0]),
                };
                self.a_values[self.slot_index[tube_start + side * n + k]] = coefficient;
                b[row] = bound;
                row += 1;
            }
        }
        b[row] = 0.0;
        b[row + 1] = 0.0;
        row += 2;
        let speed_start = tube_start + 2 * n;
        for k in 1..=n {
            let implied = data.speed + k as f64 * self.dt * data.u_lo[0] >= self.u_min;
            let (coefficient, bound) = if implied {
                (0.0, DROPPED_ROW_BOUND)
            } else {
                (-1.0, -self.u_min)
            };
            self.a_values[self.slot_index[speed_start + k - 1]] = coefficient;
            b[row] = bound;
            row += 1;
        }
        debug_assert_eq!(row, b.len());
    }
}
