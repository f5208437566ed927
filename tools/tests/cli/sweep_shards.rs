//! `kmpc sweep --perturb --shard K/N` and `kmpc sweep merge` end to end: shards merged equal the
//! unsharded sweep, a killed shard resumes to the same rows, and what is refused.

use crate::common::{csv_rows, kmpc, kmpc_command, stderr};
use std::collections::BTreeMap;
use std::path::Path;

/// The wall-clock columns of runs.csv (they differ between any two runs of a sweep).
const TIMING: [&str; 6] = [
    "solve_mean_ms",
    "solve_p50_ms",
    "solve_p99_ms",
    "solve_max_ms",
    "solve_total_ms",
    "solve_times_us",
];

/// A small perturbed LL-MPC sweep: 2x2 points x 2 draws.
const SMALL: [&str; 10] = [
    "sweep",
    "--methods",
    "ll",
    "--resolution",
    "2x2",
    "--perturb",
    "mu=0.6..1.0,delay_ms=0..20,noise=0..1",
    "--draws",
    "2",
    "--seed=7",
];

fn sweep(out: &Path, args: &[&str], extra: &[&str]) -> String {
    let mut all: Vec<&str> = args.to_vec();
    all.extend_from_slice(extra);
    all.extend_from_slice(&["--out", out.to_str().unwrap()]);
    let o = kmpc(&all);
    assert!(o.status.success(), "{all:?}: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// runs.csv's rows without the timing columns, in file order.
fn deterministic_rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    csv_rows(path)
        .into_iter()
        .map(|mut r| {
            for c in TIMING {
                assert!(r.remove(c).is_some(), "runs.csv has {c}");
            }
            r
        })
        .collect()
}

#[test]
fn shards_merged_equal_the_unsharded_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    sweep(&whole, &SMALL, &["--jobs", "2"]);
    let mut shards = Vec::new();
    for k in 1..=3 {
        let shard = dir.path().join(format!("shard-{k}"));
        let printed = sweep(
            &shard,
            &SMALL,
            &["--jobs", "1", "--shard", &format!("{k}/3")],
        );
        assert!(printed.contains(&format!("shard {k}/3:")), "{printed}");
        assert!(
            !shard.join("summary.json").exists(),
            "a shard writes rows only"
        );
        shards.push(shard);
    }
    let merged = dir.path().join("merged");
    let mut args = vec!["sweep", "merge", merged.to_str().unwrap()];
    args.extend(shards.iter().map(|s| s.to_str().unwrap()));
    let o = kmpc(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = deterministic_rows(&whole.join("runs.csv"));
    let b = deterministic_rows(&merged.join("runs.csv"));
    assert_eq!(a.len(), 8);
    assert_eq!(a, b);
    // The draws differ between points and draws, and each run carries its own.
    let mus: std::collections::BTreeSet<&str> = a.iter().map(|r| r["mu"].as_str()).collect();
    assert_eq!(mus.len(), 8, "{mus:?}");
    for file in ["robustness.csv", "sweep.json"] {
        let x = std::fs::read_to_string(whole.join(file)).unwrap();
        let y = std::fs::read_to_string(merged.join(file)).unwrap();
        assert_eq!(x, y, "{file}");
    }
    for file in [
        "summary.json",
        "report.html",
        "robustness-mu.svg",
        "robustness-noise.svg",
    ] {
        assert!(merged.join(file).is_file(), "{file}");
    }
    let html = std::fs::read_to_string(merged.join("report.html")).unwrap();
    assert!(html.contains("Robustness under plant mismatch"));
    // `kmpc report` rebuilds the page from the files, the robustness study included.
    std::fs::remove_file(merged.join("report.html")).unwrap();
    let o = kmpc(&["report", merged.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rebuilt = std::fs::read_to_string(merged.join("report.html")).unwrap();
    assert!(rebuilt.contains("Robustness under plant mismatch"));
    assert!(rebuilt.contains("Success against mu under plant mismatch"));
}

#[test]
fn a_killed_shard_resumes_to_the_same_rows() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "sweep",
        "--methods",
        "ll",
        "--resolution",
        "4x4",
        "--perturb",
        "mu=0.5..1.0,delay_ms=0..30",
        "--draws",
        "4",
        "--shard",
        "1/2",
        "--jobs",
        "1",
    ];
    let calm = dir.path().join("calm");
    sweep(&calm, &args, &[]);
    let expected = deterministic_rows(&calm.join("runs.csv"));
    assert_eq!(expected.len(), 32);

    let killed = dir.path().join("killed");
    let mut child = kmpc_command()
        .args(args)
        .args(["--out", killed.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let runs = killed.join("runs.csv");
    let start = std::time::Instant::now();
    let rows_on_disk = loop {
        let n = std::fs::read_to_string(&runs).map_or(0, |t| t.lines().count().saturating_sub(1));
        if n >= 3 || start.elapsed().as_secs() > 60 {
            break n;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        (3..32).contains(&rows_on_disk),
        "killed with {rows_on_disk} rows on disk"
    );
    let printed = sweep(&killed, &args, &[]);
    assert!(printed.contains("resuming in"), "{printed}");
    assert_eq!(deterministic_rows(&runs), expected);
}

#[test]
fn merge_refuses_shards_of_other_sweeps_missing_and_unfinished_ones() {
    let dir = tempfile::tempdir().unwrap();
    let shard = |name: &str, k: usize, seed: &str| {
        let path = dir.path().join(name);
        let mut args: Vec<&str> = SMALL.to_vec();
        args.retain(|a| !a.starts_with("--seed"));
        let seed = format!("--seed={seed}");
        let k = format!("{k}/2");
        sweep(&path, &args, &[&seed, "--shard", &k, "--jobs", "1"]);
        path
    };
    let (a1, a2, b2) = (
        shard("a1", 1, "7"),
        shard("a2", 2, "7"),
        shard("b2", 2, "8"),
    );
    let merge = |shards: &[&Path]| {
        let out = dir.path().join("merged");
        let mut args = vec![
            "sweep".to_string(),
            "merge".into(),
            out.display().to_string(),
        ];
        args.extend(shards.iter().map(|s| s.display().to_string()));
        let o = kmpc_command().args(&args).output().unwrap();
        assert!(!o.status.success());
        assert!(!out.join("runs.csv").exists(), "no half-written output");
        stderr(&o)
    };
    let err = merge(&[&a1, &b2]);
    assert!(err.contains("is not part of sweep"), "{err}");
    let err = merge(&[&a1]);
    assert!(err.contains("shards missing: 2/2"), "{err}");
    let err = merge(&[&a1, &a1]);
    assert!(err.contains("given twice"), "{err}");
    // A shard with its last row lost (killed before the rerun) is not finished.
    let text = std::fs::read_to_string(a2.join("runs.csv")).unwrap();
    let kept: Vec<&str> = text.lines().collect();
    std::fs::write(
        a2.join("runs.csv"),
        kept[..kept.len() - 1].join("\n") + "\n",
    )
    .unwrap();
    let err = merge(&[&a1, &a2]);
    assert!(
        err.contains("is not finished (3 of its 4 runs); rerun it"),
        "{err}"
    );
    // A kill in the middle of a row leaves a line cut short.
    let cut = kept[..kept.len() - 1].join("\n") + "\n" + &kept[kept.len() - 1][..40];
    std::fs::write(a2.join("runs.csv"), cut).unwrap();
    let err = merge(&[&a1, &a2]);
    assert!(err.contains("its last row was cut short"), "{err}");
}

#[test]
fn perturbed_sweeps_refuse_bad_input_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let refused = |extra: &[&str], expected: &str| {
        let mut args = vec!["sweep", "--methods", "ll", "--resolution", "2x2"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let o = kmpc(&args);
        assert!(!o.status.success(), "{extra:?}");
        let err = stderr(&o);
        assert!(err.contains(expected), "{extra:?}: {err}");
        assert!(!out.exists(), "{extra:?}: no output directory");
    };
    refused(
        &["--perturb", "grip=0.5..1"],
        "unknown name `grip` (known: mu, mass",
    );
    refused(
        &["--perturb", "mu=1.0..0.5"],
        "`mu=1.0..0.5`: the lower end 1 is above",
    );
    refused(&["--perturb", "mu=0..1"], "mu = 0 must be in (0, 2]");
    refused(
        &["--draws", "4"],
        "--draws and --perturb-grid need --perturb",
    );
    refused(
        &["--perturb", "mu=0.5..1", "--draws", "0"],
        "--draws must be at least 1",
    );
    refused(
        &["--shard", "3/2"],
        "--shard `3/2`: expected K/N with 1 <= K <= N",
    );
    refused(
        &["--perturb", "steer_rate=30..inf"],
        "a range needs finite ends",
    );
    refused(
        &[
            "--perturb",
            "mu=0.5..1,mass=1..2,delay_ms=0..40",
            "--perturb-grid",
            "--draws",
            "50",
        ],
        "--draws 50 with --perturb-grid: more than 100000 plant draws per scenario point",
    );
}

#[test]
fn a_directory_of_another_sweep_is_refused_unless_restarted() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    sweep(&out, &SMALL, &["--jobs", "1"]);
    let mut other: Vec<&str> = SMALL.to_vec();
    other.retain(|a| !a.starts_with("--seed"));
    let args: Vec<&str> = other
        .iter()
        .copied()
        .chain(["--seed=8", "--out", out.to_str().unwrap()])
        .collect();
    let o = kmpc(&args);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("settings differ); use another --out, or --restart"),
        "{}",
        stderr(&o)
    );
    let restarted: Vec<&str> = args.iter().copied().chain(["--restart"]).collect();
    let o = kmpc(&restarted);
    assert!(o.status.success(), "{}", stderr(&o));
    // The same sweep again resumes with nothing to do and rewrites its outputs.
    let again = sweep(&out, &args[..args.len() - 2], &[]);
    assert!(again.contains("8 runs done, 0 to go"), "{again}");
}
