//! The one description of the OCP's rows (Sec. IV): which blocks a QP form has, in which order,
//! how many rows each has as a function of N and the number of moves M, their cone, and what
//! each inequality row says (its terms in the OCP's variables and its bound).
//!
//! The load-transfer bound of the roll-aware formulations (issue #21, `ocp.ltr_max`) adds its
//! blocks only when the OCP has it ([`OcpRows::has_ltr`]): without it every block count, row and
//! variable is the planar OCP's.
//!
//! Every QP asks this module for its rows instead of counting by hand: the semi-condensed QP
//! ([`super::SemiCondensedQp`]), the NL-MPC subproblem ([`crate::nlmpc::subproblem`]) and the
//! dense condensed QP ([`super::condensed`]). The inequality rows read `a'w <= b` in terms of
//! [`Var`]s; a QP maps each [`Var`] to its own variable (or, condensed, eliminates it).

use super::{QpData, LTR_AXLES, LTR_OUTPUTS, OUT_PSI, OUT_Y, TUBE_OFF};
use std::ops::Range;

/// A block of rows of the OCP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Block {
    /// `2N` prediction equalities `G u - o = -h` (semi-condensed QP).
    Prediction,
    /// `4N` LTR prediction equalities `G_L u - l = -h_L`, row `4(k - 1) + c` (semi-condensed
    /// QP, with the LTR bound only; `c` as in [`Var::Ltr`]).
    LtrPrediction,
    /// `N` speed-chain equalities `U_k - U_{k-1} - dt a_x,k-1 = 0`, `U_0 = U_c`.
    SpeedChain,
    /// `NZ N` linearised shooting equalities `z_{k+1} - A_k z_k - B_k u_k = c_k` (NL-MPC, `NZ`
    /// the shooting state's size, [`Form::Shooting`]).
    Dynamics,
    /// `4N` linearised LTR definitions `l_k,c - C z - D u = L - C zb - D ub` (NL-MPC on a roll
    /// model, with the LTR bound only; `c` as in [`Var::Ltr`]).
    LtrDefinition,
    /// `2M` upper control bounds (24)-(25): `u_m,c <= u_hi,c`, row `2m + c`.
    ControlUpper,
    /// `2M` lower control bounds (24)-(25): `-u_m,c <= -u_lo,c`, row `2m + c`.
    ControlLower,
    /// `N` heading bounds (26): `psi_k - s_psi <= psi_max`, row `k - 1`.
    HeadingUpper,
    /// `N` heading bounds (26): `-psi_k - s_psi <= psi_max`.
    HeadingLower,
    /// `4N` load-transfer bounds `l_k,c - s_L <= ltr_max`, row `4(k - 1) + c` (with the LTR
    /// bound only; `c` as in [`Var::Ltr`]); relative to the axle loads
    /// ([`OcpRows::with_ltr_load`]) `l_k,c - s_L - ltr_max kappa_axle a_x,k-1 <= ltr_max`.
    LtrUpper,
    /// `4N` load-transfer bounds `-l_k,c - s_L <= ltr_max` (with the same axle-load term).
    LtrLower,
    /// `N` tube rows (27): `y_k - s <= y_hi,k`.
    TubeUpper,
    /// `N` tube rows (27): `-y_k - s <= -y_lo,k`.
    TubeLower,
    /// `2` slack signs: `-s <= 0`, `-s_psi <= 0` (and `-s_L <= 0` with the LTR bound).
    SlackSigns,
    /// `N` speed bounds `-U_k <= -u_min`.
    SpeedBounds,
}

/// The cone of a block's rows (Clarabel's zero or nonnegative cone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cone {
    /// `a'w = b`.
    Equality,
    /// `a'w <= b`.
    Inequality,
}

/// The inequality blocks every form shares, in their order.
const INEQUALITIES: [Block; 10] = [
    Block::ControlUpper,
    Block::ControlLower,
    Block::HeadingUpper,
    Block::HeadingLower,
    Block::LtrUpper,
    Block::LtrLower,
    Block::TubeUpper,
    Block::TubeLower,
    Block::SlackSigns,
    Block::SpeedBounds,
];

impl Block {
    /// Number of rows in `form` for `n` steps and `moves` control moves, `ltr` when the OCP has
    /// the load-transfer bound.
    pub fn count(self, form: Form, n: usize, moves: usize, ltr: bool) -> usize {
        let with_ltr = |rows| if ltr { rows } else { 0 };
        match self {
            Block::Prediction => 2 * n,
            Block::LtrPrediction | Block::LtrDefinition | Block::LtrUpper | Block::LtrLower => {
                with_ltr(LTR_OUTPUTS * n)
            }
            Block::SpeedChain => n,
            Block::Dynamics => form.shooting_states() * n,
            Block::ControlUpper | Block::ControlLower => 2 * moves,
            Block::HeadingUpper | Block::HeadingLower => n,
            Block::TubeUpper | Block::TubeLower | Block::SpeedBounds => n,
            Block::SlackSigns => 2 + usize::from(ltr),
        }
    }

    /// Rows per prediction step of a per-step block (heading, LTR, tube, speed): how far a
    /// working set shifts per step; 0 for the others.
    pub fn rows_per_step(self) -> usize {
        match self {
            Block::HeadingUpper
            | Block::HeadingLower
            | Block::TubeUpper
            | Block::TubeLower
            | Block::SpeedBounds => 1,
            Block::LtrUpper | Block::LtrLower => LTR_OUTPUTS,
            _ => 0,
        }
    }

    /// The block's cone.
    pub fn cone(self) -> Cone {
        match self {
            Block::Prediction
            | Block::LtrPrediction
            | Block::LtrDefinition
            | Block::SpeedChain
            | Block::Dynamics => Cone::Equality,
            _ => Cone::Inequality,
        }
    }

    /// True for the blocks that bound one variable each (control bounds, slack signs): a dense
    /// solver keeps them as simple bounds `lb <= x <= ub` instead of rows.
    pub fn is_simple_bound(self) -> bool {
        matches!(
            self,
            Block::ControlUpper | Block::ControlLower | Block::SlackSigns
        )
    }
}

/// The QP forms of the OCP, each with its list of blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    /// Variables `[u, o, (l,) s, s_psi, (s_L,) U]`; equalities: prediction (and LTR prediction),
    /// speed chain ([`super::semi`]).
    SemiCondensed,
    /// Variables `[u, z, (l,) s, s_psi (, s_L)]`; equalities: the shooting dynamics (and the
    /// LTR definitions) (NL-MPC), `states` rows per step (the shooting state's size).
    Shooting {
        /// Size of the shooting state `z_k`.
        states: usize,
    },
    /// Variables `[u, s, s_psi (, s_L)]`: outputs, LTRs and speeds eliminated; only the general
    /// rows (heading, LTR, tube, speed) are rows, the simple bounds are variable bounds
    /// ([`super::condensed`]).
    Condensed,
}

impl Form {
    /// Size of the shooting state: the dynamics rows per step ([`Form::Shooting`]; 0 in the
    /// forms without them).
    pub fn shooting_states(self) -> usize {
        match self {
            Form::Shooting { states } => states,
            Form::SemiCondensed | Form::Condensed => 0,
        }
    }

    /// The form's row blocks, in row order (equalities first).
    pub fn blocks(self) -> &'static [Block] {
        const SEMI: [Block; 13] = [
            Block::Prediction,
            Block::LtrPrediction,
            Block::SpeedChain,
            INEQUALITIES[0],
            INEQUALITIES[1],
            INEQUALITIES[2],
            INEQUALITIES[3],
            INEQUALITIES[4],
            INEQUALITIES[5],
            INEQUALITIES[6],
            INEQUALITIES[7],
            INEQUALITIES[8],
            INEQUALITIES[9],
        ];
        const SHOOTING: [Block; 12] = [
            Block::Dynamics,
            Block::LtrDefinition,
            INEQUALITIES[0],
            INEQUALITIES[1],
            INEQUALITIES[2],
            INEQUALITIES[3],
            INEQUALITIES[4],
            INEQUALITIES[5],
            INEQUALITIES[6],
            INEQUALITIES[7],
            INEQUALITIES[8],
            INEQUALITIES[9],
        ];
        const CONDENSED: [Block; 7] = [
            Block::HeadingUpper,
            Block::HeadingLower,
            Block::LtrUpper,
            Block::LtrLower,
            Block::TubeUpper,
            Block::TubeLower,
            Block::SpeedBounds,
        ];
        match self {
            Form::SemiCondensed => &SEMI,
            Form::Shooting { .. } => &SHOOTING,
            Form::Condensed => &CONDENSED,
        }
    }
}

/// A variable of the OCP, independent of any QP's layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Var {
    /// Component `c` (0: a_x, 1: delta_f) of control move `m`.
    Control(usize, usize),
    /// Output `c` ([`OUT_Y`], [`OUT_PSI`]) of step `k = 1..N`.
    Output(usize, usize),
    /// Speed `U_k`, `k = 1..N`.
    Speed(usize),
    /// Tube slack `s`.
    Slack,
    /// Heading slack `s_psi`.
    HeadingSlack,
    /// LTR output `c` of step `k = 1..N` (with the LTR bound only): `c = 2 sample + axle`, the
    /// axle's (0 front, 1 rear) LTR at the step's start `(k - 1) dt` (sample 0) or end `k dt`
    /// (sample 1), both under the step's control `u_{k-1}` ([`super::LTR_OUTPUTS`]).
    Ltr(usize, usize),
    /// LTR slack `s_L` (with the LTR bound only).
    LtrSlack,
}

/// The slack variables in their order (tube, heading, LTR): the order of their cost entries
/// ([`super::cost::CostDiagonal::slack`]), of the slack-sign rows and of every QP's slacks. The
/// LTR slack exists with the bound only ([`OcpRows::slacks`]).
pub const SLACKS: [Var; 3] = [Var::Slack, Var::HeadingSlack, Var::LtrSlack];

impl Var {
    /// The position of a slack in [`SLACKS`]; `None` for the other variables.
    pub fn slack_index(self) -> Option<usize> {
        SLACKS.iter().position(|&v| v == self)
    }
}

/// One term `coef * var` of an inequality row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    /// The variable.
    pub var: Var,
    /// Its coefficient (+-1, or `-ltr_max kappa` for the axle-load term of an LTR row).
    pub coef: f64,
    /// True when a QP may zero the coefficient to drop the row (tube, speed bounds), so a
    /// sparse QP gives it an updatable slot.
    pub droppable: bool,
}

/// An inequality row `terms' w <= bound`: one variable term, possibly a slack term and, in an
/// LTR row relative to the axle loads ([`super::LtrRows::FromConfig`]), the load's term in the
/// step's acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// The first term (the bounded variable).
    pub first: Term,
    /// The slack term, if any (coefficient -1).
    pub second: Option<Term>,
    /// The axle-load term `-ltr_max kappa_axle a_x` of an LTR row, if any.
    pub load: Option<Term>,
}

impl Row {
    /// The row's terms in order.
    pub fn terms(&self) -> impl Iterator<Item = Term> {
        std::iter::once(self.first)
            .chain(self.second)
            .chain(self.load)
    }

    /// `a'w` with `value(var)` the variable's value: the sum of `coef * w` over the terms.
    pub fn value(&self, value: impl Fn(Var) -> f64) -> f64 {
        self.terms().map(|t| t.coef * value(t.var)).sum()
    }
}

/// The bound of an inequality row and whether the row can be active at all.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowBound {
    /// The right-hand side `b` of `a'w <= b`.
    pub value: f64,
    /// False for a tube row outside every gate window and a speed bound the control bounds
    /// imply (`U_c + k dt a_x,min >= u_min`): a QP may drop it (zero coefficient, or an infinite
    /// side).
    pub active: bool,
}

/// The rows of one QP form for N steps and M moves: block offsets computed once.
#[derive(Debug, Clone)]
pub struct OcpRows {
    form: Form,
    n: usize,
    moves: usize,
    /// First row of each block of `form.blocks()`, and the row count at the end.
    starts: Vec<usize>,
    /// Prediction step [s] (for the implied speed bounds).
    dt: f64,
    psi_max: f64,
    u_min: f64,
    /// The load-transfer bound, when the OCP has it.
    ltr_max: Option<f64>,
    /// The axle-load terms of the LTR rows, when their outputs are relative to the axle loads.
    ltr_load: Option<LtrLoad>,
}

/// The axle loads an LTR row's outputs are relative to: `1 + kappa_i a_x` with the acceleration
/// of the move each step applies.
#[derive(Debug, Clone)]
struct LtrLoad {
    /// `[kappa_f, kappa_r]` [s^2/m].
    kappa: [f64; 2],
    /// The move of each step `j = 0..N-1`.
    move_of_step: Vec<usize>,
}

impl OcpRows {
    /// The rows of `form` for `n` steps and `moves` moves with the OCP's `dt`, `psi_max`,
    /// `u_min` and load-transfer bound (`ocp.ltr_bound()`: a formulation that predicts no LTR
    /// passes [`crate::config::OcpConfig::without_ltr`]).
    pub fn new(form: Form, n: usize, moves: usize, ocp: &crate::config::OcpConfig) -> Self {
        let ltr_max = ocp.ltr_bound();
        let mut starts = vec![0];
        for b in form.blocks() {
            starts.push(starts[starts.len() - 1] + b.count(form, n, moves, ltr_max.is_some()));
        }
        debug_assert!(form
            .blocks()
            .windows(2)
            .all(|w| w[0].cone() == Cone::Equality || w[1].cone() == Cone::Inequality));
        Self {
            form,
            n,
            moves,
            starts,
            dt: ocp.dt,
            psi_max: ocp.psi_max,
            u_min: ocp.u_min,
            ltr_max,
            ltr_load: None,
        }
    }

    /// The rows with the LTR outputs relative to the axle loads of `ltr`
    /// ([`super::LtrRows::FromConfig`]): `+-l_k,c - s_L - ltr_max kappa_axle a_x,k-1 <= ltr_max`,
    /// the acceleration that of the move `blocking` gives step `k - 1`. Unchanged without the
    /// bound or with a zero sensitivity.
    pub fn with_ltr_load(
        mut self,
        ltr: super::LtrRows,
        blocking: &crate::moves::MoveBlocking,
    ) -> Self {
        let kappa = ltr.load_sensitivity();
        if self.has_ltr() && kappa != [0.0; 2] {
            self.ltr_load = Some(LtrLoad {
                kappa,
                move_of_step: (0..self.n).map(|j| blocking.move_of(j)).collect(),
            });
        }
        self
    }

    /// True when the OCP has the load-transfer bound (its LTR blocks, variables and slack).
    pub fn has_ltr(&self) -> bool {
        self.ltr_max.is_some()
    }

    /// Number of slack variables: tube, heading and, with the LTR bound, LTR.
    pub fn slacks(&self) -> usize {
        2 + usize::from(self.has_ltr())
    }

    /// Rows of `block` in this form's shape (also for a block the form keeps as simple bounds).
    pub fn count(&self, block: Block) -> usize {
        block.count(self.form, self.n, self.moves, self.has_ltr())
    }

    /// The form.
    pub fn form(&self) -> Form {
        self.form
    }

    /// Prediction steps N.
    pub fn steps(&self) -> usize {
        self.n
    }

    /// Control moves M.
    pub fn moves(&self) -> usize {
        self.moves
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.starts[self.starts.len() - 1]
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of equality rows (they come first).
    pub fn equalities(&self) -> usize {
        self.blocks()
            .filter(|(b, _)| b.cone() == Cone::Equality)
            .map(|(_, r)| r.len())
            .sum()
    }

    /// The blocks with their row ranges, in order.
    pub fn blocks(&self) -> impl Iterator<Item = (Block, Range<usize>)> + '_ {
        self.form
            .blocks()
            .iter()
            .enumerate()
            .map(|(i, &b)| (b, self.starts[i]..self.starts[i + 1]))
    }

    /// The inequality blocks with their row ranges, in order.
    pub fn inequality_blocks(&self) -> impl Iterator<Item = (Block, Range<usize>)> + '_ {
        self.blocks().filter(|(b, _)| b.cone() == Cone::Inequality)
    }

    /// The rows of `block`.
    ///
    /// # Panics
    /// If the form has no such block.
    pub fn rows(&self, block: Block) -> Range<usize> {
        self.blocks()
            .find(|(b, _)| *b == block)
            .map(|(_, r)| r)
            .expect("the form has the block")
    }

    /// Row `i` of the inequality `block` (`i` from 0 within the block).
    pub fn row(&self, block: Block, i: usize) -> Row {
        let term = |var, coef| Term {
            var,
            coef,
            droppable: false,
        };
        let slack = |var| Some(term(var, -1.0));
        let k = i + 1;
        let (first, second) = match block {
            Block::ControlUpper => (term(Var::Control(i / 2, i % 2), 1.0), None),
            Block::ControlLower => (term(Var::Control(i / 2, i % 2), -1.0), None),
            Block::HeadingUpper => (term(Var::Output(k, OUT_PSI), 1.0), slack(Var::HeadingSlack)),
            Block::HeadingLower => (
                term(Var::Output(k, OUT_PSI), -1.0),
                slack(Var::HeadingSlack),
            ),
            Block::LtrUpper | Block::LtrLower => {
                let sign = if block == Block::LtrUpper { 1.0 } else { -1.0 };
                let (k, c) = (i / LTR_OUTPUTS + 1, i % LTR_OUTPUTS);
                let load = self.ltr_load.as_ref().map(|l| {
                    let limit = self.ltr_max.expect("LTR rows exist with the bound only");
                    term(
                        Var::Control(l.move_of_step[k - 1], 0),
                        -limit * l.kappa[c % LTR_AXLES],
                    )
                });
                return Row {
                    first: term(Var::Ltr(k, c), sign),
                    second: slack(Var::LtrSlack),
                    load,
                };
            }
            Block::TubeUpper | Block::TubeLower => {
                let sign = if block == Block::TubeUpper { 1.0 } else { -1.0 };
                let mut t = term(Var::Output(k, OUT_Y), sign);
                t.droppable = true;
                (t, slack(Var::Slack))
            }
            Block::SlackSigns => {
                let var = SLACKS[i];
                (term(var, -1.0), None)
            }
            Block::SpeedBounds => {
                let mut t = term(Var::Speed(k), -1.0);
                t.droppable = true;
                (t, None)
            }
            Block::Prediction
            | Block::LtrPrediction
            | Block::LtrDefinition
            | Block::SpeedChain
            | Block::Dynamics => unreachable!("Row describes inequality rows only"),
        };
        Row {
            first,
            second,
            load: None,
        }
    }

    /// The bound of row `i` of the inequality `block` for the data of one solve (control bounds
    /// (24)-(25), `psi_max` (26), tube (27), `u_min`).
    pub fn bound(&self, block: Block, i: usize, data: &QpData) -> RowBound {
        let active = |value| RowBound {
            value,
            active: true,
        };
        match block {
            Block::ControlUpper => active(data.u_hi[i % 2]),
            Block::ControlLower => active(-data.u_lo[i % 2]),
            Block::HeadingUpper | Block::HeadingLower => active(self.psi_max),
            Block::LtrUpper | Block::LtrLower => {
                active(self.ltr_max.expect("LTR rows exist with the bound only"))
            }
            Block::TubeUpper => RowBound {
                value: data.tube[i][1],
                active: data.tube[i][1] < TUBE_OFF,
            },
            Block::TubeLower => RowBound {
                value: -data.tube[i][0],
                active: data.tube[i][0] > -TUBE_OFF,
            },
            Block::SlackSigns => active(0.0),
            Block::SpeedBounds => {
                let k = i + 1;
                // Implied: U_k >= U_c + k dt a_x,min >= u_min.
                let implied = data.speed + k as f64 * self.dt * data.u_lo[0] >= self.u_min;
                RowBound {
                    value: -self.u_min,
                    active: !implied,
                }
            }
            Block::Prediction
            | Block::LtrPrediction
            | Block::LtrDefinition
            | Block::SpeedChain
            | Block::Dynamics => unreachable!("RowBound describes inequality rows only"),
        }
    }
}

/// A QP's map from the OCP's [`Var`]s to its variable indices.
pub trait VarIndex {
    /// Index of `var` in the QP's variable vector.
    fn index(&self, var: Var) -> usize;
}

impl OcpRows {
    /// Pushes every inequality row's entries into `a`, the variables mapped by `vars`. A
    /// droppable term gets the slot key `slot_base + row` when `slot_base` is given.
    pub fn push_inequalities(
        &self,
        vars: &impl VarIndex,
        a: &mut super::csc::CscBuilder,
        slot_base: Option<usize>,
    ) {
        for (block, range) in self.inequality_blocks() {
            for (i, row) in range.enumerate() {
                let r = self.row(block, i);
                for t in r.terms() {
                    let key = slot_base.filter(|_| t.droppable).map(|base| base + row);
                    a.push_opt(row, vars.index(t.var), t.coef, key);
                }
            }
        }
    }

    /// Writes every inequality row's bound into `b` (no row dropped). No allocation.
    pub fn write_bounds_kept(&self, data: &QpData, b: &mut [f64]) {
        self.write_bounds(data, b, None::<fn(usize, f64)>);
    }

    /// Writes every inequality row's bound into `b`, dropping the inactive rows: their
    /// droppable coefficient is set to 0 by `set_coef(row, 0)` and their bound to
    /// [`super::DROPPED_ROW_BOUND`] (`-s <= 1` or `0 <= 1`: the sparsity stays fixed, the row has
    /// no effect); an active droppable row gets its coefficient back. No allocation.
    pub fn write_bounds_dropping(
        &self,
        data: &QpData,
        b: &mut [f64],
        set_coef: impl FnMut(usize, f64),
    ) {
        self.write_bounds(data, b, Some(set_coef));
    }

    fn write_bounds<F: FnMut(usize, f64)>(
        &self,
        data: &QpData,
        b: &mut [f64],
        mut drop: Option<F>,
    ) {
        for (block, range) in self.inequality_blocks() {
            for (i, row) in range.enumerate() {
                let bound = self.bound(block, i, data);
                let first = self.row(block, i).first;
                b[row] = match drop.as_mut() {
                    Some(set_coef) if first.droppable => {
                        if bound.active {
                            set_coef(row, first.coef);
                            bound.value
                        } else {
                            set_coef(row, 0.0);
                            super::DROPPED_ROW_BOUND
                        }
                    }
                    _ => bound.value,
                };
            }
        }
    }
}
