//! The success checker on hand-built trajectories of the double lane change (L = 30 m:
//! gate 1 x in [30, 40] with y in [0, 0.5], gate 2 x in [70, 80] with y in [2.6, 3.6],
//! finish line x = 120 m).

use kmpc_vehicle::scenario::{DoubleLaneChange, FailureKind, GridKind, Verdict};
use kmpc_vehicle::vehicle::{State, PSI, U, X, Y};

const L: f64 = 30.0;

/// Samples every 10 ms of a car at constant speed `u` along x whose y and psi are given as
/// functions of x, for `seconds`.
fn trajectory(
    u: f64,
    seconds: f64,
    y: impl Fn(f64) -> f64,
    psi: impl Fn(f64) -> f64,
) -> Vec<(f64, State)> {
    let n = (seconds / 0.01).round() as usize;
    (0..=n)
        .map(|k| {
            let t = k as f64 * 0.01;
            let x = u * t;
            let mut xi = State::zeros();
            xi[X] = x;
            xi[Y] = y(x);
            xi[PSI] = psi(x);
            xi[U] = u;
            (t, xi)
        })
        .collect()
}

/// A clean double lane change: hold y = 0.25 through gate 1, move to y = 3.1 between the
/// gates, hold through gate 2, return to y = 0 after it.
fn good_y(x: f64) -> f64 {
    let ramp = |x0: f64, x1: f64, y0: f64, y1: f64| {
        y0 + (y1 - y0) * ((x - x0) / (x1 - x0)).clamp(0.0, 1.0)
    };
    if x < 60.0 {
        ramp(45.0, 65.0, 0.25, 3.1)
    } else {
        ramp(85.0, 110.0, 3.1, 0.0)
    }
}

fn check(samples: &[(f64, State)]) -> Verdict {
    DoubleLaneChange::new(L, 20.0)
        .checker()
        .check(samples.iter().map(|(t, xi)| (*t, xi)))
}

fn failure(v: Verdict) -> kmpc_vehicle::scenario::Failure {
    match v {
        Verdict::Fail(f) => f,
        Verdict::Pass { t } => panic!("expected a failure, got a pass at t = {t}"),
    }
}

#[test]
fn geometry_follows_table_iii() {
    let s = DoubleLaneChange::new(L, 20.0);
    let [g1, g2] = s.gates();
    assert_eq!((g1.x_lo, g1.x_hi, g1.y_lo, g1.y_hi), (30.0, 40.0, 0.0, 0.5));
    assert_eq!((g2.x_lo, g2.x_hi, g2.y_lo, g2.y_hi), (70.0, 80.0, 2.6, 3.6));
    assert_eq!(s.finish_x(), 120.0);
    assert_eq!(
        s.initial_state(),
        State::from([0.0, 0.0, 0.0, 0.0, 0.0, 20.0])
    );
}

#[test]
fn clean_double_lane_change_passes() {
    let v = check(&trajectory(20.0, 10.0, good_y, |_| 0.1));
    // Finish line x = 120 m at 20 m/s: t = 6 s.
    assert_eq!(v, Verdict::Pass { t: 6.0 });
    assert!(v.passed());
    assert!(v.to_string().starts_with("pass"));
}

#[test]
fn band_edges_are_inclusive() {
    // Exactly on gate 1's lower bound y = 0 through the gate is still inside.
    let v = check(&trajectory(
        20.0,
        10.0,
        |x| if x < 45.0 { 0.0 } else { good_y(x) },
        |_| 0.0,
    ));
    assert!(v.passed(), "{v}");
}

#[test]
fn gate_1_missed_below_the_band() {
    // Dips to y = -0.05 from x = 35 m on, inside gate 1 (but inside the lane).
    let f = failure(check(&trajectory(
        20.0,
        10.0,
        |x| {
            if (35.0..45.0).contains(&x) {
                -0.05
            } else {
                good_y(x)
            }
        },
        |_| 0.0,
    )));
    assert_eq!(
        f.kind,
        FailureKind::Gate {
            gate: 1,
            band: [0.0, 0.5]
        }
    );
    assert_eq!(f.tag(), "gate1");
    assert!(
        (f.x - 35.0).abs() < 1e-9 && (f.t - 1.75).abs() < 1e-9,
        "{f:?}"
    );
    let msg = f.to_string();
    assert!(msg.contains("gate 1 missed"), "{msg}");
    assert!(msg.contains("y = -0.050 m outside [0, 0.5] m"), "{msg}");
    assert!(
        msg.contains("x = 35.00 m") && msg.contains("t = 1.750 s"),
        "{msg}"
    );
}

#[test]
fn gate_1_missed_above_the_band_at_the_gate_entry() {
    // Moves too early: y = 0.6 already when x reaches 30 m.
    let f = failure(check(&trajectory(
        20.0,
        10.0,
        |x| if x >= 25.0 { 0.6 } else { 0.25 },
        |_| 0.0,
    )));
    assert_eq!(
        f.kind,
        FailureKind::Gate {
            gate: 1,
            band: [0.0, 0.5]
        }
    );
    assert!((f.x - 30.0).abs() < 1e-9, "{f:?}");
    // Before the gate a y of 0.6 is allowed.
    assert!(f.t > 1.25);
}

#[test]
fn gate_2_missed() {
    // Comes back too early: y = 2.5 from x = 75 m on.
    let f = failure(check(&trajectory(
        20.0,
        10.0,
        |x| if x >= 75.0 { 2.5 } else { good_y(x) },
        |_| 0.0,
    )));
    assert_eq!(
        f.kind,
        FailureKind::Gate {
            gate: 2,
            band: [2.6, 3.6]
        }
    );
    assert_eq!(f.tag(), "gate2");
    let msg = f.to_string();
    assert!(
        msg.contains("gate 2 missed") && msg.contains("x = 75.00 m") && msg.contains("t = 3.750 s"),
        "{msg}"
    );
}

#[test]
fn lane_boundary_crossed() {
    // Overshoots to y = 4.4 between the gates (x = 60..65 m), beyond the boundary y = 4.3.
    let f = failure(check(&trajectory(
        20.0,
        10.0,
        |x| {
            if (60.0..65.0).contains(&x) {
                4.4
            } else {
                good_y(x)
            }
        },
        |_| 0.0,
    )));
    assert_eq!(f.kind, FailureKind::LaneBoundary { boundary: 4.3 });
    assert_eq!(f.tag(), "lane");
    let msg = f.to_string();
    assert!(
        msg.contains("lane boundary y = 4.3 m crossed")
            && msg.contains("x = 60.00 m")
            && msg.contains("t = 3.000 s"),
        "{msg}"
    );
    // And the lower boundary, after gate 2 on the way back.
    let f = failure(check(&trajectory(
        20.0,
        10.0,
        |x| if x >= 100.0 { -0.8 } else { good_y(x) },
        |_| 0.0,
    )));
    assert_eq!(f.kind, FailureKind::LaneBoundary { boundary: -0.7 });
    assert!((f.x - 100.0).abs() < 1e-9);
}

#[test]
fn heading_bound_exceeded() {
    let f = failure(check(&trajectory(20.0, 10.0, good_y, |x| {
        if x >= 50.0 {
            0.55
        } else {
            0.0
        }
    })));
    assert_eq!(f.kind, FailureKind::Heading { bound: 0.5 });
    assert_eq!(f.tag(), "heading");
    let msg = f.to_string();
    assert!(
        msg.contains("psi = 0.550 rad")
            && msg.contains("x = 50.00 m")
            && msg.contains("t = 2.500 s"),
        "{msg}"
    );
    // Negative heading too.
    let f = failure(check(&trajectory(20.0, 10.0, good_y, |x| {
        if x >= 50.0 {
            -0.55
        } else {
            0.0
        }
    })));
    assert_eq!(f.kind, FailureKind::Heading { bound: 0.5 });
}

#[test]
fn time_limit_reached_before_the_finish() {
    // At 5 m/s the car is at x = 60 m when the 12 s limit passes.
    let f = failure(check(&trajectory(5.0, 20.0, good_y, |_| 0.0)));
    assert_eq!(f.kind, FailureKind::TimeLimit { finish_x: 120.0 });
    assert_eq!(f.tag(), "time");
    assert!(
        (f.t - 12.0).abs() < 1e-9 && (f.x - 60.0).abs() < 1e-9,
        "{f:?}"
    );
    let msg = f.to_string();
    assert!(
        msg.contains("time limit 12.00 s")
            && msg.contains("x = 60.00 m")
            && msg.contains("x = 120.00 m"),
        "{msg}"
    );
    // A trajectory that stops early fails on the time limit at its last sample.
    let f = failure(check(&trajectory(20.0, 2.0, good_y, |_| 0.0)));
    assert_eq!(f.kind, FailureKind::TimeLimit { finish_x: 120.0 });
    assert!(
        (f.t - 2.0).abs() < 1e-9 && (f.x - 40.0).abs() < 1e-9,
        "{f:?}"
    );
}

#[test]
fn non_finite_state_fails() {
    let mut samples = trajectory(20.0, 10.0, good_y, |_| 0.0);
    samples[100].1[Y] = f64::NAN;
    let f = failure(check(&samples));
    assert_eq!(f.kind, FailureKind::NotFinite);
    assert!((f.t - 1.0).abs() < 1e-9);
}

#[test]
fn verdict_is_final_once_decided() {
    let s = DoubleLaneChange::new(L, 20.0);
    let mut checker = s.checker();
    let samples = trajectory(
        20.0,
        10.0,
        |x| if x >= 35.0 { -0.05 } else { 0.25 },
        |_| 0.0,
    );
    let mut first = None;
    for (t, xi) in &samples {
        if let Some(v) = checker.observe(*t, xi) {
            first.get_or_insert(v);
            assert_eq!(v, first.unwrap());
        }
    }
    assert_eq!(checker.verdict(), first);
    assert_eq!(failure(first.unwrap()).tag(), "gate1");
}

#[test]
fn grids_span_their_ranges() {
    let pts = GridKind::Paper.points(6, 4);
    assert_eq!(pts.len(), 24);
    assert_eq!(pts[0], (20.0, 15.0));
    assert_eq!(pts[5], (45.0, 15.0));
    assert_eq!(pts[23], (45.0, 30.0));
    let pts = GridKind::Frontier.points(2, 2);
    assert_eq!(
        pts,
        vec![(10.0, 15.0), (45.0, 15.0), (10.0, 40.0), (45.0, 40.0)]
    );
}
