//! Block-Toeplitz products (placeholder, filled in part 2).
