//! The shell both processes of the pair run in: the pair configuration resolved from the
//! options ([`ProcessShell::new`]), the run directory and the termination handler
//! ([`ProcessShell::start`]), the record files fed by writer threads ([`RecordStream`]), the
//! real-time set-up ([`ProcessShell::go_realtime`]) and the report files at the end
//! ([`ProcessShell::write_report`]). One error type for both: [`ProcessError`].

use crate::latency::{write_histogram_files, LatencyHistogram};
use crate::pair_config::{PairConfig, PairConfigError, PairValues, PAIR_CONFIG_FILE};
use crate::record::CsvRecord;
use crate::ring::{ring, spawn_writer, Producer, Writer};
use crate::rt::{install_termination_handler, RtRequest, RtStatus};
use crate::run_dir::{RunDir, RunFileError};
use serde::Serialize;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Failure of a pair process.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// A bad or conflicting pair value.
    #[error(transparent)]
    Pair(#[from] PairConfigError),
    /// A run-directory file could not be written.
    #[error(transparent)]
    File(#[from] RunFileError),
    /// A bad configuration or parameter file.
    #[error(transparent)]
    Config(#[from] kmpc_vehicle::config_file::ConfigFileError),
    /// The link could not be set up.
    #[error(transparent)]
    Ipc(#[from] crate::ipc::IpcError),
    /// A bad option of this process.
    #[error("{0}")]
    Invalid(String),
    /// A part of the set-up failed (`what` names it).
    #[error("{what}: {source}")]
    Setup {
        /// What was being set up.
        what: String,
        /// The error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The control loop failed.
    #[error(transparent)]
    Loop(Box<dyn std::error::Error + Send + Sync>),
}

/// How a process runs its loop thread: pinning, SCHED_FIFO, mlockall, the keep-awake spinner.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct RtOptions {
    /// Core to pin the control loop to (default: the plant 0, the controller 1).
    #[cfg_attr(feature = "cli", arg(long))]
    pub core: Option<usize>,
    /// Do not pin the control loop to a core.
    #[cfg_attr(feature = "cli", arg(long, conflicts_with = "core"))]
    pub no_pin: bool,
    /// Run the control loop under SCHED_FIFO at this priority (1..=99); a refusal is reported.
    #[cfg_attr(feature = "cli", arg(long, value_name = "PRIORITY"))]
    pub fifo: Option<i32>,
    /// Lock the process's memory (mlockall) before the loop; a refusal is reported.
    #[cfg_attr(feature = "cli", arg(long))]
    pub mlock: bool,
    /// Keep the pinned core from idling with a `SCHED_IDLE` spinner thread (lower event
    /// wake-up latency; the core then shows 100 % busy).
    #[cfg_attr(feature = "cli", arg(long))]
    pub keep_awake: bool,
}

impl RtOptions {
    /// The request, with `default_core` when no core is given.
    pub fn request(&self, default_core: usize) -> RtRequest {
        RtRequest {
            core: (!self.no_pin).then(|| self.core.unwrap_or(default_core)),
            fifo_priority: self.fifo,
            lock_memory: self.mlock,
            keep_awake: self.keep_awake,
        }
    }
}

/// What both processes take: where to write, the pair configuration and the values given on
/// the command line, and the real-time options (with the `cli` feature, the `clap` arguments
/// both process binaries flatten into their own).
#[derive(Debug, Clone, Default, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct ProcessOptions {
    /// Run directory the process writes its report, histograms and logs to (created if missing).
    #[cfg_attr(feature = "cli", arg(long, value_name = "DIR"))]
    pub run_dir: PathBuf,
    /// Pair configuration (TOML; `kmpc run` writes `<run dir>/pair.toml`): run id, scenario,
    /// T_update, wake mode, time limit, parameters, peer timeout. Default: the run directory's
    /// `pair.toml` if present. A pair option below that disagrees with it is refused.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE.toml"))]
    pub pair_config: Option<PathBuf>,
    /// Pair values given on the command line (they must agree with a pair configuration).
    #[cfg_attr(feature = "cli", command(flatten))]
    pub given: PairValues,
    /// Real-time options.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub rt: RtOptions,
}

/// One process of the pair: its name, options and resolved pair configuration.
#[derive(Debug, Clone)]
pub struct ProcessShell {
    name: &'static str,
    options: ProcessOptions,
    /// The configuration both processes agree on.
    pub pair: PairConfig,
    /// The file it came from, if any.
    pub pair_file: Option<PathBuf>,
}

impl ProcessShell {
    /// Resolves the pair configuration of process `name` (`kmpc-plant`, `kmpc-controller`):
    /// the `--pair-config` file, else the run directory's `pair.toml` if present, checked
    /// against the values given; without a file, the given values, T_update defaulting to
    /// `t_update_default`. Validates the real-time options.
    pub fn new(
        name: &'static str,
        options: &ProcessOptions,
        t_update_default: f64,
    ) -> Result<Self, ProcessError> {
        let in_dir = options.run_dir.join(PAIR_CONFIG_FILE);
        let pair_file = options
            .pair_config
            .clone()
            .or_else(|| in_dir.is_file().then_some(in_dir));
        let pair = PairConfig::resolve(pair_file.as_deref(), &options.given, t_update_default)?;
        if let Some(p) = options.rt.fifo.filter(|p| !(1..=99).contains(p)) {
            return Err(ProcessError::Invalid(format!(
                "--fifo `{p}`: SCHED_FIFO priorities are 1..=99"
            )));
        }
        Ok(Self {
            name,
            options: options.clone(),
            pair,
            pair_file,
        })
    }

    /// Refuses a T_update from `other` (the controller's configuration file) that differs from
    /// the pair configuration's, when there is a pair configuration file.
    pub fn agree_t_update(&self, other: &str, t_update: f64) -> Result<(), ProcessError> {
        if let Some(file) = &self.pair_file {
            PairConfig::agree(file, "t_update", self.pair.t_update, other, t_update)?;
        }
        Ok(())
    }

    /// Creates the run directory and installs the SIGINT/SIGTERM handler: call after every
    /// check, just before the files and the link.
    pub fn start(&self) -> Result<RunDir, ProcessError> {
        let dir = RunDir::create(&self.options.run_dir)?;
        install_termination_handler();
        Ok(dir)
    }

    /// Applies the real-time options to the calling (loop) thread, `default_core` when no core
    /// was given; start the writer threads before, so they stay below SCHED_FIFO.
    pub fn go_realtime(&self, default_core: usize) -> RtStatus {
        self.options.rt.request(default_core).apply(self.name)
    }

    /// Writes the histograms' `.hgrm` files (`<prefix>-<name>.hgrm`) into `dir`.
    pub fn write_histograms(
        &self,
        dir: &RunDir,
        prefix: &str,
        hists: &[&LatencyHistogram],
    ) -> Result<(), ProcessError> {
        write_histogram_files(dir.path(), prefix, hists)
            .map_err(|e| RunFileError::io(dir.path(), e).into())
    }

    /// Writes the process's report `name` (JSON) atomically.
    pub fn write_report<T: Serialize>(
        &self,
        dir: &RunDir,
        name: &str,
        report: &T,
    ) -> Result<(), ProcessError> {
        Ok(dir.write_json(name, report)?)
    }
}

/// How a record file reaches the disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flush {
    /// Buffered; flushed at the end.
    AtEnd,
    /// One write per record: a process killed by a signal leaves every record it finished.
    EachRecord,
}

/// A CSV file in the run directory fed from a ring by a writer thread (off the real-time path:
/// the loop only pushes `Copy` records).
pub struct RecordStream<T> {
    path: PathBuf,
    writer: Writer<csv::Writer<File>>,
    _records: std::marker::PhantomData<T>,
}

/// How the writer thread turns one record into a CSV row.
pub type WriteRecord<T> = fn(&mut csv::Writer<File>, &T) -> csv::Result<()>;

impl<T: Copy + Default + Send + 'static> RecordStream<T> {
    /// Creates `dir/name` with `header`, and a ring of storage length `N` (`ring_slots(capacity)`
    /// holds `capacity` records) with a writer thread that writes each record with `write` every
    /// 10 ms; returns the producer end for the loop.
    pub fn spawn_with<const N: usize>(
        dir: &RunDir,
        name: &str,
        header: &str,
        flush: Flush,
        write: WriteRecord<T>,
    ) -> Result<(Producer<T>, Self), ProcessError> {
        let path = dir.file(name);
        let file = File::create(&path).map_err(|e| RunFileError::io(&path, e))?;
        let mut sink = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(file);
        sink.write_record(header.split(','))
            .and_then(|()| Ok(sink.flush()?))
            .map_err(|e| RunFileError::io(&path, e.into()))?;
        let (tx, rx) = ring::<T, N>();
        let writer = spawn_writer(rx, sink, Duration::from_millis(10), move |w, r| {
            write(w, r)?;
            if flush == Flush::EachRecord {
                w.flush()?;
            }
            Ok(())
        });
        let stream = Self {
            path,
            writer,
            _records: std::marker::PhantomData,
        };
        Ok((tx, stream))
    }

    /// Stops the writer after it drained the ring and flushes the file; returns the records the
    /// loop dropped on a full ring.
    pub fn finish(self) -> Result<u64, ProcessError> {
        let (mut sink, written, dropped) = self.writer.finish();
        written
            .and_then(|_| sink.flush())
            .map_err(|e| RunFileError::io(&self.path, e))?;
        Ok(dropped)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl<T: Copy + Default + Send + Serialize + CsvRecord + 'static> RecordStream<T> {
    /// [`RecordStream::spawn_with`] for a record type that serialises as its own row.
    pub fn spawn<const N: usize>(
        dir: &RunDir,
        name: &str,
        flush: Flush,
    ) -> Result<(Producer<T>, Self), ProcessError> {
        Self::spawn_with::<N>(dir, name, T::HEADER, flush, |w, r| w.serialize(r))
    }
}
