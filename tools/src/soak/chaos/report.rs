//! The chaos part of a soak's report: the records read back, attributed, checked, written
//! (`faults.csv`, `chaos-schedule.csv`, `chaos-faults.csv`, `chaos-timeline.svg`) and
//! summarised for `soak.json` and `report.html`.

use super::attribution::{attribute, Attribution, AttributionLimits, ChaosRecords};
use super::faults::FaultRecord;
use super::schedule::{schedule_csv, FaultKind, PlannedFault};
use super::{
    read_records, shared_memory_check, shared_memory_entries, timeline, write_fault_log,
    write_fault_table, ChaosSettings, ChaosSummary, SharedMemoryCheck,
};
use crate::html::Figure;
use crate::output::write_atomically;
use crate::soak::records::ProcSample;
use crate::soak::verdict::{instance_memory, InstanceMemory};
use anyhow::Result;
use std::collections::BTreeSet;
use std::path::Path;

/// What a chaos soak leaves for its report.
pub struct ChaosRun {
    /// Settings.
    pub settings: ChaosSettings,
    /// The schedule.
    pub schedule: Vec<PlannedFault>,
    /// The faults as carried out.
    pub log: Vec<FaultRecord>,
    /// Controller deaths the chaos did not cause [monotonic ns].
    pub unexpected_deaths: Vec<u64>,
    /// Controller instances started (1 + restarts).
    pub instances: u32,
    /// The iceoryx2 entries before the soak.
    pub shm_before: BTreeSet<String>,
    /// The attribution's limits.
    pub limits: AttributionLimits,
    /// Each grid point's verdict in the reference closed loop.
    pub reference: Vec<([f64; 2], bool)>,
    /// How the pair failed, if it did (a controller exiting with an error, say).
    pub pair_failure: Option<String>,
}

/// The chaos part, done.
pub struct ChaosReport {
    /// For `soak.json`.
    pub summary: ChaosSummary,
    /// Why the chaos part fails (empty: it passes).
    pub reasons: Vec<String>,
    /// The timeline.
    pub figure: Figure,
    /// The records (the soak's tables use every instance's cycles).
    pub records: ChaosRecords,
}

impl ChaosRun {
    /// Reads, attributes, checks and writes the chaos files of the soak in `dir` that ran over
    /// `span` (monotonic ns), with memory samples `rss` and warm-up `warmup_s`.
    pub fn report(
        &self,
        dir: &Path,
        span: [u64; 2],
        rss: &[ProcSample],
        warmup_s: f64,
    ) -> Result<ChaosReport> {
        write_atomically(&dir.join("chaos-schedule.csv"), |w| {
            Ok(w.write_all(schedule_csv(&self.schedule).as_bytes())?)
        })?;
        write_fault_log(dir, &self.log)?;
        let mut records = read_records(
            dir,
            self.instances,
            self.log.clone(),
            self.unexpected_deaths.clone(),
        )?;
        records.reference = self.reference.clone();
        records.steal = rss
            .iter()
            .filter_map(|s| Some((span[0] + (s.t_s * 1e9) as u64, s.steal_s?)))
            .collect();
        let attribution = attribute(&records, &self.limits, span);
        write_fault_table(dir, &attribution.faults)?;
        let mut reasons: Vec<String> = self.pair_failure.iter().cloned().collect();
        reasons.extend(attribution.reasons.iter().cloned());
        let shm = shared_memory_check(&self.shm_before, &shared_memory_entries());
        if !shm.left_behind.is_empty() {
            reasons.push(format!(
                "{} iceoryx2 entries left behind after the soak (first: {})",
                shm.left_behind.len(),
                shm.left_behind[0]
            ));
        }
        if self.log.len() < self.schedule.len() {
            reasons.push(format!(
                "{} of {} scheduled faults were carried out (the soak ended early?)",
                self.log.len(),
                self.schedule.len()
            ));
        }
        let svg = timeline(
            &dir.join("chaos-timeline.svg"),
            &records,
            span,
            &format!("chaos soak: {} faults", self.log.len()),
        )?;
        let figure = Figure::new(
            "Faults and what followed them: watchdog (orange: the rest of the last plan, red: \
             fallback), deadline misses, rejected samples (grey: injected), maneuvers (tall red: \
             failed), controller instances",
            "chaos-timeline.svg",
            svg,
        );
        let memory = instance_memory(rss, warmup_s);
        let summary = self.summary(attribution, memory, shm);
        Ok(ChaosReport {
            summary,
            reasons,
            figure,
            records,
        })
    }

    /// The summary for `soak.json` of the attributed faults.
    fn summary(
        &self,
        attribution: Attribution,
        memory: Vec<InstanceMemory>,
        shared_memory: SharedMemoryCheck,
    ) -> ChaosSummary {
        let count = |k: FaultKind| {
            self.log
                .iter()
                .filter(|f| f.fault_kind() == Some(k))
                .count()
        };
        let faults_by_kind = FaultKind::ALL
            .into_iter()
            .map(|k| (k, count(k)))
            .filter(|(_, n)| *n > 0)
            .collect();
        let rows = &attribution.faults;
        let kills = rows.iter().filter(|r| r.kind == FaultKind::Kill.name());
        ChaosSummary {
            settings: self.settings.clone(),
            faults_by_kind,
            restarts: u64::from(self.instances.saturating_sub(1)),
            worst_rejoin_ms: kills.filter_map(|r| r.recovered_ms).reduce(f64::max),
            injected: [
                rows.iter().map(|r| r.injected).sum(),
                rows.iter().map(|r| r.injected_rejected).sum(),
            ],
            faults: attribution.faults,
            unexplained: attribution.unexplained,
            other_failures: attribution.other_failures,
            controller_instances: memory,
            shared_memory,
        }
    }
}
