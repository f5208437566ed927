//! Fig. 2D for the scheduled KMPC (`lhs-sched`, docs/scheduled-kmpc.md): at each test point the
//! NRMSE (28) of the model the scheduled KMPC uses when the scheduling variable is that point's
//! |alpha_f|: `K(c)` with `c` from the law of eq. (29) (`[schedule]` of the default
//! configuration), the family interpolated linearly in CR between its neighbouring members.
//! The rates are linear in K, so `K(c)`'s rates are the blend of the two members' rates.

use kmpc_controller::config::ScheduleConfig;
use kmpc_controller::predict::schedule::bracket;
use kmpc_koopman::validate::{model_rates, nrmse, Binned};
use kmpc_koopman::{lhs_name, KoopmanModel, Snapshot};

/// The curve's name in `nrmse.csv` and the plots.
pub const CURVE: &str = "lhs-sched";

/// The figure beside the fixed LHS models.
pub const FIGURE: &str = "fig2d_nrmse_sched.svg";

/// The binned NRMSE of the scheduled model over `test` (`abs_alpha` its |alpha_f|).
pub fn scheduled(
    models: &[(String, KoopmanModel)],
    test: &[Snapshot],
    abs_alpha: &[f64],
    ranges: &[f64; 6],
    schedule: &ScheduleConfig,
    bins: usize,
    width: f64,
) -> Binned {
    let crs = schedule.family();
    let family: Vec<&KoopmanModel> = crs
        .iter()
        .map(|&cr| {
            let name = lhs_name(cr).expect("the schedule's family is shipped");
            &models
                .iter()
                .find(|(n, _)| n == name)
                .expect("every shipped model is loaded")
                .1
        })
        .collect();
    blended_nrmse(test, abs_alpha, ranges, bins, width, |a| {
        let (i, w) = bracket(&crs, schedule.cr_of(a));
        (
            family[i],
            family.get(i + 1).copied().unwrap_or(family[i]),
            w,
        )
    })
}

/// The binned NRMSE over `test` of the model that `pick` gives for each point's |alpha_f|:
/// `(K_a, K_b, w)` stands for `(1 - w) K_a + w K_b`. The rates are linear in K, so that model's
/// rates are the blend of the two models' rates (the second is not evaluated when `w` is 0).
pub fn blended_nrmse<'m>(
    test: &[Snapshot],
    abs_alpha: &[f64],
    ranges: &[f64; 6],
    bins: usize,
    width: f64,
    pick: impl Fn(f64) -> (&'m KoopmanModel, &'m KoopmanModel, f64),
) -> Binned {
    let mut out = Binned::new(bins, width);
    for (s, &a) in test.iter().zip(abs_alpha) {
        let (lo, hi, w) = pick(a);
        let mut rates = model_rates(lo, &s.xi, &s.u);
        if w > 0.0 {
            rates = rates * (1.0 - w) + model_rates(hi, &s.xi, &s.u) * w;
        }
        out.add(a, nrmse(s, &rates, ranges));
    }
    out
}
