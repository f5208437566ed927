//! A sharded `kmpc sweep` as a Slurm job array, for real: `tools/slurm/test-array.sh` starts a
//! one-node Slurm cluster of its own (`tools/slurm/local-cluster.sh`, which installs Debian's
//! `slurm-wlm` and `munge` when they are missing; root), runs the small LL-MPC sweep unsharded,
//! then as a 4-task array plus the dependent merge (`tools/slurm/submit.sh`), compares the merged
//! `runs.csv` with the unsharded one (wall-clock columns removed, rows sorted), checks that a
//! shard killed with SIGKILL and rerun ends as an undisturbed one, and always stops the cluster.
//!
//! Run alone with `cargo test --release -p kmpc-tools --test cli slurm::`.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

#[test]
fn sharded_sweep_runs_as_a_slurm_job_array_and_merges_to_the_unsharded_runs() {
    // The array's tasks and the sweeps take both cores.
    let _cores = crate::common::cores();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("kmpc-tools lives one level below the repository root");
    let script = root.join("tools/slurm/test-array.sh");
    let start = Instant::now();
    let out = Command::new("bash")
        .arg(&script)
        .arg(env!("CARGO_BIN_EXE_kmpc"))
        .current_dir(root)
        .output()
        .expect("bash runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{} failed ({}) after {:.1} s (it needs root, or slurm-wlm and munge installed by \
         tools/scripts/install-test-deps.sh):\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        script.display(),
        out.status,
        start.elapsed().as_secs_f64()
    );
    assert!(
        stdout.lines().any(|l| l == "PASS: test-array"),
        "no closing PASS line:\n{stdout}\n{stderr}"
    );
}
