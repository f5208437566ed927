//! Diagnostics of one closed-loop run: per-solve plan, predicted outputs versus the plant's
//! response to the same plan (open loop from the measured state), and the trajectory.
//!
//! `cargo run --release -p kmpc-controller --example diag -- METHOD L U0 OUTDIR` (one run: writes
//! `traj.csv` and `solves.csv`), `-- METHOD grid N` (success on the N x N paper grid) or
//! `-- MODEL eig` (growth of a Koopman model's A_d and its free response from straight driving).
//! METHOD: a standard Koopman model name, `ll` (LL-MPC at zero control), `ll-u` (at the applied
//! control), or the linearisation experiments `ll0` (= ll), `lld0` (applied a_x, zero steer),
//! `llax0` (zero a_x, applied steer), `llnext` (the previous plan's control at the solve time).

use kmpc_controller::config::MpcConfig;
use kmpc_controller::mpc::{Controller, LinearMpc};
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::local::{LinearisationPoint, LocalLinearModel};
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::QpData;
use kmpc_koopman::standard_model;
use kmpc_vehicle::integrate::rk4_step;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::State;
use kmpc_vehicle::vehicle::{Control, Vehicle, PSI, R, U, V, X, Y};
use std::cell::Cell;
use std::io::Write;
use std::rc::Rc;

fn run<M: PredictionModel>(
    model: M,
    hook: Option<Rc<Cell<Control>>>,
    l: f64,
    u0: f64,
    out: &str,
) -> bool {
    let quiet = out == "-";
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(l, u0);
    let plant = Vehicle::new(params, TireKind::Ntf);
    let mut mpc = LinearMpc::new(model, &config, &scenario, params.actuator);
    let plant_dt = 1e-3;
    let spu = (config.ocp.t_update / plant_dt).round() as usize;
    let n = config.steps();
    let mut checker = scenario.checker();
    let mut xi = scenario.initial_state();
    let mut plan = Plan::constant(0.0, config.ocp.t_update, Control::zeros());
    let mut u = Control::zeros();
    let dir = if quiet {
        "/tmp/llinv/null".to_string()
    } else {
        out.to_string()
    };
    std::fs::create_dir_all(&dir).unwrap();
    let mut ftraj = std::fs::File::create(format!("{dir}/traj.csv")).unwrap();
    let mut fsolve = std::fs::File::create(format!("{dir}/solves.csv")).unwrap();
    writeln!(ftraj, "t,x,y,r,V,psi,U,ax,delta,alpha_f,alpha_r,fyf,fyr").unwrap();
    writeln!(
        fsolve,
        "t,x,y,psi,r,V,U,alpha_f,u_ax,u_delta,p0_ax,p0_delta,p1_delta,p5_delta,slack,hslack,obj,status,\
         y5p,y5a,psi5p,psi5a,y10p,y10a,psi10p,psi10a,y30p,y30a,psi30p,psi30a,maxdy,maxdpsi"
    )
    .unwrap();
    let max_steps = (scenario.config.time_limit / plant_dt).ceil() as usize + 1;
    for step in 0..=max_steps {
        let t = step as f64 * plant_dt;
        if step % spu == 0 {
            if let Some(h) = &hook {
                h.set(plan.control_at(t));
            }
            let rep = mpc.solve(t, &xi.into(), &u, &mut plan);
            if !quiet {
                // open-loop plant response to the plan, from xi
                let mut z = xi;
                let mut act = vec![[0.0; 2]; n + 1];
                let sub = (config.ocp.dt / plant_dt).round() as usize;
                for k in 0..n {
                    let c = Control::new(plan.controls[k][0], plan.controls[k][1]);
                    for _ in 0..sub {
                        z = rk4_step(&plant, &z, &c, plant_dt);
                    }
                    act[k + 1] = [z[Y], z[PSI]];
                }
                let mut md = [0.0f64; 2];
                for (k, a) in act.iter().enumerate().skip(1) {
                    let o = mpc.output(k);
                    md[0] = md[0].max((o[0] - a[0]).abs());
                    md[1] = md[1].max((o[1] - a[1]).abs());
                }
                let ts = plant.tire_state(&xi, &u);
                let mut line = format!(
                "{t:.2},{:.3},{:.4},{:.4},{:.4},{:.4},{:.3},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.5},{:.4},{:?}",
                xi[X], xi[Y], xi[PSI], xi[R], xi[V], xi[U], ts.alpha_f, u[0], u[1],
                plan.controls[0][0], plan.controls[0][1], plan.controls[1][1], plan.controls[5][1],
                rep.slack, rep.heading_slack, rep.objective, rep.status
            );
                for k in [5, 10, 30] {
                    let o = mpc.output(k);
                    line += &format!(",{:.4},{:.4},{:.4},{:.4}", o[0], act[k][0], o[1], act[k][1]);
                }
                line += &format!(",{:.4},{:.4}", md[0], md[1]);
                writeln!(fsolve, "{line}").unwrap();
            }
        }
        u = plan.control_at(t);
        if step % 10 == 0 && !quiet {
            let ts = plant.tire_state(&xi, &u);
            writeln!(
                ftraj,
                "{t:.3},{:.3},{:.4},{:.4},{:.4},{:.4},{:.3},{:.4},{:.4},{:.4},{:.4},{:.1},{:.1}",
                xi[X],
                xi[Y],
                xi[R],
                xi[V],
                xi[PSI],
                xi[U],
                u[0],
                u[1],
                ts.alpha_f,
                ts.alpha_r,
                ts.fyf,
                ts.fyr
            )
            .unwrap();
        }
        if let Some(v) = checker.observe(t, &xi) {
            if !quiet {
                println!("verdict: {v:?} at t = {t:.3}");
            }
            return v.passed();
        }
        xi = rk4_step(&plant, &xi, &u, plant_dt);
    }
    println!("no verdict");
    false
}

/// LL variant: linearise at the state and a chosen control instead of u_applied.
struct LlVariant {
    inner: LocalLinearModel,
    mode: &'static str,
    hook: Rc<Cell<Control>>,
}

impl PredictionModel for LlVariant {
    fn name(&self) -> &str {
        self.mode
    }
    fn predict(&mut self, measured: &Measurement, u_applied: &Control, data: &mut QpData) {
        let xi = &measured.state;
        let u = match self.mode {
            "ll0" => Control::zeros(),
            "lld0" => Control::new(u_applied[0], 0.0),
            "llnext" => self.hook.get(),
            "llax0" => Control::new(0.0, u_applied[1]),
            _ => *u_applied,
        };
        self.inner.predict(&(*xi).into(), &u, data);
    }
}

fn one(method: &str, l: f64, u0: f64, out: &str) -> bool {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let vehicle = Vehicle::new(params, TireKind::Ntf);
    // at the applied control, so that the variants below choose the linearisation control
    let ll =
        LocalLinearModel::with_point(vehicle, config.ocp.dt, LinearisationPoint::AppliedControl);
    match method {
        "ll" => run(
            LocalLinearModel::new(vehicle, config.ocp.dt),
            None,
            l,
            u0,
            out,
        ),
        "ll-u" => run(ll, None, l, u0, out),
        "ll0" | "lld0" | "llnext" | "llax0" => {
            let hook = Rc::new(Cell::new(Control::zeros()));
            let mode: &'static str = match method {
                "ll0" => "ll0",
                "lld0" => "lld0",
                "llax0" => "llax0",
                _ => "llnext",
            };
            let v = LlVariant {
                inner: ll,
                mode,
                hook: hook.clone(),
            };
            run(v, Some(hook), l, u0, out)
        }
        _ => {
            let m = standard_model(method).unwrap();
            run(
                KoopmanPredictor::new(method, m, config.ocp.dt, config.steps()),
                None,
                l,
                u0,
                out,
            )
        }
    }
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let method = a[1].as_str();
    if a[2] == "eig" {
        let config = MpcConfig::default();
        let m = standard_model(method).unwrap();
        let (a_d, _) = m.discretize(config.ocp.dt);
        // spectral radius estimate: ||A_d^k||^(1/k), k = 256 by repeated squaring (rescaled)
        let mut p2 = a_d.clone();
        let mut log_scale = 0.0;
        for _ in 0..8 {
            p2 = &p2 * &p2;
            let nrm = p2.norm();
            p2 /= nrm;
            log_scale = 2.0 * log_scale + nrm.ln();
        }
        let rho = (log_scale / 256.0).exp();
        println!("{method}: spectral radius of A_d(0.1 s) ~ {rho:.4} (||A_d^256||^(1/256))");
        let mut p = KoopmanPredictor::new(method, m, config.ocp.dt, config.steps());
        for u0 in [15.0, 22.5, 30.0] {
            let mut xi = State::zeros();
            xi[U] = u0;
            let mut d = QpData::new(config.steps());
            p.predict(&xi.into(), &Control::zeros(), &mut d);
            println!("  U0 {u0}: free response (zero control, straight) y/psi at 1 s {:.3}/{:.4}, 2 s {:.3}/{:.4}, 3 s {:.3}/{:.4}",
                d.free[9][0], d.free[9][1], d.free[19][0], d.free[19][1], d.free[29][0], d.free[29][1]);
        }
        return;
    }
    if a[2] == "grid" {
        let n: usize = a[3].parse().unwrap();
        let mut pass = 0;
        let mut map = String::new();
        for i in 0..n {
            let u0 = 15.0 + 15.0 * i as f64 / (n - 1) as f64;
            for j in 0..n {
                let l = 20.0 + 25.0 * j as f64 / (n - 1) as f64;
                let ok = one(method, l, u0, "-");
                pass += ok as usize;
                map.push(if ok { '#' } else { '.' });
            }
            map.push('\n');
        }
        println!(
            "{method}: {pass}/{} ({:.1}%)\nrows U0 15..30, cols L 20..45\n{map}",
            n * n,
            100.0 * pass as f64 / (n * n) as f64
        );
        return;
    }
    let l: f64 = a[2].parse().unwrap();
    let u0: f64 = a[3].parse().unwrap();
    one(method, l, u0, &a[4]);
}
