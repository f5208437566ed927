//! EDMD recovers a system that is exactly representable in the degree-4 bilinear basis.

use kmpc_koopman::basis::{MonomialBasis, TrainingBox, LIFTED_STATES, NS, PHI0};
use kmpc_koopman::validate::model_rates;
use kmpc_koopman::{edmd, Method, Snapshot, TrainSpec};
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, X, Y};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A bilinear system in the scaled coordinates s: s' = M s + (e_a + F_a s) a_x + (e_d + F_d s)
/// delta, with x' and y' polynomials of degree <= 4 in s (plus a bilinear term). Every monomial's
/// derivative stays in span{Phi, Phi a_x, Phi delta}, so EDMD must recover it exactly.
struct Poly {
    m: [[f64; NS]; NS],
    ea: [f64; NS],
    fa: [[f64; NS]; NS],
    ed: [f64; NS],
    fd: [[f64; NS]; NS],
}

impl Poly {
    fn random(rng: &mut ChaCha8Rng) -> Self {
        let mut mat =
            || std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)));
        let (m, fa, fd) = (mat(), mat(), mat());
        let ea = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let ed = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        Self { m, ea, fa, ed, fd }
    }

    fn rates(&self, basis: &MonomialBasis, xi: &State, u: &Control) -> State {
        let s = basis.scaled(xi);
        let mut out = State::zeros();
        for k in 0..NS {
            let mut sd = self.ea[k] * u[0] + self.ed[k] * u[1];
            for (j, sj) in s.iter().enumerate() {
                sd += self.m[k][j] * sj + (self.fa[k][j] * u[0] + self.fd[k][j] * u[1]) * sj;
            }
            out[LIFTED_STATES[k]] = sd * basis.scaling.half_width(k);
        }
        out[X] = 20.0 + 3.0 * s[3] - 0.5 * s[1] * s[2]
            + 0.1 * s[2] * s[2] * s[3] * s[3]
            + 0.2 * u[0] * s[0];
        out[Y] = 1.0 + 2.0 * s[2] * s[3] - 0.3 * s[1].powi(3) + 0.05 * u[1] * s[1] * s[3];
        out
    }
}

#[test]
fn edmd_recovers_an_exactly_representable_system() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let bx = TrainingBox::standard();
    let basis = MonomialBasis::new(bx);
    let sys = Poly::random(&mut rng);
    let draw = |rng: &mut ChaCha8Rng| {
        let mut xi = State::zeros();
        for (k, &i) in LIFTED_STATES.iter().enumerate() {
            xi[i] = rng.random_range(bx.lo[k]..bx.hi[k]);
        }
        (
            xi,
            Control::new(rng.random_range(-4.0..1.5), rng.random_range(-0.5..0.5)),
        )
    };
    let snapshots: Vec<Snapshot> = (0..800)
        .map(|_| {
            let (xi, u) = draw(&mut rng);
            Snapshot {
                xi,
                u,
                xi_dot: sys.rates(&basis, &xi, &u),
                roll: None,
            }
        })
        .collect();
    let mut spec = TrainSpec::standard("lhs-cr100").unwrap();
    spec.method = Method::External;
    spec.tire = TireKind::Ntf;
    let model = edmd::fit(&basis, &snapshots, 0.0, spec.meta(), &mut |_| {}).unwrap();
    assert!(model.meta.condition.is_finite() && model.meta.condition > 1.0);
    // Rates at fresh points agree to near machine precision.
    for _ in 0..200 {
        let (xi, u) = draw(&mut rng);
        let (truth, fitted) = (sys.rates(&basis, &xi, &u), model_rates(&model, &xi, &u));
        for k in 0..6 {
            let err = (truth[k] - fitted[k]).abs();
            assert!(
                err < 1e-10 * (1.0 + truth[k].abs()),
                "state {k}: {} vs {}",
                truth[k],
                fitted[k]
            );
        }
    }
    // The linear part of the s-dynamics appears verbatim in A, B and N.
    for k in 0..NS {
        let row = PHI0 + basis.linear_term(k);
        for j in 0..NS {
            let col = PHI0 + basis.linear_term(j);
            assert!((model.a[(row, col)] - sys.m[k][j]).abs() < 1e-11);
            assert!((model.n[col][(row, 0)] - sys.fa[k][j]).abs() < 1e-11);
            assert!((model.n[col][(row, 1)] - sys.fd[k][j]).abs() < 1e-11);
        }
        assert!((model.b[(row, 0)] - sys.ea[k]).abs() < 1e-11);
        assert!((model.b[(row, 1)] - sys.ed[k]).abs() < 1e-11);
    }
    // The constant's row and N are zero, and x, y are not regressors.
    assert!(model.a.row(PHI0).iter().all(|v| *v == 0.0));
    assert!(model.n[PHI0].iter().all(|v| *v == 0.0));
    assert!(model
        .a
        .column(0)
        .iter()
        .chain(model.a.column(1).iter())
        .all(|v| *v == 0.0));
}

#[test]
fn rank_deficient_data_are_refused() {
    let basis = MonomialBasis::new(TrainingBox::standard());
    let xi = State::from([0.0, 0.0, 0.1, 0.2, 0.1, 20.0]);
    let s = Snapshot {
        xi,
        u: Control::new(0.5, 0.1),
        xi_dot: State::zeros(),
        roll: None,
    };
    let spec = TrainSpec::standard("lhs-cr100").unwrap();
    let err = edmd::fit(&basis, &vec![s; 500], 0.0, spec.meta(), &mut |_| {}).unwrap_err();
    assert!(matches!(err, edmd::FitError::Singular { .. }), "{err}");
    let err = edmd::fit(&basis, &[], 0.0, spec.meta(), &mut |_| {}).unwrap_err();
    assert_eq!(err, edmd::FitError::NoSamples);
}
