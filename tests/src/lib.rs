//! Integration tests of the kmpc workspace live in `tests/`; this library holds what they share:
//! finding the workspace binaries and running the process pair.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace binary `name` (`kmpc`, `kmpc-plant`, `kmpc-controller`) of the profile this test
/// was built with: `target/<profile>/<name>`, next to the `deps/` directory of the running test.
/// `cargo test --workspace` builds all three (their packages have integration tests); after
/// `cargo test -p kmpc-tests` alone, run `cargo build` with the same profile first.
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its executable");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("tests run from target/<profile>/deps");
    let bin = profile_dir.join(name);
    assert!(
        bin.is_file(),
        "{} is missing: build the workspace binaries with this profile first \
         (`cargo build --release`, or `cargo test --workspace --release`)",
        bin.display()
    );
    bin
}

/// A run id unique to this test process and `tag`, so tests can run in parallel.
pub fn run_id(tag: &str) -> String {
    format!("test-{tag}-{}", std::process::id())
}

/// Runs `kmpc-plant` and `kmpc-controller` of run `run_id` in `dir` with their extra options;
/// returns both outputs (plant, controller) after both exited.
pub fn run_pair(run_id: &str, dir: &Path, plant: &[&str], controller: &[&str]) -> (Output, Output) {
    let common = |cmd: &mut Command| {
        cmd.arg("--run-id")
            .arg(run_id)
            .arg("--run-dir")
            .arg(dir)
            .arg("--peer-timeout")
            .arg("20");
    };
    let mut p = Command::new(workspace_bin("kmpc-plant"));
    common(&mut p);
    p.args(plant);
    let mut c = Command::new(workspace_bin("kmpc-controller"));
    common(&mut c);
    c.args(controller);
    let p = p
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("kmpc-plant starts");
    let c = c
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("kmpc-controller starts");
    let c = c.wait_with_output().expect("kmpc-controller ends");
    let p = p.wait_with_output().expect("kmpc-plant ends");
    for (name, out) in [("plant", &p), ("controller", &c)] {
        assert!(
            out.status.success(),
            "{name} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    (p, c)
}

/// The rows of a `trajectory.csv` (header `t,x,y,r,V,psi,U,a_x,delta_f,watchdog`, on the roll
/// plant followed by `phi,p,ltr_front,ltr_rear`) as numbers:
/// the first nine columns (the watchdog mode: [`read_watchdog_modes`]).
pub fn read_trajectory(path: &Path) -> Vec<[f64; 9]> {
    read_rows(path)
        .into_iter()
        .map(|v| v[..9].try_into().expect("9 columns"))
        .collect()
}

/// The `watchdog` column of a `trajectory.csv` (0 normal, 1 stale plan, 2 fallback).
pub fn read_watchdog_modes(path: &Path) -> Vec<u8> {
    read_rows(path).into_iter().map(|v| v[9] as u8).collect()
}

fn read_rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).expect("the trajectory exists");
    let mut lines = text.lines();
    let header = lines.next().expect("a header");
    let columns = match header {
        "t,x,y,r,V,psi,U,a_x,delta_f,watchdog" => 10,
        // The roll plant's (issue #21).
        "t,x,y,r,V,psi,U,a_x,delta_f,watchdog,phi,p,ltr_front,ltr_rear" => 14,
        other => panic!("unexpected trajectory header {other}"),
    };
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("a number")).collect();
            assert_eq!(v.len(), columns, "{columns} columns: {l}");
            v
        })
        .collect()
}

/// Reads a JSON report as its type (`PlantReport`, `ControllerReport`, `RunReport`,
/// `SoakSummary`, ...); panics with the file and the field when it is not one.
pub fn read_report<T: serde::de::DeserializeOwned>(path: &Path) -> T {
    kmpc_link::run_dir::read_json(path).unwrap_or_else(|e| panic!("{e}"))
}

/// A child process that is killed (SIGKILL) and reaped when dropped, so a failing test leaves
/// no process behind; its stderr goes to `<dir>/<name>.stderr`.
pub struct Proc {
    /// The child.
    pub child: std::process::Child,
    /// Where its stderr goes.
    pub stderr: PathBuf,
}

impl Proc {
    /// Starts workspace binary `bin` with `args`, stderr into `dir/<name>.stderr`.
    pub fn start(bin: &str, name: &str, dir: &Path, args: &[&str]) -> Self {
        std::fs::create_dir_all(dir).expect("the test directory");
        let stderr = dir.join(format!("{name}.stderr"));
        let file = std::fs::File::create(&stderr).expect("a stderr file");
        let child = Command::new(workspace_bin(bin))
            .args(args)
            .stdout(std::process::Stdio::null())
            .stderr(file)
            .spawn()
            .unwrap_or_else(|e| panic!("{bin} starts: {e}"));
        Self { child, stderr }
    }

    /// SIGKILL, then reap (so iceoryx2 sees the process dead).
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Waits up to `timeout` for the exit; `None` if it is still running.
    pub fn wait_for(&mut self, timeout: std::time::Duration) -> Option<std::process::ExitStatus> {
        let start = std::time::Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                return Some(s);
            }
            if start.elapsed() > timeout {
                return None;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// Waits up to `timeout` for the exit and asserts it was a success; the panic names the
    /// process, its status and its stderr.
    pub fn expect_success(&mut self, timeout: std::time::Duration) {
        let name = self
            .stderr
            .file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        let status = self
            .wait_for(timeout)
            .unwrap_or_else(|| panic!("the {name} did not end within {timeout:?}"));
        assert!(
            status.success(),
            "the {name} exited with {status}:\n{}",
            self.stderr_text()
        );
    }

    /// Its stderr so far.
    pub fn stderr_text(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.kill9();
        }
    }
}

/// The common options of a pair process of run `run_id` writing into `dir`.
pub fn pair_options(run_id: &str, dir: &Path) -> Vec<String> {
    vec![
        "--run-id".into(),
        run_id.into(),
        "--run-dir".into(),
        dir.display().to_string(),
    ]
}

/// Waits up to `timeout` until `file` has at least `lines` lines (a running plant's trajectory
/// grows as its writer flushes); false on timeout.
pub fn wait_for_lines(file: &Path, lines: usize, timeout: std::time::Duration) -> bool {
    let start = std::time::Instant::now();
    while start.elapsed() < timeout {
        let n = std::fs::read(file)
            .map(|b| b.iter().filter(|&&c| c == b'\n').count())
            .unwrap_or(0);
        if n >= lines {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    false
}

/// The two cores, as the system tests that run the pair on the real-time clock share them: many
/// such tests may run at once ([`cores_shared`]), as the tests of one file always did, but a
/// test that spins both cores ([`cores_exclusive`]) runs alone.
static CORES: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// A share of the cores for a real-time pair test (see [`CORES`]).
pub fn cores_shared() -> std::sync::RwLockReadGuard<'static, ()> {
    CORES.read().unwrap_or_else(|e| e.into_inner())
}

/// Both cores for a test that spins them (see [`CORES`]).
pub fn cores_exclusive() -> std::sync::RwLockWriteGuard<'static, ()> {
    CORES.write().unwrap_or_else(|e| e.into_inner())
}
