//! Starting the two processes of the pair as children and waiting for them: finding the
//! binaries, forwarding Ctrl-C, stopping the survivor when one fails, and the controller's
//! crash policy: a controller killed by a signal (kill -9, a crash) is reported, the plant is
//! left running in its watchdog's safe behaviour, and the controller is restarted up to
//! `restarts` times (it rejoins the running plant).

use anyhow::{bail, Context, Result};
use kmpc_link::rt::{monotonic_ns, termination_requested};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// How much older than `kmpc` the sibling binaries may be and still count as the same build.
pub const STALE_AFTER: Duration = Duration::from_secs(120);

/// How each process of the pair is started.
#[derive(Debug, Clone)]
pub struct Programs {
    /// Program and leading arguments of the plant.
    pub plant: (PathBuf, Vec<String>),
    /// Program and leading arguments of the controller.
    pub controller: (PathBuf, Vec<String>),
}

impl Programs {
    /// `kmpc-plant` and `kmpc-controller` next to this executable (as `cargo build` leaves them);
    /// when they are not there, or older than this executable by more than [`STALE_AFTER`] (a
    /// `cargo run -p kmpc-tools` after a change rebuilds only `kmpc`), this executable's own `plant` and `controller`
    /// subcommands, which run the same library code.
    pub fn locate() -> Result<Self> {
        let me = std::env::current_exe().context("cannot find the kmpc executable")?;
        let dir = me.parent().unwrap_or(Path::new("."));
        let (plant, controller) = (dir.join("kmpc-plant"), dir.join("kmpc-controller"));
        let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
        // One `cargo build` links the three within a minute or two of each other.
        let fresh = |p: &Path| match (modified(p), modified(&me)) {
            (Some(bin), Some(kmpc)) => bin + STALE_AFTER >= kmpc,
            _ => false,
        };
        if fresh(&plant) && fresh(&controller) {
            return Ok(Self {
                plant: (plant, Vec::new()),
                controller: (controller, Vec::new()),
            });
        }
        Ok(Self {
            plant: (me.clone(), vec!["plant".to_string()]),
            controller: (me, vec!["controller".to_string()]),
        })
    }

    /// The programs, for messages.
    pub fn describe(&self) -> String {
        let show = |(p, a): &(PathBuf, Vec<String>)| format!("{} {}", p.display(), a.join(" "));
        format!(
            "{}, {}",
            show(&self.plant).trim(),
            show(&self.controller).trim()
        )
    }
}

/// How the pair ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairExit {
    /// Both exited successfully.
    Done,
    /// Ctrl-C (or SIGTERM) stopped the run; both children were stopped and reaped.
    Interrupted,
    /// The controller was killed by a signal (no restarts left); the plant finished the run on
    /// its own (its report says what the watchdog did).
    ControllerCrashed,
}

fn signal_pid(pid: u32, sig: libc::c_int) {
    // SAFETY: plain kill(2) on our own child's pid (it is not reaped yet, so the pid is ours).
    unsafe { libc::kill(pid as libc::pid_t, sig) };
}

/// A controller death by a signal, as the launcher saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerDeath {
    /// When it was reaped (monotonic clock, as the processes' records) [ns].
    pub at_ns: u64,
    /// The signal.
    pub signal: i32,
    /// The instance that died (0 the first start, N the N-th restart).
    pub instance: u32,
    /// The watcher killed it on purpose ([`PairHandle::kill_controller`]).
    pub on_purpose: bool,
}

/// The running pair, as the watcher of [`run_pair_watched`] sees and acts on it.
pub struct PairHandle<'a> {
    programs: &'a Programs,
    controller_args: &'a [String],
    plant: Child,
    /// `None` while the controller is down (killed and not restarted yet) or done.
    controller: Option<Child>,
    instance: u32,
    /// Every controller death by a signal so far.
    pub deaths: Vec<ControllerDeath>,
}

impl PairHandle<'_> {
    /// The plant's pid.
    pub fn plant_pid(&self) -> u32 {
        self.plant.id()
    }

    /// The running controller's pid (`None` while it is down).
    pub fn controller_pid(&self) -> Option<u32> {
        self.controller.as_ref().map(Child::id)
    }

    /// The running (or last) controller instance: 0 for the first start, N after N restarts.
    pub fn instance(&self) -> u32 {
        self.instance
    }

    /// Sends `sig` to the running controller; false while it is down.
    pub fn signal_controller(&self, sig: libc::c_int) -> bool {
        self.controller_pid()
            .map(|pid| signal_pid(pid, sig))
            .is_some()
    }

    /// Kills the controller with SIGKILL and reaps it (so iceoryx2 can see its node dead); it
    /// stays down until [`PairHandle::restart_controller`]. False when it was not running (one
    /// that exited on its own just before is left for the waiting loop to see).
    pub fn kill_controller(&mut self) -> Result<bool> {
        let Some(child) = self.controller.as_mut() else {
            return Ok(false);
        };
        if child
            .try_wait()
            .context("cannot wait for the controller")?
            .is_some()
        {
            return Ok(false);
        }
        let _ = child.kill();
        let status = child.wait().context("cannot reap the killed controller")?;
        self.controller = None;
        self.deaths.push(ControllerDeath {
            at_ns: monotonic_ns(),
            signal: status.signal().unwrap_or(0),
            instance: self.instance,
            on_purpose: true,
        });
        Ok(true)
    }

    /// Starts the next controller instance (`--instance N`): it rejoins the running plant.
    pub fn restart_controller(&mut self) -> Result<()> {
        if self.controller.is_some() {
            bail!("the controller is running; kill it first");
        }
        self.instance += 1;
        let mut args = self.controller_args.to_vec();
        args.extend(["--instance".to_string(), self.instance.to_string()]);
        self.controller = Some(spawn(&self.programs.controller, &args, "controller")?);
        Ok(())
    }
}

fn spawn((program, lead): &(PathBuf, Vec<String>), args: &[String], name: &str) -> Result<Child> {
    Command::new(program)
        .args(lead)
        .args(args)
        .spawn()
        .with_context(|| format!("cannot start the {name} ({})", program.display()))
}

/// Starts both processes with their arguments and waits for both. On Ctrl-C both get SIGINT
/// (they stop their loops and write their reports). If the controller is killed by a signal while
/// the plant runs, that is reported and the plant goes on (its watchdog holds the car safe);
/// the controller is restarted up to `restarts` times (it is reaped first, so iceoryx2 sees it
/// dead and its successor can take its ports). Any other failure stops the survivor with
/// SIGTERM. Both are always reaped.
pub fn run_pair(
    programs: &Programs,
    plant_args: &[String],
    controller_args: &[String],
    restarts: u32,
) -> Result<PairExit> {
    run_pair_watched(programs, plant_args, controller_args, restarts, &mut |_| {})
}

/// [`run_pair`], calling `watch` with the [`PairHandle`] about every 10 ms while the plant runs
/// (`kmpc soak` samples both processes' resident memory from it, and its chaos kills, stops and
/// restarts the controller through it). A controller the watcher killed is not restarted here
/// (the watcher restarts it) and is no crash.
pub fn run_pair_watched(
    programs: &Programs,
    plant_args: &[String],
    controller_args: &[String],
    restarts: u32,
    watch: &mut dyn FnMut(&mut PairHandle),
) -> Result<PairExit> {
    let plant = spawn(&programs.plant, plant_args, "plant")?;
    let controller = match spawn(&programs.controller, controller_args, "controller") {
        Ok(c) => c,
        Err(e) => {
            signal_pid(plant.id(), libc::SIGTERM);
            let mut plant = plant;
            let _ = plant.wait();
            return Err(e);
        }
    };
    let mut pair = PairHandle {
        programs,
        controller_args,
        plant,
        controller: Some(controller),
        instance: 0,
        deaths: Vec::new(),
    };
    let outcome = wait_for_pair(&mut pair, restarts, watch);
    // Whatever happened, nothing is left running.
    for child in std::iter::once(&mut pair.plant).chain(pair.controller.as_mut()) {
        if child.try_wait().ok().flatten().is_none() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
    outcome
}

/// What the waiting loop knows of both children.
#[derive(Default)]
struct Exits {
    plant: Option<ExitStatus>,
    controller: Option<ExitStatus>,
    /// The controller died by a signal with no restarts left.
    crashed: bool,
}

impl Exits {
    /// A child failed on its own (not a crash the policy handles).
    fn failed(&self) -> bool {
        self.plant.is_some_and(|s| !s.success())
            || self
                .controller
                .is_some_and(|s| !s.success() && s.signal().is_none())
    }
}

/// Longest wait for the controller after the plant ended (it stops on the plant's final sample
/// within a period; one still stopped or hung is continued and terminated, then killed).
const CONTROLLER_AFTER_PLANT: Duration = Duration::from_secs(5);

/// The waiting loop of [`run_pair_watched`].
fn wait_for_pair(
    pair: &mut PairHandle,
    restarts: u32,
    watch: &mut dyn FnMut(&mut PairHandle),
) -> Result<PairExit> {
    let mut exits = Exits::default();
    let mut interrupted = false;
    let mut stop_sent: Option<Instant> = None;
    let mut plant_ended: Option<Instant> = None;
    let mut restarts_left = restarts;
    let started = Instant::now();
    loop {
        reap(pair, &mut exits)?;
        if exits.plant.is_some() && plant_ended.is_none() {
            plant_ended = Some(Instant::now());
        }
        if restart_crashed(pair, &mut exits, &mut restarts_left, started)? {
            continue;
        }
        if exits.plant.is_some() && pair.controller.is_none() {
            break;
        }
        if exits.plant.is_none() {
            watch(pair);
        }
        let overdue = plant_ended.is_some_and(|t| t.elapsed() > CONTROLLER_AFTER_PLANT);
        if (termination_requested() || exits.failed() || overdue) && stop_sent.is_none() {
            interrupted |= termination_requested();
            let sig = if interrupted {
                libc::SIGINT
            } else {
                libc::SIGTERM
            };
            if exits.plant.is_none() {
                signal_pid(pair.plant.id(), sig);
            }
            // A stopped controller must run to see the signal.
            pair.signal_controller(libc::SIGCONT);
            pair.signal_controller(sig);
            stop_sent = Some(Instant::now());
        }
        if stop_sent.is_some_and(|t| t.elapsed() > Duration::from_secs(5)) {
            kill_survivors(pair, &mut exits)?;
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    if interrupted {
        return Ok(PairExit::Interrupted);
    }
    // The one that failed on its own first: the controller's error makes the plant stop.
    if let Some(s) = exits
        .controller
        .filter(|s| !s.success() && s.signal().is_none())
    {
        bail!("kmpc-controller failed ({s}); see its message above");
    }
    if let Some(s) = exits.plant.filter(|s| !s.success()) {
        bail!("kmpc-plant failed ({s}); see its message above");
    }
    if exits.crashed {
        return Ok(PairExit::ControllerCrashed);
    }
    Ok(PairExit::Done)
}

/// Notes the children that exited.
fn reap(pair: &mut PairHandle, exits: &mut Exits) -> Result<()> {
    if exits.plant.is_none() {
        exits.plant = pair.plant.try_wait().context("cannot wait for the plant")?;
    }
    if let Some(child) = pair.controller.as_mut() {
        if let Some(s) = child.try_wait().context("cannot wait for the controller")? {
            pair.controller = None;
            exits.controller = Some(s);
        }
    }
    Ok(())
}

/// The crash policy: a controller killed by a signal (not asked for) while the plant runs is
/// reported and restarted while restarts are left. True when it was restarted.
fn restart_crashed(
    pair: &mut PairHandle,
    exits: &mut Exits,
    restarts_left: &mut u32,
    started: Instant,
) -> Result<bool> {
    let (None, Some(s)) = (exits.plant, exits.controller) else {
        return Ok(false);
    };
    let Some(sig) = s.signal().filter(|_| !termination_requested()) else {
        return Ok(false);
    };
    let at = started.elapsed().as_secs_f64();
    eprintln!(
        "kmpc run: kmpc-controller died (signal {sig}) {at:.3} s after the start; the plant \
         keeps the car in its watchdog's safe behaviour"
    );
    pair.deaths.push(ControllerDeath {
        at_ns: monotonic_ns(),
        signal: sig,
        instance: pair.instance,
        on_purpose: false,
    });
    exits.controller = None;
    if *restarts_left == 0 {
        // No restart: the plant finishes on its own; the run reports the crash.
        exits.crashed = true;
        return Ok(false);
    }
    *restarts_left -= 1;
    pair.restart_controller()?;
    eprintln!(
        "kmpc run: restarted kmpc-controller ({restarts_left} restarts left); it rejoins the \
         running plant"
    );
    Ok(true)
}

/// Kills and reaps whichever child is still running.
fn kill_survivors(pair: &mut PairHandle, exits: &mut Exits) -> Result<()> {
    if exits.plant.is_none() {
        let _ = pair.plant.kill();
        exits.plant = Some(pair.plant.wait().context("cannot reap the plant")?);
    }
    if let Some(mut child) = pair.controller.take() {
        let _ = child.kill();
        exits.controller = Some(child.wait().context("cannot reap the controller")?);
    }
    Ok(())
}
