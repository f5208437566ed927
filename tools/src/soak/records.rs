//! The soak's raw material: the records the two processes streamed into the run directory
//! (`controller-cycles.csv`, `plant-plans.csv`, `maneuvers.csv`) and the resident-memory samples
//! the launcher took, read back by the types the processes wrote them with.

use anyhow::Result;
use kmpc_link::record::cycles_file_name;
use kmpc_link::run_dir::read_csv;
use std::path::Path;

/// One controller cycle (`controller-cycles.csv`).
pub use kmpc_link::record::CycleRecord as Cycle;
/// One maneuver's result, as the plant wrote it (`maneuvers.csv`).
pub use kmpc_link::record::ManeuverRecord as ManeuverRow;
/// One plan the plant took (`plant-plans.csv`).
pub use kmpc_link::record::PlanEvent as PlanTaken;

/// What `/proc` says at one instant: resident memory of both processes, and the time the
/// hypervisor took from their two cores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcSample {
    /// Seconds since the soak started.
    pub t_s: f64,
    /// VmRSS of the plant and the controller [KiB].
    pub rss_kib: [u64; 2],
    /// VmHWM (peak resident) of the plant and the controller [KiB].
    pub hwm_kib: [u64; 2],
    /// Steal time so far of the plant's and the controller's core [s] (`None` when not pinned
    /// or not reported): time the virtual machine's vCPU wanted to run but the host ran
    /// something else, which no scheduling inside the machine can prevent.
    pub steal_s: Option<[f64; 2]>,
    /// The controller instance sampled (0 the first start, N the N-th restart).
    pub instance: u32,
}

/// Steal time so far of CPUs `cores` [s], from the per-CPU lines of `/proc/stat` (the eighth
/// number, in `USER_HZ` ticks).
pub fn read_steal(cores: [usize; 2]) -> Option<[f64; 2]> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    let steal = |core: usize| {
        let name = format!("cpu{core}");
        let line = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(&name))?;
        let ticks: u64 = line.split_whitespace().nth(8)?.parse().ok()?;
        Some(ticks as f64 / hz)
    };
    Some([steal(cores[0])?, steal(cores[1])?])
}

/// `VmRSS` and `VmHWM` of process `pid` [KiB], from `/proc/<pid>/status`.
pub fn read_rss(pid: u32) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next()?.parse().ok())
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// `controller-cycles.csv` of `dir`.
pub fn read_cycles(dir: &Path) -> Result<Vec<Cycle>> {
    Ok(read_csv(&dir.join(cycles_file_name(0)))?)
}

/// `plant-plans.csv` of `dir`.
pub fn read_plans(dir: &Path) -> Result<Vec<PlanTaken>> {
    Ok(read_csv(&dir.join("plant-plans.csv"))?)
}

/// `maneuvers.csv` of `dir`.
pub fn read_maneuvers(dir: &Path) -> Result<Vec<ManeuverRow>> {
    Ok(read_csv(&dir.join("maneuvers.csv"))?)
}

/// States the controller never received, per cycle: the gap in the answered sequence numbers
/// less the states it drained unanswered (`skipped`). Exact when every cycle is in the records.
pub fn lost_states(cycles: &[Cycle]) -> Vec<u64> {
    let mut next = 0u64;
    cycles
        .iter()
        .map(|c| {
            let gap = c.cycle.saturating_sub(next);
            next = c.cycle + 1;
            gap.saturating_sub(c.skipped)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cycle(seq: u64, skipped: u64) -> Cycle {
        Cycle {
            maneuver: 0,
            cycle: seq,
            published_ns: 0,
            t: 0.0,
            ipc_ns: 0,
            found_by: kmpc_link::ipc::FoundBy::Event,
            solve_ns: 0,
            response_ns: 0,
            status: 0,
            iterations: 0,
            missed: false,
            skipped,
            sched_alpha_f: None,
            sched_cr: None,
        }
    }

    #[test]
    fn lost_states_are_gaps_not_explained_by_skipped_states() {
        // 0, 1, then 4 with 2 and 3 skipped: nothing lost; then 8 with one of 5..7 skipped: 2.
        let cycles = [cycle(0, 0), cycle(1, 0), cycle(4, 2), cycle(8, 1)];
        assert_eq!(lost_states(&cycles), vec![0, 0, 0, 2]);
        assert_eq!(
            lost_states(&[cycle(0, 0), cycle(1, 0), cycle(3, 1)]),
            vec![0, 0, 0]
        );
    }
}
