//! NL-MPC solve trace of one closed-loop run: per solve the SQP exit, iterations, QP iterations,
//! KKT residual, the KKT history and the solve time.
//!
//! `cargo run --release -p kmpc-controller --example nl_trace -- L U0 [T_UPDATE]`

use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::mpc::{Controller, SolveReport};
use kmpc_controller::nlmpc::NonlinearMpc;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, Vehicle};

/// Wraps NL-MPC to print every solve.
struct Traced(NonlinearMpc);

impl Controller for Traced {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn set_budget(&mut self, budget: Option<std::time::Duration>) {
        self.0.set_budget(budget);
    }
    fn start_maneuver(&mut self, scenario: &DoubleLaneChange) {
        self.0.start_maneuver(scenario);
    }
    fn solve(
        &mut self,
        t: f64,
        measured: &Measurement,
        u: &Control,
        plan: &mut Plan,
    ) -> SolveReport {
        let xi = &measured.state;
        let r = self.0.solve(t, measured, u, plan);
        let s = self.0.last_summary().expect("solved");
        let hist: Vec<String> = self
            .0
            .sqp()
            .history()
            .iter()
            .map(|h| {
                format!(
                    "{:.1e}@{} (s{:.0e} d{:.0e} v{:.0e} c{:.0e})",
                    h.kkt_residual,
                    h.step,
                    h.stationarity,
                    h.defect,
                    h.violation,
                    h.complementarity
                )
            })
            .collect();
        println!(
            "t {t:5.2} x {:6.2} {:?} {:?} it {} qp {} kkt {:.2e} def {:.1e} obj {:.4} s {:.2e} {:.2} ms  [{}]",
            xi[0],
            r.status,
            s.exit,
            r.iterations,
            r.qp_iterations,
            r.kkt_residual,
            s.defect,
            r.objective,
            r.slack,
            r.solve_time * 1e3,
            hist.join(" ")
        );
        r
    }
}

fn main() {
    if std::env::var_os("NL_TIMING").is_some() {
        timing();
        return;
    }
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("numbers: L U0 [T_UPDATE]"))
        .collect();
    let (l, u0) = (args[0], args[1]);
    let mut config = MpcConfig::default();
    if let Some(&t) = args.get(2) {
        config.ocp.t_update = t;
    }
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(l, u0);
    let mut mpc = Traced(NonlinearMpc::new(&config, &scenario, &params));
    let plant = Vehicle::new(params, TireKind::Ntf);
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: config.ocp.t_update,
        record_every: 100,
    };
    let run = run_closed_loop(plant, &mut mpc, &scenario, opts);
    let mut times: Vec<f64> = run.solves.iter().map(|s| s.solve_time * 1e3).collect();
    times.sort_by(f64::total_cmp);
    println!(
        "verdict: {}  solves {}  median {:.2} ms  max {:.2} ms",
        run.verdict,
        times.len(),
        times[times.len() / 2],
        times[times.len() - 1]
    );
}

/// Times the shooting map's derivatives (printed when `NL_TIMING` is set).
#[allow(dead_code)]
fn timing() {
    use kmpc_controller::nlmpc::shooting::{ShootState, ShootingMap, NZ_PLANAR};
    let map = ShootingMap::new(Vehicle::new(Params::hmmwv(), TireKind::Ntf), 0.1, 2);
    let z = ShootState::<NZ_PLANAR>::new(0.5, 0.2, -1.0, 0.1, 22.0);
    let u = Control::new(0.3, 0.05);
    let t = std::time::Instant::now();
    let mut acc = 0.0;
    for _ in 0..3000 {
        acc += map.step_with_jacobians(&z, &u).1[(1, 1)];
    }
    println!(
        "jacobians {:.2} us",
        t.elapsed().as_secs_f64() / 3000.0 * 1e6
    );
    let t = std::time::Instant::now();
    for _ in 0..3000 {
        acc += map.weighted_hessian(&z, &u, &z)[(1, 1)];
    }
    println!("hessian {:.2} us", t.elapsed().as_secs_f64() / 3000.0 * 1e6);
    let t = std::time::Instant::now();
    for _ in 0..3000 {
        acc += map.step(&z, &u)[1];
    }
    println!(
        "step {:.2} us ({acc})",
        t.elapsed().as_secs_f64() / 3000.0 * 1e6
    );
}
