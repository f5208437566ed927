//! The integration tests of kmpc-controller: the QPs against dense references, the active-set
//! backend, the closed loop, NL-MPC, the budget, configuration and no allocation.
//!
//! One test binary for the crate (each binary is linked with thin LTO in the release test
//! build): one module per former test file.

/// Counts each test thread's allocations for the no-allocation tests (`count_allocations`).
#[global_allocator]
static ALLOCATOR: kmpc_alloc_count::CountingAllocator = kmpc_alloc_count::CountingAllocator;

#[path = "common/dense_ocp.rs"]
mod dense_ocp;

mod active_set_reference;
mod budget;
mod closed_loop;
mod condensed_qp;
mod config;
mod kmpc_roll;
mod koopman_prediction;
mod ltr_bound;
mod mismatch;
mod nl_roll;
mod nl_roll_dynamic;
mod nlmpc;
mod nlmpc_active_set;
mod no_alloc;
mod qp_reference;
mod scheduled;
