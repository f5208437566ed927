//! `runs.csv`: one row per closed-loop run of a sweep, written and read by one type
//! ([`RunRow`]). A sweep appends each row as its run ends and flushes it ([`RunLog`]), so a
//! killed sweep loses at most the runs in flight and a rerun resumes from the rows on disk; the
//! finished file is rewritten in run order ([`write_runs_csv`]); `kmpc sweep merge` reads shards
//! back ([`read_whole_rows`]).

use crate::stats::quantile;
use anyhow::{anyhow, bail, Context, Result};
use kmpc_controller::methods::Formulation;
use kmpc_vehicle::mismatch::{Knob, PlantMismatch};
use kmpc_vehicle::scenario::Verdict;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

/// How a run ended, as `runs.csv` records it.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The maneuver passed.
    pub passed: bool,
    /// The failure's tag (`gate1`, `lane`, ...; empty on a pass).
    pub failure: String,
    /// The failure in words (empty on a pass).
    pub detail: String,
    /// Plant time of the failure [s].
    pub fail_t: Option<f64>,
    /// x position of the failure [m].
    pub fail_x: Option<f64>,
}

impl From<&Verdict> for Outcome {
    fn from(verdict: &Verdict) -> Self {
        match verdict {
            Verdict::Pass { .. } => Self {
                passed: true,
                failure: String::new(),
                detail: String::new(),
                fail_t: None,
                fail_x: None,
            },
            Verdict::Fail(f) => Self {
                passed: false,
                failure: f.tag().to_string(),
                detail: f.to_string(),
                // As written (3 and 2 decimals), so a row read back equals the row written.
                fail_t: Some(round_to(f.t, 3)),
                fail_x: Some(round_to(f.x, 2)),
            },
        }
    }
}

/// `x` rounded to `digits` decimals, as `runs.csv` writes a value with that many: a row holding
/// rounded values equals the row read back.
pub fn round_to(x: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits);
    (x * scale).round() / scale
}

/// The result of one closed-loop run of a sweep: a row of `runs.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// Index in the sweep's run list (formulation x T_update x budget x point x draw).
    pub run: usize,
    /// Formulation.
    pub method: Formulation,
    /// Execution horizon [s].
    pub t_update: f64,
    /// Per-solve budget [ms] (infinite: unbounded, plans take effect at once).
    pub budget_ms: f64,
    /// L_OBS1 [m].
    pub l_obs1: f64,
    /// U0 [m/s].
    pub u0: f64,
    /// Index of the plant draw at this scenario point (0 without `--perturb`).
    pub draw: usize,
    /// The plant's mismatch in this run.
    pub mismatch: PlantMismatch,
    /// Pass or the failure.
    pub outcome: Outcome,
    /// Solve times [s] (wall clock: they differ between two runs of the same sweep).
    pub solve_times: Vec<f64>,
    /// Mean iterations per solve.
    pub iterations_mean: f64,
    /// Most iterations of a solve.
    pub iterations_max: u32,
    /// Solves without a usable solution.
    pub failed_solves: usize,
    /// Solves that missed the budget.
    pub deadline_misses: usize,
    /// The scheduled KMPC's largest scheduling |alpha_f| [rad], mean and largest CR [%]; `None`
    /// for the other formulations.
    pub schedule: Option<[f64; 3]>,
    /// On the roll plant (`--plant roll`): the largest |LTR| of the front and the rear axle and
    /// the largest |roll angle| [rad] of the run; `None` on the planar plant.
    pub roll: Option<[f64; 3]>,
}

/// The columns before the knobs.
const LEADING: [&str; 9] = [
    "run",
    "method",
    "label",
    "cr",
    "t_update",
    "budget_ms",
    "l_obs1",
    "u0",
    "draw",
];

/// The columns after the knobs. The `solve_*_ms` and `solve_times_us` columns are wall-clock
/// measurements ([`TIMING_COLUMNS`]).
const TRAILING: [&str; 23] = [
    "pass",
    "failure",
    "failure_detail",
    "fail_t",
    "fail_x",
    "solves",
    "solve_mean_ms",
    "solve_p50_ms",
    "solve_p99_ms",
    "solve_max_ms",
    "solve_total_ms",
    "iterations_mean",
    "iterations_max",
    "failed_solves",
    "deadline_misses",
    "sched_alpha_f_max",
    "sched_cr_mean",
    "sched_cr_max",
    "ltr_front_max",
    "ltr_rear_max",
    "roll_max",
    "solve_times_us",
    "end",
];

/// The columns that are wall-clock measurements: two runs of the same sweep agree on every
/// other column, byte for byte.
pub const TIMING_COLUMNS: [&str; 6] = [
    "solve_mean_ms",
    "solve_p50_ms",
    "solve_p99_ms",
    "solve_max_ms",
    "solve_total_ms",
    "solve_times_us",
];

/// The header of `runs.csv`: the leading columns, one per [`Knob`], the trailing ones (the last,
/// `end`, is always `1`: a row cut short by a kill lacks it).
pub fn header() -> Vec<&'static str> {
    let mut h: Vec<&str> = LEADING.to_vec();
    h.extend(Knob::ALL.iter().map(|k| k.name()));
    h.extend(TRAILING);
    h
}

impl RunRow {
    /// The row's fields in the order of [`header`].
    fn record(&self) -> Vec<String> {
        let o = &self.outcome;
        let opt =
            |v: Option<f64>, digits: usize| v.map_or(String::new(), |x| format!("{x:.digits$}"));
        let t = &self.solve_times;
        let n = t.len().max(1) as f64;
        let total: f64 = t.iter().sum();
        let ms = |s: f64| format!("{:.4}", s * 1e3);
        let sched = |i: usize, digits: usize| opt(self.schedule.map(|s| s[i]), digits);
        let roll = |i: usize| opt(self.roll.map(|s| s[i]), 4);
        let mut r = vec![
            self.run.to_string(),
            self.method.name().to_string(),
            self.method.label(),
            format!("{}", self.method.cr()),
            format!("{}", self.t_update),
            format!("{}", self.budget_ms),
            format!("{}", self.l_obs1),
            format!("{}", self.u0),
            self.draw.to_string(),
        ];
        r.extend(self.mismatch.values().iter().map(|v| format!("{v}")));
        r.extend([
            o.passed.to_string(),
            o.failure.clone(),
            o.detail.clone(),
            opt(o.fail_t, 3),
            opt(o.fail_x, 2),
            t.len().to_string(),
            ms(total / n),
            ms(quantile(t, 0.5)),
            ms(quantile(t, 0.99)),
            ms(t.iter().copied().fold(0.0, f64::max)),
            format!("{:.3}", total * 1e3),
            format!("{:.2}", self.iterations_mean),
            self.iterations_max.to_string(),
            self.failed_solves.to_string(),
            self.deadline_misses.to_string(),
            sched(0, 4),
            sched(1, 2),
            sched(2, 2),
            roll(0),
            roll(1),
            roll(2),
            t.iter()
                .map(|s| format!("{:.1}", s * 1e6))
                .collect::<Vec<_>>()
                .join(" "),
            "1".to_string(),
        ]);
        r
    }

    /// The row of `record` (fields in the order of [`header`]); the error names the column.
    fn from_record(record: &csv::StringRecord, names: &[&str]) -> Result<Self> {
        if record.len() != names.len() {
            bail!("{} fields, expected {}", record.len(), names.len());
        }
        let field = |name: &str| -> &str {
            let i = names
                .iter()
                .position(|n| *n == name)
                .expect("a known column");
            &record[i]
        };
        let num = |name: &str| -> Result<f64> {
            field(name)
                .parse::<f64>()
                .map_err(|_| anyhow!("column `{name}`: `{}` is not a number", field(name)))
        };
        let whole = |name: &str| -> Result<usize> {
            field(name)
                .parse::<usize>()
                .map_err(|_| anyhow!("column `{name}`: `{}` is not a whole number", field(name)))
        };
        let opt = |name: &str| -> Result<Option<f64>> {
            if field(name).is_empty() {
                Ok(None)
            } else {
                num(name).map(Some)
            }
        };
        if field("end") != "1" {
            bail!("the row is cut short (no `end` mark)");
        }
        let mut mismatch = PlantMismatch::nominal();
        for knob in Knob::ALL {
            mismatch
                .set(knob, num(knob.name())?)
                .map_err(|e| anyhow!("column `{}`: {e}", knob.name()))?;
        }
        let schedule = match (
            opt("sched_alpha_f_max")?,
            opt("sched_cr_mean")?,
            opt("sched_cr_max")?,
        ) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        let roll = match (
            opt("ltr_front_max")?,
            opt("ltr_rear_max")?,
            opt("roll_max")?,
        ) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        let solve_times = field("solve_times_us")
            .split_whitespace()
            .map(|s| s.parse::<f64>().map(|us| us * 1e-6))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| anyhow!("column `solve_times_us`: not a list of numbers"))?;
        Ok(Self {
            run: whole("run")?,
            method: field("method")
                .parse()
                .map_err(|e: String| anyhow!("column `method`: {e}"))?,
            t_update: num("t_update")?,
            budget_ms: num("budget_ms")?,
            l_obs1: num("l_obs1")?,
            u0: num("u0")?,
            draw: whole("draw")?,
            mismatch,
            outcome: Outcome {
                passed: match field("pass") {
                    "true" => true,
                    "false" => false,
                    other => bail!("column `pass`: `{other}` is not true or false"),
                },
                failure: field("failure").to_string(),
                detail: field("failure_detail").to_string(),
                fail_t: opt("fail_t")?,
                fail_x: opt("fail_x")?,
            },
            solve_times,
            iterations_mean: num("iterations_mean")?,
            iterations_max: whole("iterations_max")? as u32,
            failed_solves: whole("failed_solves")?,
            deadline_misses: whole("deadline_misses")?,
            schedule,
            roll,
        })
    }
}

/// Writes `rows` as a whole `runs.csv` (header and rows in the order given).
pub fn write_runs_csv(w: &mut dyn Write, rows: &[RunRow]) -> Result<()> {
    let mut csv = csv::Writer::from_writer(w);
    csv.write_record(header())?;
    for r in rows {
        csv.write_record(r.record())?;
    }
    csv.flush()?;
    Ok(())
}

/// The rows of a `runs.csv` read from `input` (`path` names it in errors).
fn read_rows(input: impl std::io::Read, path: &Path) -> Result<Vec<RunRow>> {
    let mut csv = csv::ReaderBuilder::new().flexible(true).from_reader(input);
    let found: Vec<String> = csv
        .headers()
        .with_context(|| format!("{}: no header", path.display()))?
        .iter()
        .map(str::to_string)
        .collect();
    let names = header();
    if found != names {
        bail!(
            "{}: not a runs.csv of this kmpc (its header differs: {} columns, expected {})",
            path.display(),
            found.len(),
            names.len()
        );
    }
    let mut rows = Vec::new();
    for (i, record) in csv.records().enumerate() {
        let line = i + 2;
        let record = record.with_context(|| format!("{} line {line}", path.display()))?;
        rows.push(
            RunRow::from_record(&record, &names)
                .with_context(|| format!("{} line {line}", path.display()))?,
        );
    }
    Ok(rows)
}

/// The whole rows of a `runs.csv` that may end in a row cut short by a kill, and whether it did;
/// an error names the file, the line and the column.
pub fn read_whole_rows(path: &Path) -> Result<(Vec<RunRow>, bool)> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let complete = complete_prefix(&bytes);
    Ok((read_rows(&bytes[..complete], path)?, complete < bytes.len()))
}

/// `runs.csv` of a sweep in progress: rows appended and flushed one by one.
pub struct RunLog {
    csv: csv::Writer<File>,
    path: std::path::PathBuf,
}

impl RunLog {
    /// Starts a new `path` with the header (replacing what was there).
    pub fn create(path: &Path) -> Result<Self> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut log = Self::appending(file, path);
        log.write(header())?;
        Ok(log)
    }

    /// Reopens `path` to append to it, with the rows it holds. A last line cut short by a kill
    /// (no newline, or no `end` mark) is dropped from the file first.
    pub fn resume(path: &Path) -> Result<(Self, Vec<RunRow>)> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        let complete = complete_prefix(&bytes);
        let rows = read_rows(&bytes[..complete], path)?;
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("cannot append to {}", path.display()))?;
        if complete < bytes.len() {
            file.set_len(complete as u64)
                .with_context(|| format!("cannot truncate {}", path.display()))?;
        }
        Ok((Self::appending(file, path), rows))
    }

    /// A log writing to `file` (at `path`).
    fn appending(file: File, path: &Path) -> Self {
        Self {
            csv: csv::WriterBuilder::new()
                .has_headers(false)
                .from_writer(file),
            path: path.to_path_buf(),
        }
    }

    /// Appends `row` and flushes it to the file.
    pub fn append(&mut self, row: &RunRow) -> Result<()> {
        self.write(row.record())
    }

    /// Writes one record and flushes it; the error names the file.
    fn write<I: IntoIterator<Item = T>, T: AsRef<[u8]>>(&mut self, record: I) -> Result<()> {
        self.csv
            .write_record(record)
            .map_err(anyhow::Error::from)
            .and_then(|()| Ok(self.csv.flush()?))
            .with_context(|| format!("cannot append to {}", self.path.display()))
    }
}

/// The length of the part of `bytes` made of whole rows: up to the last newline after which no
/// partial row follows, dropping a last line without its `end` mark.
fn complete_prefix(bytes: &[u8]) -> usize {
    let mut end = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    // A row is whole when its last field is the `end` mark.
    while end > 0 {
        let line_start = bytes[..end - 1]
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |i| i + 1);
        let line = &bytes[line_start..end - 1];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line_start == 0 || line.ends_with(b",1") {
            break;
        }
        end = line_start;
    }
    end
}

/// A row for unit tests: LHS-CR70 at L 27.5 m, U0 21 m/s, draw 3, friction `mu`, a 17.25 ms
/// steering delay, passed or failed on `lane` (with a quoted sentence).
#[cfg(test)]
pub(crate) fn sample_row(run: usize, mu: f64, passed: bool) -> RunRow {
    let mut mismatch = PlantMismatch::nominal();
    mismatch.set(Knob::Mu, mu).unwrap();
    mismatch.set(Knob::DelayMs, 17.25).unwrap();
    RunRow {
        run,
        method: "lhs-cr70".parse().unwrap(),
        t_update: 0.1,
        budget_ms: f64::INFINITY,
        l_obs1: 27.5,
        u0: 21.0,
        draw: 3,
        mismatch,
        outcome: if passed {
            Outcome::from(&Verdict::Pass { t: 4.0 })
        } else {
            Outcome {
                passed: false,
                failure: "lane".into(),
                detail: "left the lane, \"upper\" bound".into(),
                fail_t: Some(2.125),
                fail_x: Some(40.5),
            }
        },
        solve_times: vec![25.5e-6, 31.0e-6],
        iterations_mean: 4.5,
        iterations_max: 7,
        failed_solves: 0,
        deadline_misses: 1,
        schedule: None,
        // A failed sample row flew the roll plant (both forms of the columns are read back).
        roll: (!passed).then_some([0.8123, 1.0, 0.0612]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(run: usize, passed: bool) -> RunRow {
        sample_row(run, 0.6125, passed)
    }

    #[test]
    fn a_row_read_back_equals_the_row_written() {
        let rows = vec![row(0, true), row(5, false)];
        let mut bytes = Vec::new();
        write_runs_csv(&mut bytes, &rows).unwrap();
        let back = read_rows(bytes.as_slice(), Path::new("runs.csv")).unwrap();
        assert_eq!(back, rows);
        let mut again = Vec::new();
        write_runs_csv(&mut again, &back).unwrap();
        assert_eq!(again, bytes);
    }

    #[test]
    fn resume_drops_a_row_cut_short_and_appends_after_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("runs.csv");
        let mut log = RunLog::create(&path).unwrap();
        log.append(&row(0, true)).unwrap();
        log.append(&row(1, false)).unwrap();
        drop(log);
        let whole = std::fs::read(&path).unwrap();
        // A kill in the middle of the third row.
        let mut third = Vec::new();
        write_runs_csv(&mut third, &[row(2, true)]).unwrap();
        let third_row = &third[third.iter().position(|&b| b == b'\n').unwrap() + 1..];
        let mut cut = whole.clone();
        cut.extend_from_slice(&third_row[..third_row.len() / 2]);
        std::fs::write(&path, &cut).unwrap();
        let (mut log, rows) = RunLog::resume(&path).unwrap();
        assert_eq!(rows.iter().map(|r| r.run).collect::<Vec<_>>(), [0, 1]);
        assert_eq!(std::fs::read(&path).unwrap(), whole);
        log.append(&row(2, true)).unwrap();
        drop(log);
        let (all, cut) = read_whole_rows(&path).unwrap();
        assert!(!cut);
        assert_eq!(all, vec![row(0, true), row(1, false), row(2, true)]);
    }

    #[test]
    fn bad_files_are_refused_with_the_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("runs.csv");
        std::fs::write(&path, "method,pass\nll,true\n").unwrap();
        let err = format!("{:#}", read_whole_rows(&path).unwrap_err());
        assert!(err.contains("not a runs.csv of this kmpc"), "{err}");
        let mut bytes = Vec::new();
        write_runs_csv(&mut bytes, &[row(0, true)]).unwrap();
        let text = String::from_utf8(bytes)
            .unwrap()
            .replace(",0.6125,", ",zero,");
        std::fs::write(&path, text).unwrap();
        let err = format!("{:#}", read_whole_rows(&path).unwrap_err());
        assert!(
            err.contains("line 2") && err.contains("column `mu`: `zero`"),
            "{err}"
        );
    }
}
