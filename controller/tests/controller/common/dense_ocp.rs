//! An independent dense statement of the linear MPCs' condensed QP, built in the tests from the
//! OCP's definition (cost (23), bounds (24)-(26), tube (27), speed floor) and not from the
//! controller's row description: the reference the QP solvers are checked against.
// Each test binary uses a part of this module.
#![allow(dead_code)]

use kmpc_controller::config::MpcConfig;
use kmpc_controller::moves::MoveBlocking;
use kmpc_controller::qp::QpData;
use nalgebra::{DMatrix, DVector};

/// Dense condensed QP: minimise 1/2 w'Hw + f'w subject to C w <= d, w = [u, s, s_psi].
pub struct DenseQp {
    pub h: DMatrix<f64>,
    pub f: DVector<f64>,
    pub c: DMatrix<f64>,
    pub d: DVector<f64>,
}

pub fn dense_qp(config: &MpcConfig, data: &QpData) -> DenseQp {
    let n = config.steps();
    let ocp = &config.ocp;
    let w = &ocp.weights;
    let (nu, s, sp) = (2 * n, 2 * n, 2 * n + 1);
    let nw = 2 * n + 2;
    // Outputs o = G u + hvec, rows 2(k-1) + c.
    let mut g = DMatrix::zeros(2 * n, nu);
    let mut hvec = DVector::zeros(2 * n);
    for k in 1..=n {
        for j in 0..k {
            let e = data.markov[k - 1 - j];
            for co in 0..2 {
                for ci in 0..2 {
                    g[(2 * (k - 1) + co, 2 * j + ci)] = e[(co, ci)];
                }
            }
        }
        hvec[2 * (k - 1)] = data.free[k - 1][0];
        hvec[2 * (k - 1) + 1] = data.free[k - 1][1];
    }
    let q_out = DMatrix::from_fn(2 * n, 2 * n, |i, j| {
        if i != j {
            0.0
        } else if i % 2 == 0 {
            2.0 * ocp.dt * w.y
        } else {
            2.0 * ocp.dt * w.psi
        }
    });
    let mut h = DMatrix::zeros(nw, nw);
    let huu = g.transpose() * &q_out * &g;
    h.view_mut((0, 0), (nu, nu)).copy_from(&huu);
    for k in 0..n {
        h[(2 * k, 2 * k)] += 2.0 * ocp.dt * w.ax;
        h[(2 * k + 1, 2 * k + 1)] += 2.0 * ocp.dt * w.delta;
    }
    h[(s, s)] = 2.0 * ocp.horizon * w.slack;
    h[(sp, sp)] = 2.0 * ocp.horizon * w.heading_slack;
    let mut f = DVector::zeros(nw);
    f.rows_mut(0, nu)
        .copy_from(&(g.transpose() * &q_out * &hvec));
    f[s] = w.slack_linear;
    f[sp] = w.heading_slack_linear;

    let mut rows: Vec<(DVector<f64>, f64)> = Vec::new();
    let unit = |i: usize, v: f64| {
        let mut r = DVector::zeros(nw);
        r[i] = v;
        r
    };
    for k in 0..n {
        for c in 0..2 {
            rows.push((unit(2 * k + c, 1.0), data.u_hi[c]));
            rows.push((unit(2 * k + c, -1.0), -data.u_lo[c]));
        }
    }
    for k in 1..=n {
        for (sign, out, slack) in [(1.0, 1, sp), (-1.0, 1, sp), (1.0, 0, s), (-1.0, 0, s)] {
            let i = 2 * (k - 1) + out;
            let mut r = DVector::zeros(nw);
            r.rows_mut(0, nu).copy_from(&(g.row(i).transpose() * sign));
            r[slack] = -1.0;
            let bound = if out == 1 {
                ocp.psi_max
            } else if sign > 0.0 {
                data.tube[k - 1][1]
            } else {
                -data.tube[k - 1][0]
            };
            rows.push((r, bound - sign * hvec[i]));
        }
        let mut r = DVector::zeros(nw);
        for j in 0..k {
            r[2 * j] = -ocp.dt;
        }
        rows.push((r, data.speed - ocp.u_min));
    }
    rows.push((unit(s, -1.0), 0.0));
    rows.push((unit(sp, -1.0), 0.0));
    let c = DMatrix::from_fn(rows.len(), nw, |i, j| rows[i].0[j]);
    let d = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
    DenseQp { h, f, c, d }
}

impl DenseQp {
    /// The same QP with each step's control taken from its move of `blocking` (move blocking):
    /// `u = T v` with `v` the moves, so `H -> T'HT`, `f -> T'f`, `C -> CT`; the per-step control bounds of one move
    /// become identical rows, kept once (the active-set KKT system needs independent rows).
    pub fn blocked(self, blocking: MoveBlocking) -> DenseQp {
        let (n, moves) = (blocking.steps(), blocking.moves());
        let mut t = DMatrix::zeros(2 * n + 2, 2 * moves + 2);
        for k in 0..n {
            for c in 0..2 {
                t[(2 * k + c, 2 * blocking.move_of(k) + c)] = 1.0;
            }
        }
        t[(2 * n, 2 * moves)] = 1.0;
        t[(2 * n + 1, 2 * moves + 1)] = 1.0;
        let c = &self.c * &t;
        let mut keep: Vec<usize> = Vec::new();
        for i in 0..c.nrows() {
            let same = |&j: &usize| c.row(j) == c.row(i) && self.d[j] == self.d[i];
            if !keep.iter().any(same) {
                keep.push(i);
            }
        }
        DenseQp {
            h: t.transpose() * &self.h * &t,
            f: t.transpose() * &self.f,
            c: c.select_rows(&keep),
            d: self.d.select_rows(&keep),
        }
    }
}
