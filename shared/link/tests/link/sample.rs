//! The shared-memory sample types: layout, names and round trips.

use iceoryx2::prelude::ZeroCopySend;
use kmpc_link::sample::{PlanSample, StateSample, LAYOUT_VERSION};
use kmpc_vehicle::plan::{Plan, MAX_PLAN_LEN};
use kmpc_vehicle::vehicle::{Control, State};
use std::mem::{align_of, size_of};

#[test]
fn type_names_carry_the_layout_version_and_no_module_path() {
    // SAFETY: type_name only returns the literal given to the derive.
    let (state, plan) = unsafe { (StateSample::type_name(), PlanSample::type_name()) };
    assert_eq!(state, format!("kmpc.StateSample.v{LAYOUT_VERSION}"));
    assert_eq!(plan, format!("kmpc.PlanSample.v{LAYOUT_VERSION}"));
}

#[test]
fn layouts_are_fixed_and_free_of_implicit_padding() {
    // 4 + 4 + 8 + 8 + 2*8 + 8 + 6*8 + 2*8 + 2*8 + 8 bytes.
    assert_eq!(size_of::<StateSample>(), 136);
    // 4 + 4 + 8 + 8 + 8 + 8 + 8 + 4 + 4 + 64*2*8 + 8 + 3*8 bytes.
    assert_eq!(size_of::<PlanSample>(), 88 + 16 * MAX_PLAN_LEN);
    assert_eq!(
        (align_of::<StateSample>(), align_of::<PlanSample>()),
        (8, 8)
    );
}

#[test]
fn samples_round_trip_states_and_plans() {
    let xi = State::from([1.0, -2.0, 0.3, -0.4, 0.05, 21.5]);
    let u = Control::new(-1.5, 0.02);
    let s = StateSample::new(7, 1.25, &xi, &u, 123_456);
    assert_eq!(
        (s.sequence, s.plant_time, s.published_ns, s.layout_version),
        (7, 1.25, 123_456, LAYOUT_VERSION)
    );
    assert_eq!((s.state(), s.applied_control()), (xi, u));
    assert!(!s.is_final());
    let last = StateSample {
        flags: StateSample::FINAL,
        ..s
    };
    assert!(last.is_final());
    // A planar sample has no roll states; the roll plant's carries them, flagged.
    assert_eq!(s.measurement().roll, None);
    assert_eq!(s.measurement().state, xi);
    let rolled = s.with_roll(Some([0.05, -0.2]));
    assert_eq!(rolled.flags, StateSample::ROLL);
    assert_eq!(rolled.measurement().roll, Some([0.05, -0.2]));
    assert!(!rolled.is_final());
    assert_eq!(s.with_roll(None), s);
    let tagged = s.in_maneuver(4, [25.0, 18.0]);
    assert_eq!((tagged.maneuver, tagged.scenario), (4, [25.0, 18.0]));
    assert_eq!((s.maneuver, tagged.sequence), (0, 7));

    let mut plan = Plan::constant(1.2, 0.1, Control::zeros());
    plan.len = 30;
    for k in 0..30 {
        plan.controls[k] = [k as f64 * 0.01, -(k as f64) * 0.001];
    }
    let p = PlanSample::new(3, 7, &plan, 0, 0.0011);
    assert_eq!((p.sequence, p.answers, p.len, p.status), (3, 7, 30, 0));
    assert!(!p.deadline_missed());
    assert!(PlanSample {
        flags: PlanSample::DEADLINE_MISSED,
        ..p
    }
    .deadline_missed());
    let back = p.plan();
    assert_eq!((back.t_start, back.dt, back.len), (1.2, 0.1, 30));
    assert_eq!(&back.controls[..30], &plan.controls[..30]);
    assert!(
        p.controls[30..].iter().all(|c| *c == [0.0, 0.0]),
        "entries past len are zero"
    );
    assert_eq!(
        back.control_at(1.2 + 0.1 * 5.5),
        Control::from(plan.controls[5])
    );
}
