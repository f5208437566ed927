//! The dense condensed QP (placeholder, filled in part 2).
