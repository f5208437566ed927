//! The machine's state beside a timing: the load average and the host's steal time per CPU over
//! the measured interval (a shared VM's host takes the vCPUs at times; a figure measured then
//! measures the host).

use serde::{Deserialize, Serialize};

/// Cumulative CPU times of every CPU from `/proc/stat` [jiffies]: (busy + idle, steal).
#[derive(Debug, Clone)]
pub struct CpuTimes(Vec<(u64, u64)>);

impl CpuTimes {
    /// Reads the per-CPU lines of `/proc/stat` (`cpuN user nice system idle iowait irq softirq
    /// steal ...`); `None` where the file cannot be read (not Linux).
    pub fn now() -> Option<Self> {
        let text = std::fs::read_to_string("/proc/stat").ok()?;
        Some(Self(parse_proc_stat(&text)))
    }

    /// Steal time of each CPU since `earlier`, in percent of that CPU's elapsed time.
    pub fn steal_pct_since(&self, earlier: &CpuTimes) -> Vec<f64> {
        self.0
            .iter()
            .zip(&earlier.0)
            .map(|(&(total, steal), &(total0, steal0))| {
                let dt = total.saturating_sub(total0);
                if dt == 0 {
                    0.0
                } else {
                    100.0 * steal.saturating_sub(steal0) as f64 / dt as f64
                }
            })
            .collect()
    }
}

/// (total, steal) jiffies of each `cpuN` line, in CPU order.
fn parse_proc_stat(text: &str) -> Vec<(u64, u64)> {
    text.lines()
        .filter(|l| l.starts_with("cpu") && l.as_bytes().get(3).is_some_and(u8::is_ascii_digit))
        .map(|l| {
            let fields: Vec<u64> = l
                .split_whitespace()
                .skip(1)
                .filter_map(|f| f.parse().ok())
                .collect();
            let total = fields.iter().take(8).sum();
            (total, fields.get(7).copied().unwrap_or(0))
        })
        .collect()
}

/// The one-minute load average of `/proc/loadavg`, if readable.
pub fn load_average() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// What the machine did while a measurement ran: printed and stored beside the figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MachineState {
    /// One-minute load average at the start.
    pub load_start: Option<f64>,
    /// One-minute load average at the end.
    pub load_end: Option<f64>,
    /// Host steal time of each CPU over the measurement [%].
    pub steal_pct: Vec<f64>,
}

/// Watches the machine from [`MachineWatch::start`] to [`MachineWatch::finish`].
#[derive(Debug)]
pub struct MachineWatch {
    load_start: Option<f64>,
    cpu: Option<CpuTimes>,
}

impl MachineWatch {
    /// Starts watching.
    pub fn start() -> Self {
        Self {
            load_start: load_average(),
            cpu: CpuTimes::now(),
        }
    }

    /// The machine's state since [`Self::start`].
    pub fn finish(&self) -> MachineState {
        let steal_pct = match (&self.cpu, CpuTimes::now()) {
            (Some(before), Some(after)) => after.steal_pct_since(before),
            _ => Vec::new(),
        };
        MachineState {
            load_start: self.load_start,
            load_end: load_average(),
            steal_pct,
        }
    }
}

impl std::fmt::Display for MachineState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let load = |l: Option<f64>| l.map_or("?".to_string(), |l| format!("{l:.2}"));
        let steal: Vec<String> = self.steal_pct.iter().map(|s| format!("{s:.1}")).collect();
        write!(
            f,
            "load average {} -> {}, host steal per CPU [%]: {}",
            load(self.load_start),
            load(self.load_end),
            if steal.is_empty() {
                "?".to_string()
            } else {
                steal.join(" / ")
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steal_is_the_eighth_field_over_the_first_eight() {
        let before = CpuTimes(parse_proc_stat(
            "cpu  9 9 9 9 9 9 9 9 0 0\ncpu0 100 0 0 100 0 0 0 0 0 0\ncpu1 50 0 0 50 0 0 0 0 0 0\n",
        ));
        let after = CpuTimes(parse_proc_stat(
            "cpu  9 9 9 9 9 9 9 9 0 0\ncpu0 150 0 0 130 0 0 0 20 0 0\ncpu1 60 0 0 140 0 0 0 0 0 0\n",
        ));
        let steal = after.steal_pct_since(&before);
        assert_eq!(steal.len(), 2);
        assert!((steal[0] - 20.0).abs() < 1e-12, "{steal:?}");
        assert_eq!(steal[1], 0.0);
    }
}
