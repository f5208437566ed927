//! The soak's raw material: the records the two processes streamed into the run directory
//! (`controller-cycles.csv`, `plant-plans.csv`, `maneuvers.csv`) and the resident-memory samples
//! the launcher took, read back by column name.

use anyhow::{bail, Context, Result};
use std::collections::HashMap;
use std::path::Path;

/// One controller cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// Maneuver index.
    pub maneuver: u64,
    /// State sequence number answered.
    pub cycle: u64,
    /// Plan published (monotonic clock) [ns].
    pub published_ns: u64,
    /// State published -> received [ns].
    pub ipc_ns: u64,
    /// Solve time [ns].
    pub solve_ns: u64,
    /// State published -> plan published [ns].
    pub response_ns: u64,
    /// Past the deadline.
    pub missed: bool,
    /// Older states drained unanswered to answer this one.
    pub skipped: u64,
}

/// One plan the plant took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanTaken {
    /// Received (monotonic clock) [ns].
    pub received_ns: u64,
    /// State published -> plan received at the plant [ns].
    pub end_to_end_ns: u64,
}

/// One maneuver's result, as the plant wrote it.
#[derive(Debug, Clone, PartialEq)]
pub struct ManeuverRow {
    /// Index in the sequence.
    pub index: u64,
    /// L_OBS1 [m].
    pub l_obs1: f64,
    /// U0 [m/s].
    pub u0: f64,
    /// Passed.
    pub passed: bool,
    /// Ended (monotonic clock) [ns].
    pub end_ns: u64,
    /// The plant's real-time steps in it that woke more than a step late.
    pub step_overruns: u64,
    /// The verdict in words (`interrupted` for a maneuver cut short).
    pub verdict: String,
}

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

/// The rows of a CSV file with a header, each as a map from column name to text.
fn read_table(path: &Path) -> Result<Vec<HashMap<String, String>>> {
    let mut reader = csv::Reader::from_path(path)
        .with_context(|| format!("cannot read {} (did the process start?)", path.display()))?;
    let header: Vec<String> = reader
        .headers()
        .with_context(|| format!("{}: no header", path.display()))?
        .iter()
        .map(str::to_string)
        .collect();
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        // A process stopped by a signal can leave a cut last line: it is skipped.
        let Ok(record) = record else { continue };
        if record.len() != header.len() {
            if i > 0 {
                continue;
            }
            bail!(
                "{}: row {} has {} fields",
                path.display(),
                i + 1,
                record.len()
            );
        }
        rows.push(
            header
                .iter()
                .cloned()
                .zip(record.iter().map(str::to_string))
                .collect(),
        );
    }
    Ok(rows)
}

fn field<T: std::str::FromStr>(
    row: &HashMap<String, String>,
    name: &str,
    path: &Path,
) -> Result<T> {
    row.get(name).and_then(|v| v.parse().ok()).with_context(|| {
        format!(
            "{}: column `{name}` missing or not a number",
            path.display()
        )
    })
}

/// `controller-cycles.csv` of `dir`.
pub fn read_cycles(dir: &Path) -> Result<Vec<Cycle>> {
    let path = dir.join("controller-cycles.csv");
    read_table(&path)?
        .iter()
        .map(|r| {
            Ok(Cycle {
                maneuver: field(r, "maneuver", &path)?,
                cycle: field(r, "cycle", &path)?,
                published_ns: field(r, "published_ns", &path)?,
                ipc_ns: field(r, "ipc_ns", &path)?,
                solve_ns: field(r, "solve_ns", &path)?,
                response_ns: field(r, "response_ns", &path)?,
                missed: field::<u8>(r, "missed", &path)? != 0,
                skipped: field(r, "skipped", &path)?,
            })
        })
        .collect()
}

/// `plant-plans.csv` of `dir`.
pub fn read_plans(dir: &Path) -> Result<Vec<PlanTaken>> {
    let path = dir.join("plant-plans.csv");
    read_table(&path)?
        .iter()
        .map(|r| {
            Ok(PlanTaken {
                received_ns: field(r, "received_ns", &path)?,
                end_to_end_ns: field(r, "end_to_end_ns", &path)?,
            })
        })
        .collect()
}

/// `maneuvers.csv` of `dir`.
pub fn read_maneuvers(dir: &Path) -> Result<Vec<ManeuverRow>> {
    let path = dir.join("maneuvers.csv");
    read_table(&path)?
        .iter()
        .map(|r| {
            Ok(ManeuverRow {
                index: field(r, "maneuver", &path)?,
                l_obs1: field(r, "l_obs1", &path)?,
                u0: field(r, "u0", &path)?,
                passed: field::<u8>(r, "passed", &path)? != 0,
                end_ns: field(r, "end_ns", &path)?,
                step_overruns: field(r, "step_overruns", &path)?,
                verdict: r.get("verdict").cloned().unwrap_or_default(),
            })
        })
        .collect()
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
            ipc_ns: 0,
            solve_ns: 0,
            response_ns: 0,
            missed: false,
            skipped,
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
