//! Sharded and resumable sweeps: `--shard K/N` runs every N-th run of the list (the runs whose
//! index is K-1 modulo N), each output directory carries `sweep.json` (the sweep's settings and
//! their id), a rerun resumes from the rows on disk, and `kmpc sweep merge` joins the shards.
//!
//! Everything random in a run is seeded by its scenario point and plant draw, never by the
//! shard, so a shard's rows equal the same rows of the unsharded sweep.

use super::perturb::{Design, PerturbSpec};
use super::runs::{RunLog, RunRow};
use crate::output::write_atomically;
use anyhow::{bail, Context, Result};
use kmpc_controller::config::QpBackend;
use kmpc_vehicle::scenario::GridKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::Path;

/// `--shard K/N`: the K-th of N parts (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K, from 1.
    pub index: usize,
    /// N.
    pub count: usize,
}

impl Shard {
    /// Parses `K/N` with 1 <= K <= N.
    pub fn parse(text: &str) -> Result<Self> {
        let parsed = text
            .split_once('/')
            .and_then(|(k, n)| Some((k.trim().parse().ok()?, n.trim().parse().ok()?)));
        match parsed {
            Some((index, count)) if index >= 1 && index <= count => Ok(Self { index, count }),
            _ => bail!("--shard `{text}`: expected K/N with 1 <= K <= N, like 2/4"),
        }
    }

    /// [`Shard::parse`] for clap.
    pub fn parse_arg(text: &str) -> Result<Self, String> {
        Self::parse(text).map_err(|e| e.to_string())
    }

    /// True when run `run` belongs to this shard.
    pub fn includes(&self, run: usize) -> bool {
        run % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Everything that decides a sweep's run list and its runs (not where or how it is run: no
/// shard, output directory or worker count). Two directories hold parts of one sweep exactly
/// when their settings are equal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSettings {
    /// The kmpc version that ran it.
    pub kmpc_version: String,
    /// Formulation names, in order.
    pub methods: Vec<String>,
    /// Execution horizons T_update [s].
    pub t_update: Vec<f64>,
    /// Per-solve budgets [ms] as given (`inf`: unbounded; empty: the plain sweep).
    pub budget_ms: Vec<String>,
    /// The scenario grid (`paper` or `frontier` in the file).
    pub grid: GridKind,
    /// `N_LxN_U`.
    pub resolution: String,
    /// `--backend`, if given.
    pub backend: Option<QpBackend>,
    /// The plant perturbations.
    pub perturb: PerturbSpec,
    /// How the draws cover them.
    pub design: Design,
    /// `--draws`.
    pub draws: usize,
    /// `--seed`.
    pub seed: u64,
    /// `--plant`: `planar`, or `roll (dynamic)` / `roll (quasi-static)` by the parameters'
    /// transfer model. Left out of the file (and so of the id) for the planar plant, so a sweep
    /// started before the roll plant existed keeps its id.
    #[serde(default = "planar_plant", skip_serializing_if = "is_planar")]
    pub plant: String,
    /// `--wheel-lift-ltr`; left out of the file when it is the default 1.
    #[serde(default = "full_lift", skip_serializing_if = "is_full_lift")]
    pub wheel_lift_ltr: f64,
    /// A digest of the controller configuration and the vehicle parameters in use.
    pub config_digest: String,
    /// Runs in the whole sweep.
    pub runs: usize,
}

fn planar_plant() -> String {
    "planar".to_string()
}

fn is_planar(plant: &str) -> bool {
    plant == "planar"
}

fn full_lift() -> f64 {
    kmpc_vehicle::scenario::FULL_LIFT_LTR
}

fn is_full_lift(ltr: &f64) -> bool {
    *ltr == full_lift()
}

impl SweepSettings {
    /// The sweep's id: a 64-bit FNV-1a hash of the settings, in hex.
    pub fn id(&self) -> String {
        let text = serde_json::to_string(self).expect("settings serialise");
        format!("{:016x}", fnv1a(text.as_bytes()))
    }
}

/// A 64-bit FNV-1a hash (stable across platforms and releases, unlike `DefaultHasher`).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// `sweep.json`: what a sweep directory holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`SweepSettings::id`].
    pub sweep_id: String,
    /// The shard this directory runs (none: the whole sweep).
    pub shard: Option<Shard>,
    /// Runs this directory is to hold.
    pub runs_here: usize,
    /// The sweep's settings.
    pub settings: SweepSettings,
}

/// The manifest's file name.
pub const MANIFEST: &str = "sweep.json";

impl Manifest {
    /// The manifest of `shard` of the sweep `settings`, holding `runs_here` runs.
    pub fn new(settings: SweepSettings, shard: Option<Shard>, runs_here: usize) -> Self {
        Self {
            sweep_id: settings.id(),
            shard,
            runs_here,
            settings,
        }
    }

    /// Reads `dir/sweep.json`; `None` when there is none.
    pub fn read(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(MANIFEST);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let manifest: Self = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a kmpc sweep manifest", path.display()))?;
        Ok(Some(manifest))
    }

    /// Writes `dir/sweep.json` (atomically).
    pub fn write(&self, dir: &Path) -> Result<()> {
        write_atomically(&dir.join(MANIFEST), |w| {
            serde_json::to_writer_pretty(&mut *w, self)?;
            Ok(())
        })
    }

    /// What the directory holds, for messages: `sweep <id>` and the shard.
    fn describe(&self) -> String {
        match self.shard {
            Some(s) => format!("shard {s} of sweep {}", self.sweep_id),
            None => format!("sweep {}", self.sweep_id),
        }
    }
}

/// Opens `dir/runs.csv` for `manifest`'s runs: resumes it (with the rows it holds) when the
/// directory holds the same sweep and shard, starts it afresh when the directory has no
/// manifest (or `restart`), and refuses a directory of another sweep or shard.
pub fn open_log(dir: &Path, manifest: &Manifest, restart: bool) -> Result<(RunLog, Vec<RunRow>)> {
    let path = dir.join("runs.csv");
    if !restart {
        if let Some(found) = Manifest::read(dir)? {
            if found.sweep_id != manifest.sweep_id || found.shard != manifest.shard {
                let why = if found.sweep_id == manifest.sweep_id {
                    "another shard"
                } else {
                    "settings differ"
                };
                bail!(
                    "{} holds {}, not {} ({why}); use another --out, or --restart to replace it",
                    dir.display(),
                    found.describe(),
                    manifest.describe()
                );
            }
            if path.exists() {
                return RunLog::resume(&path);
            }
        }
    }
    manifest.write(dir)?;
    Ok((RunLog::create(&path)?, Vec::new()))
}

/// Options of `kmpc sweep merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Output directory of the merged sweep (created if missing; must not be a shard directory).
    pub out: std::path::PathBuf,
    /// The shard directories (each made by `kmpc sweep --shard K/N --out DIR`), all N of them.
    #[arg(required = true)]
    pub shards: Vec<std::path::PathBuf>,
}

/// The shards' rows, checked to be all the runs of one sweep exactly once, in run order, with
/// the sweep's settings.
pub fn gather(shards: &[std::path::PathBuf]) -> Result<(SweepSettings, Vec<RunRow>)> {
    let mut first: Option<Manifest> = None;
    let mut seen_shards = BTreeSet::new();
    let mut rows = Vec::new();
    for dir in shards {
        let manifest = Manifest::read(dir)?
            .with_context(|| format!("{}: no {MANIFEST}; not a sweep directory", dir.display()))?;
        let Some(shard) = manifest.shard else {
            bail!("{}: holds a whole sweep, not a shard", dir.display());
        };
        if let Some(f) = &first {
            if manifest.sweep_id != f.sweep_id || manifest.settings != f.settings {
                bail!(
                    "{}: {} is not part of sweep {} (its settings differ from {}'s)",
                    dir.display(),
                    manifest.describe(),
                    f.sweep_id,
                    shards[0].display()
                );
            }
            if shard.count != f.shard.map_or(0, |s| s.count) {
                bail!("{}: shard {shard} of another split", dir.display());
            }
        }
        if !seen_shards.insert(shard.index) {
            bail!("{}: shard {shard} is given twice", dir.display());
        }
        let (mine, cut) = super::runs::read_whole_rows(&dir.join("runs.csv"))?;
        if cut {
            bail!(
                "{}: shard {shard} is not finished (its last row was cut short: killed?); rerun it to resume",
                dir.display()
            );
        }
        if mine.len() != manifest.runs_here || mine.iter().any(|r| !shard.includes(r.run)) {
            bail!(
                "{}: shard {shard} is not finished ({} of its {} runs); rerun it to resume",
                dir.display(),
                mine.len(),
                manifest.runs_here
            );
        }
        rows.extend(mine);
        first.get_or_insert(manifest);
    }
    let manifest = first.expect("clap requires a shard");
    let count = manifest.shard.expect("checked").count;
    let missing: Vec<String> = (1..=count)
        .filter(|k| !seen_shards.contains(k))
        .map(|k| format!("{k}/{count}"))
        .collect();
    if !missing.is_empty() {
        bail!("shards missing: {}", missing.join(", "));
    }
    rows.sort_by_key(|r| r.run);
    let distinct: BTreeSet<usize> = rows.iter().map(|r| r.run).collect();
    let in_range = rows.last().is_none_or(|r| r.run < manifest.settings.runs);
    if distinct.len() != rows.len() || rows.len() != manifest.settings.runs || !in_range {
        bail!(
            "the shards hold {} rows ({} distinct runs) of a sweep of {} runs",
            rows.len(),
            distinct.len(),
            manifest.settings.runs
        );
    }
    Ok((manifest.settings, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_runs() {
        let shards: Vec<Shard> = (1..=4).map(|k| Shard { index: k, count: 4 }).collect();
        for run in 0..100 {
            assert_eq!(shards.iter().filter(|s| s.includes(run)).count(), 1);
        }
        assert_eq!(Shard::parse("2/4").unwrap(), shards[1]);
        for bad in ["0/4", "5/4", "2", "a/b", "1/0"] {
            let err = Shard::parse(bad).unwrap_err().to_string();
            assert!(err.contains(&format!("--shard `{bad}`")), "{err}");
        }
    }

    #[test]
    fn the_id_changes_with_any_setting() {
        let s = SweepSettings {
            kmpc_version: "0".into(),
            methods: vec!["ll".into()],
            t_update: vec![0.1],
            budget_ms: vec![],
            grid: GridKind::Paper,
            resolution: "2x2".into(),
            backend: None,
            perturb: PerturbSpec::parse("mu=0.5..1").unwrap(),
            design: Design::LatinHypercube,
            draws: 2,
            seed: 7,
            plant: "planar".into(),
            wheel_lift_ltr: 1.0,
            config_digest: "x".into(),
            runs: 8,
        };
        let mut t = s.clone();
        assert_eq!(s.id(), t.id());
        t.seed = 8;
        assert_ne!(s.id(), t.id());
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
