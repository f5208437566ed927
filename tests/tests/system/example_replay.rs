//! Workspace-level checks on the shipped example: the plant replay is deterministic and the
//! example's open-loop lane change does what the README says.

use kmpc_plant::replay::{replay, ControlSchedule, ReplayOptions};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::scenario::{DoubleLaneChange, Verdict};
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Vehicle, PSI, X, Y};
use std::path::Path;

/// The rows of `examples/lane-change.csv` (header `t,a_x,delta_f`).
fn example_rows() -> Vec<(f64, f64, f64)> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/lane-change.csv");
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,a_x,delta_f"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            (v[0], v[1], v[2])
        })
        .collect()
}

fn run(tire: TireKind) -> Vec<kmpc_plant::replay::Sample> {
    let schedule = ControlSchedule::new(&example_rows()).unwrap();
    let vehicle = Vehicle::new(Params::hmmwv(), tire);
    let scenario = DoubleLaneChange::new(30.0, 20.0);
    let opts = ReplayOptions {
        dt: 1e-3,
        sample_dt: 0.01,
        t_end: 7.0,
    };
    replay(vehicle, &schedule, scenario.initial_state(), opts).unwrap()
}

#[test]
fn replay_is_bit_for_bit_deterministic() {
    for tire in [TireKind::Ntf, TireKind::Ltf] {
        let (a, b) = (run(tire), run(tire));
        assert_eq!(a.len(), 701);
        for (s, t) in a.iter().zip(&b) {
            assert_eq!(s.t.to_bits(), t.t.to_bits());
            for i in 0..6 {
                assert_eq!(
                    s.state[i].to_bits(),
                    t.state[i].to_bits(),
                    "{tire} t = {}",
                    s.t
                );
            }
        }
    }
}

#[test]
fn example_is_an_open_loop_lane_change_to_the_left() {
    // Steer left 0.5..1.3 s, right 1.3..2.1 s, straight after: the car crosses into the left
    // lane (y past gate 2's lower edge 2.6 m by x = 70 m) and, open loop, keeps the small
    // residual heading (about 0.023 rad) the unbalanced steer pulses leave, so y still creeps
    // up, staying inside the lane boundary y = 4.3 m through 7 s.
    let samples = run(TireKind::Ntf);
    let end = samples.last().unwrap().state;
    assert!((3.5..4.3).contains(&end[Y]), "y(7 s) = {}", end[Y]);
    assert!((0.015..0.03).contains(&end[PSI]), "psi(7 s) = {}", end[PSI]);
    assert!(samples.iter().all(|s| s.state[PSI].abs() < 0.2));
    let at_70 = samples.iter().find(|s| s.state[X] >= 70.0).unwrap();
    assert!(at_70.state[Y] > 2.6, "y(x = 70) = {}", at_70.state[Y]);
    let lane = DoubleLaneChange::new(30.0, 20.0).config.lane_y;
    assert!(samples
        .iter()
        .all(|s| s.state[Y] > lane[0] && s.state[Y] < lane[1]));
    // It is not a double lane change: at L = 30 m it is already above gate 1's band (y > 0.5)
    // when it reaches the gate.
    let verdict = DoubleLaneChange::new(30.0, 20.0)
        .checker()
        .check(samples.iter().map(|s| (s.t, &s.state)));
    match verdict {
        Verdict::Fail(f) => {
            assert_eq!(f.tag(), "gate1", "{f}");
            assert!(f.y > 0.5 && (f.x - 30.0).abs() < 0.2, "{f}");
        }
        v => panic!("{v}"),
    }
}
