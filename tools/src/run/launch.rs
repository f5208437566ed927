//! Starting the two processes of the pair as children and waiting for them: finding the
//! binaries, forwarding Ctrl-C, stopping the survivor when one fails, and the controller's
//! crash policy: a controller killed by a signal (kill -9, a crash) is reported, the plant is
//! left running in its watchdog's safe behaviour, and the controller is restarted up to
//! `restarts` times (it rejoins the running plant).

use anyhow::{bail, Context, Result};
use kmpc_link::rt::termination_requested;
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

fn signal(child: &Child, sig: libc::c_int) {
    // SAFETY: plain kill(2) on our own child's pid (it is not reaped yet, so the pid is ours).
    unsafe { libc::kill(child.id() as libc::pid_t, sig) };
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

/// [`run_pair`], calling `watch([plant pid, controller pid])` about every 10 ms while both
/// run (`kmpc soak` samples their resident memory from it).
pub fn run_pair_watched(
    programs: &Programs,
    plant_args: &[String],
    controller_args: &[String],
    restarts: u32,
    watch: &mut dyn FnMut([u32; 2]),
) -> Result<PairExit> {
    let spawn = |(program, lead): &(PathBuf, Vec<String>), args: &[String], name: &str| {
        Command::new(program)
            .args(lead)
            .args(args)
            .spawn()
            .with_context(|| format!("cannot start the {name} ({})", program.display()))
    };
    let mut plant = spawn(&programs.plant, plant_args, "plant")?;
    let mut controller = match spawn(&programs.controller, controller_args, "controller") {
        Ok(c) => c,
        Err(e) => {
            signal(&plant, libc::SIGTERM);
            let _ = plant.wait();
            return Err(e);
        }
    };
    let mut status: [Option<ExitStatus>; 2] = [None, None];
    let mut interrupted = false;
    let mut stop_sent: Option<Instant> = None;
    let mut restarts_left = restarts;
    let mut crashed = false;
    let started = Instant::now();
    loop {
        for (i, child) in [&mut plant, &mut controller].into_iter().enumerate() {
            if status[i].is_none() {
                status[i] = child.try_wait().context("cannot wait for a child")?;
            }
        }
        // The controller crashed (killed by a signal) while the plant runs.
        if let (None, Some(s)) = (status[0], status[1]) {
            if let Some(sig) = s.signal().filter(|_| !termination_requested()) {
                let at = started.elapsed().as_secs_f64();
                eprintln!(
                    "kmpc run: kmpc-controller died (signal {sig}) {at:.3} s after the start; \
                     the plant keeps the car in its watchdog's safe behaviour"
                );
                if restarts_left > 0 {
                    restarts_left -= 1;
                    let mut args = controller_args.to_vec();
                    let instance = restarts - restarts_left;
                    args.extend(["--instance".to_string(), instance.to_string()]);
                    controller = spawn(&programs.controller, &args, "controller")?;
                    status[1] = None;
                    eprintln!(
                        "kmpc run: restarted kmpc-controller ({} restarts left); it rejoins the \
                         running plant",
                        restarts_left
                    );
                    continue;
                }
                // No restart: the plant finishes on its own; the run reports the crash.
                status[1] = Some(ExitStatus::from_raw(1 << 8));
                crashed = true;
            }
        }
        if status.iter().all(Option::is_some) {
            break;
        }
        if status.iter().all(Option::is_none) {
            watch([plant.id(), controller.id()]);
        }
        let failed = status[0].is_some_and(|s| !s.success())
            || (!crashed && status[1].is_some_and(|s| !s.success()));
        if (termination_requested() || failed) && stop_sent.is_none() {
            interrupted |= termination_requested();
            let sig = if interrupted {
                libc::SIGINT
            } else {
                libc::SIGTERM
            };
            for (i, child) in [&plant, &controller].into_iter().enumerate() {
                if status[i].is_none() {
                    signal(child, sig);
                }
            }
            stop_sent = Some(Instant::now());
        }
        if stop_sent.is_some_and(|t| t.elapsed() > Duration::from_secs(5)) {
            for (i, child) in [&mut plant, &mut controller].into_iter().enumerate() {
                if status[i].is_none() {
                    let _ = child.kill();
                    status[i] = Some(child.wait().context("cannot reap a child")?);
                }
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    if interrupted {
        return Ok(PairExit::Interrupted);
    }
    let names = ["kmpc-plant", "kmpc-controller"];
    for (name, s) in names.iter().zip(&status) {
        let s = s.expect("both reaped");
        // A crashed controller was reported when it died; the plant's verdict tells the rest.
        let excused = crashed && *name == "kmpc-controller";
        if !(s.success() || excused) {
            bail!("{name} failed ({s}); see its message above");
        }
    }
    if crashed {
        return Ok(PairExit::ControllerCrashed);
    }
    Ok(PairExit::Done)
}
