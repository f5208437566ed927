//! Plant mismatch (issue #19): how the simulated vehicle differs from the nominal one the
//! controllers are built for. The controllers keep their nominal models and parameters; only the
//! plant changes, so every perturbation is a model error the feedback has to absorb.
//!
//! A [`PlantMismatch`] holds one value per [`Knob`]:
//! - static changes of the vehicle ([`PlantMismatch::plant_params`]): the friction scale on the
//!   Pacejka peak of both axles (PAC2002's lambda_muy), mass and yaw-inertia scales (the static
//!   axle loads and the load-transfer gain scale with the mass), a shift of the centre of gravity;
//! - actuators between the plan and the tires ([`Actuators`]): a transport delay and a rate limit
//!   on delta_f, a first-order lag on a_x;
//! - Gaussian noise on the state the controller is given ([`MeasurementNoise`], seeded).
//!
//! The nominal mismatch (every knob at [`Knob::nominal`]) is the identity: the same parameters,
//! controls applied as planned, the exact state.

use crate::params::Params;
use crate::vehicle::{Control, State, AX, DELTA, NX, PSI, R, U, V, X, Y};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One way the plant can differ from the nominal vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Knob {
    /// Friction scale on the Pacejka peak factor D of both axles (1: dry road).
    Mu,
    /// Mass scale (static axle loads and the load-transfer gain scale with it).
    Mass,
    /// Yaw inertia scale.
    Izz,
    /// Centre of gravity moved towards the front axle [m] (negative: towards the rear).
    CgShift,
    /// Transport delay of the steering actuator [ms].
    DelayMs,
    /// Steering rate limit [deg/s] (`inf`: none).
    SteerRate,
    /// Time constant of a first-order lag on a_x [ms] (0: none).
    AxLagMs,
    /// Scale on the reference measurement noise ([`REFERENCE_NOISE`]) of every state.
    Noise,
    /// Measurement noise on x [m] (standard deviation, on top of `noise`).
    NoiseX,
    /// Measurement noise on y [m].
    NoiseY,
    /// Measurement noise on the yaw rate r [rad/s].
    NoiseR,
    /// Measurement noise on the lateral speed V [m/s].
    NoiseV,
    /// Measurement noise on the yaw angle psi [rad].
    NoisePsi,
    /// Measurement noise on the longitudinal speed U [m/s].
    NoiseU,
}

/// Number of knobs.
pub const KNOBS: usize = 14;

/// One unit of `noise`: standard deviations per state `[x, y, r, V, psi, U]` of a GNSS-aided
/// inertial estimate (0.1 m position, 0.005 rad/s yaw rate, 0.05 m/s speeds, 0.005 rad heading).
pub const REFERENCE_NOISE: [f64; NX] = [0.1, 0.1, 0.005, 0.05, 0.005, 0.05];

/// Longest steering delay the actuator model holds [plant steps].
pub const MAX_DELAY_STEPS: usize = 511;

impl Knob {
    /// Every knob, in the order of [`PlantMismatch`]'s values (and of `runs.csv`'s columns).
    pub const ALL: [Knob; KNOBS] = [
        Knob::Mu,
        Knob::Mass,
        Knob::Izz,
        Knob::CgShift,
        Knob::DelayMs,
        Knob::SteerRate,
        Knob::AxLagMs,
        Knob::Noise,
        Knob::NoiseX,
        Knob::NoiseY,
        Knob::NoiseR,
        Knob::NoiseV,
        Knob::NoisePsi,
        Knob::NoiseU,
    ];

    /// The name on the command line and in `runs.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Knob::Mu => "mu",
            Knob::Mass => "mass",
            Knob::Izz => "izz",
            Knob::CgShift => "cg_shift",
            Knob::DelayMs => "delay_ms",
            Knob::SteerRate => "steer_rate",
            Knob::AxLagMs => "ax_lag_ms",
            Knob::Noise => "noise",
            Knob::NoiseX => "noise_x",
            Knob::NoiseY => "noise_y",
            Knob::NoiseR => "noise_r",
            Knob::NoiseV => "noise_v",
            Knob::NoisePsi => "noise_psi",
            Knob::NoiseU => "noise_u",
        }
    }

    /// What the knob is, with its unit (for `--help` texts and reports).
    pub fn describe(self) -> &'static str {
        match self {
            Knob::Mu => "friction scale on the Pacejka peak of both axles",
            Knob::Mass => "mass scale (axle loads follow)",
            Knob::Izz => "yaw inertia scale (on top of the mass scale)",
            Knob::CgShift => "CG moved towards the front axle [m]",
            Knob::DelayMs => "steering transport delay [ms]",
            Knob::SteerRate => "steering rate limit [deg/s]",
            Knob::AxLagMs => "a_x first-order lag time constant [ms]",
            Knob::Noise => "measurement noise, in units of the reference noise",
            Knob::NoiseX => "measurement noise sigma on x [m]",
            Knob::NoiseY => "measurement noise sigma on y [m]",
            Knob::NoiseR => "measurement noise sigma on r [rad/s]",
            Knob::NoiseV => "measurement noise sigma on V [m/s]",
            Knob::NoisePsi => "measurement noise sigma on psi [rad]",
            Knob::NoiseU => "measurement noise sigma on U [m/s]",
        }
    }

    /// The knob called `name`, if any.
    pub fn from_name(name: &str) -> Option<Knob> {
        Knob::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The value of the nominal vehicle (no mismatch).
    pub fn nominal(self) -> f64 {
        match self {
            Knob::Mu | Knob::Mass | Knob::Izz => 1.0,
            Knob::SteerRate => f64::INFINITY,
            _ => 0.0,
        }
    }

    /// Checks that `value` is one the plant can take; the reason otherwise.
    pub fn check(self, value: f64) -> Result<(), String> {
        let (ok, rule) = match self {
            Knob::Mu => (value > 0.0 && value <= 2.0, "must be in (0, 2]"),
            Knob::Mass | Knob::Izz => (value > 0.0 && value <= 3.0, "must be in (0, 3]"),
            Knob::CgShift => (value.abs() <= 1.0, "must be in [-1, 1] m"),
            Knob::DelayMs => ((0.0..=500.0).contains(&value), "must be in [0, 500] ms"),
            Knob::SteerRate => (value > 0.0, "must be positive (inf: no limit)"),
            Knob::AxLagMs => ((0.0..=2000.0).contains(&value), "must be in [0, 2000] ms"),
            _ => (
                value >= 0.0 && value.is_finite(),
                "must be a finite value >= 0",
            ),
        };
        if value.is_nan() || !ok {
            Err(format!("{} = {value} {rule}", self.name()))
        } else {
            Ok(())
        }
    }
}

/// A plant perturbation: one value per [`Knob`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantMismatch {
    values: [f64; KNOBS],
}

impl Default for PlantMismatch {
    fn default() -> Self {
        Self::nominal()
    }
}

impl PlantMismatch {
    /// No mismatch: every knob at its nominal value.
    pub fn nominal() -> Self {
        Self {
            values: Knob::ALL.map(Knob::nominal),
        }
    }

    /// The value of `knob`.
    pub fn get(&self, knob: Knob) -> f64 {
        self.values[knob as usize]
    }

    /// Sets `knob` to `value` after [`Knob::check`].
    pub fn set(&mut self, knob: Knob, value: f64) -> Result<(), String> {
        knob.check(value)?;
        self.values[knob as usize] = value;
        Ok(())
    }

    /// The values in the order of [`Knob::ALL`].
    pub fn values(&self) -> &[f64; KNOBS] {
        &self.values
    }

    /// True when every knob is at its nominal value.
    pub fn is_nominal(&self) -> bool {
        *self == Self::nominal()
    }

    /// The plant's parameters: `nominal` with the friction, mass, inertia and CG changes.
    /// Mass scales m, the static axle loads and the load-transfer gain kzx = m h / L (same CG
    /// height), and the roll section's sprung mass, roll inertia and quasi-static gains
    /// ([`crate::roll::params::RollParams::scaled_by_mass`]); Izz scales with the mass (same radius of gyration) times the `izz` scale; a CG
    /// shift d towards the front moves W d / L of the weight W onto the front axle (moment
    /// balance of the static loads; Izz is not moved to the new CG). Fails when the shift leaves
    /// the wheelbase.
    pub fn plant_params(&self, nominal: &Params) -> Result<Params, String> {
        let mut p = *nominal;
        let v = &mut p.vehicle;
        let mass = self.get(Knob::Mass);
        v.m *= mass;
        v.izz *= mass * self.get(Knob::Izz);
        v.fzf0 *= mass;
        v.fzr0 *= mass;
        v.kzx *= mass;
        p.roll = p.roll.map(|r| r.scaled_by_mass(mass));
        let d = self.get(Knob::CgShift);
        let wheelbase = v.la + v.lb;
        if d >= v.la || -d >= v.lb {
            return Err(format!(
                "cg_shift = {d} m moves the centre of gravity off the wheelbase (la {} m, lb {} m)",
                v.la, v.lb
            ));
        }
        let moved = (v.fzf0 + v.fzr0) * d / wheelbase;
        v.la -= d;
        v.lb += d;
        v.fzf0 += moved;
        v.fzr0 -= moved;
        p.pacejka.lmuy *= self.get(Knob::Mu);
        Ok(p)
    }

    /// Standard deviations of the measurement noise per state: the reference noise times
    /// `noise` and the per-state sigma, as independent sources (variances add).
    pub fn noise_sigma(&self) -> [f64; NX] {
        let scale = self.get(Knob::Noise);
        let own = [
            (X, Knob::NoiseX),
            (Y, Knob::NoiseY),
            (R, Knob::NoiseR),
            (V, Knob::NoiseV),
            (PSI, Knob::NoisePsi),
            (U, Knob::NoiseU),
        ];
        let mut sigma = [0.0; NX];
        for (i, knob) in own {
            sigma[i] = (scale * REFERENCE_NOISE[i]).hypot(self.get(knob));
        }
        sigma
    }
}

/// The actuators between the plan and the tires: delta_f through a transport delay and a rate
/// limit, a_x through a first-order lag. The identity for the nominal mismatch. No heap.
#[derive(Debug, Clone)]
pub struct Actuators {
    /// Commanded delta_f of the last `delay_steps + 1` steps (a ring).
    ring: [f64; MAX_DELAY_STEPS + 1],
    head: usize,
    delay_steps: usize,
    /// Largest delta_f change per plant step [rad] (infinite: none).
    max_step: f64,
    /// Share of the a_x error closed per plant step (1: no lag).
    ax_gain: f64,
    applied: Control,
}

impl Actuators {
    /// The actuators of `mismatch` at plant step `plant_dt` [s], starting at zero controls.
    /// Fails when the delay is longer than [`MAX_DELAY_STEPS`] plant steps.
    pub fn new(mismatch: &PlantMismatch, plant_dt: f64) -> Result<Self, String> {
        let delay_steps = (mismatch.get(Knob::DelayMs) * 1e-3 / plant_dt).round() as usize;
        if delay_steps > MAX_DELAY_STEPS {
            return Err(format!(
                "delay_ms = {} is {delay_steps} plant steps of {plant_dt} s; at most {MAX_DELAY_STEPS}",
                mismatch.get(Knob::DelayMs)
            ));
        }
        let tau = mismatch.get(Knob::AxLagMs) * 1e-3;
        Ok(Self {
            ring: [0.0; MAX_DELAY_STEPS + 1],
            head: 0,
            delay_steps,
            max_step: mismatch.get(Knob::SteerRate).to_radians() * plant_dt,
            ax_gain: if tau > 0.0 {
                1.0 - (-plant_dt / tau).exp()
            } else {
                1.0
            },
            applied: Control::zeros(),
        })
    }

    /// The control the tires get over the next plant step when `command` is commanded now:
    /// delta_f commanded `delay` ago, moved towards at the rate limit; a_x moved towards the
    /// command by the lag's exact zero-order-hold step. The value reached at the end of the step
    /// is held over the step (a lead of one plant step, 1 ms, on the rate limit and the lag).
    pub fn apply(&mut self, command: &Control) -> Control {
        let delayed = if self.delay_steps == 0 {
            command[DELTA]
        } else {
            let n = self.delay_steps + 1;
            self.ring[self.head] = command[DELTA];
            self.head = (self.head + 1) % n;
            self.ring[self.head]
        };
        // Without a limit or a lag the command passes exactly (bit for bit), not as a + (b - a).
        if self.max_step.is_finite() {
            let step = (delayed - self.applied[DELTA]).clamp(-self.max_step, self.max_step);
            self.applied[DELTA] += step;
        } else {
            self.applied[DELTA] = delayed;
        }
        if self.ax_gain < 1.0 {
            self.applied[AX] += self.ax_gain * (command[AX] - self.applied[AX]);
        } else {
            self.applied[AX] = command[AX];
        }
        self.applied
    }

    /// The control applied over the last plant step.
    pub fn applied(&self) -> &Control {
        &self.applied
    }
}

/// Gaussian noise on the state a controller is given, seeded (the same seed gives the same
/// noise). No draws at all when every sigma is 0, so the nominal case is exact.
#[derive(Debug, Clone)]
pub struct MeasurementNoise {
    sigma: [f64; NX],
    rng: ChaCha8Rng,
}

impl MeasurementNoise {
    /// The noise of `mismatch`, drawn from a generator seeded with `seed`.
    pub fn new(mismatch: &PlantMismatch, seed: u64) -> Self {
        Self {
            sigma: mismatch.noise_sigma(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// `state` plus a fresh draw of the noise (Box-Muller on two uniform draws per state).
    pub fn measure(&mut self, state: &State) -> State {
        let mut measured = *state;
        if self.sigma.iter().all(|&s| s == 0.0) {
            return measured;
        }
        for (i, sigma) in self.sigma.iter().enumerate() {
            let u1: f64 = 1.0 - self.rng.random::<f64>();
            let u2: f64 = self.rng.random::<f64>();
            let normal = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            measured[i] += sigma * normal;
        }
        measured
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nominal_mismatch_changes_nothing() {
        let p = Params::hmmwv();
        let m = PlantMismatch::nominal();
        assert_eq!(m.plant_params(&p).unwrap(), p);
        let mut act = Actuators::new(&m, 1e-3).unwrap();
        let u = Control::new(1.5, -0.2);
        assert_eq!(act.apply(&u), u);
        let xi = State::from([1.0, 2.0, 0.3, 0.4, 0.5, 20.0]);
        assert_eq!(MeasurementNoise::new(&m, 3).measure(&xi), xi);
    }

    #[test]
    fn mass_and_cg_shift_keep_the_static_loads_in_balance() {
        let p = Params::hmmwv();
        let mut m = PlantMismatch::nominal();
        m.set(Knob::Mass, 1.2).unwrap();
        m.set(Knob::CgShift, 0.3).unwrap();
        let q = m.plant_params(&p).unwrap().vehicle;
        let w0 = p.vehicle.fzf0 + p.vehicle.fzr0;
        assert!((q.fzf0 + q.fzr0 - 1.2 * w0).abs() < 1e-9);
        assert!((q.m - 1.2 * p.vehicle.m).abs() < 1e-9);
        // W d / L of the weight moves to the front axle: the static balance fzf0 la = fzr0 lb
        // changes exactly as shifting the CG by d changes it.
        let wheelbase = p.vehicle.la + p.vehicle.lb;
        let moved = 1.2 * w0 * 0.3 / wheelbase;
        assert!((q.fzf0 - (1.2 * p.vehicle.fzf0 + moved)).abs() < 1e-9);
        assert!((q.fzr0 - (1.2 * p.vehicle.fzr0 - moved)).abs() < 1e-9);
        assert!((q.la - (p.vehicle.la - 0.3)).abs() < 1e-12);
        assert!((q.la + q.lb - wheelbase).abs() < 1e-12);
        m.set(Knob::CgShift, -1.0).unwrap();
        assert!(m.plant_params(&p).is_ok());
        m.set(Knob::CgShift, 1.0).unwrap();
        let mut short = p;
        short.vehicle.la = 0.9;
        assert!(m
            .plant_params(&short)
            .unwrap_err()
            .contains("off the wheelbase"));
    }

    #[test]
    fn friction_scales_the_peak_force_and_keeps_the_cornering_stiffness() {
        use crate::tire::pacejka_fy;
        let p = Params::hmmwv();
        let mut m = PlantMismatch::nominal();
        m.set(Knob::Mu, 0.5).unwrap();
        let wet = m.plant_params(&p).unwrap().pacejka;
        let fz = p.vehicle.fzf0;
        let peak = |c: &crate::params::PacejkaParams| {
            (0..=400)
                .map(|k| pacejka_fy(c, k as f64 * 1e-3, fz).abs())
                .fold(0.0, f64::max)
        };
        let ratio = peak(&wet) / peak(&p.pacejka);
        assert!((ratio - 0.5).abs() < 0.01, "peak ratio {ratio}");
        // The cornering stiffness K = B C D, the slope where the shifted slip x = alpha + S_H is 0.
        let dfz = (fz - p.pacejka.fz0) / p.pacejka.fz0;
        let alpha0 = -(p.pacejka.phy1 + p.pacejka.phy2 * dfz);
        let slope = |c: &crate::params::PacejkaParams| {
            let h = 1e-6;
            (pacejka_fy(c, alpha0 + h, fz) - pacejka_fy(c, alpha0 - h, fz)) / (2.0 * h)
        };
        assert!((slope(&wet) / slope(&p.pacejka) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn knob_checks_name_the_knob() {
        let mut m = PlantMismatch::nominal();
        assert_eq!(
            m.set(Knob::Mu, 0.0).unwrap_err(),
            "mu = 0 must be in (0, 2]"
        );
        assert!(m
            .set(Knob::DelayMs, -1.0)
            .unwrap_err()
            .starts_with("delay_ms"));
        assert!(m.set(Knob::Noise, f64::NAN).is_err());
        assert!(m.set(Knob::SteerRate, f64::INFINITY).is_ok());
        assert_eq!(Knob::from_name("noise_psi"), Some(Knob::NoisePsi));
        for k in Knob::ALL {
            assert_eq!(Knob::from_name(k.name()), Some(k));
            assert!(k.check(k.nominal()).is_ok(), "{k:?}");
        }
    }

    #[test]
    fn the_steering_delay_is_a_pure_shift_and_the_rate_limit_a_ramp() {
        let mut m = PlantMismatch::nominal();
        m.set(Knob::DelayMs, 20.0).unwrap();
        let mut act = Actuators::new(&m, 1e-3).unwrap();
        let step = Control::new(0.0, 0.1);
        for k in 0..40 {
            let applied = act.apply(&step)[DELTA];
            assert_eq!(applied, if k < 20 { 0.0 } else { 0.1 }, "step {k}");
        }
        let mut m = PlantMismatch::nominal();
        m.set(Knob::SteerRate, 10.0).unwrap();
        let mut act = Actuators::new(&m, 1e-3).unwrap();
        let per_step = 10f64.to_radians() * 1e-3;
        for k in 1..=100 {
            let applied = act.apply(&step)[DELTA];
            assert!((applied - (k as f64 * per_step).min(0.1)).abs() < 1e-12);
        }
        m.set(Knob::DelayMs, 2000.0).unwrap_err();
        m.set(Knob::DelayMs, 500.0).unwrap();
        assert!(Actuators::new(&m, 1e-4).unwrap_err().contains("at most"));
    }

    #[test]
    fn the_a_x_lag_reaches_63_percent_after_one_time_constant() {
        let mut m = PlantMismatch::nominal();
        m.set(Knob::AxLagMs, 100.0).unwrap();
        let mut act = Actuators::new(&m, 1e-3).unwrap();
        let mut ax = 0.0;
        for _ in 0..100 {
            ax = act.apply(&Control::new(2.0, 0.0))[AX];
        }
        assert!((ax / 2.0 - (1.0 - (-1.0f64).exp())).abs() < 1e-9, "{ax}");
    }

    #[test]
    fn measurement_noise_has_the_set_spread_and_is_repeatable() {
        let mut m = PlantMismatch::nominal();
        m.set(Knob::Noise, 2.0).unwrap();
        m.set(Knob::NoiseY, 0.3).unwrap();
        let sigma = m.noise_sigma();
        assert!((sigma[Y] - (0.2f64.powi(2) + 0.09).sqrt()).abs() < 1e-12);
        let xi = State::zeros();
        let mut noise = MeasurementNoise::new(&m, 11);
        let n = 20_000;
        let mut sum = [0.0; NX];
        let mut sq = [0.0; NX];
        for _ in 0..n {
            let z = noise.measure(&xi);
            for i in 0..NX {
                sum[i] += z[i];
                sq[i] += z[i] * z[i];
            }
        }
        for i in 0..NX {
            let mean = sum[i] / n as f64;
            let sd = (sq[i] / n as f64 - mean * mean).sqrt();
            assert!(
                mean.abs() < 4.0 * sigma[i] / (n as f64).sqrt(),
                "state {i} mean {mean}"
            );
            assert!(
                (sd / sigma[i] - 1.0).abs() < 0.03,
                "state {i} sd {sd} vs {}",
                sigma[i]
            );
        }
        let a = MeasurementNoise::new(&m, 5).measure(&xi);
        let b = MeasurementNoise::new(&m, 5).measure(&xi);
        let c = MeasurementNoise::new(&m, 6).measure(&xi);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
