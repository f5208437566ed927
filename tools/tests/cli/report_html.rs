//! `report.html` of every kind of output directory, opened in a real headless browser (Debian's
//! chromium over the DevTools protocol, `report_html/browser.rs`): each report is made from a
//! small real output (`kmpc run --clock lockstep`, a 2x2 `kmpc sweep` of two methods with a
//! budget, a short lockstep `kmpc soak`, a one-scenario `kmpc bench`) and must render with no
//! console error, no script and no remote resource, with its headings, its figures and links to
//! files that exist.
//!
//! Without chromium the tests FAIL and name `tools/scripts/install-test-deps.sh`.
//!
//! Screenshots for the docs (`docs/screenshots/{run,sweep,soak,bench}.png`):
//!   KMPC_SCREENSHOTS=1 cargo test --release -p kmpc-tools --test cli report_html::

mod browser;

use crate::common::{expect_success, kmpc_command};
use browser::{Browser, INSTALL_SCRIPT};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// What the page shows, as the browser sees it.
#[derive(Debug, Deserialize)]
struct Facts {
    /// Inline `<svg>` elements in figures.
    svgs: usize,
    /// Of which drawn with a width and a height.
    svgs_drawn: usize,
    /// Text of the `h1` and `h2` headings.
    headings: Vec<String>,
    /// The verdict badge (`PASS`, `FAIL`), if any.
    verdict: Option<String>,
    /// Targets of the links to the directory's files.
    files: Vec<String>,
    /// Scripts, style sheets, images, frames and objects (none belong in the report).
    external: usize,
    /// Table captions.
    captions: Vec<String>,
}

/// The kinds of report whose screenshot goes into `docs/screenshots/`.
const SCREENSHOTS: [&str; 4] = ["run", "sweep", "soak", "bench"];

/// The expression that gathers [`Facts`].
const FACTS: &str = r#"JSON.stringify({
  svgs: document.querySelectorAll('figure svg').length,
  svgs_drawn: Array.from(document.querySelectorAll('figure svg')).filter(s => {
    const r = s.getBoundingClientRect(); return r.width > 100 && r.height > 50; }).length,
  headings: Array.from(document.querySelectorAll('h1, h2')).map(h => h.textContent),
  verdict: (document.getElementById('verdict') || {}).textContent || null,
  files: Array.from(document.querySelectorAll('#files a')).map(a => a.getAttribute('href')),
  external: document.querySelectorAll('script, link, img, iframe, object, embed').length,
  captions: Array.from(document.querySelectorAll('caption')).map(c => c.textContent)
})"#;

/// Opens `dir/report.html`, checks what every report must have and returns its facts; with
/// `KMPC_SCREENSHOTS` set, saves `docs/screenshots/<kind>.png`.
fn open_report(dir: &Path, kind: &str) -> Facts {
    let page = dir.join("report.html");
    let html = std::fs::read_to_string(&page).expect("report.html is written");
    for remote in ["src=\"http", "href=\"http", "<script", "url(http"] {
        assert!(!html.contains(remote), "{kind}: `{remote}` in the report");
    }
    let mut browser = Browser::launch();
    let session = browser.open(&page.canonicalize().unwrap());
    let facts: Facts = browser.evaluate(&session, FACTS);
    if SCREENSHOTS.contains(&kind) && std::env::var_os("KMPC_SCREENSHOTS").is_some() {
        let png = browser.screenshot(&session, 9000.0);
        let out = workspace().join("docs/screenshots");
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(out.join(format!("{kind}.png")), png).unwrap();
    }
    assert!(browser.errors.is_empty(), "{kind}: {:?}", browser.errors);
    assert_eq!(facts.external, 0, "{kind}: {facts:?}");
    assert_eq!(
        facts.svgs, facts.svgs_drawn,
        "{kind}: every figure is drawn: {facts:?}"
    );
    assert!(facts.headings.iter().any(|h| h == "Files"), "{facts:?}");
    assert!(!facts.files.is_empty(), "{kind}: no file links");
    for file in &facts.files {
        assert!(dir.join(file).is_file(), "{kind}: link to a missing {file}");
    }
    facts
}

/// The workspace root.
fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Asserts that every heading of `expected` is on the page.
fn assert_headings(facts: &Facts, expected: &[&str]) {
    for h in expected {
        assert!(
            facts.headings.iter().any(|x| x == h),
            "heading `{h}` missing: {:?}",
            facts.headings
        );
    }
}

/// Runs `kmpc` with `args` and `--out`/`--run-id` style arguments; returns stdout.
fn kmpc_in(args: &[&str], out: &Path) -> String {
    let output = kmpc_command()
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    expect_success(&output)
}

#[test]
fn a_run_report_shows_the_path_the_states_and_the_latency() {
    let _cores = crate::common::cores();
    let out = tempfile::tempdir().unwrap();
    let id = crate::common::unique_run_id("html-run");
    kmpc_in(
        &[
            "run",
            "--clock",
            "lockstep",
            "--scenario",
            "30:22",
            "--run-id",
            &id,
        ],
        out.path(),
    );
    let facts = open_report(&out.path().join(&id), "run");
    assert_eq!(facts.verdict.as_deref(), Some("PASS"));
    assert_eq!(facts.svgs, 3, "path, states, latency: {facts:?}");
    assert_headings(
        &facts,
        &[
            format!("kmpc run {id}").as_str(),
            "Path, gates and lane bounds",
            "Controls and states against time",
            "Deadline",
            "Watchdog",
            "Latency percentiles",
        ],
    );
    for file in [
        "trajectory.svg",
        "states.svg",
        "latency.svg",
        "report.json",
        "trajectory.csv",
    ] {
        assert!(facts.files.iter().any(|f| f == file), "{file}: {facts:?}");
    }
}

#[test]
fn a_grid_run_report_links_every_run_s_report() {
    let _cores = crate::common::cores();
    let out = tempfile::tempdir().unwrap();
    let id = crate::common::unique_run_id("html-grid");
    let args = [
        "run",
        "--clock",
        "lockstep",
        "--grid",
        "paper",
        "--resolution",
        "1x2",
        "--run-id",
        &id,
    ];
    kmpc_in(&args, out.path());
    let root = out.path().join(&id);
    let facts = open_report(&root, "grid");
    assert_headings(&facts, &["Reports of the runs"]);
    assert!(facts.files.iter().any(|f| f == "grid.json"), "{facts:?}");
    let points = ["000-L20-U15", "001-L20-U30"];
    for run in points {
        let run_facts = open_report(&root.join(run), "grid-point");
        assert_eq!(run_facts.svgs, 3, "{run}: {run_facts:?}");
    }
    // `kmpc report` writes every page of the grid again from its files.
    let pages: Vec<PathBuf> = std::iter::once(root.join("report.html"))
        .chain(points.iter().map(|p| root.join(p).join("report.html")))
        .collect();
    let before: Vec<String> = pages.iter().map(|p| read(p)).collect();
    for page in &pages {
        std::fs::remove_file(page).unwrap();
    }
    expect_success(&kmpc_command().arg("report").arg(&root).output().unwrap());
    for (page, before) in pages.iter().zip(&before) {
        let after = read(page);
        assert_eq!(
            after.matches("<svg").count(),
            before.matches("<svg").count(),
            "{page:?}"
        );
        assert_eq!(
            after.matches("<h2").count(),
            before.matches("<h2").count(),
            "{page:?}"
        );
    }
    // A point directory that grid.json names but that is gone is an error naming it.
    std::fs::remove_dir_all(root.join(points[1])).unwrap();
    let failed = kmpc_command().arg("report").arg(&root).output().unwrap();
    assert!(!failed.status.success());
    let err = crate::common::stderr(&failed);
    assert!(err.contains("`001-L20-U30`"), "{err}");
}

/// The text of `path`.
fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_sweep_report_shows_the_maps_the_budget_curves_and_table_iv() {
    let _cores = crate::common::cores();
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("sweep");
    kmpc_in(
        &[
            "sweep",
            "--methods",
            "lhs-cr100,ll",
            "--resolution",
            "2x2",
            "--budget-ms",
            "50,inf",
        ],
        &dir,
    );
    let facts = open_report(&dir, "sweep");
    assert_eq!(
        facts.svgs, 4,
        "2 maps, success vs T_update, budget: {facts:?}"
    );
    assert_headings(
        &facts,
        &[
            "Success rate",
            "Success maps",
            "Success and deadline misses against the per-solve budget",
            "Table IV: solve times per trajectory",
            "Real-time budget study",
        ],
    );
    assert!(
        facts.files.iter().any(|f| f == "budget-study.svg"),
        "{facts:?}"
    );
}

#[test]
fn a_soak_report_shows_the_minutes_and_the_failed_maneuvers() {
    let _cores = crate::common::cores();
    let out = tempfile::tempdir().unwrap();
    let id = crate::common::unique_run_id("html-soak");
    // Lockstep: the 2x2 grid (its hard corner fails) cycled for 2 s in a few seconds; the
    // verdict's limits are wide, for a debug build on a loaded machine.
    let args = [
        "soak",
        "--clock",
        "lockstep",
        "--duration",
        "2s",
        "--warmup",
        "0.2s",
        "--rss-every",
        "0.1",
        "--resolution",
        "2x2",
        "--deadline-ms",
        "10000",
        "--max-rss-growth-mib",
        "256",
        "--run-id",
        &id,
    ];
    kmpc_in(&args, out.path());
    let facts = open_report(&out.path().join(&id), "soak");
    assert_eq!(facts.verdict.as_deref(), Some("PASS"));
    assert_eq!(facts.svgs, 1, "the per-minute plot: {facts:?}");
    assert_headings(&facts, &["Per minute", "Failed maneuvers"]);
    assert!(
        facts
            .captions
            .iter()
            .any(|c| c.starts_with("Failed maneuvers")),
        "the 2x2 grid's hard corner fails: {facts:?}"
    );
}

#[test]
fn a_bench_report_shows_the_solve_times_with_the_machine() {
    let _cores = crate::common::cores();
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("bench");
    let args = [
        "bench",
        "--methods",
        "lhs-cr100,ll",
        "--backends",
        "active-set,clarabel",
        "--scenarios",
        "45:15",
        "--repeats",
        "1",
        "--core",
        "none",
    ];
    kmpc_in(&args, &dir);
    let facts = open_report(&dir, "bench");
    assert_headings(&facts, &["kmpc bench", "Machine", "Solve times"]);
    assert!(
        facts
            .captions
            .iter()
            .any(|c| c.starts_with("Solve time per formulation and backend")),
        "{facts:?}"
    );
    assert!(
        facts.captions.iter().any(|c| c.contains("host steals")),
        "{facts:?}"
    );
}

#[test]
fn a_missing_browser_fails_naming_the_install_script() {
    let Err(e) = Browser::launch_at(Path::new("/nonexistent/chromium")) else {
        panic!("a browser at /nonexistent");
    };
    assert!(e.contains(INSTALL_SCRIPT), "{e}");
}

#[test]
fn the_browser_reports_a_page_with_console_errors() {
    let _cores = crate::common::cores();
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("broken.html");
    std::fs::write(
        &page,
        "<!DOCTYPE html><title>t</title><script>console.error('bad figure');\
         throw new Error('boom');</script>",
    )
    .unwrap();
    let mut browser = Browser::launch();
    browser.open(&page);
    let errors = browser.errors.join("\n");
    assert!(errors.contains("bad figure"), "{errors}");
    assert!(errors.contains("boom"), "{errors}");
}

/// Copies the files (not the subdirectories) of `results/<name>` into `to`.
fn copy_results(name: &str, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(workspace().join("results").join(name)).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    }
}

#[test]
fn kmpc_report_rebuilds_the_reports_of_the_results_directories() {
    let _cores = crate::common::cores();
    let out = tempfile::tempdir().unwrap();
    let kinds = [
        ("budget-paper", "sweep-results"),
        ("soak-10min-50hz", "soak-results"),
        ("bench-active-set", "bench-results"),
    ];
    for (name, _) in kinds {
        copy_results(name, &out.path().join(name));
    }
    let dirs: Vec<PathBuf> = kinds.iter().map(|(n, _)| out.path().join(n)).collect();
    let output = kmpc_command().arg("report").args(&dirs).output().unwrap();
    expect_success(&output);
    let sweep = open_report(&dirs[0], "sweep-results");
    assert_eq!(
        sweep.svgs, 5,
        "3 maps, success vs T_update, budget: {sweep:?}"
    );
    assert_headings(
        &sweep,
        &[
            "Table IV: solve times per trajectory",
            "Real-time budget study",
        ],
    );
    let budget = std::fs::read_to_string(dirs[0].join("budget-study.svg")).unwrap();
    assert!(
        !budget.contains("#FFE119"),
        "no yellow line in the redrawn budget study"
    );
    let soak = open_report(&dirs[1], "soak-results");
    assert_eq!(soak.verdict.as_deref(), Some("PASS"));
    let bench = open_report(&dirs[2], "bench-results");
    assert_headings(&bench, &["Machine", "Solve times"]);
}

#[test]
fn bad_input_is_an_error_naming_the_file_and_leaves_no_report() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("soak.json"), "{\"settings\": 1}").unwrap();
    let output = kmpc_command()
        .arg("report")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!output.status.success());
    let err = crate::common::stderr(&output);
    assert!(err.contains("soak.json"), "{err}");
    let empty = tempfile::tempdir().unwrap();
    let output = kmpc_command()
        .arg("report")
        .arg(empty.path())
        .output()
        .unwrap();
    let err = crate::common::stderr(&output);
    assert!(err.contains("not an output directory"), "{err}");
    for d in [dir.path(), empty.path()] {
        let names: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert!(!names.iter().any(|n| n == "report.html"), "{names:?}");
        assert!(names.len() <= 1, "no temporary file left: {names:?}");
    }
}
