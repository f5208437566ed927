//! `kmpc simulate`: open-loop replay of a control CSV through the plant model.

use crate::output::write_atomically;
use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use kmpc_plant::control_csv::{read_control_rows, ControlRows};
use kmpc_plant::replay::{replay, ControlSchedule, ReplayError, ReplayOptions};
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{State, PSI, R, U, V, X, Y};
use std::path::PathBuf;

/// Options of `kmpc simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Control CSV with header `t,a_x,delta_f`: piecewise-constant controls from each `t` on,
    /// the first row at t = 0, times strictly increasing, values inside the actuator limits.
    #[arg(long, value_name = "IN.csv")]
    pub controls: PathBuf,
    /// Output CSV (header `t,x,y,r,V,psi,U,alpha_f,alpha_r,Fyf,Fyr,Fzf,Fzr`, on the roll plant
    /// followed by `phi,p,ltr_front,ltr_rear,Fz_fl,Fz_fr,Fz_rl,Fz_rr`); written only if the whole
    /// replay succeeds.
    #[arg(long, value_name = "OUT.csv")]
    pub out: PathBuf,
    /// Initial longitudinal speed U0 [m/s].
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub u0: f64,
    /// Initial lateral speed V0 [m/s].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub v0: f64,
    /// Initial yaw rate r0 [rad/s].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub r0: f64,
    /// Initial yaw angle psi0 [rad].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub psi0: f64,
    /// Initial x position [m].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub x0: f64,
    /// Initial y position [m].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub y0: f64,
    /// End time [s].
    #[arg(long, default_value_t = 7.0)]
    pub t_end: f64,
    /// Output sampling period [s]; a whole multiple of --dt.
    #[arg(long, default_value_t = 0.01)]
    pub sample_dt: f64,
    /// RK4 integration step [s].
    #[arg(long, default_value_t = DEFAULT_PLANT_DT)]
    pub dt: f64,
    /// Tire model of the plant: `ntf` (Pacejka) or `ltf` (linear).
    #[arg(long, default_value = "ntf")]
    pub tire: TireKind,
    /// Parameter file (TOML); the built-in HMMWV set when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// The plant: `planar` (the 3-DOF vehicle) or `roll` (per-wheel loads and roll from the
    /// parameters' `[roll]` section, starting upright; docs/rollover.md).
    #[arg(long, default_value = "planar")]
    pub plant: PlantKind,
}

/// Header of the output CSV.
pub const OUTPUT_HEADER: [&str; 13] = [
    "t", "x", "y", "r", "V", "psi", "U", "alpha_f", "alpha_r", "Fyf", "Fyr", "Fzf", "Fzr",
];

/// The columns the roll plant adds to [`OUTPUT_HEADER`].
pub const ROLL_HEADER: [&str; 8] = [
    "phi",
    "p",
    "ltr_front",
    "ltr_rear",
    "Fz_fl",
    "Fz_fr",
    "Fz_rl",
    "Fz_rr",
];

/// Runs `kmpc simulate`.
pub fn run(args: &SimulateArgs) -> Result<()> {
    let params = Params::load_or_builtin(args.params.as_deref())?;
    let plant = args
        .plant
        .model_with_tire(&params, args.tire)
        .map_err(|e| anyhow!("{}: {e}", Params::origin(args.params.as_deref())))?;
    let name = args.controls.display().to_string();
    let file = std::fs::File::open(&args.controls)
        .with_context(|| format!("cannot read control file {name}"))?;
    let ControlRows { rows, lines } = read_control_rows(std::io::BufReader::new(file), &name)?;
    let at_line = |index: usize| format!("{}:{}", args.controls.display(), lines[index]);
    let schedule = ControlSchedule::new(&rows).map_err(|e| explain(e, &at_line))?;
    let mut xi0 = State::zeros();
    for (i, v) in [
        (X, args.x0),
        (Y, args.y0),
        (R, args.r0),
        (V, args.v0),
        (PSI, args.psi0),
        (U, args.u0),
    ] {
        xi0[i] = v;
    }
    if !xi0.iter().all(|v| v.is_finite()) {
        bail!("the initial state must be finite");
    }
    if args.u0 <= 0.0 {
        bail!("--u0 {} m/s: the initial speed must be positive", args.u0);
    }
    let opts = ReplayOptions {
        dt: args.dt,
        sample_dt: args.sample_dt,
        t_end: args.t_end,
    };
    let samples = replay(plant, &schedule, xi0, opts).map_err(|e| explain(e, &at_line))?;
    write_atomically(&args.out, |w| {
        let mut csv = csv::Writer::from_writer(w);
        let roll_columns = if plant.kind() == PlantKind::Roll {
            &ROLL_HEADER[..]
        } else {
            &[]
        };
        csv.write_record(OUTPUT_HEADER.iter().chain(roll_columns))?;
        for s in &samples {
            let x = &s.state;
            let tire = &s.tire;
            let values = [
                s.t,
                x[X],
                x[Y],
                x[R],
                x[V],
                x[PSI],
                x[U],
                tire.alpha_f,
                tire.alpha_r,
                tire.fyf,
                tire.fyr,
                tire.fzf,
                tire.fzr,
            ];
            let roll = s
                .roll
                .zip(s.wheels)
                .map(|(r, w)| [r.phi, r.p, r.ltr[0], r.ltr[1], w[0], w[1], w[2], w[3]]);
            let values = values.iter().chain(roll.iter().flatten());
            csv.write_record(values.map(|v| format!("{v}")))?;
        }
        csv.flush()?;
        Ok(())
    })?;
    let last = samples
        .last()
        .expect("a replay has at least its initial sample");
    println!(
        "wrote {} samples to {} (t = 0..{} s, final x = {:.2} m, y = {:.3} m, U = {:.2} m/s)",
        samples.len(),
        args.out.display(),
        last.t,
        last.state[X],
        last.state[Y],
        last.state[U]
    );
    Ok(())
}

/// Turns a replay error into one that names the file and line of the schedule row.
fn explain(err: ReplayError, at_line: &dyn Fn(usize) -> String) -> anyhow::Error {
    let index = match &err {
        ReplayError::FirstNotZero { index, .. }
        | ReplayError::TimeNotIncreasing { index, .. }
        | ReplayError::NotFinite { index, .. }
        | ReplayError::OutOfLimits { index, .. } => Some(*index),
        _ => None,
    };
    match index {
        Some(i) => anyhow::anyhow!("{}: {}", at_line(i), strip_row(&err.to_string())),
        None => anyhow::anyhow!(err),
    }
}

fn strip_row(message: &str) -> &str {
    message.split_once(": ").map_or(message, |(_, rest)| rest)
}
