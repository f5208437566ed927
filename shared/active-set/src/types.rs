//! Plain types of the solver's interface: constraint identifiers, sides, working-set entries,
//! the status of a solve and the choice of starting working set.

/// Identifies one constraint of the problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ConstraintId {
    /// The simple bound `lb_i <= x_i <= ub_i` on variable `i` (its row is `e_i'`, never formed).
    Bound(usize),
    /// The general row `bl_i <= a_i'x <= bu_i` (row `i` of `A`).
    Row(usize),
}

/// Which side of a two-sided constraint holds with equality.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// The lower side (`x_i = lb_i` or `a_i'x = bl_i`); its multiplier is `<= 0`.
    Lower,
    /// The upper side (`x_i = ub_i` or `a_i'x = bu_i`); its multiplier is `>= 0`.
    Upper,
    /// An equality (`lb_i == ub_i` or `bl_i == bu_i`); its multiplier is free. On input any side
    /// given for an equality constraint is read as `Equal`.
    Equal,
}

/// One entry of a working set: a constraint held at one of its sides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Active {
    /// The constraint.
    pub id: ConstraintId,
    /// The side at which it holds.
    pub side: Side,
}

impl Active {
    /// The simple bound on `x_i` at `side`.
    pub fn bound(i: usize, side: Side) -> Self {
        Self {
            id: ConstraintId::Bound(i),
            side,
        }
    }

    /// General row `i` at `side`.
    pub fn row(i: usize, side: Side) -> Self {
        Self {
            id: ConstraintId::Row(i),
            side,
        }
    }
}

/// Outcome of a solve. Only [`Status::Solved`] claims optimality.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(C)]
pub enum Status {
    /// No solve has run since the data last changed.
    Unsolved = 0,
    /// KKT conditions hold within `primal_tol` / `dual_tol` (and, with proximal iterations,
    /// `proximal_tol`).
    Solved = 1,
    /// The problem is primally infeasible: a violated constraint could not be added because it
    /// depends on the working set and no working-set multiplier blocks the dual ray (DAQP's
    /// certificate; the dual is unbounded).
    PrimalInfeasible = 2,
    /// `max_iter` active-set iterations (or `max_proximal_iter` outer iterations) ran out; the
    /// iterate is not optimal.
    MaxIterations = 3,
    /// The time budget or deadline passed; the iterate is not optimal.
    TimeLimit = 4,
    /// The iteration converged, but a constraint that was set aside as consistent with the
    /// working set up to rounding (a dependent addition with no blocking multiplier and a
    /// violation within `primal_tol` scaled by the sides involved) is violated by more than
    /// `primal_tol` at the final `x`: the working set is (numerically) optimal but `x` is not
    /// accurate to `primal_tol`. Happens only when `cond(H) cond(A_W)^2` nears `1/eps_mach`;
    /// [`crate::Solver::max_violation`] says by how much.
    Inaccurate = 6,
    /// A NaN or infinity appeared in the iterate, or an infeasibility certificate failed its
    /// check in the original coordinates (a dependence seen only through an ill-conditioned
    /// factor); the iterate is not optimal.
    NumericalError = 5,
}

/// Working set a solve starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start<'a> {
    /// The empty working set (equality constraints are added first).
    Cold,
    /// The final working set of the previous solve on this solver.
    Previous,
    /// A working set given by the caller (for example the previous one, shifted). Entries that
    /// are duplicated, at an infinite side, or linearly dependent on earlier entries are dropped;
    /// entries that are dual-infeasible leave in the first iterations.
    Given(&'a [Active]),
}
