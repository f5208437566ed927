//! `kmpc train`: generate training snapshots (OL1, OL2, LHS at a control range CR, Table II and
//! eq. (18)) and fit bilinear Koopman models by EDMD (eqs. (10)-(16)).

use crate::output::write_atomically;
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use kmpc_koopman as koopman;
use kmpc_koopman::{
    self, file, KoopmanModel, Method, Snapshot, TrainSpec, TrainingBox, MODEL_EXT, ROLL_MODELS,
    STANDARD_NAMES,
};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::Vehicle;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of `kmpc train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Train the standard set (OL1/OL2 x CR 40/70/100 % and LHS x CR 40..100 % on the ntf
    /// vehicle, plus `ltf`: LHS CR 100 % on the linear-tire vehicle) and each one's roll
    /// versions (`<name>-roll` on the nominal set, `<name>-roll-worst` on the worst case) into
    /// --out-dir as <name>.kmodel.
    #[arg(long, conflicts_with_all = ["method", "cr", "tire", "out", "export_data", "params", "plant"])]
    pub all: bool,
    /// Data generation method: ol1 (random knots, cubic interpolation), ol2 (new random control
    /// every step) or lhs (Latin hypercube of state and control).
    #[arg(long, value_parser = parse_method, default_value = "lhs")]
    pub method: Method,
    /// Control range CR in percent of the actuator limits, eq. (18); in (0, 100].
    #[arg(long, default_value_t = 100.0)]
    pub cr: f64,
    /// Number of snapshots.
    #[arg(long, default_value_t = koopman::STANDARD_SAMPLES)]
    pub samples: usize,
    /// Seed of the ChaCha8 data generator (same seed, same model file bytes).
    #[arg(long, default_value_t = koopman::STANDARD_SEED)]
    pub seed: u64,
    /// Tire model of the vehicle that generates the data: ntf (Pacejka) or ltf (linear).
    #[arg(long, default_value = "ntf")]
    pub tire: TireKind,
    /// Ridge term added to the unit-diagonal scaled normal equations.
    #[arg(long, default_value_t = koopman::STANDARD_RIDGE)]
    pub ridge: f64,
    /// Output model file (one model).
    #[arg(long, value_name = "FILE.kmodel", required_unless_present = "all")]
    pub out: Option<PathBuf>,
    /// Output directory of --all.
    #[arg(long, value_name = "DIR", default_value = "shared/koopman/models")]
    pub out_dir: PathBuf,
    /// Also write the snapshot pairs (state, control, state derivative, alpha_f) as CSV.
    #[arg(long, value_name = "FILE.csv")]
    pub export_data: Option<PathBuf>,
    /// Parameter file (TOML); the built-in HMMWV set when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// The plant that generates the data: `planar` (the 3-DOF vehicle) or `roll` (the
    /// rollover-aware plant of the parameters' `[roll]` section, any method: the model also gets
    /// the roll coordinates on the dynamic set and the LTR read-out; docs/rollover.md).
    #[arg(long, default_value = "planar")]
    pub plant: PlantKind,
}

/// Parses a method name for clap.
pub fn parse_method(s: &str) -> Result<Method, String> {
    match s {
        "ol1" => Ok(Method::Ol1),
        "ol2" => Ok(Method::Ol2),
        "lhs" => Ok(Method::Lhs),
        other => Err(format!(
            "unknown method `{other}` (expected ol1, ol2 or lhs)"
        )),
    }
}

/// Runs `kmpc train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    let params = Params::load_or_builtin(args.params.as_deref())?;
    let jobs: Vec<(String, TrainSpec, PathBuf, Params)> = if args.all {
        std::fs::create_dir_all(&args.out_dir)
            .with_context(|| format!("cannot create --out-dir {}", args.out_dir.display()))?;
        let roll = ROLL_MODELS.iter().map(|m| (m.name, (m.params)()));
        STANDARD_NAMES
            .iter()
            .map(|name| (*name, params))
            .chain(roll)
            .map(|(name, params)| {
                let mut spec = TrainSpec::standard(name).expect("standard names have specs");
                spec.samples = args.samples;
                spec.seed = args.seed;
                spec.ridge = args.ridge;
                let path = args.out_dir.join(format!("{name}.{MODEL_EXT}"));
                (name.to_string(), spec, path, params)
            })
            .collect()
    } else {
        let spec = TrainSpec {
            method: args.method,
            cr: args.cr,
            samples: args.samples,
            seed: args.seed,
            tire: args.tire,
            ridge: args.ridge,
            training_box: TrainingBox::standard(),
            roll: None,
        };
        let spec = match args.plant {
            PlantKind::Planar => spec,
            PlantKind::Roll => {
                let Some(roll) = params.roll else {
                    let file = args
                        .params
                        .as_deref()
                        .map_or("the built-in set".into(), |p| p.display().to_string());
                    bail!("--plant roll: {file} has no [roll] section (the built-in set and shared/vehicle/params/hmmwv-roll-worst.toml have one)");
                };
                spec.on_roll_plant(roll)
            }
        };
        let out = args.out.clone().expect("clap requires --out without --all");
        let plant = spec
            .roll
            .map_or(String::new(), |r| format!("-roll-{}", r.transfer_name()));
        let name = format!("{}-cr{}-{}{plant}", spec.method, spec.cr, spec.tire);
        vec![(name, spec, out, params)]
    };
    for (name, spec, path, params) in &jobs {
        if let Err(reason) = spec.validate() {
            bail!("invalid training options for {name}: {reason}");
        }
        let started = Instant::now();
        let snapshots = spec.snapshots(params);
        if let Some(csv) = &args.export_data {
            export(csv, &Vehicle::new(*params, spec.tire), &snapshots)?;
        }
        let mut model = fit_with_progress(name, spec, &snapshots)?;
        koopman::calibrate::calibrate(&mut model, &spec.plant(params));
        if let (false, Some(file)) = (args.all, &args.params) {
            model.meta.note = spec.command_with(Some(&file.display().to_string()));
        }
        let text = file::to_text(&model)?;
        write_atomically(path, |w| Ok(w.write_all(text.as_bytes())?))?;
        println!(
            "{}",
            summary(name, &model, started.elapsed().as_secs_f64(), path)
        );
    }
    Ok(())
}

/// Fits one model with a progress bar over the snapshots folded into the normal equations.
fn fit_with_progress(name: &str, spec: &TrainSpec, snapshots: &[Snapshot]) -> Result<KoopmanModel> {
    let bar = ProgressBar::new(snapshots.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>10} fit {bar:40} {pos}/{len} snapshots {elapsed}")
            .expect("valid template"),
    );
    bar.set_prefix(name.to_string());
    let model = koopman::fit_spec(spec, snapshots, &mut |done| bar.set_position(done as u64))
        .with_context(|| format!("fitting {name}"))?;
    bar.finish_and_clear();
    Ok(model)
}

/// The one-line summary printed per model.
fn summary(name: &str, m: &KoopmanModel, seconds: f64, path: &Path) -> String {
    let r = &m.meta.fit_residual;
    let roll = match (&m.meta.roll_plant, m.meta.roll_fit_residual, &m.ltr) {
        (Some(plant), Some(q), Some(l)) => format!(
            ", {plant} roll plant: p' {:.2e} transfer front {:.2e} rear {:.2e}, calibration {:.3} / {:.3}",
            q[1], q[2], q[3], l.calibration[0], l.calibration[1]
        ),
        _ => String::new(),
    };
    format!(
        "{name}: {} CR {}% {} tire, {} snapshots, seed {}, cond {:.2e}, rel. residual r' {:.2e} V' {:.2e} x' {:.2e} y' {:.2e}{roll}, {seconds:.2} s -> {}",
        m.meta.method,
        m.meta.cr,
        m.meta.tire,
        m.meta.samples,
        m.meta.seed,
        m.meta.condition,
        r[2],
        r[3],
        r[0],
        r[1],
        path.display()
    )
}

/// Header of the exported snapshot CSV.
pub const EXPORT_HEADER: &str = "x,y,r,V,psi,U,a_x,delta_f,dx,dy,dr,dV,dpsi,dU,alpha_f";
/// The columns a roll plant's snapshots add to [`EXPORT_HEADER`]: the roll states and rates,
/// the LTRs and the axle-load sensitivities (the read-out fits `ltr_i (1 + kappa_i a_x)`).
pub const EXPORT_ROLL_HEADER: &str = ",phi,p,dphi,dp,ltr_front,ltr_rear,kappa_front,kappa_rear";

/// Writes the snapshot pairs (state, control, exact state derivative) and alpha_f as CSV, with
/// shortest round-trip floats; a roll plant's snapshots add their roll states, rates, LTRs and
/// axle-load sensitivities ([`EXPORT_ROLL_HEADER`]).
fn export(path: &Path, vehicle: &Vehicle, snapshots: &[Snapshot]) -> Result<()> {
    let roll = snapshots.first().is_some_and(|s| s.roll.is_some());
    write_atomically(path, |w| {
        let extra = if roll { EXPORT_ROLL_HEADER } else { "" };
        writeln!(w, "{EXPORT_HEADER}{extra}")?;
        for s in snapshots {
            let alpha = vehicle.tire_state(&s.xi, &s.u).alpha_f;
            let roll = s.roll.iter().flat_map(koopman::RollSnapshot::values);
            let fields: Vec<String> =
                s.xi.iter()
                    .chain(s.u.iter())
                    .chain(s.xi_dot.iter())
                    .chain(std::iter::once(&alpha))
                    .chain(roll)
                    .map(|v| v.to_string())
                    .collect();
            writeln!(w, "{}", fields.join(","))?;
        }
        Ok(())
    })
}
