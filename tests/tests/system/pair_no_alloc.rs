//! Real-time discipline of the process pair: the plant's and the controller's steady-state loops
//! (`PlantLoop::run`, `ControllerLoop::run`, the real code of both binaries) make no heap
//! allocation of their own. The suite's counting global allocator counts, per thread, the allocations
//! made while that thread's loop runs; the two loops run in two threads linked over iceoryx2 as in the
//! pair, each flying two maneuvers back to back (the plant's `ManeuverSequence`, the
//! controller's maneuver switch), so switching maneuvers is covered too.
//!
//! Two allocations are not ours and are pinned down exactly instead: iceoryx2 0.10's
//! `Publisher::loan_uninit` allocates one `Rc` per published sample (its `ChunkMutSharedState`;
//! freed when the sample is sent), so a loop's count must equal its number of publications, no
//! more; and Clarabel's `solve` refills its timer maps (see `controller/tests/controller/no_alloc.rs`),
//! counted apart and bounded.

use kmpc_alloc_count::count_allocations;
use kmpc_controller::config::MpcConfig;
use kmpc_controller::methods::Formulation;
use kmpc_controller::mpc::{Controller, SolveReport};
use kmpc_controller::pair::{ControllerEnd, ControllerLoop, InjectedDelay};
use kmpc_link::ipc::{ControllerEndpoint, PlantEndpoint, Side, Wake};
use kmpc_link::ring::{ring, ring_slots, spawn_writer};
use kmpc_plant::pair::{Clock, PlantEnd, PlantLoop, PlantTiming};
use kmpc_plant::sequence::ManeuverSequence;
use kmpc_plant::watchdog::WatchdogConfig;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::scenario::{DoubleLaneChange, ScenarioConfig};
use kmpc_vehicle::vehicle::Control;
use std::cell::Cell;
use std::time::Duration;

thread_local! {
    /// The allocations inside this thread's solver calls, counted apart from its loop's.
    static SOLVER_ALLOCS: Cell<u64> = const { Cell::new(0) };
}

/// Runs `f` with this thread's allocations counted; returns its value and the count.
fn counting<R>(f: impl FnOnce() -> R) -> (R, u64) {
    count_allocations(f)
}

/// The real controller, with the allocations inside its `solve` (Clarabel's) counted apart.
struct SolverCountedApart(Box<dyn Controller>);

impl Controller for SolverCountedApart {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn set_budget(&mut self, budget: Option<Duration>) {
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
        let (report, allocs) = count_allocations(|| self.0.solve(t, measured, u, plan));
        SOLVER_ALLOCS.with(|c| c.set(c.get() + allocs));
        report
    }
}

struct Counts {
    plant_loop: u64,
    plant_publishes: u64,
    controller_loop: u64,
    solver: u64,
    solves: u64,
    rows: u64,
    plant_steps: usize,
    maneuvers: [u64; 2],
}

/// The controller's side: the real `ControllerLoop` of LHS-KMPC on `scenario` until the plant
/// finishes; (loop allocations, solver allocations, solves, maneuvers).
fn fly_controller(
    id: &str,
    wake: Wake,
    scenario: DoubleLaneChange,
    timeout: Duration,
) -> (u64, u64, u64, u64) {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let t_update = config.ocp.t_update;
    let method: Formulation = "lhs-cr100".parse().unwrap();
    let inner = method.prepare().unwrap().build(&config, &scenario, &params);
    let (cycles_tx, cycles_rx) = ring::<_, { ring_slots(1024) }>();
    let writer = spawn_writer(cycles_rx, 0u64, Duration::from_millis(5), |n, _| {
        *n += 1;
        Ok(())
    });
    let endpoint = ControllerEndpoint::connect(Side::Controller, id, wake, timeout).unwrap();
    let mut lp = ControllerLoop::new(
        endpoint,
        Box::new(SolverCountedApart(inner)),
        t_update,
        Duration::from_secs_f64(t_update),
        timeout,
        // The deadline monitor's miss path runs too (every 7th solve 1 ms slower).
        Some(InjectedDelay {
            delay: Duration::from_millis(1),
            every: 7,
        }),
        200,
        cycles_tx,
    )
    .with_scenario_config(scenario.config);
    SOLVER_ALLOCS.with(|c| c.set(0));
    let (end, allocs) = counting(|| lp.run());
    assert_eq!(end.unwrap(), ControllerEnd::PlantFinished);
    let (logged, written, _) = writer.finish();
    written.unwrap();
    assert_eq!(logged, lp.stats().solves, "every cycle was logged");
    let s = lp.stats();
    (
        allocs,
        SOLVER_ALLOCS.with(|c| c.get()),
        s.solves,
        s.maneuvers,
    )
}

/// The plant's side: the real `PlantLoop` flying `scenarios` back to back on `clock` with
/// `plant`; (loop allocations, publications, recorded rows, plant steps, maneuvers).
fn fly_plant(
    id: &str,
    (wake, clock, plant): (Wake, Clock, PlantKind),
    scenarios: [DoubleLaneChange; 2],
    timeout: Duration,
) -> (u64, u64, u64, usize, u64) {
    let params = Params::hmmwv();
    let t_update = MpcConfig::default().ocp.t_update;
    let sequence = ManeuverSequence {
        scenarios: scenarios.to_vec(),
        plant: plant.model(&params).unwrap(),
        plant_dt: 1e-3,
        t_update,
        until_ns: None,
    };
    let (mut results_tx, results_rx) = ring::<_, { ring_slots(16) }>();
    let results = spawn_writer(results_rx, Vec::new(), Duration::from_millis(5), |v, r| {
        v.push(*r);
        Ok(())
    });
    let (rows_tx, rows_rx) = ring::<_, { ring_slots(8192) }>();
    let (events_tx, events_rx) = ring::<_, { ring_slots(1024) }>();
    let rows = spawn_writer(rows_rx, 0u64, Duration::from_millis(5), |n, _| {
        *n += 1;
        Ok(())
    });
    let events = spawn_writer(events_rx, (), Duration::from_millis(5), |_, _| Ok(()));
    let endpoint = PlantEndpoint::connect(Side::Plant, id, wake, timeout).unwrap();
    let timing = PlantTiming {
        clock,
        spin_ns: 20_000,
        peer_timeout: timeout,
        record_every: 1,
        watchdog: WatchdogConfig::for_t_update(t_update),
    };
    let mut lp = PlantLoop::new(
        endpoint,
        sequence.first(),
        t_update,
        timing,
        rows_tx,
        events_tx,
    );
    let (end, allocs) = counting(|| {
        let end = sequence.run(&mut lp, &mut results_tx);
        lp.finish().map(|()| end)
    });
    let end = end.unwrap().unwrap();
    assert!(matches!(end.last, PlantEnd::Decided(_)));
    let (results, _, _) = results.finish();
    assert_eq!(results.len(), 2, "one result per maneuver");
    assert_eq!(
        results.iter().map(|r| [r.l_obs1, r.u0]).collect::<Vec<_>>(),
        scenarios.map(|s| [s.l_obs1, s.u0]).to_vec()
    );
    let steps: usize = results
        .iter()
        .map(|r| (r.t_end / 1e-3).round() as usize)
        .sum();
    let (rows, written, dropped) = rows.finish();
    written.unwrap();
    assert_eq!(dropped, 0);
    events.finish().1.unwrap();
    // The states, and the final sample that stops the controller.
    let publishes = lp.stats().counters.states_published + 1;
    (allocs, publishes, rows, steps, end.maneuvers)
}

fn run_pair_in_threads(
    tag: &str,
    (clock, plant): (Clock, PlantKind),
    scenarios: [DoubleLaneChange; 2],
    wake: Wake,
) -> Counts {
    let run_id = format!("noalloc-{tag}-{}", std::process::id());
    let timeout = Duration::from_secs(20);
    std::thread::scope(|s| {
        let id = run_id.as_str();
        let controller = s.spawn(move || fly_controller(id, wake, scenarios[0], timeout));
        let plant = s.spawn(move || fly_plant(id, (wake, clock, plant), scenarios, timeout));
        let (plant_loop, plant_publishes, rows, plant_steps, plant_maneuvers) =
            plant.join().unwrap();
        let (controller_loop, solver, solves, controller_maneuvers) = controller.join().unwrap();
        Counts {
            plant_loop,
            plant_publishes,
            controller_loop,
            solver,
            solves,
            rows,
            plant_steps,
            maneuvers: [plant_maneuvers, controller_maneuvers],
        }
    })
}

fn assert_allocation_free(name: &str, c: &Counts) {
    println!(
        "{name}: plant loop {} allocations over {} steps and {} publications, controller loop {} \
         over {} solves and publications (+{} inside Clarabel's solve)",
        c.plant_loop, c.plant_steps, c.plant_publishes, c.controller_loop, c.solves, c.solver
    );
    assert!(c.solves > 5 && c.plant_steps > 500, "{name}: the loops ran");
    assert_eq!(
        c.maneuvers,
        [2, 2],
        "{name}: both loops flew both maneuvers"
    );
    // Steps 0..=n of each maneuver are recorded; a time-limit verdict comes after integrating
    // the last one.
    assert!(
        (c.plant_steps..=c.plant_steps + 2).contains(&(c.rows as usize)),
        "{name}: {} rows for {} steps",
        c.rows,
        c.plant_steps
    );
    assert_eq!(
        c.plant_loop, c.plant_publishes,
        "{name}: the plant loop allocated beyond iceoryx2's one per publication"
    );
    assert_eq!(
        c.controller_loop, c.solves,
        "{name}: the controller loop allocated beyond iceoryx2's one per publication"
    );
    assert!(
        c.solver <= 2 * c.solves,
        "{name}: Clarabel allocated {} times in {} solves",
        c.solver,
        c.solves
    );
}

/// On the roll plant (issue #21): its loads, roll states and wheel-lift check allocate nothing.
#[test]
fn lockstep_loops_allocate_nothing_but_the_iceoryx2_loans() {
    let counts = run_pair_in_threads(
        "lockstep",
        (Clock::Lockstep, PlantKind::Roll),
        [
            DoubleLaneChange::new(30.0, 22.0),
            DoubleLaneChange::new(25.0, 28.0),
        ],
        Wake::Event,
    );
    assert_allocation_free("lockstep on the roll plant, event wake-ups", &counts);
}

/// Two maneuvers of 1.5 s of wall clock each: each ends on the (shortened) time limit.
fn real_time_maneuvers() -> [DoubleLaneChange; 2] {
    let config = ScenarioConfig {
        time_limit: 1.5,
        ..ScenarioConfig::default()
    };
    [
        DoubleLaneChange::with_config(30.0, 22.0, config),
        DoubleLaneChange::with_config(25.0, 28.0, config),
    ]
}

#[test]
fn real_time_loops_allocate_nothing_but_the_iceoryx2_loans() {
    let _cores = kmpc_tests::cores_exclusive();
    let counts = run_pair_in_threads(
        "real-time",
        (Clock::RealTime, PlantKind::Planar),
        real_time_maneuvers(),
        Wake::Poll,
    );
    assert_allocation_free("real time, busy-poll", &counts);
}

#[test]
fn hybrid_wake_ups_allocate_nothing_but_the_iceoryx2_loans() {
    let _cores = kmpc_tests::cores_shared();
    let counts = run_pair_in_threads(
        "hybrid",
        (Clock::RealTime, PlantKind::Planar),
        real_time_maneuvers(),
        Wake::Hybrid,
    );
    assert_allocation_free("real time, hybrid wake-ups", &counts);
}
