//! Closed loops on a perturbed plant (issue #19): the nominal mismatch is the plain closed loop
//! bit for bit; friction, delay and noise change what the controller flies as physics says they
//! should; the noise is repeatable by seed; the perturbed plant steps allocate nothing.

use kmpc_alloc_count::count_allocations;
use kmpc_controller::closed_loop::{
    run_closed_loop, run_closed_loop_perturbed, ClosedLoopOptions, ClosedLoopResult,
};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::methods::{Formulation, Prepared};
use kmpc_vehicle::mismatch::{Knob, PlantMismatch};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::stepper::ManeuverStepper;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, Vehicle, DELTA};
use std::sync::OnceLock;

fn lhs() -> &'static Prepared {
    static LHS: OnceLock<Prepared> = OnceLock::new();
    LHS.get_or_init(|| Formulation::Koopman("lhs-cr100".into()).prepare().unwrap())
}

fn opts() -> ClosedLoopOptions {
    ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: MpcConfig::default().ocp.t_update,
        record_every: 1,
    }
}

fn plant() -> Vehicle {
    Vehicle::new(Params::hmmwv(), TireKind::Ntf)
}

fn perturbed(
    prepared: &Prepared,
    l: f64,
    u0: f64,
    m: &PlantMismatch,
    seed: u64,
) -> ClosedLoopResult {
    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(l, u0);
    let mut controller = prepared.build(&config, &scenario, &Params::hmmwv());
    run_closed_loop_perturbed(
        plant(),
        controller.as_mut(),
        &scenario,
        opts(),
        m,
        seed,
        None,
    )
    .unwrap()
}

fn mismatch(pairs: &[(Knob, f64)]) -> PlantMismatch {
    let mut m = PlantMismatch::nominal();
    for &(knob, value) in pairs {
        m.set(knob, value).unwrap();
    }
    m
}

/// Largest lateral acceleration (Fyf + Fyr) / m of a run on the plant `m` makes [m/s^2].
fn peak_lateral_acceleration(result: &ClosedLoopResult, m: &PlantMismatch) -> f64 {
    let vehicle = Vehicle::new(m.plant_params(&Params::hmmwv()).unwrap(), TireKind::Ntf);
    result
        .trajectory
        .iter()
        .map(|p| {
            let tires = vehicle.tire_state(&p.state, &p.control);
            ((tires.fyf + tires.fyr) / vehicle.params.vehicle.m).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_nominal_mismatch_is_the_plain_closed_loop_bit_for_bit() {
    let config = MpcConfig::default();
    for prepared in [lhs(), &Prepared::LocalLinear] {
        for (l, u0) in [(30.0, 20.0), (22.0, 27.0)] {
            let scenario = DoubleLaneChange::new(l, u0);
            let mut c = prepared.build(&config, &scenario, &Params::hmmwv());
            let plain = run_closed_loop(plant(), c.as_mut(), &scenario, opts());
            let nominal = perturbed(prepared, l, u0, &PlantMismatch::nominal(), 99);
            assert_eq!(plain.verdict, nominal.verdict);
            assert_eq!(plain.trajectory, nominal.trajectory, "{l} m, {u0} m/s");
        }
    }
}

#[test]
fn a_slippery_road_caps_the_lateral_acceleration_and_fails_a_nominal_pass() {
    // On mu = 0.3 the tires give at most about 0.3 of the dry grip, so a maneuver the nominal
    // plant passes at speed cannot be flown: the car runs wide.
    let dry = perturbed(lhs(), 40.0, 20.0, &PlantMismatch::nominal(), 0);
    assert!(dry.verdict.passed(), "{}", dry.verdict);
    let icy_road = mismatch(&[(Knob::Mu, 0.3)]);
    let icy = perturbed(lhs(), 40.0, 20.0, &icy_road, 0);
    assert!(!icy.verdict.passed(), "{}", icy.verdict);
    let g = 9.81;
    let (dry_peak, icy_peak) = (
        peak_lateral_acceleration(&dry, &PlantMismatch::nominal()),
        peak_lateral_acceleration(&icy, &icy_road),
    );
    assert!(dry_peak > 0.45 * g, "{dry_peak}");
    // pdy1 0.74 times mu 0.3: the tires' peak is about 0.22 g (a little more from load transfer).
    assert!(icy_peak < 0.3 * g, "{icy_peak}");
}

#[test]
fn the_plant_steers_with_the_set_delay() {
    let delay_ms = 40.0;
    let m = mismatch(&[(Knob::DelayMs, delay_ms)]);
    let r = perturbed(&Prepared::LocalLinear, 35.0, 20.0, &m, 0);
    // The trajectory records the applied control. Until the steering acts, both plants fly the
    // same states and so get the same commands: the delayed plant's first steering is the
    // undelayed one's, 40 plant steps of 1 ms later.
    let lag = delay_ms as usize;
    let first_command = r
        .trajectory
        .iter()
        .position(|p| p.control[DELTA] != 0.0)
        .expect("it steers");
    let undelayed = perturbed(
        &Prepared::LocalLinear,
        35.0,
        20.0,
        &PlantMismatch::nominal(),
        0,
    );
    let undelayed_first = undelayed
        .trajectory
        .iter()
        .position(|p| p.control[DELTA] != 0.0)
        .unwrap();
    assert_eq!(first_command, undelayed_first + lag);
}

#[test]
fn measurement_noise_is_repeatable_by_seed_and_changes_the_flight() {
    let m = mismatch(&[(Knob::Noise, 2.0)]);
    let a = perturbed(&Prepared::LocalLinear, 35.0, 20.0, &m, 5);
    let b = perturbed(&Prepared::LocalLinear, 35.0, 20.0, &m, 5);
    let c = perturbed(&Prepared::LocalLinear, 35.0, 20.0, &m, 6);
    assert_eq!(a.trajectory, b.trajectory);
    assert_ne!(a.trajectory, c.trajectory);
    let clean = perturbed(
        &Prepared::LocalLinear,
        35.0,
        20.0,
        &PlantMismatch::nominal(),
        5,
    );
    assert_ne!(a.trajectory, clean.trajectory);
}

#[test]
fn a_cg_shift_off_the_wheelbase_is_refused() {
    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(30.0, 20.0);
    let mut c = Prepared::LocalLinear.build(&config, &scenario, &Params::hmmwv());
    let err = run_closed_loop_perturbed(
        plant(),
        c.as_mut(),
        &scenario,
        opts(),
        &mismatch(&[(Knob::CgShift, -1.0), (Knob::Mass, 1.0)]),
        0,
        None,
    );
    // The HMMWV's CG is 1.72 m ahead of the rear axle: a 1 m shift stays on the wheelbase.
    assert!(err.is_ok());
    let mut short = Params::hmmwv();
    short.vehicle.lb = 0.8;
    let short_plant = Vehicle::new(short, TireKind::Ntf);
    let err = run_closed_loop_perturbed(
        short_plant,
        c.as_mut(),
        &scenario,
        opts(),
        &mismatch(&[(Knob::CgShift, -1.0)]),
        0,
        None,
    )
    .unwrap_err();
    assert!(err.contains("off the wheelbase"), "{err}");
}

#[test]
fn perturbed_plant_steps_allocate_nothing() {
    let scenario = DoubleLaneChange::new(30.0, 20.0);
    let m = mismatch(&[
        (Knob::Mu, 0.7),
        (Knob::DelayMs, 25.0),
        (Knob::SteerRate, 30.0),
        (Knob::AxLagMs, 150.0),
        (Knob::Noise, 1.0),
    ]);
    let mut stepper = ManeuverStepper::new(plant(), &scenario, 1e-3, 0.1)
        .with_mismatch(&m, 3)
        .unwrap();
    stepper.adopt(Plan::constant(0.0, 5.0, Control::new(0.5, 0.02)));
    let ((), allocations) = count_allocations(|| {
        for _ in 0..2000 {
            if stepper.is_update_step() {
                std::hint::black_box(stepper.measured_state());
            }
            if stepper.apply().is_some() || stepper.advance().is_some() {
                break;
            }
        }
    });
    assert_eq!(allocations, 0);
    assert!(stepper.step() > 500);
}
