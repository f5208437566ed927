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
    let mut out = Binned::new(bins, width);
    for (s, &a) in test.iter().zip(abs_alpha) {
        let (i, w) = bracket(&crs, schedule.cr_of(a));
        let mut rates = model_rates(family[i], &s.xi, &s.u);
        if w > 0.0 {
            rates = rates * (1.0 - w) + model_rates(family[i + 1], &s.xi, &s.u) * w;
        }
        out.add(a, nrmse(s, &rates, ranges));
    }
    out
}
