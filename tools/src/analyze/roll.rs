//! The roll models' multi-step roll and LTR prediction error (issue #21): each shipped roll model
//! ([`ROLL_MODELS`]) predicts from an upright start under open-loop controls, linearised once at
//! the start and discretised exactly as the KMPC does (eq. (17) and the LTR read-out), against
//! the roll plant of its own parameter set (RK4, 1 ms).

use super::multistep::{cases, DT, STEPS};
use crate::output::write_atomically;
use anyhow::{Context, Result};
use kmpc_koopman::validate::{plant_roll_rollout, predict_lbk_roll};
use kmpc_koopman::{file, standard_model, KoopmanModel, ROLL_MODELS};
use kmpc_vehicle::plant::{PlantKind, PlantModel};
use kmpc_vehicle::vehicle::{Control, State};
use std::fmt::Write as _;
use std::path::Path;

/// Plant substeps per prediction step (the calibration's).
const SUBSTEPS: usize = kmpc_koopman::calibrate::SUBSTEPS;

/// Header of `roll_multistep.csv`.
pub const HEADER: &str = "model,plant,cr,starts,ltr_rms_front_median,ltr_rms_rear_median,ltr_rms_rear_p95,ltr_err_0.1s_rear_median,ltr_gain_front,ltr_gain_rear,ltr_max_plant_median,phi_err_1s_median,phi_err_3s_median,ltr_calibration_front,ltr_calibration_rear";

/// The shipped roll models, from `dir` when given (as `<name>.kmodel`), else the standard ones.
pub fn load(dir: Option<&Path>) -> Result<Vec<(String, KoopmanModel, PlantModel)>> {
    ROLL_MODELS
        .iter()
        .map(|m| {
            let model = match dir {
                Some(d) => file::load(&d.join(format!("{}.kmodel", m.name)))?,
                None => standard_model(m.name)?,
            };
            let plant = PlantKind::Roll
                .model(&(m.params)())
                .map_err(anyhow::Error::msg)?;
            Ok((m.name.to_string(), model, plant))
        })
        .collect::<Result<_>>()
        .context("kmpc analyze needs the roll models (ship them or run `kmpc train --all`)")
}

/// Per model and control range: the RMS over the 3 s of each axle's LTR error (the read-out at
/// each step's end under its control against the plant's), its median and 95th percentile over
/// the starts, the error after the first step, the least-squares gain of the predicted on the
/// plant's LTR (1 is unbiased, below 1 the model underpredicts the transfer), the plant's
/// largest |LTR|, the roll angle error at 1 s and 3 s (0 on the quasi-static plant) and the
/// read-out's multi-step calibration (the errors and gains are of the calibrated read-out the
/// KMPC uses; `kmpc_koopman::calibrate`). Writes `path` and prints one line per row.
pub fn multistep(
    models: &[(String, KoopmanModel, PlantModel)],
    starts: usize,
    seed: u64,
    path: &Path,
) -> Result<()> {
    let mut csv = format!("{HEADER}\n");
    for cr in [0.05, 0.2] {
        for (name, model, plant) in models {
            let cases = cases(plant.vehicle(), cr, starts, seed ^ 0x7011);
            let row = errors(model, plant, &cases);
            let kind = match plant {
                PlantModel::Roll(r) => r.roll.transfer_name(),
                PlantModel::Planar(_) => "planar",
            };
            writeln!(
                csv,
                "{name},{kind},{},{starts},{}",
                cr * 100.0,
                row.join(",")
            )?;
            println!(
                "roll multistep {name:<21} CR {:>3}%: LTR RMS rear median {} (p95 {}), gain front {} rear {}; roll error at 1 s {} rad",
                cr * 100.0, row[1], row[2], row[4], row[5], row[7]
            );
        }
    }
    write_atomically(path, |w| Ok(w.write_all(csv.as_bytes())?))
}

/// The CSV fields of one model on `cases` (see [`multistep`]), formatted.
fn errors(
    model: &KoopmanModel,
    plant: &PlantModel,
    cases: &[(State, Vec<Control>)],
) -> Vec<String> {
    let (ad, gamma) = model.discretize(DT);
    let mut rms: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let (mut first, mut peak, mut phi_1s, mut phi_3s) = (vec![], vec![], vec![], vec![]);
    let (mut cross, mut plant_sq) = ([0.0; 2], [0.0; 2]);
    for (xi0, controls) in cases {
        let pred = predict_lbk_roll(model, &ad, &gamma, xi0, [0.0; 2], controls);
        let steps = plant_roll_rollout(plant, xi0, controls, DT, SUBSTEPS).expect("a roll plant");
        let (mut sq, mut largest) = ([0.0; 2], 0.0f64);
        for (k, (p, (roll, actual))) in pred.iter().zip(&steps).enumerate() {
            let predicted = p.ltr.expect("a roll model has the read-out");
            for a in 0..2 {
                sq[a] += (predicted[a] - actual[a]).powi(2);
                cross[a] += predicted[a] * actual[a];
                plant_sq[a] += actual[a] * actual[a];
            }
            largest = largest.max(actual[0].abs()).max(actual[1].abs());
            match k {
                0 => first.push((predicted[1] - actual[1]).abs()),
                9 => phi_1s.push((p.roll[0] - roll[0]).abs()),
                _ => {}
            }
        }
        let (roll_3s, _) = steps[STEPS - 1];
        phi_3s.push((pred[STEPS - 1].roll[0] - roll_3s[0]).abs());
        peak.push(largest);
        for a in 0..2 {
            rms[a].push((sq[a] / STEPS as f64).sqrt());
        }
    }
    let q = |v: &mut Vec<f64>, f: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * f).round() as usize]
    };
    let [mut front, mut rear] = rms;
    let calibration = model.ltr.as_ref().map_or([1.0; 2], |l| l.calibration);
    [
        q(&mut front, 0.5),
        q(&mut rear, 0.5),
        q(&mut rear, 0.95),
        q(&mut first, 0.5),
        cross[0] / plant_sq[0],
        cross[1] / plant_sq[1],
        q(&mut peak, 0.5),
        q(&mut phi_1s, 0.5),
        q(&mut phi_3s, 0.5),
        calibration[0],
        calibration[1],
    ]
    .iter()
    .map(|v| format!("{v:.4}"))
    .collect()
}
