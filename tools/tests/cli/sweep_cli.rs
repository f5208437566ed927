//! `kmpc sweep` and `kmpc bench` end to end on tiny grids, and their refusals of bad input.

use crate::common::{kmpc, stderr};
use std::path::Path;

#[test]
fn sweep_writes_runs_maps_summary_and_solve_times() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("sweep");
    let out = kmpc(&[
        "sweep",
        "--methods",
        "lhs-cr100",
        "--t-update",
        "0.1,0.2",
        "--resolution",
        "2x2",
        "--out",
        out_dir.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let runs = std::fs::read_to_string(out_dir.join("runs.csv")).unwrap();
    let lines: Vec<&str> = runs.lines().collect();
    assert!(lines[0].starts_with("run,method,label,cr,t_update,budget_ms,l_obs1,u0,draw,mu,"));
    assert_eq!(
        lines.len(),
        1 + 2 * 4,
        "one row per T_update and grid point"
    );
    let rows = crate::common::csv_rows(&out_dir.join("runs.csv"));
    let at = |t: &str, l: &str, u0: &str| {
        rows.iter()
            .find(|r| r["t_update"] == t && r["l_obs1"] == l && r["u0"] == u0)
            .unwrap_or_else(|| panic!("no row at {t} s, {l} m, {u0} m/s: {runs}"))
    };
    // The easy corner passes (L = 45 m at 15 m/s) and the hard corner (20 m at 30 m/s) fails.
    assert_eq!(at("0.1", "45", "15")["pass"], "true", "{runs}");
    assert_eq!(at("0.1", "20", "30")["pass"], "false", "{runs}");
    assert!(rows
        .iter()
        .all(|r| r["method"] == "lhs-cr100" && r["budget_ms"] == "inf"));
    // Without --perturb every run is on the nominal plant.
    assert!(rows
        .iter()
        .all(|r| r["draw"] == "0" && r["mu"] == "1" && r["delay_ms"] == "0"));
    let indices: Vec<&str> = rows.iter().map(|r| r["run"].as_str()).collect();
    assert_eq!(indices, ["0", "1", "2", "3", "4", "5", "6", "7"]);
    for f in [
        "map-lhs-cr100-tu0.1.svg",
        "map-lhs-cr100-tu0.2.svg",
        "success-vs-tupdate.svg",
    ] {
        let svg = std::fs::read_to_string(out_dir.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("LHS-MPC"), "{f}");
    }
    let summary = std::fs::read_to_string(out_dir.join("summary.json")).unwrap();
    assert!(
        summary.contains("\"success_rate\"") && summary.contains("\"paper_success_rate\": 63.0")
    );
    let table = std::fs::read_to_string(out_dir.join("solve-times.csv")).unwrap();
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(rows.len(), 3, "header, easy and hard: {table}");
    assert!(
        rows[1].starts_with("easy,lhs-cr100,LHS-MPC (CR 100%),45.0,15.0,true"),
        "{table}"
    );
    assert!(
        rows[2].starts_with("hard,") && rows[2].contains(",true,"),
        "the hard point is a passed run: {table}"
    );
}

#[test]
fn sweep_refuses_bad_input_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let o = out.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (
            &["sweep", "--budget-ms", "5,-1", "--out", o],
            "`-1` is not a budget",
        ),
        (
            &["sweep", "--methods", "lhs-cr55", "--out", o],
            "unknown method `lhs-cr55`",
        ),
        (
            &["sweep", "--resolution", "3by3", "--out", o],
            "--resolution `3by3`",
        ),
        (
            &[
                "sweep",
                "--t-update",
                "0.15",
                "--resolution",
                "1x1",
                "--out",
                o,
            ],
            "key `ocp.t_update`",
        ),
        (
            &["sweep", "--config", "/nonexistent.toml", "--out", o],
            "cannot read /nonexistent.toml",
        ),
    ];
    for (args, want) in cases {
        let r = kmpc(args);
        assert!(!r.status.success(), "{args:?} must fail");
        assert!(stderr(&r).contains(want), "{args:?}: {}", stderr(&r));
    }
    assert!(
        !Path::new(&out).exists(),
        "nothing is written for refused input"
    );
}

#[test]
fn bench_times_every_method_on_the_same_states() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("bench");
    let out = kmpc(&[
        "bench",
        "--methods",
        "lhs-cr100,ll",
        "--scenarios",
        "30:22",
        "--repeats",
        "1",
        "--core",
        "none",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let mut csv = csv::Reader::from_path(out_dir.join("bench.csv")).unwrap();
    let header = csv.headers().unwrap().clone();
    let column = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (method, backend, solves) = (column("method"), column("backend"), column("solves"));
    let rows: Vec<(String, String, usize)> = csv
        .records()
        .map(|r| {
            let r = r.unwrap();
            (
                r[method].to_string(),
                r[backend].to_string(),
                r[solves].parse().unwrap(),
            )
        })
        .collect();
    let pairs: Vec<(&str, &str)> = rows
        .iter()
        .map(|(m, b, _)| (m.as_str(), b.as_str()))
        .collect();
    assert_eq!(
        pairs,
        [
            ("lhs-cr100", "active-set"),
            ("lhs-cr100", "clarabel"),
            ("ll", "active-set"),
            ("ll", "clarabel")
        ],
        "every method on every backend (the default --backends)"
    );
    assert!(rows[0].2 > 10);
    assert!(
        rows.iter().all(|r| r.2 == rows[0].2),
        "every method and backend solves the same states: {rows:?}"
    );
    let bad = kmpc(&[
        "bench",
        "--scenarios",
        "30-22",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(
        !bad.status.success() && stderr(&bad).contains("`30-22` is not L:U0"),
        "{}",
        stderr(&bad)
    );
}

#[test]
fn budget_study_at_an_unbounded_budget_reproduces_the_plain_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = |name: &str, extra: &[&str]| {
        let out_dir = dir.path().join(name);
        let mut args = vec![
            "sweep",
            "--methods",
            "lhs-cr100,ll",
            "--resolution",
            "2x2",
            "--out",
            out_dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = kmpc(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        out_dir
    };
    let plain = sweep("plain", &[]);
    let study = sweep("study", &["--budget-ms", "0.001,inf"]);
    // Per-run rows without the timing columns (solve times differ from run to run).
    let outcome = |dir: &Path, budget: &str| -> Vec<Vec<String>> {
        let keep = [
            "method", "t_update", "l_obs1", "u0", "pass", "failure", "fail_t", "solves",
        ];
        crate::common::csv_rows(&dir.join("runs.csv"))
            .iter()
            .filter(|r| r["budget_ms"] == budget)
            .map(|r| keep.iter().map(|k| format!("{k}={}", r[*k])).collect())
            .collect()
    };
    assert_eq!(outcome(&plain, "inf").len(), 8);
    assert_eq!(outcome(&plain, "inf"), outcome(&study, "inf"));
    let csv = std::fs::read_to_string(study.join("budget-study.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "method,label,t_update,budget_ms,runs,passes,success_rate,solves,deadline_misses,deadline_miss_rate"
    );
    assert_eq!(lines.len(), 1 + 2 * 2, "{csv}");
    for line in &lines[1..] {
        let f: Vec<&str> = line.split(',').collect();
        if f[3] == "inf" {
            assert_eq!(f[8], "0", "no deadline without a budget: {line}");
        } else {
            // A 1 us budget stops every solve: each one is a miss and no run passes.
            assert_eq!(f[5], "0", "{line}");
            assert_eq!(f[7], f[8], "every solve missed: {line}");
            assert_eq!(f[9], "100.0", "{line}");
        }
    }
    let svg = std::fs::read_to_string(study.join("budget-study.svg")).unwrap();
    assert!(svg.contains("Deadline misses") && svg.contains("LL-MPC"));
}
