//! The run report: the two processes' reports merged into `report.json`, and the summary printed
//! after a run (pass/fail, the deadline-miss report, the latency percentiles).

use anyhow::{Context, Result};
use serde_json::{json, Value};
use std::path::Path;

/// Reads a JSON file a process wrote.
pub fn read_json(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read {} (did the process finish?)", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))
}

/// The merged report of one run.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// `report.json`'s content.
    pub json: Value,
}

impl RunReport {
    /// Merges the reports `plant.json` and `controller.json` of `dir` with the run's `settings`.
    pub fn merge(dir: &Path, settings: Value) -> Result<Self> {
        let plant = read_json(&dir.join("plant.json"))?;
        // A controller killed mid-run (and not restarted) leaves no report.
        let controller_path = dir.join("controller.json");
        let controller = if controller_path.exists() {
            read_json(&controller_path)?
        } else {
            json!({ "missing": "kmpc-controller did not finish (killed), so it wrote no report" })
        };
        let mut latency = Vec::new();
        for (who, v) in [("controller", &controller), ("plant", &plant)] {
            for s in v["latency"].as_array().into_iter().flatten() {
                let mut s = s.clone();
                s["measured_by"] = json!(who);
                latency.push(s);
            }
        }
        let json = json!({
            "settings": settings,
            "passed": plant["passed"],
            "verdict": plant["verdict"],
            "interrupted": plant["interrupted"],
            "deadline": controller["deadline"],
            "latency": latency,
            "plant": plant,
            "controller": controller,
        });
        Ok(Self { json })
    }

    /// True when the maneuver passed.
    pub fn passed(&self) -> bool {
        self.json["passed"].as_bool().unwrap_or(false)
    }

    /// Deadline misses.
    pub fn misses(&self) -> u64 {
        self.json["deadline"]["misses"].as_u64().unwrap_or(0)
    }

    /// Controller cycles.
    pub fn cycles(&self) -> u64 {
        self.json["deadline"]["cycles"].as_u64().unwrap_or(0)
    }

    /// A latency summary by name (`solve`, `ipc`, `state_send`, `response`, `end_to_end`,
    /// `plan_ipc`, `wakeup_jitter`).
    pub fn latency(&self, name: &str) -> Option<&Value> {
        self.json["latency"]
            .as_array()?
            .iter()
            .find(|s| s["name"] == name)
    }

    /// The summary printed after a run.
    pub fn summary(&self) -> String {
        let j = &self.json;
        let s = &j["settings"];
        let mut out = String::new();
        let mut line = |t: String| {
            out.push_str(&t);
            out.push('\n');
        };
        line(format!(
            "kmpc run {}: {} on L_OBS1 = {} m, U0 = {} m/s, {} clock, {} wake-ups",
            s["run_id"].as_str().unwrap_or("?"),
            j["controller"]["label"].as_str().unwrap_or("?"),
            s["l_obs1"],
            s["u0"],
            s["clock"].as_str().unwrap_or("?"),
            s["wake"].as_str().unwrap_or("?"),
        ));
        let verdict = j["verdict"].as_str().unwrap_or("?");
        let verdict = verdict
            .replacen("pass", "PASS", 1)
            .replacen("fail", "FAIL", 1);
        line(format!("result: {verdict}"));
        let d = &j["deadline"];
        line(format!(
            "deadline {} ms: {} misses in {} cycles (rate {:.4}), worst overrun {:.3} ms",
            d["deadline_ms"],
            self.misses(),
            self.cycles(),
            d["miss_rate"].as_f64().unwrap_or(0.0),
            d["worst_overrun_ms"].as_f64().unwrap_or(0.0)
        ));
        let missed = d["missed_cycles"].as_array().cloned().unwrap_or_default();
        for m in missed.iter().take(10) {
            line(format!(
                "  missed cycle {} (t = {:.3} s): response {:.3} ms, overrun {:.3} ms",
                m["cycle"],
                m["t"].as_f64().unwrap_or(0.0),
                m["response_ms"].as_f64().unwrap_or(0.0),
                m["overrun_ms"].as_f64().unwrap_or(0.0)
            ));
        }
        if missed.len() > 10 {
            line(format!("  ... {} more in report.json", missed.len() - 10));
        }
        let p = &j["plant"];
        line(format!(
            "plant: {} states, {} plans received, {} periods began before their plan, {} step overruns",
            p["states_published"], p["plans_received"], p["plans_late"], p["step_overruns"]
        ));
        line(validation_line("plant", "plans", &p["plan_validation"]));
        if let Some(missing) = j["controller"]["missing"].as_str() {
            line(format!("controller: {missing}"));
        } else {
            line(validation_line(
                "controller",
                "states",
                &j["controller"]["state_validation"],
            ));
            if let Some(found) = j["controller"]["found_by"].as_object() {
                let parts: Vec<String> = found.iter().map(|(k, v)| format!("{k} {v}")).collect();
                line(format!("controller: states found by {}", parts.join(", ")));
            }
            if let Some(n) = j["controller"]["instance"].as_u64().filter(|&n| n > 0) {
                line(format!(
                    "controller: this report is restart {n}'s; every instance's cycles are in \
                     controller-cycles*.csv"
                ));
            }
        }
        let w = &p["watchdog"];
        line(format!(
            "watchdog (timeout {} ms): {} trips, {:.3} s without a fresh plan, {:.3} s in the fallback law",
            w["timeout_ms"].as_f64().unwrap_or(0.0),
            w["trips"],
            w["time_tripped_s"].as_f64().unwrap_or(0.0),
            w["time_in_fallback_s"].as_f64().unwrap_or(0.0)
        ));
        let intervals = w["intervals"].as_array().cloned().unwrap_or_default();
        for i in intervals.iter().take(5) {
            let t = |k: &str| i[k].as_f64().map_or("-".to_string(), |v| format!("{v:.3}"));
            line(format!(
                "  tripped at t = {} s ({}), fallback from {} s, resumed at {} s",
                t("start"),
                i["reason"].as_str().unwrap_or("?"),
                t("fallback_start"),
                t("end")
            ));
        }
        line(format!(
            "{:<34} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
            "latency [us]", "p50", "p90", "p99", "p99.9", "max", "count"
        ));
        let names = [
            ("solve", "solve time"),
            ("ipc", "IPC one way (state -> controller)"),
            ("state_send", "  of it: plant stamp -> sent"),
            ("response", "response (state -> plan sent)"),
            ("plan_ipc", "IPC one way (plan -> plant) *"),
            ("end_to_end", "end to end (state -> plan back)"),
            ("wakeup_jitter", "plant wake-up jitter"),
        ];
        for (name, label) in names {
            let Some(h) = self.latency(name) else {
                continue;
            };
            if h["count"].as_u64().unwrap_or(0) == 0 {
                line(format!("{label:<34} (not measured with this clock)"));
                continue;
            }
            let f = |k: &str| h[k].as_f64().unwrap_or(0.0);
            line(format!(
                "{label:<34} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>7}",
                f("p50_us"),
                f("p90_us"),
                f("p99_us"),
                f("p999_us"),
                f("max_us"),
                h["count"]
            ));
        }
        if s["clock"] == "real-time" {
            line("* real time: seen by the plant at its next 1 ms step".to_string());
        }
        for who in ["plant", "controller"] {
            let rt = &j[who]["rt"];
            line(format!(
                "{who}: pinning {}, SCHED_FIFO {}, mlockall {}",
                rt["pinned"].as_str().unwrap_or("?"),
                rt["fifo"].as_str().unwrap_or("?"),
                rt["mlock"].as_str().unwrap_or("?")
            ));
        }
        out
    }
}

/// One line of received-sample validation: rejections by kind and lost samples.
fn validation_line(who: &str, what: &str, v: &Value) -> String {
    let kinds: Vec<String> = v["by_kind"]
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(_, n)| n.as_u64().unwrap_or(0) > 0)
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    let detail = if kinds.is_empty() {
        String::new()
    } else {
        format!(
            " ({}; last: {})",
            kinds.join(", "),
            v["last"].as_str().unwrap_or("-")
        )
    };
    format!(
        "{who}: {} {what} rejected{detail}, {} lost",
        v["rejected"].as_u64().unwrap_or(0),
        v["lost"].as_u64().unwrap_or(0)
    )
}
