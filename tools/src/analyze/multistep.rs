//! The planar models' multi-step validation: the linearised bilinear model (17), discretised
//! exactly, against the RK4 plant.

use crate::output::write_atomically;
use anyhow::Result;
use kmpc_koopman::validate::predict_lbk;
use kmpc_koopman::{data, KoopmanModel};
use kmpc_vehicle::integrate::rk4_span;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle, PSI, R, U, V, X, Y};
use std::fmt::Write as _;
use std::path::Path;

/// Prediction step [s] of the multi-step studies.
pub const DT: f64 = 0.1;
/// Steps of the multi-step studies (3 s).
pub const STEPS: usize = 30;

/// The open-loop cases of the multi-step studies: 3 s at [`DT`] ([`data::open_loop_cases`]).
pub fn cases(vehicle: &Vehicle, cr: f64, starts: usize, seed: u64) -> Vec<(State, Vec<Control>)> {
    data::open_loop_cases(vehicle, cr, starts, STEPS, DT, seed)
}

/// Multi-step validation: from `starts` held-out starting states, 3 s of smooth random controls
/// (OL1-type knots, held 0.1 s) at CR 5 % (|delta_f| <= 0.026 rad, the steering of the
/// scenario's lane changes) and CR 20 % (|delta_f| <= 0.1 rad, near saturation); the LBK model (17) linearised once at the
/// start and discretised exactly (dt = 0.1 s) against the RK4 plant (1 ms). Writes per model and
/// CR the median and 95th percentile of the position, heading and speed errors at 3 s and the
/// RMS position error over the horizon.
pub fn multistep(
    models: &[(String, KoopmanModel)],
    params: &Params,
    starts: usize,
    seed: u64,
    path: &Path,
) -> Result<()> {
    let mut csv = String::from("model,cr,starts,pos_err_3s_median,pos_err_3s_p95,pos_rms_median,psi_err_3s_median,psi_err_3s_p95,V_err_3s_median,r_err_3s_median,U_err_3s_median\n");
    let discrete: Vec<_> = models.iter().map(|(_, m)| m.discretize(DT)).collect();
    for cr in [0.05, 0.2] {
        let cases = cases(
            &Vehicle::new(*params, TireKind::Ntf),
            cr,
            starts,
            seed ^ 0x5eed,
        );
        for ((name, model), (ad, gamma)) in models.iter().zip(&discrete) {
            let plant = Vehicle::new(*params, TireKind::Ntf);
            let mut e: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(starts)).collect();
            for (xi0, controls) in &cases {
                let pred = predict_lbk(model, ad, gamma, xi0, controls);
                let mut xi = *xi0;
                let mut sq = 0.0;
                for (u, p) in controls.iter().zip(&pred) {
                    xi = rk4_span(&plant, &xi, u, DT, 1e-3);
                    sq += (xi[X] - p[X]).powi(2) + (xi[Y] - p[Y]).powi(2);
                }
                let p = pred.last().expect("30 steps");
                e[0].push(((xi[X] - p[X]).powi(2) + (xi[Y] - p[Y]).powi(2)).sqrt());
                e[1].push((sq / STEPS as f64).sqrt());
                e[2].push((xi[PSI] - p[PSI]).abs());
                e[3].push((xi[V] - p[V]).abs());
                e[4].push((xi[R] - p[R]).abs());
                e[5].push((xi[U] - p[U]).abs());
            }
            let q = |v: &mut Vec<f64>, f: f64| {
                v.sort_by(f64::total_cmp);
                v[((v.len() - 1) as f64 * f).round() as usize]
            };
            let (p0m, p0p) = (q(&mut e[0], 0.5), q(&mut e[0], 0.95));
            let (psim, psip) = (q(&mut e[2], 0.5), q(&mut e[2], 0.95));
            writeln!(
                csv,
                "{name},{},{starts},{p0m},{p0p},{},{psim},{psip},{},{},{}",
                cr * 100.0,
                q(&mut e[1], 0.5),
                q(&mut e[3], 0.5),
                q(&mut e[4], 0.5),
                q(&mut e[5], 0.5)
            )?;
            println!("multistep {name:<10} CR {:>3}%: position error at 3 s median {p0m:.3} m, p95 {p0p:.3} m; heading median {psim:.4} rad", cr * 100.0);
        }
    }
    write_atomically(path, |w| Ok(w.write_all(csv.as_bytes())?))
}
