//! Training data generators of Table II (Sec. III-C): OL1, OL2 and LHS, all at a control range
//! CR (eq. (18)), seeded with ChaCha8 so that the same seed gives the same snapshots bit for bit.
//!
//! Snapshot derivatives are exact: each snapshot stores f(xi, zeta) of eq. (3), and the lifted
//! derivative is taken by the chain rule (eq. (9)). A forward difference (eq. (10)) would add a
//! truncation error of order dt * f' that is largest exactly where the tire saturates, and the LHS
//! snapshots are isolated points with no "next" state to difference against.
//!
//! Controls are drawn in unit coordinates w in [0, 1] and mapped to the CR-scaled box at the
//! snapshot's speed: a_x = CR (a_x,min(U) + w (a_x,max(U) - a_x,min(U))), delta_f = CR delta_max
//! (2 w - 1). The a_x limits are U-dependent (eq. (25)), so the map uses the sampled U.

use super::basis::{RollRange, TrainingBox};
use super::edmd::{RollSnapshot, Snapshot};
use kmpc_vehicle::plant::PlantModel;
use kmpc_vehicle::roll::{planar_part, with_roll, RollVehicle, P, PHI};
use kmpc_vehicle::vehicle::{Control, State, Vehicle, PSI, R, U, V};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Sampling period of the open-loop trajectories [s] (the paper's "new control actions every
/// 0.05 s").
pub const OL_SAMPLE_DT: f64 = 0.05;
/// RK4 substeps per sampling period of the open-loop trajectories.
pub const OL_SUBSTEPS: usize = 5;
/// Length of one open-loop trajectory [s].
pub const OL_DURATION: f64 = 5.0;
/// Spacing of the random control knots of OL1 [s].
pub const OL1_KNOT_DT: f64 = 1.0;
/// Initial speeds of the open-loop trajectories [m/s] (the scenario grid and its frontier).
pub const OL_U0: [f64; 2] = [15.0, 38.0];

/// Maps unit coordinates (w_ax, w_delta) in [0, 1]^2 to the CR-scaled control box of eq. (18)
/// at speed `u`; `cr` is a fraction (1.0 = 100 %).
pub fn control_from_unit(vehicle: &Vehicle, cr: f64, u: f64, w_ax: f64, w_delta: f64) -> Control {
    let act = &vehicle.params.actuator;
    let (lo, hi) = (act.ax_min(u), act.ax_max(u));
    Control::new(
        cr * (lo + w_ax * (hi - lo)),
        cr * act.delta_max * (2.0 * w_delta - 1.0),
    )
}

/// A Latin hypercube of `n` points in [0, 1]^D: in every dimension each stratum
/// [i/n, (i+1)/n) holds exactly one point (uniform inside its stratum).
pub fn latin_hypercube<const D: usize>(n: usize, rng: &mut ChaCha8Rng) -> Vec<[f64; D]> {
    latin_hypercube_rows(n, D, rng)
        .into_iter()
        .map(|row| std::array::from_fn(|d| row[d]))
        .collect()
}

/// [`latin_hypercube`] with the dimension `dims` known only at run time (the same points for
/// the same generator state): `n` rows of `dims` coordinates.
pub fn latin_hypercube_rows(n: usize, dims: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    let mut points = vec![vec![0.0; dims]; n];
    let mut strata: Vec<usize> = (0..n).collect();
    for d in 0..dims {
        strata.shuffle(rng);
        for (p, &s) in points.iter_mut().zip(&strata) {
            let upper = (s as f64 + 1.0) / n as f64 * (1.0 - f64::EPSILON);
            p[d] = ((s as f64 + rng.random::<f64>()) / n as f64).min(upper);
        }
    }
    points
}

/// LHS snapshots: a Latin hypercube over (r, V, psi, U) in `bx` and (a_x, delta_f) in the
/// CR-scaled control box (x = y = 0: the dynamics do not depend on them).
pub fn lhs(vehicle: &Vehicle, cr: f64, bx: &TrainingBox, n: usize, seed: u64) -> Vec<Snapshot> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    latin_hypercube::<6>(n, &mut rng)
        .iter()
        .map(|w| {
            let xi = state_from_unit(bx, w);
            let u = control_from_unit(vehicle, cr, xi[U], w[4], w[5]);
            Snapshot {
                xi,
                u,
                xi_dot: vehicle.derivative(&xi, &u),
                roll: None,
            }
        })
        .collect()
}

/// The state of an LHS point: (r, V, psi, U) from its first four unit coordinates over `bx`,
/// x = y = 0.
fn state_from_unit(bx: &TrainingBox, w: &[f64]) -> State {
    let mut xi = State::zeros();
    for (k, &i) in [R, V, PSI, U].iter().enumerate() {
        xi[i] = bx.lo[k] + w[k] * (bx.hi[k] - bx.lo[k]);
    }
    xi
}

/// The roll range of a roll plant's data (LHS draws from it, open-loop trajectories stay in
/// it): `bx.roll` for a plant with roll states
/// (`has_roll_states`, the dynamic model), none for the quasi-static one; `Err(reason)` when
/// the box does not fit the plant.
pub fn roll_range(has_roll_states: bool, bx: &TrainingBox) -> Result<Option<RollRange>, String> {
    match (has_roll_states, bx.roll) {
        (true, Some(range)) => Ok(Some(range)),
        (false, None) => Ok(None),
        (true, None) => Err("the dynamic roll plant needs a training box with a roll range".into()),
        (false, Some(_)) => Err(
            "the quasi-static roll plant has no roll states: the training box must have no roll range"
                .into(),
        ),
    }
}

/// LHS snapshots of the roll plant (issue #21): as [`lhs`], with the roll angle and rate drawn
/// from `bx.roll` as two more dimensions when the plant has roll states (the quasi-static plant
/// stays upright), and each snapshot's roll rates and LTRs from the roll plant.
pub fn lhs_roll(
    plant: &RollVehicle,
    cr: f64,
    bx: &TrainingBox,
    n: usize,
    seed: u64,
) -> Result<Vec<Snapshot>, String> {
    let range = roll_range(plant.has_roll_states(), bx)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dims = 6 + if range.is_some() { 2 } else { 0 };
    let points = latin_hypercube_rows(n, dims, &mut rng);
    Ok(points
        .iter()
        .map(|w| {
            let xi = state_from_unit(bx, w);
            let roll: [f64; 2] = match range {
                Some(r) => std::array::from_fn(|c| r.lo[c] + w[6 + c] * (r.hi[c] - r.lo[c])),
                None => [0.0; 2],
            };
            let u = control_from_unit(&plant.planar, cr, xi[U], w[4], w[5]);
            roll_snapshot(plant, xi, roll, u)
        })
        .collect())
}

/// The roll plant's snapshot at `(xi, roll)` under `u`: the planar derivative, the roll rates
/// and the LTRs.
fn roll_snapshot(plant: &RollVehicle, xi: State, roll: [f64; 2], u: Control) -> Snapshot {
    let x = with_roll(&xi, roll);
    let f = plant.derivative(&x, &u.data.0[0]);
    let loads = plant.wheel_loads(&x.data.0[0], &u.data.0[0]);
    Snapshot {
        xi,
        u,
        xi_dot: planar_part(&f),
        roll: Some(RollSnapshot {
            state: roll,
            rate: [f[PHI], f[P]],
            ltr: loads.ltr(),
            load_sensitivity: plant.planar.params.vehicle.axle_load_sensitivity(),
        }),
    }
}

/// How an open-loop generator chooses the control in unit coordinates over a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenLoop {
    /// OL1: random knots every [`OL1_KNOT_DT`], Catmull-Rom cubic interpolation between them.
    Knots,
    /// OL2: a new uniform random control every sampling period.
    EveryStep,
}

/// `starts` starting states (U 15-30 m/s, |V| <= 0.5 m/s, |r| <= 0.1 rad/s, |psi| <= 0.1 rad,
/// upright), each with `steps` OL1-type controls (smooth knots, held `step_dt`) at `cr` (a
/// fraction) on `vehicle`, drawn from `seed`: the multi-step studies' and the LTR
/// calibration's open-loop cases.
pub fn open_loop_cases(
    vehicle: &Vehicle,
    cr: f64,
    starts: usize,
    steps: usize,
    step_dt: f64,
    seed: u64,
) -> Vec<(State, Vec<Control>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..starts)
        .map(|_| {
            let mut xi = State::zeros();
            xi[U] = rng.random_range(15.0..30.0);
            xi[V] = rng.random_range(-0.5..0.5);
            xi[R] = rng.random_range(-0.1..0.1);
            xi[PSI] = rng.random_range(-0.1..0.1);
            let w = profile(OpenLoop::Knots, steps, step_dt, &mut rng);
            let controls = w
                .iter()
                .map(|w| control_from_unit(vehicle, cr, xi[U], w[0], w[1]))
                .collect();
            (xi, controls)
        })
        .collect()
}

/// Unit-coordinate control profile of one trajectory, one entry per step of `step_dt` (knots
/// of [`OpenLoop::Knots`] every [`OL1_KNOT_DT`]).
pub fn profile(kind: OpenLoop, steps: usize, step_dt: f64, rng: &mut ChaCha8Rng) -> Vec<[f64; 2]> {
    let mut draw = || [rng.random::<f64>(), rng.random::<f64>()];
    match kind {
        OpenLoop::EveryStep => (0..steps).map(|_| draw()).collect(),
        OpenLoop::Knots => {
            let per_knot = ((OL1_KNOT_DT / step_dt).round() as usize).max(1);
            let n_knots = steps / per_knot + 2;
            // Knot 0 repeats at -1 so the spline starts with zero slope bias.
            let knots: Vec<[f64; 2]> = (0..n_knots + 1).map(|_| draw()).collect();
            (0..steps)
                .map(|s| {
                    let seg = s / per_knot;
                    let t = (s % per_knot) as f64 / per_knot as f64;
                    let p0 = knots[seg.saturating_sub(1)];
                    let (p1, p2, p3) = (knots[seg], knots[seg + 1], knots[seg + 2]);
                    std::array::from_fn(|c| {
                        catmull_rom(p0[c], p1[c], p2[c], p3[c], t).clamp(0.0, 1.0)
                    })
                })
                .collect()
        }
    }
}

/// Catmull-Rom cubic through p1 (t = 0) and p2 (t = 1).
fn catmull_rom(p0: f64, p1: f64, p2: f64, p3: f64, t: f64) -> f64 {
    let t2 = t * t;
    let t3 = t2 * t;
    0.5 * (2.0 * p1
        + (p2 - p0) * t
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * t3)
}

/// Open-loop snapshots (OL1 or OL2) of `plant`: trajectories from straight driving at a random
/// speed in [`OL_U0`], controls held for [`OL_SAMPLE_DT`], integrated by RK4, one snapshot per
/// sampling period, until `n` snapshots are collected. A trajectory ends early when it leaves
/// `bx` (spin-outs are outside every model's domain). On the roll plant (issue #21) the
/// trajectories start upright, each snapshot carries the roll states, rates and LTRs, and a
/// trajectory also ends when its roll states leave `bx.roll` (the dynamic set; the quasi-static
/// plant stays upright). `Err` when the box does not fit the plant ([`roll_range`]).
pub fn open_loop(
    plant: &PlantModel,
    kind: OpenLoop,
    cr: f64,
    bx: &TrainingBox,
    n: usize,
    seed: u64,
) -> Result<Vec<Snapshot>, String> {
    let range = match plant {
        PlantModel::Roll(r) => roll_range(r.has_roll_states(), bx)?,
        PlantModel::Planar(_) => None,
    };
    let inside = |xi: &State, roll: [f64; 2]| {
        bx.contains(xi)
            && range.is_none_or(|r| (0..2).all(|c| roll[c] >= r.lo[c] && roll[c] <= r.hi[c]))
    };
    let vehicle = plant.vehicle();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let steps = (OL_DURATION / OL_SAMPLE_DT).round() as usize;
    let h = OL_SAMPLE_DT / OL_SUBSTEPS as f64;
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let mut xi = State::zeros();
        let mut roll = [0.0; 2];
        xi[U] = rng.random_range(OL_U0[0]..OL_U0[1]);
        for w in profile(kind, steps, OL_SAMPLE_DT, &mut rng) {
            if out.len() == n || !inside(&xi, roll) {
                break;
            }
            let u = control_from_unit(vehicle, cr, xi[U], w[0], w[1]);
            out.push(match plant {
                PlantModel::Planar(v) => Snapshot {
                    xi,
                    u,
                    xi_dot: v.derivative(&xi, &u),
                    roll: None,
                },
                PlantModel::Roll(r) => roll_snapshot(r, xi, roll, u),
            });
            for _ in 0..OL_SUBSTEPS {
                (xi, roll) = plant.rk4_step(&xi, roll, &u, h);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latin_hypercube_has_one_point_per_stratum() {
        for n in [1, 7, 100, 1000] {
            let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
            let pts = latin_hypercube::<6>(n, &mut rng);
            for d in 0..6 {
                let mut hits = vec![0usize; n];
                for p in &pts {
                    assert!((0.0..1.0).contains(&p[d]));
                    hits[(p[d] * n as f64).floor() as usize] += 1;
                }
                assert!(hits.iter().all(|&h| h == 1), "n = {n}, dim {d}");
            }
        }
    }

    #[test]
    fn catmull_rom_interpolates_knots() {
        assert_eq!(catmull_rom(0.3, 0.1, 0.9, 0.4, 0.0), 0.1);
        assert!((catmull_rom(0.3, 0.1, 0.9, 0.4, 1.0) - 0.9).abs() < 1e-15);
    }
}
