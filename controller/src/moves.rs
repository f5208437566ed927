//! Move blocking: which prediction step's control is which free control move of the QP.
//!
//! The first `free_moves` steps each have their own move (the near-term resolution the closed
//! loop needs: only the first T_update of a plan is applied); after them each move holds
//! `move_block` consecutive steps, the last move possibly shorter. `move_block = 1` leaves every
//! step free (the paper's OCP, whatever `free_moves` is).

use crate::config::OcpConfig;
use std::ops::Range;

/// The step-to-move map of one horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MoveBlocking {
    steps: usize,
    free: usize,
    block: usize,
}

impl MoveBlocking {
    /// The blocking of `ocp` (`ocp.free_moves`, `ocp.move_block`) over `steps` prediction steps.
    pub fn new(ocp: &OcpConfig, steps: usize) -> Self {
        Self::with(steps, ocp.free_moves, ocp.move_block)
    }

    /// `free` single-step moves, then moves of `block` steps, over `steps` steps.
    ///
    /// # Panics
    /// If `block` is 0 (the configuration refuses it).
    pub fn with(steps: usize, free: usize, block: usize) -> Self {
        assert!(
            block >= 1,
            "MoveBlocking::with: move_block must be at least 1"
        );
        Self {
            steps,
            free: if block == 1 { steps } else { free.min(steps) },
            block,
        }
    }

    /// Number of prediction steps N.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Number of free control moves M.
    pub fn moves(&self) -> usize {
        self.free + (self.steps - self.free).div_ceil(self.block)
    }

    /// The move that step `j` (j = 0..N-1) applies.
    pub fn move_of(&self, j: usize) -> usize {
        if j < self.free {
            j
        } else {
            self.free + (j - self.free) / self.block
        }
    }

    /// The steps that move `m` holds.
    pub fn steps_of(&self, m: usize) -> Range<usize> {
        if m < self.free {
            m..m + 1
        } else {
            let start = self.free + (m - self.free) * self.block;
            start..(start + self.block).min(self.steps)
        }
    }

    /// Number of moves that start before step `k` (k = 1..N): those the output `o_k` depends on.
    pub fn moves_before(&self, k: usize) -> usize {
        self.move_of(k - 1) + 1
    }
}
