//! Open-loop replay: sampling, exact control switch times, and refusal of bad schedules.

use kmpc_plant::replay::{replay, ControlSchedule, ReplayError, ReplayOptions, MIN_SPEED};
use kmpc_vehicle::integrate::rk4_span;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle, R, U, V, Y};

fn vehicle() -> Vehicle {
    Vehicle::new(Params::hmmwv(), TireKind::Ntf)
}

fn start(u0: f64) -> State {
    State::from([0.0, 0.0, 0.0, 0.0, 0.0, u0])
}

const OPTS: ReplayOptions = ReplayOptions {
    dt: 1e-3,
    sample_dt: 0.01,
    t_end: 0.2,
};

/// Max-norm difference of two states.
fn diff(a: &State, b: &State) -> f64 {
    (a - b).amax()
}

#[test]
fn samples_every_sample_dt_from_zero_to_t_end() {
    let schedule = ControlSchedule::new(&[(0.0, -1.0, 0.02)]).unwrap();
    let out = replay(vehicle(), &schedule, start(20.0), OPTS).unwrap();
    assert_eq!(out.len(), 21);
    for (k, s) in out.iter().enumerate() {
        assert!(
            (s.t - k as f64 * 0.01).abs() < 1e-12,
            "sample {k} at {}",
            s.t
        );
        assert_eq!(s.control, Control::new(-1.0, 0.02));
        assert_eq!(s.tire, vehicle().tire_state(&s.state, &s.control));
    }
    assert_eq!(out[0].state, start(20.0));
    // U' = a_x exactly (RK4 integrates a constant exactly).
    assert!((out[20].state[U] - (20.0 - 0.2)).abs() < 1e-12);
    // The same as integrating directly with RK4 at 1 ms.
    let direct = rk4_span(
        &vehicle(),
        &start(20.0),
        &Control::new(-1.0, 0.02),
        0.2,
        1e-3,
    );
    assert!(diff(&out[20].state, &direct) < 1e-12);
}

/// A switch at t = 0.1234567 s (between the 1 ms grid points) is applied exactly: the replay
/// at dt = 1 ms agrees with a reference that integrates each piece separately at 10 us, and
/// clearly differs from switching at either neighbouring grid point.
#[test]
fn off_grid_switch_time_is_honoured_exactly() {
    let ts = 0.1234567;
    let (c0, c1) = (Control::new(0.0, 0.0), Control::new(-2.0, 0.08));
    let piecewise = |t_switch: f64, h: f64| {
        let xi = rk4_span(&vehicle(), &start(20.0), &c0, t_switch, h);
        rk4_span(&vehicle(), &xi, &c1, 0.2 - t_switch, h)
    };
    let reference = piecewise(ts, 1e-5);
    let schedule = ControlSchedule::new(&[(0.0, 0.0, 0.0), (ts, -2.0, 0.08)]).unwrap();
    let out = replay(vehicle(), &schedule, start(20.0), OPTS).unwrap();
    let end = out.last().unwrap().state;
    let err = diff(&end, &reference);
    let early = diff(&piecewise(0.123, 1e-5), &reference);
    let late = diff(&piecewise(0.124, 1e-5), &reference);
    eprintln!(
        "off-grid switch: error {err:.2e}; switching at 123 ms: {early:.2e}, at 124 ms: {late:.2e}"
    );
    assert!(err < 1e-10, "error {err}");
    assert!(early > 1e-6 && late > 1e-6, "{early} {late}");
    // U shows the switch time directly: U(0.2) = 20 - 2 (0.2 - ts).
    assert!(
        (end[U] - (20.0 - 2.0 * (0.2 - ts))).abs() < 1e-12,
        "U = {}",
        end[U]
    );
    // Sample at 0.12 still has the old control, at 0.13 the new one.
    assert_eq!(out[12].control, c0);
    assert_eq!(out[13].control, c1);
}

#[test]
fn ltf_and_ntf_give_different_trajectories() {
    let schedule = ControlSchedule::new(&[(0.0, 0.0, 0.05)]).unwrap();
    let ntf = replay(vehicle(), &schedule, start(20.0), OPTS).unwrap();
    let ltf = replay(
        Vehicle::new(Params::hmmwv(), TireKind::Ltf),
        &schedule,
        start(20.0),
        OPTS,
    )
    .unwrap();
    let (a, b) = (ntf.last().unwrap().state, ltf.last().unwrap().state);
    assert!(a[R] > 0.0 && b[R] > 0.0 && a[Y] > 0.0);
    assert!((a[V] - b[V]).abs() > 1e-4);
}

#[test]
fn bad_schedules_are_refused() {
    assert_eq!(ControlSchedule::new(&[]), Err(ReplayError::Empty));
    assert_eq!(
        ControlSchedule::new(&[(0.1, 0.0, 0.0)]),
        Err(ReplayError::FirstNotZero { index: 0, t: 0.1 })
    );
    assert_eq!(
        ControlSchedule::new(&[(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)]),
        Err(ReplayError::TimeNotIncreasing {
            index: 2,
            t: 1.0,
            previous: 1.0
        })
    );
    assert!(matches!(
        ControlSchedule::new(&[(0.0, 0.0, 0.0), (1.0, 0.0, f64::NAN)]),
        Err(ReplayError::NotFinite {
            index: 1,
            what: "delta_f",
            ..
        })
    ));
}

#[test]
fn controls_outside_the_limits_are_refused_at_the_speed_they_are_applied() {
    let v = vehicle();
    let act = v.params.actuator;
    // a_x,max falls with speed: 1.4 m/s^2 is allowed at 10 m/s but not at 20 m/s.
    assert!(act.ax_max(10.0) > 1.4 && act.ax_max(20.0) < 1.4);
    let schedule = ControlSchedule::new(&[(0.0, 1.4, 0.0)]).unwrap();
    assert!(replay(v, &schedule, start(10.0), OPTS).is_ok());
    match replay(v, &schedule, start(20.0), OPTS) {
        Err(ReplayError::OutOfLimits {
            index: 0,
            t,
            reason,
        }) => {
            assert_eq!(t, 0.0);
            assert!(
                reason.contains("a_x = 1.4") && reason.contains("U = 20.000"),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
    let schedule = ControlSchedule::new(&[(0.0, 0.0, 0.0), (0.05, 0.0, -0.6)]).unwrap();
    match replay(v, &schedule, start(20.0), OPTS) {
        Err(ReplayError::OutOfLimits {
            index: 1,
            t,
            reason,
        }) => {
            assert_eq!(t, 0.05);
            assert!(reason.contains("steering limit"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn stopping_below_the_minimum_speed_is_an_error() {
    let schedule = ControlSchedule::new(&[(0.0, -3.0, 0.0)]).unwrap();
    let opts = ReplayOptions { t_end: 2.0, ..OPTS };
    match replay(vehicle(), &schedule, start(2.0), opts) {
        Err(ReplayError::TooSlow { t, u }) => {
            assert!(u < MIN_SPEED && (t - 0.5).abs() < 2e-3, "t = {t}, u = {u}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_options_are_refused() {
    let schedule = ControlSchedule::new(&[(0.0, 0.0, 0.0)]).unwrap();
    for opts in [
        ReplayOptions { dt: 0.0, ..OPTS },
        ReplayOptions {
            dt: f64::NAN,
            ..OPTS
        },
        ReplayOptions {
            sample_dt: 0.0105,
            ..OPTS
        },
        ReplayOptions {
            sample_dt: 0.0005,
            ..OPTS
        },
        ReplayOptions { t_end: 0.0, ..OPTS },
        ReplayOptions {
            t_end: f64::INFINITY,
            ..OPTS
        },
    ] {
        assert!(
            matches!(
                replay(vehicle(), &schedule, start(20.0), opts),
                Err(ReplayError::BadOption(_))
            ),
            "{opts:?}"
        );
    }
}
