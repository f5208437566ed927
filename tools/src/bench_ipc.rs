//! `kmpc bench-ipc`: one-way latency of the pair's iceoryx2 link between two processes on two
//! cores, for each wake-up mode. The parent plays the plant (publishes a state sample every
//! period, waking every step in between and loaning the next sample's slot a step ahead, like
//! the plant), a child `kmpc bench-ipc --echo` plays the controller (answers each at once,
//! stamping when it received it). Both use the pair's own link (`kmpc_link::ipc`). The child
//! also counts which part of its wait found each state (spin, approach, event: see
//! `kmpc_link::ipc::FoundBy`) and reports the counts to the parent on its stdout.

use crate::output::write_atomically;
use crate::real_time_note::real_time_note;
use anyhow::{bail, Context, Result};
use clap::Args;
use kmpc_link::ipc::{ControllerEndpoint, FoundBy, PlantEndpoint, Received, Side, Wake};
use kmpc_link::latency::{write_histogram_files, LatencyHistogram, LatencySummary};
use kmpc_link::rt::{
    install_termination_handler, monotonic_ns, sleep_until_ns, RealTimeMeasure, RtRequest, RtStatus,
};
use kmpc_link::sample::{PlanSample, StateSample};
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::vehicle::{Control, State};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

/// Options of `kmpc bench-ipc`.
#[derive(Debug, Args)]
pub struct BenchIpcArgs {
    /// Wake-up modes to measure, one after the other (`event`, `hybrid`, `poll`).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "hybrid,event,poll"
    )]
    pub wake: Vec<Wake>,
    /// Samples per mode.
    #[arg(long, default_value_t = 5000)]
    pub samples: u64,
    /// Period between samples [us] (the plant's rhythm; 0 = back to back).
    #[arg(long, default_value_t = 1000)]
    pub period_us: u64,
    /// The sender wakes every step [us] between samples, as the plant does for its 1 ms
    /// integration step (0 or at least the period: it sleeps through the period). A sender that
    /// sleeps through a long period publishes cold (about 40 us instead of 4 us per sample).
    #[arg(long, default_value_t = 1000)]
    pub sender_step_us: u64,
    /// Core of the sending process.
    #[arg(long, default_value_t = 0)]
    pub sender_core: usize,
    /// Core of the echoing process.
    #[arg(long, default_value_t = 1)]
    pub echo_core: usize,
    /// SCHED_FIFO priority for both processes (see `kmpc run --help` on busy-poll under FIFO).
    #[arg(long, value_name = "PRIORITY")]
    pub fifo: Option<i32>,
    /// Keep both cores from idling with a `SCHED_IDLE` spinner each (see `kmpc run --help`):
    /// an idle vCPU of this virtual machine is slow to wake for an event.
    #[arg(long)]
    pub keep_awake: bool,
    /// Output directory for `ipc-latency.json` and the `.hgrm` files.
    #[arg(long, default_value = "bench-ipc-out")]
    pub out: PathBuf,
    /// Internal: run as the echoing child of run `--run-id`.
    #[arg(long, hide = true)]
    pub echo: bool,
    /// Internal: the run id the child connects to.
    #[arg(long, hide = true)]
    pub run_id: Option<String>,
}

fn rt(core: usize, args: &BenchIpcArgs) -> RtRequest {
    RtRequest {
        core: Some(core),
        fifo_priority: args.fifo,
        lock_memory: args.fifo.is_some(),
        keep_awake: args.keep_awake,
    }
}

/// How many states each part of the echo's wait found, by `FoundBy::name`.
pub type FoundByCounts = BTreeMap<String, u64>;

/// The report's file name in `--out`.
pub const IPC_LATENCY_FILE: &str = "ipc-latency.json";

/// One latency summary of one wake-up mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WakeLatency {
    /// The wake-up mode.
    pub wake: Wake,
    /// The summary (`state_one_way`, `plan_one_way` or `round_trip`).
    pub summary: LatencySummary,
}

/// `ipc-latency.json`: the settings of the bench, every mode's latencies, and what found each
/// state in the echo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcLatencyReport {
    /// Samples per mode.
    pub samples: u64,
    /// Period between samples [us].
    pub period_us: u64,
    /// The sender's wake-up step between samples [us].
    pub sender_step_us: u64,
    /// Keep-awake spinners on both cores.
    pub keep_awake: bool,
    /// Core of the sending process.
    pub sender_core: usize,
    /// Core of the echoing process.
    pub echo_core: usize,
    /// SCHED_FIFO priority of both processes.
    pub fifo: Option<i32>,
    /// Three summaries per mode, in the order measured.
    pub results: Vec<WakeLatency>,
    /// The echo's counts per mode, by `Wake::name`.
    pub found_by: BTreeMap<String, FoundByCounts>,
}

/// The child: answers every state sample with a plan sample carrying the receive stamp; at the
/// end it prints its `FoundByCounts` as one JSON line on stdout.
fn echo(args: &BenchIpcArgs, run_id: &str, wake: Wake) -> Result<()> {
    let timeout = Duration::from_secs(10);
    let endpoint = ControllerEndpoint::connect(Side::Controller, run_id, wake, timeout)?;
    rt(args.echo_core, args).apply("kmpc bench-ipc echo");
    let plan = Plan::constant(0.0, 0.1, Control::zeros());
    let mut found_by = [0u64; FoundBy::ALL.len()];
    loop {
        let (state, found) = match endpoint.wait_latest(timeout)? {
            Received::Sample(s, found) => (s, found),
            Received::Terminated => return Ok(()),
            Received::Timeout => bail!("the sender went silent"),
        };
        let received = monotonic_ns();
        if state.is_final() {
            println!("{}", serde_json::json!(FoundBy::named_counts(&found_by)));
            return Ok(());
        }
        found_by[found.by.index()] += 1;
        let mut reply = PlanSample::new(state.sequence, state.sequence, &plan, 0, 0.0);
        reply.state_published_ns = state.published_ns;
        reply.state_received_ns = received;
        reply.published_ns = monotonic_ns();
        endpoint.publish(reply)?;
        let period_ns = args.period_us * 1000;
        endpoint.expect_next_at(state.published_ns + period_ns, period_ns);
    }
}

/// One mode: spawns the echo, sends `samples` states, returns (state one way, plan one way,
/// round trip), the echo's `FoundByCounts` and what the system granted the sender.
fn measure(
    args: &BenchIpcArgs,
    wake: Wake,
) -> Result<([LatencyHistogram; 3], FoundByCounts, RtStatus)> {
    let run_id = format!("bench-ipc-{}-{:?}", std::process::id(), wake).to_lowercase();
    let me = std::env::current_exe().context("cannot find the kmpc executable")?;
    let mut cmd = Command::new(me);
    cmd.args(["bench-ipc", "--echo", "--run-id", &run_id, "--wake"])
        .arg(wake.name())
        .args(["--echo-core", &args.echo_core.to_string()])
        .args(["--period-us", &args.period_us.to_string()]);
    if let Some(p) = args.fifo {
        cmd.args(["--fifo", &p.to_string()]);
    }
    if args.keep_awake {
        cmd.arg("--keep-awake");
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .spawn()
        .context("cannot start the echo process")?;
    let mut granted = None;
    let result = (|| -> Result<[LatencyHistogram; 3]> {
        let timeout = Duration::from_secs(10);
        let endpoint = PlantEndpoint::connect(Side::Plant, &run_id, wake, timeout)?;
        granted = Some(rt(args.sender_core, args).apply("kmpc bench-ipc"));
        let mut hists = [
            LatencyHistogram::new("state_one_way"),
            LatencyHistogram::new("plan_one_way"),
            LatencyHistogram::new("round_trip"),
        ];
        let period = args.period_us * 1000;
        let step = match args.sender_step_us * 1000 {
            0 => period.max(1),
            s => s.min(period.max(1)),
        };
        let mut next = monotonic_ns() + period;
        for seq in 0..args.samples {
            // Wake every step up to the sample's time, like the plant's integration loop.
            let mut tick = next - period + step;
            while tick < next {
                sleep_until_ns(tick, 0);
                tick += step;
            }
            // As the plant does: the slot is loaned a step ahead of the sample.
            endpoint.loan_ahead()?;
            sleep_until_ns(next, 0);
            next += period;
            let published = monotonic_ns();
            let state = StateSample::new(seq, 0.0, &State::zeros(), &Control::zeros(), published);
            endpoint.publish(state)?;
            let reply = loop {
                match endpoint.wait_latest(timeout)? {
                    Received::Sample(p, _) if p.answers == seq => break p,
                    Received::Sample(..) => continue,
                    Received::Terminated => bail!("interrupted"),
                    Received::Timeout => bail!("no echo of sample {seq} within {timeout:?}"),
                }
            };
            let back = monotonic_ns();
            hists[0].record_ns(reply.state_received_ns.saturating_sub(published));
            hists[1].record_ns(back.saturating_sub(reply.published_ns));
            hists[2].record_ns(back - published);
        }
        let last = StateSample {
            flags: StateSample::FINAL,
            ..StateSample::new(args.samples, 0.0, &State::zeros(), &Control::zeros(), 0)
        };
        endpoint.publish(last)?;
        Ok(hists)
    })();
    if result.is_err() {
        let _ = child.kill();
    }
    let output = child
        .wait_with_output()
        .context("cannot reap the echo process")?;
    let hists = result?;
    if !output.status.success() {
        bail!("the echo process failed ({})", output.status);
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    let found_by = serde_json::from_str(stdout.trim()).with_context(|| {
        format!("the echo process did not report its found_by counts: {stdout:?}")
    })?;
    let granted = granted.context("the sender never connected")?;
    Ok((hists, found_by, granted))
}

/// Runs `kmpc bench-ipc`.
pub fn run(args: &BenchIpcArgs) -> Result<()> {
    install_termination_handler();
    if args.echo {
        let run_id = args.run_id.as_deref().context("--echo needs --run-id")?;
        let wake = *args.wake.first().context("--echo needs --wake")?;
        return echo(args, run_id, wake);
    }
    if args.samples == 0 {
        bail!("--samples must be at least 1");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut results = Vec::new();
    let mut found_by = BTreeMap::new();
    println!(
        "{:<8} {:<14} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
        "wake", "latency [us]", "p50", "p90", "p99", "p99.9", "max", "count"
    );
    let mut statuses = Vec::new();
    for &wake in &args.wake {
        let (hists, found, granted) = measure(args, wake)?;
        statuses.push(granted);
        let name = wake.name();
        let refs: Vec<&LatencyHistogram> = hists.iter().collect();
        write_histogram_files(&args.out, name, &refs)
            .with_context(|| format!("cannot write histograms to {}", args.out.display()))?;
        for h in &hists {
            let s = h.summary();
            println!(
                "{name:<8} {:<14} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>7}",
                s.name, s.p50_us, s.p90_us, s.p99_us, s.p999_us, s.max_us, s.count
            );
            results.push(WakeLatency { wake, summary: s });
        }
        let counts: Vec<String> = found.iter().map(|(k, n)| format!("{k} {n}")).collect();
        println!("{name:<8} states found by: {}", counts.join(", "));
        found_by.insert(name.to_string(), found);
    }
    let report = IpcLatencyReport {
        samples: args.samples,
        period_us: args.period_us,
        sender_step_us: args.sender_step_us,
        keep_awake: args.keep_awake,
        sender_core: args.sender_core,
        echo_core: args.echo_core,
        fifo: args.fifo,
        results,
        found_by,
    };
    write_atomically(&args.out.join(IPC_LATENCY_FILE), |w| {
        serde_json::to_writer_pretty(&mut *w, &report)?;
        Ok(())
    })?;
    println!(
        "wrote {}/{IPC_LATENCY_FILE} and the .hgrm files",
        args.out.display()
    );
    // `--fifo` brings mlockall with it.
    let offered = [RealTimeMeasure::Fifo, RealTimeMeasure::KeepAwake];
    if let Some(note) = real_time_note(&statuses, &offered) {
        println!("{note}");
    }
    Ok(())
}
