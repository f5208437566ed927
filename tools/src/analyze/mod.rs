//! `kmpc analyze`: the modelling study of Fig. 2 (alpha_f distributions of the training sets,
//! NRMSE of eq. (28) binned by |alpha_f| on a common held-out test set, the alpha_f of the error
//! minimum per CR, the interpolated model of eq. (29), the scheduled KMPC's model ([`sched`])) and
//! a multi-step validation of the linearised bilinear model (17), discretised exactly, against
//! the RK4 plant; for the roll plant's models the multi-step roll and LTR error ([`roll`]).

mod multistep;
mod roll;
mod sched;

use crate::output::write_atomically;
use crate::plot::{line_plot, Axes, Series};
use anyhow::{bail, Context, Result};
use clap::Args;
use kmpc_koopman::validate::{alpha_of_minimum, binned_nrmse, rate_ranges, Binned};
use kmpc_koopman::{
    file, standard_model, KoopmanModel, Method, Snapshot, TrainSpec, STANDARD_NAMES,
};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::Vehicle;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The paper's LHS error minima (Sec. V-A) for CR 40, 70, 100 %.
const PAPER_LHS_MINIMA: [(f64, f64); 3] = [(40.0, 0.10), (70.0, 0.18), (100.0, 0.24)];

/// Options of `kmpc analyze`.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// Directory holding the standard models (<name>.kmodel); the compiled-in models (or
    /// `$KMPC_MODELS`) when absent.
    #[arg(long, value_name = "DIR")]
    pub models_dir: Option<PathBuf>,
    /// Output directory for the CSV and SVG files.
    #[arg(long, value_name = "DIR", default_value = "out/analyze")]
    pub out_dir: PathBuf,
    /// Size of the held-out test set (one third each LHS, OL1 and OL2 at CR 100 %).
    #[arg(long, default_value_t = 30_000)]
    pub test_samples: usize,
    /// Seed of the test set and of the multi-step starts (must differ from the training seed).
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
    /// Width of the |alpha_f| bins [rad].
    #[arg(long, default_value_t = 0.02)]
    pub bin_width: f64,
    /// Largest |alpha_f| binned [rad].
    #[arg(long, default_value_t = 0.6)]
    pub alpha_max: f64,
    /// Number of starting states of the multi-step validation.
    #[arg(long, default_value_t = 200)]
    pub starts: usize,
    /// CR values [%] of the extra LHS models trained for Fig. 2E (alpha_f,mean and alpha_f,min
    /// against CR).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "20,30,40,50,60,70,80,90,100"
    )]
    pub sweep_cr: Vec<f64>,
    /// Snapshots per extra LHS model of the Fig. 2E sweep.
    #[arg(long, default_value_t = 30_000)]
    pub sweep_samples: usize,
    /// Parameter file (TOML); the built-in HMMWV set when absent (the roll models are checked
    /// on the roll plant of their own sets).
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// Only the roll models' multi-step roll and LTR error (`roll_multistep.csv`, issue #21).
    #[arg(long)]
    pub roll_only: bool,
}

/// The "intersection" curve of Fig. 2D: per bin the lowest mean NRMSE of the given curves
/// (switching to the best model for each |alpha_f|). All curves share the test set's counts.
fn intersection(curves: &[&Binned]) -> Binned {
    let mut out = curves[0].clone();
    for i in 0..out.count.len() {
        let best = curves
            .iter()
            .map(|b| b.sum[i])
            .fold(f64::INFINITY, f64::min);
        out.sum[i] = best;
    }
    out
}

/// Fig. 2E: LHS models at the CR values of `--sweep-cr`, trained on the fly; alpha_f,mean of
/// each training set and alpha_f,min of its NRMSE curve on the common test set.
fn cr_sweep(
    args: &AnalyzeArgs,
    params: &Params,
    test: &[Snapshot],
    abs_alpha: &[f64],
    ranges: &[f64; 6],
    bins: usize,
) -> Result<()> {
    let mut csv = String::from("cr,alpha_f_mean_train,alpha_f_min\n");
    let (mut means, mut minima) = (Vec::new(), Vec::new());
    for &cr in &args.sweep_cr {
        let mut spec = TrainSpec::standard("lhs-cr100").expect("standard");
        spec.cr = cr;
        spec.samples = args.sweep_samples;
        if let Err(reason) = spec.validate() {
            bail!("--sweep-cr {cr}: {reason}");
        }
        let snaps = spec.snapshots(params);
        let vehicle = Vehicle::new(*params, spec.tire);
        let mean = snaps
            .iter()
            .map(|s| vehicle.tire_state(&s.xi, &s.u).alpha_f.abs())
            .sum::<f64>()
            / snaps.len() as f64;
        let model = kmpc_koopman::fit_spec(&spec, &snaps, &mut |_| {})?;
        let curve = binned_nrmse(&model, test, abs_alpha, ranges, bins, args.bin_width);
        let amin = alpha_of_minimum(&curve.means(30), args.bin_width);
        writeln!(
            csv,
            "{cr},{mean:.4},{}",
            amin.map(|a| format!("{a:.4}")).unwrap_or_default()
        )?;
        means.push((cr, mean));
        if let Some(a) = amin {
            minima.push((cr, a));
        }
    }
    write_atomically(&args.out_dir.join("fig2e_alpha_vs_cr.csv"), |w| {
        Ok(w.write_all(csv.as_bytes())?)
    })?;
    let mut series = vec![
        Series {
            label: "alpha_f,mean (training set)".into(),
            points: means,
        },
        Series {
            label: "alpha_f,min (NRMSE minimum)".into(),
            points: minima,
        },
    ];
    series.push(Series {
        label: "paper alpha_f,min".into(),
        points: PAPER_LHS_MINIMA.to_vec(),
    });
    let axes = Axes {
        title: "Fig. 2E: alpha_f,mean and alpha_f,min of LHS models vs CR",
        x_label: "CR [%]",
        y_label: "|alpha_f| [rad]",
        log_x: false,
        log_y: false,
    };
    line_plot(&args.out_dir.join("fig2e_alpha_vs_cr.svg"), &axes, &series)?;
    Ok(())
}

/// Runs `kmpc analyze`.
pub fn run(args: &AnalyzeArgs) -> Result<()> {
    if !(args.bin_width > 0.0 && args.alpha_max > args.bin_width) {
        bail!("--bin-width must be > 0 and below --alpha-max");
    }
    if args.test_samples < 300 || args.starts == 0 {
        bail!("--test-samples must be >= 300 and --starts >= 1");
    }
    let params = Params::load_or_builtin(args.params.as_deref())?;
    if args.roll_only {
        return run_roll_only(args);
    }
    let models = load_models(args.models_dir.as_deref())?;
    let roll_models = roll::load(args.models_dir.as_deref())?;
    if models.iter().any(|(_, m)| m.meta.seed == args.seed) {
        bail!(
            "--seed {} equals a training seed; the test set must be held out",
            args.seed
        );
    }
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("cannot create --out-dir {}", args.out_dir.display()))?;
    let ntf = Vehicle::new(params, TireKind::Ntf);
    let bins = (args.alpha_max / args.bin_width).round() as usize;
    let out = |name: &str| args.out_dir.join(name);

    histograms(
        &models,
        &params,
        args.bin_width,
        &out("alpha_hist.csv"),
        &args.out_dir,
    )?;
    let test = test_set(&params, args.test_samples, args.seed);
    let abs_alpha: Vec<f64> = test
        .iter()
        .map(|s| ntf.tire_state(&s.xi, &s.u).alpha_f.abs())
        .collect();
    let ranges = rate_ranges(&test);
    let mut curves: Vec<(String, Binned)> = models
        .iter()
        .map(|(n, m)| {
            (
                n.clone(),
                binned_nrmse(m, &test, &abs_alpha, &ranges, bins, args.bin_width),
            )
        })
        .collect();
    let min_count = 30;
    let minimum = |b: &Binned| alpha_of_minimum(&b.means(min_count), args.bin_width);
    let find = |name: &str| {
        curves
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b)
            .expect("standard")
    };
    let intersection = intersection(&["lhs-cr40", "lhs-cr70", "lhs-cr100"].map(find));
    let (a_lo, a_hi) = (minimum(find("lhs-cr40")), minimum(find("lhs-cr100")));
    if let (Some(a_lo), Some(a_hi)) = (a_lo, a_hi) {
        if a_hi > a_lo {
            curves.push((
                "lhs-interpolated".into(),
                interpolated(
                    &models,
                    &test,
                    &abs_alpha,
                    &ranges,
                    (a_lo, a_hi),
                    bins,
                    args.bin_width,
                ),
            ));
        }
    }
    curves.push(("lhs-intersection".into(), intersection));
    let schedule = kmpc_controller::config::MpcConfig::default().schedule;
    curves.push((
        sched::CURVE.into(),
        sched::scheduled(
            &models,
            &test,
            &abs_alpha,
            &ranges,
            &schedule,
            bins,
            args.bin_width,
        ),
    ));
    write_nrmse(&curves, min_count, &out("nrmse.csv"))?;
    let report = write_minima(
        &models,
        &curves,
        &params,
        min_count,
        args.bin_width,
        &out("minima.csv"),
    )?;
    print!("{report}");
    plot_nrmse(&curves, min_count, &args.out_dir)?;
    cr_sweep(args, &params, &test, &abs_alpha, &ranges, bins)?;
    multistep::multistep(
        &models,
        &params,
        args.starts,
        args.seed,
        &out("multistep.csv"),
    )?;
    roll::multistep(
        &roll_models,
        args.starts,
        args.seed,
        &out("roll_multistep.csv"),
    )?;
    println!("wrote {}", args.out_dir.display());
    Ok(())
}

/// `kmpc analyze --roll-only`: the roll models' multi-step roll and LTR error alone.
fn run_roll_only(args: &AnalyzeArgs) -> Result<()> {
    let roll_models = roll::load(args.models_dir.as_deref())?;
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("cannot create --out-dir {}", args.out_dir.display()))?;
    let path = args.out_dir.join("roll_multistep.csv");
    roll::multistep(&roll_models, args.starts, args.seed, &path)?;
    println!("wrote {}", args.out_dir.display());
    Ok(())
}

/// The standard planar models, from `dir` when given (as `<name>.kmodel`), else the shipped ones.
fn load_models(dir: Option<&Path>) -> Result<Vec<(String, KoopmanModel)>> {
    STANDARD_NAMES
        .iter()
        .map(|n| {
            let model = match dir {
                Some(dir) => file::load(&dir.join(format!("{n}.kmodel")))?,
                None => standard_model(n)?,
            };
            Ok((n.to_string(), model))
        })
        .collect::<Result<_>>()
        .context("kmpc analyze needs the standard models (ship them or run `kmpc train --all`)")
}

/// The common held-out test set: one third each LHS, OL1 and OL2 at CR 100 % on the ntf vehicle.
fn test_set(params: &Params, n: usize, seed: u64) -> Vec<Snapshot> {
    [Method::Lhs, Method::Ol1, Method::Ol2]
        .iter()
        .flat_map(|&method| {
            let mut spec = TrainSpec::standard("lhs-cr100").expect("standard");
            spec.method = method;
            spec.samples = n / 3;
            spec.seed = seed;
            spec.snapshots(params)
        })
        .collect()
}

/// Fig. 2A-B: signed alpha_f histograms (probability density) of each model's training set,
/// regenerated from its metadata.
fn histograms(
    models: &[(String, KoopmanModel)],
    params: &Params,
    width: f64,
    csv: &Path,
    dir: &Path,
) -> Result<()> {
    let half = (1.0 / width).round() as usize; // bins over [-1, 1] rad
    let mut dens: Vec<(String, Vec<f64>)> = Vec::new();
    for (name, m) in models {
        let spec = TrainSpec {
            method: m.meta.method,
            cr: m.meta.cr,
            samples: m.meta.samples,
            seed: m.meta.seed,
            tire: m.meta.tire,
            ridge: m.meta.ridge,
            training_box: m.meta.training_box,
            roll: None,
        };
        let vehicle = Vehicle::new(*params, spec.tire);
        let mut h = vec![0.0; 2 * half];
        let snaps = spec.snapshots(params);
        for s in &snaps {
            let a = vehicle.tire_state(&s.xi, &s.u).alpha_f;
            let i = ((a + 1.0) / width).floor();
            if i >= 0.0 && (i as usize) < h.len() {
                h[i as usize] += 1.0 / (snaps.len() as f64 * width);
            }
        }
        dens.push((name.clone(), h));
    }
    let center = |i: usize| -1.0 + (i as f64 + 0.5) * width;
    let mut text = String::from("alpha_f");
    for (n, _) in &dens {
        write!(text, ",{n}")?;
    }
    text.push('\n');
    for i in 0..2 * half {
        write!(text, "{:.4}", center(i))?;
        for (_, h) in &dens {
            write!(text, ",{}", h[i])?;
        }
        text.push('\n');
    }
    write_atomically(csv, |w| Ok(w.write_all(text.as_bytes())?))?;
    for (file, prefix, title) in [
        (
            "fig2a_alpha_hist_ol.svg",
            "ol",
            "Fig. 2A: alpha_f distribution, OL1/OL2 training sets",
        ),
        (
            "fig2b_alpha_hist_lhs.svg",
            "lhs",
            "Fig. 2B: alpha_f distribution, LHS training sets",
        ),
    ] {
        let series: Vec<Series> = dens
            .iter()
            .filter(|(n, _)| n.starts_with(prefix))
            .map(|(n, h)| Series {
                label: n.clone(),
                points: (0..h.len()).map(|i| (center(i), h[i])).collect(),
            })
            .collect();
        let axes = Axes {
            title,
            x_label: "alpha_f [rad]",
            y_label: "probability density [1/rad]",
            log_x: false,
            log_y: false,
        };
        line_plot(&dir.join(file), &axes, &series)?;
    }
    Ok(())
}

/// The interpolated model of eq. (29) between lhs-cr40 (L) and lhs-cr100 (U): at each test
/// point w = clamp((|alpha_f| - a_L) / (a_U - a_L), 0, 1). Since the rates are linear in K,
/// the blended model's rates are the blend of the two models' rates.
fn interpolated(
    models: &[(String, KoopmanModel)],
    test: &[Snapshot],
    abs_alpha: &[f64],
    ranges: &[f64; 6],
    (a_lo, a_hi): (f64, f64),
    bins: usize,
    width: f64,
) -> Binned {
    let get = |name: &str| &models.iter().find(|(n, _)| n == name).expect("standard").1;
    let (lo, hi) = (get("lhs-cr40"), get("lhs-cr100"));
    sched::blended_nrmse(test, abs_alpha, ranges, bins, width, |a| {
        (lo, hi, ((a - a_lo) / (a_hi - a_lo)).clamp(0.0, 1.0))
    })
}

/// nrmse.csv: per |alpha_f| bin the test-point count and each model's mean NRMSE (28).
fn write_nrmse(curves: &[(String, Binned)], min_count: usize, path: &Path) -> Result<()> {
    let mut text = String::from("alpha_f,count");
    for (n, _) in curves {
        write!(text, ",{n}")?;
    }
    text.push('\n');
    let first = &curves[0].1;
    let means: Vec<Vec<Option<f64>>> = curves.iter().map(|(_, b)| b.means(min_count)).collect();
    for i in 0..first.count.len() {
        write!(text, "{:.4},{}", first.center(i), first.count[i])?;
        for m in &means {
            match m[i] {
                Some(v) => write!(text, ",{v}")?,
                None => text.push(','),
            }
        }
        text.push('\n');
    }
    write_atomically(path, |w| Ok(w.write_all(text.as_bytes())?))
}

/// minima.csv and the printed table: alpha_f,mean (mean |alpha_f| of the training set) and
/// alpha_f,min per model, beside the paper's LHS values.
fn write_minima(
    models: &[(String, KoopmanModel)],
    curves: &[(String, Binned)],
    params: &Params,
    min_count: usize,
    width: f64,
    path: &Path,
) -> Result<String> {
    let mut csv = String::from(
        "model,method,cr,alpha_f_mean_train,alpha_f_min,paper_alpha_f_min,min_nrmse\n",
    );
    let mut report = String::from("model        alpha_f,mean  alpha_f,min  paper   min NRMSE\n");
    for (name, b) in curves {
        let means = b.means(min_count);
        let amin = alpha_of_minimum(&means, width);
        let nmin = amin.and_then(|a| means[(a / width) as usize]);
        let (method, cr, mean) = match models.iter().find(|(n, _)| n == name) {
            Some((_, m)) => {
                let spec = TrainSpec {
                    method: m.meta.method,
                    cr: m.meta.cr,
                    samples: m.meta.samples.min(20_000),
                    seed: m.meta.seed,
                    tire: m.meta.tire,
                    ridge: m.meta.ridge,
                    training_box: m.meta.training_box,
                    roll: None,
                };
                let v = Vehicle::new(*params, spec.tire);
                let s = spec.snapshots(params);
                let mean = s
                    .iter()
                    .map(|p| v.tire_state(&p.xi, &p.u).alpha_f.abs())
                    .sum::<f64>()
                    / s.len() as f64;
                (m.meta.method.to_string(), m.meta.cr.to_string(), Some(mean))
            }
            None => ("interpolated".into(), String::new(), None),
        };
        let paper = PAPER_LHS_MINIMA
            .iter()
            .find(|(c, _)| method == "lhs" && cr == c.to_string() && !name.starts_with("ltf"))
            .map(|p| p.1);
        let opt = |v: Option<f64>| v.map(|v| format!("{v:.4}")).unwrap_or_default();
        writeln!(
            csv,
            "{name},{method},{cr},{},{},{},{}",
            opt(mean),
            opt(amin),
            opt(paper),
            nmin.map(|v| format!("{v:.4e}")).unwrap_or_default()
        )?;
        writeln!(
            report,
            "{name:<14} {:>10} {:>11} {:>7} {:>11}",
            opt(mean),
            opt(amin),
            opt(paper),
            nmin.map(|v| format!("{v:.3e}")).unwrap_or_default()
        )?;
    }
    write_atomically(path, |w| Ok(w.write_all(csv.as_bytes())?))?;
    Ok(report)
}

/// Fig. 2C-D: NRMSE curves (log scale) for the open-loop and the LHS models (the paper's three
/// CRs and eq. (29)), and Fig. 2D for the scheduled KMPC beside every shipped LHS model.
fn plot_nrmse(curves: &[(String, Binned)], min_count: usize, dir: &Path) -> Result<()> {
    let series = |pred: &dyn Fn(&str) -> bool| -> Vec<Series> {
        curves
            .iter()
            .filter(|(n, _)| pred(n))
            .map(|(n, b)| Series {
                label: n.clone(),
                points: b
                    .means(min_count)
                    .iter()
                    .enumerate()
                    .filter_map(|(i, m)| m.map(|m| (b.center(i), m)))
                    .collect(),
            })
            .collect()
    };
    let axes = |title| Axes {
        title,
        x_label: "|alpha_f| [rad]",
        y_label: "NRMSE, eq. (28)",
        log_x: false,
        log_y: true,
    };
    line_plot(
        &dir.join("fig2c_nrmse_ol.svg"),
        &axes("Fig. 2C: NRMSE vs |alpha_f|, OL1/OL2"),
        &series(&|n| n.starts_with("ol")),
    )?;
    line_plot(
        &dir.join("fig2d_nrmse_lhs.svg"),
        &axes("Fig. 2D: NRMSE vs |alpha_f|, LHS and eq. (29)"),
        &series(&|n| {
            ["lhs-cr40", "lhs-cr70", "lhs-cr100"].contains(&n)
                || n == "lhs-interpolated"
                || n == "lhs-intersection"
        }),
    )?;
    line_plot(
        &dir.join(sched::FIGURE),
        &axes("Fig. 2D, scheduled: NRMSE of the model lhs-sched uses vs |alpha_f|"),
        &series(&|n| n.starts_with("lhs-cr") || n == sched::CURVE),
    )?;
    Ok(())
}
