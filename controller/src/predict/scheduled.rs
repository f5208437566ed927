//! The scheduled KMPC (`lhs-sched`, docs/scheduled-kmpc.md): the Koopman model interpolated by
//! front slip, eq. (29), over a family of LHS models, with offline-initialised prediction maps.
//!
//! The prediction maps are not linear in `K` (they go through `A_d = exp(A dt)`), so the exact
//! maps (as [`super::koopman::KoopmanPredictor`] computes them) are precomputed offline for the
//! interpolated models `K(c)` at a fixed grid of CRs ([`ScheduleConfig::grid`]). Online, the
//! scheduling variable gives `c` ([`ScheduleConfig::cr_of`]) and the two neighbouring exact maps
//! are applied to `[1, z0]` and blended linearly (or the nearest one is taken). The blend's
//! error against the exact map of `K(c)` is measured in docs/scheduled-kmpc.md.
//!
//! With [`ScheduleVariable::HorizonMax`] the maps also carry the output `q = V + la r` (the
//! numerator of alpha_f, eq. (6)), so that after each solve the front slip along the plan's
//! predicted trajectory costs one short convolution.
//!
//! On the roll plant (issue #21) the family is the LHS models' roll versions: eq. (29)
//! interpolates their LTR read-outs with the dynamics, and the maps end with the LTR rows of
//! [`ltr_map`], blended like the others, for the load-transfer bound.

use super::koopman::{fill_ltr, fill_outputs, ltr_map, output_map, stack_rows, y_psi_rows};
use super::schedule::{bracket, model_at, SchedulePoint};
use super::PredictionModel;
use crate::config::{ScheduleConfig, ScheduleVariable};
use crate::qp::QpData;
use kmpc_koopman::{KoopmanModel, MonomialBasis, PHI0};
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::vehicle::{Control, AX, DELTA, NU, R, U, V};
use nalgebra::{DMatrix, DVector};

/// Lifted coordinates (r, V, psi, U) of the basis: r and V.
const LIFTED_R: usize = 0;
const LIFTED_V: usize = 1;

/// The scheduled Koopman prediction: exact LBK maps (eq. (17)) at a grid of interpolated models,
/// blended online by the scheduling variable.
#[derive(Debug, Clone)]
pub struct ScheduledPredictor {
    name: String,
    dt: f64,
    steps: usize,
    schedule: ScheduleConfig,
    /// Front axle to centre of gravity [m] (eq. (6)).
    la: f64,
    /// Lowest speed used in the slip's denominator [m/s].
    u_floor: f64,
    /// The family: CR [%] and model, ascending in CR.
    family: Vec<(f64, KoopmanModel)>,
    basis: MonomialBasis,
    /// CR [%] of each exact map.
    grid: Vec<f64>,
    /// The exact maps, laid out as [`output_map`] for `[y, psi]` (6N rows), followed with
    /// `HorizonMax` by the map of `q = V + la r` (3N rows) and, for a roll family, by the
    /// [`ltr_map`] rows.
    maps: Vec<DMatrix<f64>>,
    /// First row of the LTR rows (a roll family only).
    ltr_rows: Option<usize>,
    /// Constant parts of `y`, `psi` and `q`.
    offset: [f64; 3],
    one_z0: DVector<f64>,
    stacked: DVector<f64>,
    other: DVector<f64>,
    /// `q` and `U` of the state of the last prediction.
    now: (f64, f64),
    /// The largest |alpha_f| along the last plan's prediction (`HorizonMax`).
    horizon_max: Option<f64>,
    last: SchedulePoint,
}

impl ScheduledPredictor {
    /// Precomputes the exact maps at every grid point of `schedule` for `steps` prediction steps
    /// of length `dt`. `family` holds the LHS models (CR [%], model) of `schedule.family()` in
    /// that order; `la` is the vehicle's front axle distance, `u_floor` the lowest speed in the
    /// slip's denominator. `Err` names what does not fit.
    pub fn new(
        name: &str,
        family: Vec<(f64, KoopmanModel)>,
        schedule: ScheduleConfig,
        la: f64,
        u_floor: f64,
        dt: f64,
        steps: usize,
    ) -> Result<Self, String> {
        let crs: Vec<f64> = family.iter().map(|(c, _)| *c).collect();
        if crs.len() < 2 || crs != schedule.family() {
            return Err(format!(
                "the family has CRs {crs:?}, the schedule needs {:?}",
                schedule.family()
            ));
        }
        let basis = family[0].1.basis.clone();
        if let Some((cr, _)) = family.iter().find(|(_, m)| m.basis != basis) {
            return Err(format!(
                "the CR {cr} % model's basis differs from the family's"
            ));
        }
        let plant = &family[0].1.meta.roll_plant;
        if let Some((cr, m)) = family
            .iter()
            .find(|(_, m)| m.meta.roll_plant != *plant || m.ltr.is_some() != plant.is_some())
        {
            return Err(format!(
                "the CR {cr} % model was trained on the {} plant, the CR {} % one on the {}",
                m.meta.roll_plant.as_deref().unwrap_or("planar"),
                family[0].0,
                plant.as_deref().unwrap_or("planar")
            ));
        }
        let kappa = |m: &KoopmanModel| m.ltr.as_ref().map(|l| l.load_sensitivity);
        if let Some((cr, m)) = family.iter().find(|(_, m)| kappa(m) != kappa(&family[0].1)) {
            return Err(format!(
                "the CR {cr} % model's LTR read-out has the axle-load sensitivity {:?}, the CR {} % one {:?}",
                kappa(m),
                family[0].0,
                kappa(&family[0].1)
            ));
        }
        let grid = schedule.grid();
        let slip = schedule.variable == ScheduleVariable::HorizonMax;
        let mut offset = [0.0; 3];
        let mut maps = Vec::with_capacity(grid.len());
        for &c in &grid {
            let model = model_at(&family, c).ok_or("the family's bases differ")?;
            let (map, off) = exact_map(&model, la, slip, dt, steps);
            offset = off;
            maps.push(map);
        }
        let rows = maps[0].nrows();
        let outputs = 6 * steps + if slip { 3 * steps } else { 0 };
        let ltr_rows = family[0].1.ltr.is_some().then_some(outputs);
        let mut one_z0 = DVector::zeros(1 + family[0].1.nz());
        one_z0[0] = 1.0;
        Ok(Self {
            name: name.to_string(),
            dt,
            steps,
            schedule,
            la,
            u_floor,
            family,
            basis,
            grid,
            maps,
            ltr_rows,
            offset,
            one_z0,
            stacked: DVector::zeros(rows),
            other: DVector::zeros(rows),
            now: (0.0, 0.0),
            horizon_max: None,
            last: SchedulePoint {
                alpha_f: 0.0,
                cr: schedule.cr_lo,
            },
        })
    }

    /// True when the maps were computed for this step, horizon, schedule, `la` and speed floor.
    pub fn fits(
        &self,
        dt: f64,
        steps: usize,
        schedule: &ScheduleConfig,
        (la, u_floor): (f64, f64),
    ) -> bool {
        self.dt == dt
            && self.steps == steps
            && self.schedule == *schedule
            && self.la == la
            && self.u_floor == u_floor
    }

    /// The roll plant the family was trained on (`dynamic`, `quasi-static`); `None` for the
    /// planar family.
    pub fn trained_on(&self) -> Option<&str> {
        self.family[0].1.meta.roll_plant.as_deref()
    }

    /// The CRs [%] of the exact maps.
    pub fn grid(&self) -> &[f64] {
        &self.grid
    }

    /// The schedule.
    pub fn schedule(&self) -> &ScheduleConfig {
        &self.schedule
    }

    /// The interpolated model `K(c)` at CR `c` [%] (eq. (29) between the neighbouring members).
    pub fn model_at(&self, c: f64) -> KoopmanModel {
        model_at(&self.family, c).expect("the family shares one basis (checked in new)")
    }

    /// The prediction at CR `c` [%] from the blended (or nearest) grid maps, bypassing the
    /// scheduling variable: what [`PredictionModel::predict`] does once it has chosen `c`.
    /// Returns the CR actually used. Allocation-free.
    pub fn predict_at(&mut self, c: f64, measured: &Measurement, data: &mut QpData) -> f64 {
        let (mut i, mut w) = bracket(&self.grid, c);
        if !self.schedule.blend {
            if w >= 0.5 {
                i += 1;
            }
            w = 0.0;
        }
        self.basis.lift_with_roll_into(
            &measured.state,
            measured.roll_or_upright(),
            &mut self.one_z0.as_mut_slice()[1..],
        );
        self.maps[i].mul_to(&self.one_z0, &mut self.stacked);
        let used = if w > 0.0 {
            self.maps[i + 1].mul_to(&self.one_z0, &mut self.other);
            // stacked = (1 - w) map_i [1, z0] + w map_{i+1} [1, z0]
            self.stacked.axpy(w, &self.other, 1.0 - w);
            self.grid[i] + w * (self.grid[i + 1] - self.grid[i])
        } else {
            self.grid[i]
        };
        fill_outputs(
            self.stacked.as_slice(),
            &[self.offset[0], self.offset[1]],
            data,
        );
        if let Some(first) = self.ltr_rows {
            fill_ltr(&self.stacked.as_slice()[first..], data);
        }
        used
    }

    /// |alpha_f| of eq. (6) from `q = V + la r`, the speed and the steering.
    fn slip(&self, q: f64, u: f64, delta: f64) -> f64 {
        ((q / u.max(self.u_floor)).atan() - delta).abs()
    }
}

/// The exact prediction map of `model` (as [`output_map`]: `[y, psi]`, then with `slip` the
/// output `q = V + la r`, then with an LTR read-out the [`ltr_map`] rows) and the outputs'
/// constant parts `[y, psi, q]`.
pub fn exact_map(
    model: &KoopmanModel,
    la: f64,
    slip: bool,
    dt: f64,
    steps: usize,
) -> (DMatrix<f64>, [f64; 3]) {
    let (a_d, gamma) = model.discretize(dt);
    let (c, [oy, opsi]) = y_psi_rows(model);
    let outputs = output_map(model, &a_d, &gamma, c, steps);
    let sc = &model.basis.scaling;
    let oq = sc.center(LIFTED_V) + la * sc.center(LIFTED_R);
    let mut blocks = vec![outputs];
    if slip {
        let mut cq = DMatrix::zeros(1, model.nz());
        cq[(0, PHI0 + model.basis.linear_term(LIFTED_V))] = sc.half_width(LIFTED_V);
        cq[(0, PHI0 + model.basis.linear_term(LIFTED_R))] = la * sc.half_width(LIFTED_R);
        blocks.push(output_map(model, &a_d, &gamma, cq, steps));
    }
    if let Some(readout) = &model.ltr {
        blocks.push(ltr_map(model, readout, &a_d, &gamma, steps));
    }
    (stack_rows(&blocks), [oy, opsi, oq])
}

impl PredictionModel for ScheduledPredictor {
    fn name(&self) -> &str {
        &self.name
    }

    /// Chooses the CR from the scheduling variable (eq. (29) by [`ScheduleConfig::cr_of`]) and
    /// predicts with the blended exact maps ([`Self::predict_at`]).
    fn predict(&mut self, measured: &Measurement, u_applied: &Control, data: &mut QpData) {
        let xi = &measured.state;
        let q0 = xi[V] + self.la * xi[R];
        self.now = (q0, xi[U]);
        let current = self.slip(q0, xi[U], u_applied[DELTA]);
        let alpha = match (self.schedule.variable, self.horizon_max) {
            (ScheduleVariable::HorizonMax, Some(a)) => a,
            _ => current,
        };
        let cr = self.predict_at(self.schedule.cr_of(alpha), measured, data);
        self.last = SchedulePoint { alpha_f: alpha, cr };
    }

    /// With `HorizonMax`: the largest |alpha_f| along the plan's predicted trajectory,
    /// `q_k = h^q_k + sum_j E^q_{k-1-j} u_j` from the last prediction's maps, `U_k` integrated
    /// from `a_x`, for the next solve. Allocation-free.
    fn observe_plan(&mut self, plan: &Plan) {
        if self.schedule.variable != ScheduleVariable::HorizonMax {
            return;
        }
        let n = self.steps.min(plan.len);
        let q_block = &self.stacked.as_slice()[6 * self.steps..9 * self.steps];
        let (markov, free) = q_block.split_at(NU * self.steps);
        let (q0, mut speed) = self.now;
        let mut worst = self.slip(q0, speed, plan.controls[0][DELTA]);
        for k in 1..n {
            let mut q = free[k - 1] + self.offset[2];
            for (j, u) in plan.controls[..k].iter().enumerate() {
                let e = &markov[NU * (k - 1 - j)..NU * (k - j)];
                q += e[0] * u[AX] + e[1] * u[DELTA];
            }
            speed += self.dt * plan.controls[k - 1][AX];
            worst = worst.max(self.slip(q, speed, plan.controls[k][DELTA]));
        }
        self.horizon_max = Some(worst);
    }

    fn start_maneuver(&mut self) {
        self.horizon_max = None;
    }

    fn schedule_point(&self) -> Option<SchedulePoint> {
        Some(self.last)
    }

    fn predicts_ltr(&self) -> bool {
        self.ltr_rows.is_some()
    }

    fn ltr_load_sensitivity(&self) -> [f64; 2] {
        self.family[0]
            .1
            .ltr
            .as_ref()
            .map_or([0.0; 2], |l| l.load_sensitivity)
    }
}
