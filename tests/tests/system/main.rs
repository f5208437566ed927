//! The system tests: the process pair, its faults, validation, configuration and reports (the
//! soak has its own binary, `soak.rs`, so that it has the two cores to itself).
//!
//! One test binary for the crate (each binary is linked with thin LTO in the release test
//! build): one module per former test file.

/// Counts each test thread's allocations for the no-allocation tests (`count_allocations`).
#[global_allocator]
static ALLOCATOR: kmpc_alloc_count::CountingAllocator = kmpc_alloc_count::CountingAllocator;

mod example_replay;
mod fallback;
mod faults_join;
mod faults_kill;
mod faults_validation;
mod pair;
mod pair_config;
mod pair_no_alloc;
mod reports;
