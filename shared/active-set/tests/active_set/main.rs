//! The integration tests of kmpc-active-set: KKT checks on random and MPC-shaped QPs against
//! Clarabel, special cases, errors, warm starts and limits, no allocation.
//!
//! One test binary for the crate (each binary is linked with thin LTO in the release test
//! build): one module per former test file.

/// Counts each test thread's allocations for the no-allocation tests (`count_allocations`).
#[global_allocator]
static ALLOCATOR: kmpc_alloc_count::CountingAllocator = kmpc_alloc_count::CountingAllocator;

mod common;

mod errors;
mod mpc_shaped;
mod no_alloc;
mod random_kkt;
mod special;
mod warm_limits;
