//! Real-time discipline: after set-up, a solve makes no heap allocation in this project's code.
//! The suite's counting global allocator counts each test thread's allocations; each test runs the
//! real controller code (KMPC on the shipped LHS model, LL-MPC) on states from a closed-loop run.

use kmpc_alloc_count::count_allocations;
use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::config::ScheduleVariable;
use kmpc_controller::mpc::{Controller, LinearMpc};
use kmpc_controller::nlmpc::NonlinearMpc;
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::local::LocalLinearModel;
use kmpc_controller::predict::scheduled::ScheduledPredictor;
use kmpc_controller::predict::PredictionModel;
use kmpc_koopman::{lhs_name, standard_model};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle};

/// This thread's allocations while `f` runs (the suite's counting global allocator).
fn allocations_during(f: impl FnOnce()) -> usize {
    count_allocations(f).1 as usize
}

/// States (with the control in force) from a real closed-loop run of `mpc` on `scenario`.
fn closed_loop_states(
    mpc: &mut dyn Controller,
    scenario: &DoubleLaneChange,
) -> Vec<(f64, State, Control)> {
    let plant = Vehicle::new(Params::hmmwv(), TireKind::Ntf);
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: 0.1,
        record_every: 100,
    };
    let run = run_closed_loop(plant, mpc, scenario, opts);
    run.trajectory
        .iter()
        .map(|p| (p.t, p.state, p.control))
        .collect()
}

/// Asserts that preparing a solve (prediction model, bounds and tube, in-place QP update) never
/// allocates; returns `(allocations in whole solves, solves)`. What a whole solve adds is
/// Clarabel's own: its `solve()` resets the nested timer maps it keeps for its statistics, and
/// refilling them allocates about once per solve.
fn check<M: PredictionModel>(mut mpc: LinearMpc<M>, scenario: &DoubleLaneChange) -> (usize, usize) {
    let states = closed_loop_states(&mut mpc, scenario);
    assert!(states.len() > 20, "the closed-loop run produced states");
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    mpc.solve(states[0].0, &states[0].1.into(), &states[0].2, &mut plan); // warm-up
    let ours = allocations_during(|| {
        for (_, xi, u) in &states {
            mpc.prepare(&(*xi).into(), u);
        }
    });
    assert_eq!(
        ours, 0,
        "prediction, bounds and QP update allocated {ours} times"
    );
    let whole = allocations_during(|| {
        for (t, xi, u) in &states {
            mpc.solve(*t, &(*xi).into(), u, &mut plan);
        }
    });
    (whole, states.len())
}

/// Clarabel's allocations stay bounded: at most two per solve (its timer maps), never growing
/// with the problem data.
fn assert_clarabel_bounded(name: &str, (whole, solves): (usize, usize)) {
    println!("{name}: {whole} allocations in {solves} whole solves, all inside Clarabel's solve()");
    assert!(
        whole <= 2 * solves,
        "{name}: {whole} allocations in {solves} solves"
    );
}

#[test]
fn kmpc_solve_allocates_nothing_outside_clarabel() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let model = standard_model("lhs-cr100").expect("the shipped LHS model loads");
    let predictor = KoopmanPredictor::new("LHS-MPC", model, config.ocp.dt, config.steps());
    let counts = check(
        LinearMpc::new(predictor, &config, &scenario, params.actuator),
        &scenario,
    );
    assert_clarabel_bounded("KMPC", counts);
}

/// The scheduled KMPC (both scheduling variables) on the default active-set backend: nothing at
/// all, neither in the prediction (two map products and the blend) nor in the whole solve (the
/// QP, the plan, and the horizon-max slip read from the plan).
#[test]
fn scheduled_kmpc_solve_allocates_nothing() {
    let config = MpcConfig::default();
    assert_eq!(
        config.solver.backend,
        kmpc_controller::config::QpBackend::ActiveSet
    );
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    for variable in [ScheduleVariable::Current, ScheduleVariable::HorizonMax] {
        let mut schedule = config.schedule;
        schedule.variable = variable;
        let family = schedule
            .family()
            .into_iter()
            .map(|cr| (cr, standard_model(lhs_name(cr).unwrap()).unwrap()))
            .collect();
        let predictor = ScheduledPredictor::new(
            "LHS-MPC (scheduled)",
            family,
            schedule,
            params.vehicle.la,
            config.ocp.u_min,
            config.ocp.dt,
            config.steps(),
        )
        .unwrap();
        let mpc = LinearMpc::new(predictor, &config, &scenario, params.actuator);
        let (whole, solves) = check(mpc, &scenario);
        println!("scheduled KMPC ({variable:?}): {whole} allocations in {solves} whole solves");
        assert_eq!(
            whole, 0,
            "{variable:?}: {whole} allocations in {solves} solves"
        );
    }
}

#[test]
fn ll_mpc_solve_allocates_nothing_outside_clarabel() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let model = LocalLinearModel::new(Vehicle::new(params, TireKind::Ntf), config.ocp.dt);
    let counts = check(
        LinearMpc::new(model, &config, &scenario, params.actuator),
        &scenario,
    );
    assert_clarabel_bounded("LL-MPC", counts);
}

#[test]
fn nl_mpc_solve_allocates_only_inside_clarabel() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let mut mpc = NonlinearMpc::new(&config, &scenario, &params);
    let states = closed_loop_states(&mut mpc, &scenario);
    assert!(states.len() > 20, "the closed-loop run produced states");
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    mpc.solve(states[0].0, &states[0].1.into(), &states[0].2, &mut plan); // warm-up
    let mut qps = 0;
    let whole = allocations_during(|| {
        for (t, xi, u) in &states {
            qps += mpc.solve(*t, &(*xi).into(), u, &mut plan).iterations as usize;
        }
    });
    // Everything of ours (shooting map and its derivatives, Hessian projection, QP updates,
    // KKT residuals, line search, warm start) is preallocated; what remains is Clarabel's
    // per-solve() allocation (its timer maps): one per QP, measured.
    println!(
        "NL-MPC: {whole} allocations in {} solves with {qps} QPs",
        states.len()
    );
    assert!(qps >= states.len(), "every solve ran a QP");
    assert!(whole <= qps, "NL-MPC: {whole} allocations for {qps} QPs");
}

#[test]
fn condensed_qp_write_allocates_nothing() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let model = LocalLinearModel::new(Vehicle::new(params, TireKind::Ntf), config.ocp.dt);
    let mut mpc = LinearMpc::new(model, &config, &scenario, params.actuator);
    let states = closed_loop_states(&mut mpc, &scenario);
    let mut qp = kmpc_controller::qp::condensed::CondensedQp::new(
        &config,
        kmpc_controller::qp::LtrRows::Without,
    );
    let mut data = mpc.data().clone();
    let mut model = LocalLinearModel::new(Vehicle::new(params, TireKind::Ntf), config.ocp.dt);
    let bounds = kmpc_controller::ocp::OcpBounds::new(config.ocp, &scenario, params.actuator);
    let count = allocations_during(|| {
        for (_, xi, u) in &states {
            model.predict(&(*xi).into(), u, &mut data);
            bounds.fill(xi, &mut data);
            qp.write(&data);
        }
    });
    assert_eq!(count, 0, "CondensedQp::write allocated {count} times");
}

#[test]
fn nl_mpc_with_the_active_set_subproblem_allocates_nothing() {
    let mut config = MpcConfig::default();
    config.sqp.qp_solver = kmpc_controller::config::QpBackend::ActiveSet;
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let mut mpc = NonlinearMpc::new(&config, &scenario, &params);
    let states = closed_loop_states(&mut mpc, &scenario);
    assert!(states.len() > 20, "the closed-loop run produced states");
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    mpc.solve(states[0].0, &states[0].1.into(), &states[0].2, &mut plan); // warm-up
    let whole = allocations_during(|| {
        for (t, xi, u) in &states {
            mpc.solve(*t, &(*xi).into(), u, &mut plan);
        }
    });
    assert_eq!(
        whole, 0,
        "NL-MPC (active-set subproblems): {whole} allocations"
    );
}
