//! Model validation: the one-step rate error NRMSE of eq. (28), binned by |alpha_f| (Fig. 2), and
//! the multi-step open-loop prediction of the linearised model (17), discretised exactly.

use super::basis::{NROLL, NS, NZ_ROLL};
use super::edmd::Snapshot;
use super::model::KoopmanModel;
use kmpc_vehicle::plant::PlantModel;
use kmpc_vehicle::vehicle::{Control, State, NX};
use nalgebra::DMatrix;

/// Physical state rates [x', y', r', V', psi', U'] predicted by the bilinear model (15) at
/// (xi, u).
pub fn model_rates(model: &KoopmanModel, xi: &State, u: &Control) -> State {
    let nz = model.nz();
    let (mut z, mut zdot) = ([0.0; NZ_ROLL], [0.0; NZ_ROLL]);
    model.basis.lift_into(xi, &mut z[..nz]);
    model.derivative_into(&z[..nz], &[u[0], u[1]], &mut zdot[..nz]);
    let mut out = State::zeros();
    out[0] = zdot[0];
    out[1] = zdot[1];
    for k in 0..NS {
        out[super::basis::LIFTED_STATES[k]] = model.basis.state_rate(k, &zdot);
    }
    out
}

/// Normalising ranges of eq. (28), one per state: the range (max - min) of each true state rate
/// over `test`. The paper writes "range(xi_k)"; dividing a rate error by a position range would
/// weigh x (100 m) and r (1 rad/s) arbitrarily, so the rate's own range is used.
pub fn rate_ranges(test: &[Snapshot]) -> [f64; NX] {
    std::array::from_fn(|k| {
        let (lo, hi) = test
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                (lo.min(s.xi_dot[k]), hi.max(s.xi_dot[k]))
            });
        if hi > lo {
            hi - lo
        } else {
            1.0
        }
    })
}

/// NRMSE of eq. (28) at one snapshot: (1/6) sum_k |f_k - model_k| / range_k, where `rates` are
/// the model's rates at the snapshot.
pub fn nrmse(s: &Snapshot, rates: &State, ranges: &[f64; NX]) -> f64 {
    (0..NX)
        .map(|k| (s.xi_dot[k] - rates[k]).abs() / ranges[k])
        .sum::<f64>()
        / NX as f64
}

/// A histogram over |alpha_f| with `bins` bins of width `width` from 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Binned {
    /// Bin width [rad].
    pub width: f64,
    /// Number of values per bin.
    pub count: Vec<usize>,
    /// Sum of the values per bin.
    pub sum: Vec<f64>,
}

impl Binned {
    /// Empty bins.
    pub fn new(bins: usize, width: f64) -> Self {
        Self {
            width,
            count: vec![0; bins],
            sum: vec![0.0; bins],
        }
    }

    /// Adds `value` at |alpha_f| = `abs_alpha` (values beyond the last bin are dropped).
    pub fn add(&mut self, abs_alpha: f64, value: f64) {
        let i = (abs_alpha / self.width).floor() as usize;
        if i < self.count.len() {
            self.count[i] += 1;
            self.sum[i] += value;
        }
    }

    /// Bin centre of bin `i`.
    pub fn center(&self, i: usize) -> f64 {
        (i as f64 + 0.5) * self.width
    }

    /// Mean per bin (`None` where a bin has fewer than `min_count` values).
    pub fn means(&self, min_count: usize) -> Vec<Option<f64>> {
        self.count
            .iter()
            .zip(&self.sum)
            .map(|(&c, &s)| (c >= min_count && c > 0).then(|| s / c as f64))
            .collect()
    }
}

/// Mean NRMSE (28) per |alpha_f| bin of `model` over `test`; `abs_alpha[i]` is |alpha_f| of
/// `test[i]`.
pub fn binned_nrmse(
    model: &KoopmanModel,
    test: &[Snapshot],
    abs_alpha: &[f64],
    ranges: &[f64; NX],
    bins: usize,
    width: f64,
) -> Binned {
    let mut out = Binned::new(bins, width);
    for (s, &a) in test.iter().zip(abs_alpha) {
        out.add(a, nrmse(s, &model_rates(model, &s.xi, &s.u), ranges));
    }
    out
}

/// Location of the error minimum: the |alpha_f| bin centre with the smallest mean beyond the
/// first local maximum of the curve (the paper's "local minimum" after the small-slip hump);
/// the global minimum when the curve has no interior maximum.
pub fn alpha_of_minimum(means: &[Option<f64>], width: f64) -> Option<f64> {
    let pts: Vec<(usize, f64)> = means
        .iter()
        .enumerate()
        .filter_map(|(i, m)| m.map(|m| (i, m)))
        .collect();
    let hump = (1..pts.len().saturating_sub(1))
        .find(|&j| pts[j].1 > pts[j - 1].1 && pts[j].1 >= pts[j + 1].1)
        .unwrap_or(0);
    pts[hump..]
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|&(i, _)| (i as f64 + 0.5) * width)
}

/// Open-loop prediction with the LBK model (17) linearised once at xi0 and discretised exactly:
/// z_{k+1} = A_d z_k + Gamma (B + sum_j z0_j N_j) u_k. Returns the predicted states after each
/// control (length `controls.len()`).
pub fn predict_lbk(
    model: &KoopmanModel,
    ad: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    xi0: &State,
    controls: &[Control],
) -> Vec<State> {
    predict_lbk_roll(model, ad, gamma, xi0, [0.0; NROLL], controls)
        .into_iter()
        .map(|p| p.state)
        .collect()
}

/// One step of a roll model's open-loop prediction ([`predict_lbk_roll`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictedStep {
    /// The planar state after the step.
    pub state: State,
    /// `[phi, p]` after the step (upright for a basis without roll coordinates).
    pub roll: [f64; NROLL],
    /// The LTRs `[front, rear]` at the step's end under its control, from the read-out
    /// linearised at z0: the transfer `C_L z + D_lin u`, as the controller predicts it, over the
    /// axle load `1 + kappa a_x` ([`crate::model::LtrReadout`]); `None` without a read-out.
    pub ltr: Option<[f64; 2]>,
}

/// [`predict_lbk`] from the roll states `roll0` too, with the roll states and the LTRs of a roll
/// model (issue #21): what the KMPC's QP predicts, for the multi-step roll and LTR error.
pub fn predict_lbk_roll(
    model: &KoopmanModel,
    ad: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    xi0: &State,
    roll0: [f64; NROLL],
    controls: &[Control],
) -> Vec<PredictedStep> {
    let nz = model.nz();
    let mut z = nalgebra::DVector::zeros(nz);
    model
        .basis
        .lift_with_roll_into(xi0, roll0, z.as_mut_slice());
    let mut b_lin = DMatrix::zeros(nz, 2);
    model.b_lin_into(z.as_slice(), &mut b_lin);
    let bd = gamma * b_lin;
    let d_lin = model.ltr.as_ref().map(|l| {
        let mut d = DMatrix::zeros(2, 2);
        l.d_lin_into(z.as_slice(), &mut d);
        d
    });
    controls
        .iter()
        .map(|u| {
            let u = nalgebra::DVector::from_column_slice(u.as_slice());
            z = ad * &z + &bd * &u;
            let ltr = model.ltr.as_ref().zip(d_lin.as_ref()).map(|(l, d)| {
                let tau = &l.c * &z + d * &u;
                std::array::from_fn(|i| tau[i] / (1.0 + l.load_sensitivity[i] * u[0]))
            });
            PredictedStep {
                state: model.basis.state_from_lifted(z.as_slice()),
                roll: model.basis.roll_from_lifted(z.as_slice()),
                ltr,
            }
        })
        .collect()
}

/// The roll plant's side of an open-loop roll study: from upright at `xi0`, each of `controls`
/// held for `dt` (RK4 in `substeps` substeps), the plant's roll states `[phi, p]` and LTRs
/// `[front, rear]` at each step's end under its control; `None` for a planar plant. The
/// counterpart of [`predict_lbk_roll`] for the LTR calibration and `kmpc analyze`.
pub fn plant_roll_rollout(
    plant: &PlantModel,
    xi0: &State,
    controls: &[Control],
    dt: f64,
    substeps: usize,
) -> Option<Vec<([f64; NROLL], [f64; 2])>> {
    let (mut xi, mut roll) = (*xi0, [0.0; NROLL]);
    controls
        .iter()
        .map(|u| {
            for _ in 0..substeps {
                (xi, roll) = plant.rk4_step(&xi, roll, u, dt / substeps as f64);
            }
            Some((roll, plant.roll_reading(&xi, roll, u)?.0.ltr))
        })
        .collect()
}
