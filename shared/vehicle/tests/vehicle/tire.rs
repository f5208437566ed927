//! Tire forces against the design's expected values (docs/vehicle-model.md).

use kmpc_vehicle::params::Params;
use kmpc_vehicle::tire::{lateral_force, linear_fy, pacejka_fy, Axle, TireKind};

fn stiffness(fz: f64) -> f64 {
    let p = Params::hmmwv().pacejka;
    let h = 1e-6;
    // Slope through the force-free point, i.e. around the slip where the offsets cancel.
    let a0 = {
        // Find the slip with zero force by bisection (the offsets S_H and S_V move it off zero).
        let (mut lo, mut hi) = (-0.05, 0.05);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if pacejka_fy(&p, mid, fz) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    (pacejka_fy(&p, a0 + h, fz) - pacejka_fy(&p, a0 - h, fz)) / (2.0 * h)
}

#[test]
fn pacejka_front_forces_at_static_load_match_design_values() {
    let params = Params::hmmwv();
    let fz = params.vehicle.fzf0;
    let f01 = pacejka_fy(&params.pacejka, 0.1, fz);
    let f02 = pacejka_fy(&params.pacejka, 0.2, fz);
    assert!((f01 - -7000.0).abs() < 150.0, "Fy(0.1) = {f01}");
    assert!((f02 - -9700.0).abs() < 150.0, "Fy(0.2) = {f02}");
}

#[test]
fn cornering_stiffness_matches_design_values() {
    let params = Params::hmmwv();
    let cf = stiffness(params.vehicle.fzf0);
    let cr = stiffness(params.vehicle.fzr0);
    assert!((cf - -83000.0).abs() < 1500.0, "front stiffness {cf}");
    assert!((cr - -77000.0).abs() < 1500.0, "rear stiffness {cr}");
}

#[test]
fn pacejka_force_is_odd_up_to_offsets_and_saturates() {
    let p = Params::hmmwv().pacejka;
    let fz = 13680.0;
    let peak = (0..=100)
        .map(|i| pacejka_fy(&p, i as f64 * 0.01, fz).abs())
        .fold(0.0, f64::max);
    let d = (p.pdy1 + p.pdy2 * (fz - p.fz0) / p.fz0) * fz;
    // The peak magnitude is bounded by D plus the vertical shift.
    assert!(peak <= d + 500.0 && peak > 0.9 * d, "peak {peak}, D {d}");
    // Positive slip gives negative force and vice versa.
    assert!(pacejka_fy(&p, 0.05, fz) < 0.0 && pacejka_fy(&p, -0.05, fz) > 0.0);
}

#[test]
fn linear_tire_is_stiffness_times_slip() {
    let params = Params::hmmwv();
    for i in -20..=20 {
        let a = i as f64 * 0.013;
        assert_eq!(linear_fy(&params.linear_tire, Axle::Front, a), -84138.0 * a);
        assert_eq!(linear_fy(&params.linear_tire, Axle::Rear, a), -78126.0 * a);
        assert_eq!(
            lateral_force(&params, TireKind::Ltf, Axle::Rear, a, 1.0),
            -78126.0 * a
        );
    }
}
