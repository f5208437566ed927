//! Failure paths: each refused input gives its typed error and message, and leaves the solver
//! usable.

use kmpc_active_set::{DataError, Settings, SettingsError, SolveError, Solver, Start, Status};

const INF: f64 = f64::INFINITY;

fn two_by_two() -> Solver {
    let mut s = Solver::new(2, 1, Settings::default()).unwrap();
    s.set_hessian(&[2.0, 0.0, 0.0, 1.0]).unwrap();
    s.set_linear(&[-2.0, -1.0]).unwrap();
    s.set_rows(&[1.0, 1.0], &[-INF], &[1.0]).unwrap();
    s
}

#[test]
fn settings_are_validated() {
    let bad = |s: Settings| Solver::new(2, 1, s).unwrap_err();
    let d = Settings::default();
    let e = bad(Settings {
        primal_tol: -1.0,
        ..d
    });
    assert_eq!(
        e,
        SettingsError::NotPositive {
            field: "primal_tol",
            value: -1.0
        }
    );
    assert_eq!(
        e.to_string(),
        "setting primal_tol must be finite and positive, got -1"
    );
    assert!(matches!(
        bad(Settings {
            dual_tol: f64::NAN,
            ..d
        }),
        SettingsError::NotPositive {
            field: "dual_tol",
            ..
        }
    ));
    assert_eq!(
        bad(Settings {
            pivot_tol: 1.0,
            ..d
        }),
        SettingsError::PivotTolTooLarge(1.0)
    );
    assert_eq!(
        bad(Settings {
            proximal_eps: -1e-3,
            ..d
        }),
        SettingsError::NegativeProximalEps(-1e-3)
    );
    let e = bad(Settings { max_iter: 0, ..d });
    assert_eq!(e, SettingsError::ZeroCap { field: "max_iter" });
    assert_eq!(e.to_string(), "setting max_iter must be at least 1");
    let mut s = two_by_two();
    let e = s
        .set_settings(Settings {
            proximal_eps: 1e-3,
            ..d
        })
        .unwrap_err();
    assert_eq!(
        e,
        SettingsError::SetupOnly {
            field: "proximal_eps"
        }
    );
    assert!(s.set_settings(Settings { max_iter: 7, ..d }).is_ok());
    assert_eq!(s.settings().max_iter, 7);
}

#[test]
fn dimensions_are_checked_with_their_names() {
    let mut s = two_by_two();
    let e = s.set_hessian(&[1.0, 0.0, 1.0]).unwrap_err();
    assert_eq!(
        e,
        DataError::Dimension {
            what: "H",
            expected: 4,
            found: 3
        }
    );
    assert_eq!(e.to_string(), "H has length 3, expected 4");
    assert!(matches!(
        s.set_linear(&[1.0]),
        Err(DataError::Dimension { what: "f", .. })
    ));
    assert!(matches!(
        s.set_bounds(&[0.0; 2], &[1.0; 3]),
        Err(DataError::Dimension { what: "ub", .. })
    ));
    assert!(matches!(
        s.set_rows(&[1.0; 3], &[0.0], &[1.0]),
        Err(DataError::Dimension { what: "A", .. })
    ));
    assert!(matches!(
        s.set_row_sides(&[0.0; 2], &[1.0]),
        Err(DataError::Dimension { what: "bl", .. })
    ));
    assert!(matches!(
        s.set_hessian_factor(&[1.0; 5]),
        Err(DataError::Dimension { what: "R", .. })
    ));
    assert_eq!(
        s.solve(Start::Cold).unwrap(),
        Status::Solved,
        "still usable"
    );
}

#[test]
fn nan_inputs_are_refused_with_their_index() {
    let mut s = two_by_two();
    let e = s.set_linear(&[0.0, f64::NAN]).unwrap_err();
    assert!(matches!(
        e,
        DataError::NotFinite {
            what: "f",
            index: 1,
            ..
        }
    ));
    assert_eq!(e.to_string(), "f[1] is not finite (NaN)");
    assert!(matches!(
        s.set_hessian(&[1.0, INF, INF, 1.0]),
        Err(DataError::NotFinite {
            what: "H",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        s.set_bounds(&[0.0, f64::NAN], &[1.0, 1.0]),
        Err(DataError::NotFinite {
            what: "lb",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        s.set_rows(&[1.0, f64::NAN], &[0.0], &[1.0]),
        Err(DataError::NotFinite {
            what: "A",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        s.set_row_sides(&[0.0], &[f64::NAN]),
        Err(DataError::NotFinite {
            what: "bu",
            index: 0,
            ..
        })
    ));
    // refused before any change: the previous data are still in force
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved);
}

#[test]
fn empty_sides_name_the_index_and_keep_the_previous_data() {
    let mut s = two_by_two();
    s.set_bounds(&[0.0, 0.0], &[1.0, 1.0]).unwrap();
    let e = s.set_bounds(&[0.0, 2.0], &[1.0, 1.0]).unwrap_err();
    assert_eq!(
        e,
        DataError::InconsistentBounds {
            index: 1,
            lower: 2.0,
            upper: 1.0
        }
    );
    assert_eq!(e.to_string(), "bound 1 is empty: lb = 2 > ub = 1");
    let e = s.set_bounds(&[INF, 0.0], &[INF, 1.0]).unwrap_err();
    assert!(matches!(e, DataError::InconsistentBounds { index: 0, .. }));
    let e = s.set_row_sides(&[3.0], &[1.0]).unwrap_err();
    assert_eq!(
        e,
        DataError::InconsistentRowBounds {
            index: 0,
            lower: 3.0,
            upper: 1.0
        }
    );
    assert_eq!(e.to_string(), "row 0 is empty: bl = 3 > bu = 1");
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved);
    // min (x0-1)^2 + 1/2 (x1-1)^2, x0 + x1 <= 1, 0 <= x <= 1: previous data still in force
    let x = s.x();
    assert!(
        (x[0] + x[1] - 1.0).abs() < 1e-12 && (x[0] - 2.0 / 3.0).abs() < 1e-12,
        "{x:?}"
    );
}

#[test]
fn hessian_problems_are_refused() {
    let mut s = Solver::new(2, 0, Settings::default()).unwrap();
    assert_eq!(s.solve(Start::Cold).unwrap_err(), SolveError::NoHessian);
    assert_eq!(
        SolveError::NoHessian.to_string(),
        "no Hessian has been set: call set_hessian or set_hessian_factor first"
    );
    let e = s.set_hessian(&[1.0, 2.0, 2.0, 1.0]).unwrap_err();
    assert!(
        matches!(e, DataError::NotPositiveDefinite { column: 1, .. }),
        "{e:?}"
    );
    assert!(e
        .to_string()
        .starts_with("H + eps I is not positive definite: pivot -3 at column 1"));
    assert_eq!(s.solve(Start::Cold).unwrap_err(), SolveError::NoHessian);
    s.set_hessian(&[1.0, 0.0, 0.0, 1.0]).unwrap();
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved);
    // a factorisation that fails leaves no Hessian (the workspace holds a partial factor)
    assert!(s.set_hessian(&[1.0, 2.0, 2.0, 1.0]).is_err());
    assert_eq!(s.solve(Start::Cold).unwrap_err(), SolveError::NoHessian);
    let e = s.set_hessian_factor(&[1.0, 0.5, 0.0, 0.0]).unwrap_err();
    assert_eq!(
        e,
        DataError::BadFactor {
            index: 1,
            value: 0.0
        }
    );
}

#[test]
fn a_supplied_factor_gives_the_same_solution() {
    let mut a = two_by_two();
    a.set_bounds(&[0.0, -INF], &[INF, INF]).unwrap();
    let mut b = Solver::new(2, 1, Settings::default()).unwrap();
    // H = diag(2, 1) = R'R with R = diag(sqrt 2, 1); the lower triangle is ignored
    b.set_hessian_factor(&[2f64.sqrt(), 0.0, 99.0, 1.0])
        .unwrap();
    b.set_linear(&[-2.0, -1.0]).unwrap();
    b.set_bounds(&[0.0, -INF], &[INF, INF]).unwrap();
    b.set_rows(&[1.0, 1.0], &[-INF], &[1.0]).unwrap();
    assert_eq!(a.solve(Start::Cold).unwrap(), Status::Solved);
    assert_eq!(b.solve(Start::Cold).unwrap(), Status::Solved);
    for i in 0..2 {
        assert!((a.x()[i] - b.x()[i]).abs() < 1e-14);
    }
    assert!((a.objective() - b.objective()).abs() < 1e-14);
}
