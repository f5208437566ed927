//! Typed errors: one enum for settings, one for problem data, one for a solve's inputs.

use thiserror::Error;

/// A field of [`crate::Settings`] is out of range.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum SettingsError {
    /// A tolerance is not finite and positive.
    #[error("setting {field} must be finite and positive, got {value}")]
    NotPositive {
        /// Name of the field.
        field: &'static str,
        /// Value given.
        value: f64,
    },
    /// `pivot_tol` must be below 1 (it is a relative measure).
    #[error("setting pivot_tol must be below 1, got {0}")]
    PivotTolTooLarge(f64),
    /// `proximal_eps` must be finite and non-negative.
    #[error("setting proximal_eps must be finite and >= 0, got {0}")]
    NegativeProximalEps(f64),
    /// A setup-only field was changed after the solver was built.
    #[error("setting {field} is fixed at set-up; build a new solver to change it")]
    SetupOnly {
        /// Name of the field.
        field: &'static str,
    },
    /// An iteration cap or interval is zero.
    #[error("setting {field} must be at least 1")]
    ZeroCap {
        /// Name of the field.
        field: &'static str,
    },
}

/// Problem data refused by a `set_*` method of [`crate::Solver`]; the previous data are kept
/// only where the error says so (see each method).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum DataError {
    /// A slice has the wrong length.
    #[error("{what} has length {found}, expected {expected}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Length the solver was sized for.
        expected: usize,
        /// Length given.
        found: usize,
    },
    /// An entry is NaN (or infinite where only finite values are allowed).
    #[error("{what}[{index}] is not finite ({value})")]
    NotFinite {
        /// Which argument.
        what: &'static str,
        /// Flat index of the entry (row-major for matrices).
        index: usize,
        /// The value.
        value: f64,
    },
    /// A simple bound with `lb_i > ub_i`, `lb_i = +inf` or `ub_i = -inf`.
    #[error("bound {index} is empty: lb = {lower} > ub = {upper}")]
    InconsistentBounds {
        /// Index of the variable.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// A general row with `bl_i > bu_i`, `bl_i = +inf` or `bu_i = -inf`.
    #[error("row {index} is empty: bl = {lower} > bu = {upper}")]
    InconsistentRowBounds {
        /// Index of the row.
        index: usize,
        /// Its lower side.
        lower: f64,
        /// Its upper side.
        upper: f64,
    },
    /// The Cholesky factorisation of `H + eps I` met a non-positive pivot.
    #[error("H + eps I is not positive definite: pivot {pivot} at column {column}")]
    NotPositiveDefinite {
        /// Column of the failing pivot.
        column: usize,
        /// Value of the pivot before the square root.
        pivot: f64,
    },
    /// A supplied factor `R` has a non-positive or non-finite diagonal entry.
    #[error("factor R has diagonal {value} at {index}; it must be finite and positive")]
    BadFactor {
        /// Diagonal index.
        index: usize,
        /// The entry.
        value: f64,
    },
}

/// A solve refused before it started (nothing was changed).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum SolveError {
    /// No Hessian (or factor) has been set since the solver was built.
    #[error("no Hessian has been set: call set_hessian or set_hessian_factor first")]
    NoHessian,
    /// A warm-start entry names a bound or row that does not exist.
    #[error("warm start entry {position} names {what} {index}, but there are only {count}")]
    WarmStartIndex {
        /// Position in the warm-start slice.
        position: usize,
        /// `"bound"` or `"row"`.
        what: &'static str,
        /// Index given.
        index: usize,
        /// Number of bounds or rows.
        count: usize,
    },
}
