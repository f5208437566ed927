//! Solver-speed experiments on KMPC (issue #4): solves the fixed closed-loop states of
//! `kmpc bench` with several QP variants interleaved in one run (so that the machine's load hits
//! every variant alike), and reports per variant the solve-time distribution, the split into
//! prediction + QP update and Clarabel, the iteration counts and how far the optimal controls
//! move from the first variant's.
//!
//! `cargo run --release -p kmpc-controller --example speed -- [--repeats R] [--method M]
//! VARIANT...` with `VARIANT` = `name` or `name:key=value,key=value` (keys below, in
//! [`apply`]); the first variant is the reference for the control deviations. Pin it with
//! `taskset -c 1`.

use clarabel::solver::DefaultSettings;
use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::methods::Formulation;
use kmpc_controller::ocp::OcpBounds;
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::{LtrRows, QpData, SemiCondensedQp};
use kmpc_koopman::standard_model;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle};
use std::time::Instant;

struct Variant {
    name: String,
    config: MpcConfig,
    settings: DefaultSettings<f64>,
}

fn apply(spec: &str) -> Variant {
    let (name, keys) = spec.split_once(':').unwrap_or((spec, ""));
    let mut config = MpcConfig::default();
    let mut pending: Vec<(String, String)> = Vec::new();
    for kv in keys.split(',').filter(|s| !s.is_empty()) {
        let (k, v) = kv.split_once('=').expect("key=value");
        pending.push((k.to_string(), v.to_string()));
    }
    // Config keys first (the settings derive from the config).
    for (k, v) in &pending {
        let f = || v.parse::<f64>().expect("number");
        match k.as_str() {
            "tol" => {
                config.solver.tol_gap = f();
                config.solver.tol_feas = f();
            }
            "equilibrate" => config.solver.equilibrate = v == "1",
            "ir" => config.solver.iterative_refinement = v == "1",
            "slack" => config.ocp.weights.slack = f(),
            "slack_linear" => config.ocp.weights.slack_linear = f(),
            "heading_slack" => config.ocp.weights.heading_slack = f(),
            "heading_slack_linear" => config.ocp.weights.heading_slack_linear = f(),
            "move_block" => config.ocp.move_block = f() as usize,
            "free_moves" => config.ocp.free_moves = f() as usize,
            _ => {}
        }
    }
    let mut settings = SemiCondensedQp::settings(&config);
    for (k, v) in &pending {
        let f = || v.parse::<f64>().expect("number");
        match k.as_str() {
            "tol"
            | "equilibrate"
            | "ir"
            | "slack"
            | "slack_linear"
            | "heading_slack"
            | "heading_slack_linear"
            | "move_block"
            | "free_moves" => {}
            "tol_gap_abs" => settings.tol_gap_abs = f(),
            "tol_gap_rel" => settings.tol_gap_rel = f(),
            "tol_feas" => settings.tol_feas = f(),
            "tol_ktratio" => settings.tol_ktratio = f(),
            "eq_iter" => settings.equilibrate_max_iter = f() as u32,
            "eq_min" => settings.equilibrate_min_scaling = f(),
            "eq_max" => settings.equilibrate_max_scaling = f(),
            "max_step" => settings.max_step_fraction = f(),
            "backtrack" => settings.linesearch_backtrack_step = f(),
            "min_switch" => settings.min_switch_step_length = f(),
            "static_reg" => settings.static_regularization_enable = v == "1",
            "static_c" => settings.static_regularization_constant = f(),
            "dyn_reg" => settings.dynamic_regularization_enable = v == "1",
            "dyn_eps" => settings.dynamic_regularization_eps = f(),
            "dyn_delta" => settings.dynamic_regularization_delta = f(),
            "method" => settings.direct_solve_method = v.clone(),
            other => panic!("unknown key {other}"),
        }
    }
    Variant {
        name: name.to_string(),
        config,
        settings,
    }
}

/// One pass of `variant` over the states (the only function callgrind collects in, with
/// `--toggle-collect='*speed::measure*'`).
#[inline(never)]
fn measure(
    v: &Variant,
    run: &mut Run,
    states: &[(DoubleLaneChange, State, Control)],
    params: &Params,
    keep_controls: bool,
) {
    for (i, (scenario, xi, u)) in states.iter().enumerate() {
        let bounds = OcpBounds::new(v.config.ocp, scenario, params.actuator);
        let start = Instant::now();
        run.predictor.predict(&(*xi).into(), u, &mut run.data);
        bounds.fill(xi, &mut run.data);
        run.qp.update(&run.data);
        let mid = Instant::now();
        let outcome = run.qp.solve_updated();
        let end = Instant::now();
        run.total.push((end - start).as_secs_f64() * 1e3);
        run.prepare.push((mid - start).as_secs_f64() * 1e3);
        run.iterations.push(outcome.iterations);
        run.failed += usize::from(!outcome.usable());
        if keep_controls {
            run.controls[i] = (0..run.qp.steps()).map(|k| run.qp.control(k)).collect();
        }
    }
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[rank - 1]
}

struct Run {
    qp: SemiCondensedQp,
    predictor: KoopmanPredictor,
    data: QpData,
    total: Vec<f64>,
    prepare: Vec<f64>,
    iterations: Vec<u32>,
    failed: usize,
    controls: Vec<Vec<[f64; 2]>>,
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut repeats = 5;
    let mut method = "lhs-cr100".to_string();
    while args.first().is_some_and(|a| a.starts_with("--")) {
        let flag = args.remove(0);
        let value = args.remove(0);
        match flag.as_str() {
            "--repeats" => repeats = value.parse().expect("repeats"),
            "--method" => method = value,
            other => panic!("unknown flag {other}"),
        }
    }
    if args.is_empty() {
        args.push("base".to_string());
    }
    let variants: Vec<Variant> = args.iter().map(|s| apply(s)).collect();
    let params = Params::hmmwv();
    let plant = Vehicle::new(params, TireKind::Ntf);
    let base_config = MpcConfig::default();
    let reference: Formulation = "lhs-cr100".parse().expect("standard name");
    let prepared = reference.prepare().expect("model");
    let mut states: Vec<(DoubleLaneChange, State, Control)> = Vec::new();
    for (l, u0) in [(45.0, 15.0), (30.0, 22.0), (20.0, 30.0)] {
        let scenario = DoubleLaneChange::new(l, u0);
        let mut controller = prepared.build(&base_config, &scenario, &params);
        let opts = ClosedLoopOptions {
            plant_dt: 1e-3,
            t_update: base_config.ocp.t_update,
            record_every: (base_config.ocp.t_update / 1e-3).round() as usize,
        };
        let run = run_closed_loop(plant, controller.as_mut(), &scenario, opts);
        states.extend(
            run.trajectory
                .iter()
                .map(|p| (scenario, p.state, p.control)),
        );
    }
    let model = standard_model(&method).expect("model");
    let mut runs: Vec<Run> = variants
        .iter()
        .map(|v| {
            let n = v.config.steps();
            let qp =
                SemiCondensedQp::with_settings(&v.config, v.settings.clone(), LtrRows::Without);
            Run {
                predictor: KoopmanPredictor::new(&method, model.clone(), v.config.ocp.dt, n),
                data: QpData::new(n),
                qp,
                total: Vec::new(),
                prepare: Vec::new(),
                iterations: Vec::new(),
                failed: 0,
                controls: vec![Vec::new(); states.len()],
            }
        })
        .collect();
    for rep in 0..repeats {
        for (v, run) in variants.iter().zip(runs.iter_mut()) {
            measure(v, run, &states, &params, rep == 0);
        }
    }
    println!(
        "{} states, {} repeats, method {method}; times in ms; du = max |u - u_ref| over states \
         and horizon (a_x, delta)",
        states.len(),
        repeats
    );
    let reference_controls = runs[0].controls.clone();
    for (v, run) in variants.iter().zip(&runs) {
        let its: Vec<f64> = run.iterations.iter().map(|&i| f64::from(i)).collect();
        let mut hist = std::collections::BTreeMap::new();
        for &i in &run.iterations[..states.len()] {
            *hist.entry(i).or_insert(0) += 1;
        }
        let (mut du_ax, mut du_d) = (0.0f64, 0.0f64);
        for (a, b) in run.controls.iter().zip(&reference_controls) {
            for (x, y) in a.iter().zip(b) {
                du_ax = du_ax.max((x[0] - y[0]).abs());
                du_d = du_d.max((x[1] - y[1]).abs());
            }
        }
        let info = &run.qp.solver_info().linsolver;
        println!(
            "{:<14} KKT nnz {} L nnz {} ({})",
            v.name, info.nnzA, info.nnzL, info.name
        );
        println!(
            "{:<14} p50 {:.3} p90 {:.3} p99 {:.3} max {:.3} | prep p50 {:.4} | it {:.2} max {} \
             fail {} | du {:.1e} {:.1e} | hist {:?}",
            v.name,
            quantile(&run.total, 0.5),
            quantile(&run.total, 0.9),
            quantile(&run.total, 0.99),
            quantile(&run.total, 1.0),
            quantile(&run.prepare, 0.5),
            its.iter().sum::<f64>() / its.len() as f64,
            run.iterations.iter().max().unwrap(),
            run.failed,
            du_ax,
            du_d,
            hist
        );
    }
}
