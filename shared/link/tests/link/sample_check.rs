//! Received-sample validation: valid streams pass, every kind of bad sample (NaN, infinity, huge
//! values, replayed or out-of-order sequence numbers, a wrong layout version, time going
//! backwards, a plan answering an unpublished state) is rejected and counted, and a sequence gap
//! is counted as lost samples and resynchronised; a new maneuver may restart plant time, an old
//! one may not come back.

use kmpc_link::sample::{PlanSample, StateSample, LAYOUT_VERSION};
use kmpc_link::sample_check::{PlanSampleCheck, Rejection, StateSampleCheck};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::vehicle::{Control, State};
use proptest::prelude::*;

fn state(seq: u64, t: f64) -> StateSample {
    let xi = State::from([10.0 * t, 0.3, 0.1, -0.2, 0.05, 20.0]);
    StateSample::new(seq, t, &xi, &Control::new(-1.0, 0.02), 0)
}

/// A 30-step plan at `t` (braking and steering within the limits).
fn plan(seq: u64, answers: u64, t: f64) -> PlanSample {
    let mut p = Plan::constant(t, 0.1, Control::new(-2.0, 0.1));
    p.len = 30;
    for k in 0..30 {
        p.controls[k] = [-2.0 + 0.05 * k as f64, 0.1 - 0.01 * k as f64];
    }
    PlanSample::new(seq, answers, &p, 0, 1e-3)
}

fn plan_check() -> PlanSampleCheck {
    PlanSampleCheck::new(Params::hmmwv().actuator)
}

proptest! {
    #[test]
    fn valid_streams_pass(start in 0u64..1000, n in 1usize..200, dt in 1e-3f64..0.5) {
        let mut states = StateSampleCheck::new();
        let mut plans = plan_check();
        for i in 0..n as u64 {
            let t = i as f64 * dt;
            prop_assert_eq!(states.accept(&state(start + i, t)), Ok(()));
            prop_assert_eq!(plans.accept(&plan(start + i, start + i, t), start + i), Ok(()));
        }
        prop_assert_eq!(states.order.rejected.total() + plans.order.rejected.total(), 0);
    }

    #[test]
    fn any_non_finite_or_huge_state_value_is_rejected(
        field in 0usize..6,
        bad in prop_oneof![
            Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(1e300), Just(-1e12)
        ],
    ) {
        let mut check = StateSampleCheck::new();
        check.accept(&state(1, 0.0)).unwrap();
        let mut s = state(2, 0.1);
        s.state[field] = bad;
        let err = check.accept(&s).unwrap_err();
        prop_assert!(matches!(err, Rejection::NotFinite { .. } | Rejection::OutOfRange { .. }), "{err}");
        prop_assert_eq!(check.order.rejected.total(), 1);
        // It came in order, so it used up sequence 2: sequence 3 follows without a gap, and a
        // second sample numbered 2 is a replay.
        prop_assert_eq!(check.accept(&state(3, 0.2)), Ok(()));
        let replay = check.accept(&state(2, 0.1));
        prop_assert!(
            matches!(replay, Err(Rejection::SequenceNotIncreasing { .. })),
            "{:?}",
            replay
        );
        prop_assert_eq!(check.order.lost, 0);
    }

    #[test]
    fn any_bad_plan_control_is_rejected(
        k in 0usize..30,
        column in 0usize..2,
        bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(1e9), Just(-50.0), Just(0.9)],
    ) {
        let mut check = plan_check();
        let mut p = plan(1, 1, 0.0);
        p.controls[k][column] = bad;
        // delta 0.9 rad is past the steering limit; a_x 0.9 is fine, so skip that one.
        prop_assume!(!(column == 0 && bad == 0.9));
        prop_assert!(check.accept(&p, 1).is_err());
        prop_assert_eq!(check.order.rejected.total(), 1);
        // Entries past `len` are not part of the plan and are not looked at.
        // (The rejected plan used up sequence 1, so this one is number 2.)
        let mut short = plan(2, 1, 0.0);
        short.len = k as u32;
        short.controls[k][column] = bad;
        prop_assume!(k >= 1);
        prop_assert_eq!(check.accept(&short, 1), Ok(()));
    }
}

#[test]
fn replayed_out_of_order_and_gapped_sequences() {
    let mut check = StateSampleCheck::new();
    for i in 1..=5 {
        check.accept(&state(i, i as f64 * 0.1)).unwrap();
    }
    assert_eq!(
        check.accept(&state(5, 0.5)),
        Err(Rejection::SequenceNotIncreasing {
            sequence: 5,
            last: 5
        })
    );
    assert_eq!(
        check.accept(&state(3, 0.3)),
        Err(Rejection::SequenceNotIncreasing {
            sequence: 3,
            last: 5
        })
    );
    let gap = check.accept(&state(9, 0.9)).unwrap_err();
    assert_eq!(
        gap,
        Rejection::SequenceGap {
            sequence: 9,
            last: 5
        }
    );
    assert_eq!(gap.to_string(), "sequence 9 after 5: 3 samples lost");
    assert_eq!(check.order.lost, 3);
    check.accept(&state(10, 1.0)).unwrap();
    let counts = check.order.rejected.tagged();
    assert_eq!(counts[3], ("sequence", 2));
    assert_eq!(counts[4], ("gap", 1));
    assert_eq!(check.order.rejected.total(), 3);
}

#[test]
fn wrong_version_time_backwards_and_unknown_answers() {
    let mut states = StateSampleCheck::new();
    let mut s = state(1, 0.0);
    s.layout_version = LAYOUT_VERSION + 1;
    let err = states.accept(&s).unwrap_err();
    assert_eq!(
        err,
        Rejection::LayoutVersion {
            found: LAYOUT_VERSION + 1
        }
    );
    assert!(err.to_string().contains("this build reads"));
    states.accept(&state(1, 0.5)).unwrap();
    assert!(matches!(
        states.accept(&state(2, 0.4)),
        Err(Rejection::TimeBackwards { .. })
    ));
    let mut speed = state(2, 0.6);
    speed.state[5] = -1.0;
    assert!(matches!(
        states.accept(&speed),
        Err(Rejection::OutOfRange { field: "U", .. })
    ));

    let mut plans = plan_check();
    assert_eq!(
        plans.accept(&plan(1, 7, 0.0), 6),
        Err(Rejection::AnswersUnknownState {
            answers: 7,
            published: 6
        })
    );
    let mut long = plan(1, 1, 0.0);
    long.len = 1000;
    assert!(matches!(
        plans.accept(&long, 1),
        Err(Rejection::OutOfRange { field: "len", .. })
    ));
    let mut status = plan(1, 1, 0.0);
    status.status = 9;
    assert!(plans.accept(&status, 1).is_err());
    // The first rejected plan used up sequence 1 (the others were not in order).
    plans.accept(&plan(2, 1, 0.5), 1).unwrap();
    assert!(matches!(
        plans.accept(&plan(3, 2, 0.4), 2),
        Err(Rejection::TimeBackwards { .. })
    ));
    assert_eq!(plans.order.rejected.total(), 4);
}

#[test]
fn a_new_maneuver_restarts_time_and_an_old_one_is_rejected() {
    let mut states = StateSampleCheck::new();
    let mut plans = plan_check();
    let in_maneuver =
        |seq: u64, t: f64, m: u64| state(seq, t).in_maneuver(m, [20.0, 15.0 + m as f64]);
    let plan_in = |seq: u64, t: f64, m: u64| PlanSample {
        maneuver: m,
        ..plan(seq, seq, t)
    };
    // Maneuver 0 runs to 4.9 s, maneuver 1 starts again at 0 s: nothing rejected, nothing lost.
    for (i, (t, m)) in [(4.8, 0), (4.9, 0), (0.0, 1), (0.1, 1), (0.0, 2)]
        .into_iter()
        .enumerate()
    {
        let seq = 10 + i as u64;
        assert_eq!(
            states.accept(&in_maneuver(seq, t, m)),
            Ok(()),
            "state {seq}"
        );
        assert_eq!(plans.accept(&plan_in(seq, t, m), seq), Ok(()), "plan {seq}");
    }
    // Within a maneuver time still may not go back.
    assert_eq!(states.accept(&in_maneuver(15, 3.0, 2)), Ok(()));
    assert!(matches!(
        states.accept(&in_maneuver(16, 2.0, 2)),
        Err(Rejection::TimeBackwards { .. })
    ));
    // A sample of an earlier maneuver (in sequence order) is rejected and counted.
    let back = states.accept(&in_maneuver(16, 5.0, 1)).unwrap_err();
    assert_eq!(
        back,
        Rejection::ManeuverBackwards {
            maneuver: 1,
            last: 2
        }
    );
    assert_eq!(back.tag(), "maneuver");
    assert_eq!(
        plans.accept(&plan_in(15, 0.2, 1), 15),
        Err(Rejection::ManeuverBackwards {
            maneuver: 1,
            last: 2
        })
    );
    assert_eq!((states.order.rejected.total(), states.order.lost), (2, 0));
    assert_eq!(states.order.rejected.tagged()[7], ("maneuver", 1));
    // A corrupt scenario in the sample is rejected like any other value.
    let mut bad = in_maneuver(16, 3.5, 2);
    bad.scenario[1] = f64::NAN;
    assert_eq!(
        states.accept(&bad),
        Err(Rejection::NotFinite { field: "U0" })
    );
    // So are corrupt roll states.
    let bad = in_maneuver(16, 3.5, 2).with_roll(Some([f64::NAN, 0.0]));
    assert_eq!(
        states.accept(&bad),
        Err(Rejection::NotFinite { field: "phi" })
    );
    let bad = in_maneuver(16, 3.5, 2).with_roll(Some([0.1, 80.0]));
    assert!(
        matches!(
            states.accept(&bad),
            Err(Rejection::OutOfRange { field: "p", .. })
        ),
        "a roll rate of 80 rad/s"
    );
}
