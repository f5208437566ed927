//! Physical sanity of the single-track model: the straight-line drift that the Pacejka offsets
//! S_H/S_V cause, and the low-speed steady yaw rate against the kinematic U delta / (la + lb).

use kmpc_vehicle::integrate::rk4_step;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::tire::{pacejka_fy, TireKind};
use kmpc_vehicle::vehicle::{Control, State, Vehicle, PSI, R, U, V, Y};

const DT: f64 = 1e-3;

/// Integrates `seconds` with a constant control; returns the state every step (t = k DT).
fn run(vehicle: &Vehicle, xi0: State, zeta: Control, seconds: f64) -> Vec<State> {
    let n = (seconds / DT).round() as usize;
    let mut out = Vec::with_capacity(n + 1);
    let mut xi = xi0;
    out.push(xi);
    for _ in 0..n {
        xi = rk4_step(vehicle, &xi, &zeta, DT);
        out.push(xi);
    }
    out
}

fn straight(u0: f64) -> State {
    State::from([0.0, 0.0, 0.0, 0.0, 0.0, u0])
}

/// Residual Pacejka forces at zero slip and the static loads: about -280 N front, -260 N rear
/// (S_V dominates; S_H adds a little through the cornering stiffness).
#[test]
fn zero_slip_residual_forces() {
    let p = Params::hmmwv();
    let f0 = pacejka_fy(&p.pacejka, 0.0, p.vehicle.fzf0);
    let r0 = pacejka_fy(&p.pacejka, 0.0, p.vehicle.fzr0);
    eprintln!("residual force at zero slip: front {f0:.1} N, rear {r0:.1} N");
    assert!((f0 - -280.0).abs() < 15.0, "front {f0}");
    assert!((r0 - -260.0).abs() < 15.0, "rear {r0}");
}

/// Zero steering from V = r = 0 at 20 m/s: the residual forces push the car sideways at
/// a_y(0) = (Fyf0 + Fyr0) / m, so over the first 20 ms y follows a_y(0) t^2 / 2. The slip angles
/// the motion builds then cancel the offsets and the car settles on a slight steady curve (the
/// linear-tire steady state with the offsets, solved below); y after 3 s stays within a bound
/// that this steady state explains.
#[test]
fn zero_steer_drift_is_small_and_explained() {
    let p = Params::hmmwv();
    let vp = p.vehicle;
    let u0 = 20.0;
    let vehicle = Vehicle::new(p, TireKind::Ntf);
    let traj = run(&vehicle, straight(u0), Control::zeros(), 3.0);

    // Initial lateral acceleration from the offsets.
    let f0 = pacejka_fy(&p.pacejka, 0.0, vp.fzf0);
    let r0 = pacejka_fy(&p.pacejka, 0.0, vp.fzr0);
    let ay0 = (f0 + r0) / vp.m;
    let t1 = 0.02;
    let y1 = traj[(t1 / DT).round() as usize][Y];
    let y1_pred = 0.5 * ay0 * t1 * t1;
    eprintln!("a_y(0) = {ay0:.4} m/s^2; y(20 ms) = {y1:.4e} m, predicted {y1_pred:.4e} m");
    assert!(
        (y1 / y1_pred - 1.0).abs() < 0.05,
        "y(20 ms) {y1} vs {y1_pred}"
    );

    // Steady state of the linearised tires with offsets: Fy = Fy0 + C alpha, alpha_f =
    // (V + la r)/U, alpha_r = (V - lb r)/U, with V' = 0 and r' = 0:
    //   Fyf + Fyr = m U r,   la Fyf = lb Fyr.
    let c = |fz: f64| {
        let h = 1e-6;
        (pacejka_fy(&p.pacejka, h, fz) - pacejka_fy(&p.pacejka, -h, fz)) / (2.0 * h)
    };
    let (cf, cr) = (c(vp.fzf0), c(vp.fzr0));
    let (la, lb, m) = (vp.la, vp.lb, vp.m);
    // Unknowns (V, r): rows  [cf+cr, la cf - lb cr - m u^2] and [la cf - lb cr, la^2 cf + lb^2 cr]
    // (multiplied through by U) with right-hand sides -(f0 + r0) U and -(la f0 - lb r0) U.
    let a11 = (cf + cr) / u0;
    let a12 = (la * cf - lb * cr) / u0 - m * u0;
    let a21 = (la * cf - lb * cr) / u0;
    let a22 = (la * la * cf + lb * lb * cr) / u0;
    let (b1, b2) = (-(f0 + r0), -(la * f0 - lb * r0));
    let det = a11 * a22 - a12 * a21;
    let v_ss = (b1 * a22 - a12 * b2) / det;
    let r_ss = (a11 * b2 - a21 * b1) / det;
    let end = traj.last().unwrap();
    eprintln!(
        "after 3 s: V = {:.5} m/s (steady {v_ss:.5}), r = {:.6} rad/s (steady {r_ss:.6}), \
         psi = {:.5} rad, y = {:.4} m",
        end[V], end[R], end[PSI], end[Y]
    );
    assert!(
        (end[V] - v_ss).abs() < 0.05 * v_ss.abs() + 1e-4,
        "V {} vs {v_ss}",
        end[V]
    );
    assert!(
        (end[R] - r_ss).abs() < 0.05 * r_ss.abs() + 1e-5,
        "r {} vs {r_ss}",
        end[R]
    );
    // Bound the drift: |y(3 s)| is below the steady curve's worst case, |V_ss| T + U |r_ss| T^2/2
    // (the steady values are approached from zero), and small against the 0.5 m band of gate 1.
    let t = 3.0;
    let bound = v_ss.abs() * t + 0.5 * u0 * r_ss.abs() * t * t;
    eprintln!("|y(3 s)| = {:.4} m, bound {bound:.4} m", end[Y].abs());
    assert!(end[Y].abs() <= bound, "y {} bound {bound}", end[Y]);
    assert!(end[Y].abs() < 0.25, "drift {} m", end[Y]);
    // With the linear tires (no offsets) there is no drift at all.
    let ltf = run(
        &Vehicle::new(p, TireKind::Ltf),
        straight(u0),
        Control::zeros(),
        3.0,
    );
    assert_eq!(ltf.last().unwrap()[Y], 0.0);
}

/// A constant small steer at U = 5 m/s converges to a steady yaw rate close to the kinematic
/// U delta / (la + lb). The differences, both small at this speed: the understeer gradient
/// K_us = m/L (lb/|Cf| - la/|Cr|) ~ 2.4e-4 rad/(m/s^2) lowers r by about K_us U^2 / L ~ 0.2 %
/// (measured: 0.13 %), and the S_H/S_V offsets add a bias of about 1.4e-5 rad/s (0.02 %). The
/// antisymmetric part (r(+delta) - r(-delta)) / 2 removes the offsets and must be within 0.5 %
/// of the kinematic value, the raw yaw rate within 1 %: a few times the expected deviation,
/// and far below what a wrong sign or lever arm would give (tens of percent).
#[test]
fn low_speed_steady_yaw_rate_is_kinematic() {
    let p = Params::hmmwv();
    let vp = p.vehicle;
    let (u0, delta) = (5.0, 0.05);
    let kinematic = u0 * delta / (vp.la + vp.lb);
    for tire in [TireKind::Ntf, TireKind::Ltf] {
        let vehicle = Vehicle::new(p, tire);
        let steady = |d: f64| {
            let traj = run(&vehicle, straight(u0), Control::new(0.0, d), 10.0);
            let (a, b) = (traj[traj.len() - 1001], traj[traj.len() - 1]);
            // Converged: r changes by less than 1e-6 rad/s over the last second.
            assert!(
                (a[R] - b[R]).abs() < 1e-6,
                "{tire}: r not steady: {} -> {}",
                a[R],
                b[R]
            );
            assert_eq!(b[U], u0);
            b[R]
        };
        let (plus, minus) = (steady(delta), steady(-delta));
        let odd = 0.5 * (plus - minus);
        eprintln!(
            "{tire}: U = {u0} m/s, delta = {delta}: r = {plus:.6} (+delta), {minus:.6} (-delta), \
             antisymmetric {odd:.6}, kinematic {kinematic:.6} rad/s ({:+.3} %)",
            100.0 * (odd / kinematic - 1.0)
        );
        assert!(
            (odd / kinematic - 1.0).abs() < 0.005,
            "{tire}: {odd} vs {kinematic}"
        );
        assert!(
            (plus / kinematic - 1.0).abs() < 0.01,
            "{tire}: {plus} vs {kinematic}"
        );
        // Understeer: the car turns a little less than the kinematic rate, never more.
        assert!(odd < kinematic);
    }
}
