//! `Wake::Hybrid` (issue #6): the receiver sleeps on the event outside the spin window that
//! `Endpoint::expect_next_at` sets and spins inside it. A sample that comes before the window or
//! after it still wakes the receiver (by its event); a sample inside the window is found by the
//! spin even when its sender sends no notification.

use kmpc_link::ipc::{ControllerEndpoint, FoundBy, PlantEndpoint, Received, Side, Wake};
use kmpc_link::rt::monotonic_ns;
use kmpc_link::sample::StateSample;
use kmpc_vehicle::vehicle::{Control, State};
use std::sync::mpsc;
use std::time::Duration;

const MS: u64 = 1_000_000;

/// The tests measure delays on a 2-core machine: one at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs one exchange: the receiver (`Wake::Hybrid`) expects the next state at `due_after` ms
/// after the start, one `period` ms after the last; the sender (`sender_wake`) publishes it at
/// `publish_after` ms. Returns the publish and the receive time [ns since the start] and which
/// part of the wait found the sample.
fn exchange(
    tag: &str,
    sender_wake: Wake,
    due_after: u64,
    period: u64,
    publish_after: u64,
) -> (u64, u64, FoundBy) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let id = format!("ipc-wake-{tag}-{}", std::process::id());
    let timeout = Duration::from_secs(20);
    let (ready_tx, ready_rx) = mpsc::channel();
    let (start_tx, start_rx) = mpsc::channel::<u64>();
    let sender_id = id.clone();
    // iceoryx2's ports are !Send: each side lives in its own thread.
    let sender = std::thread::spawn(move || {
        let plant = PlantEndpoint::connect(Side::Plant, &sender_id, sender_wake, timeout).unwrap();
        let start = start_rx.recv().unwrap();
        while monotonic_ns() < start + publish_after * MS {
            std::thread::sleep(Duration::from_micros(200));
        }
        let published = monotonic_ns();
        let sample = StateSample::new(0, 0.0, &State::zeros(), &Control::zeros(), published);
        plant.publish(sample).unwrap();
        // Stay connected until the receiver is done.
        ready_rx.recv().unwrap();
        published - start
    });
    let controller =
        ControllerEndpoint::connect(Side::Controller, &id, Wake::Hybrid, timeout).unwrap();
    // Drain the connection notification.
    assert!(matches!(
        controller.wait_latest(Duration::from_millis(50)).unwrap(),
        Received::Timeout
    ));
    let start = monotonic_ns();
    controller.expect_next_at(start + due_after * MS, period * MS);
    start_tx.send(start).unwrap();
    let (received, found_by) = match controller.wait_latest(timeout).unwrap() {
        Received::Sample(s, found) if found.skipped == 0 => {
            assert_eq!(s.sequence, 0);
            (monotonic_ns() - start, found.by)
        }
        other => panic!("{tag}: expected the sample, got {other:?}"),
    };
    ready_tx.send(()).unwrap();
    let published = sender.join().unwrap();
    println!(
        "{tag}: published at {:.3} ms, received at {:.3} ms, found by {}",
        published as f64 / 1e6,
        received as f64 / 1e6,
        found_by.name()
    );
    (published, received, found_by)
}

#[test]
fn a_sample_before_the_spin_window_wakes_the_receiver_by_its_event() {
    // Due in 3 s, published after 50 ms: the receiver must not sleep until the window.
    let (published, received, found_by) = exchange("early", Wake::Event, 3000, 3000, 50);
    assert!(received >= published);
    assert_eq!(found_by, FoundBy::Event);
    assert!(
        received < 1500 * MS,
        "received at {} ms, long before the approach began at 2989.5 ms",
        received / MS
    );
}

#[test]
fn a_sample_after_the_spin_window_wakes_the_receiver_by_its_event() {
    // Due after 20 ms (approach from 9.5 ms, spin 19.5..21 ms), published after 300 ms.
    let (published, received, found_by) = exchange("late", Wake::Event, 20, 100, 300);
    assert!(received >= published && published >= 300 * MS);
    assert_eq!(found_by, FoundBy::Event);
    assert!(
        received < published + 1000 * MS,
        "received {} ms after publication",
        (received - published) / MS
    );
}

/// The smallest delay from publication to reception [ns] over five exchanges in which a sender
/// that does not notify (`Wake::Poll`) publishes `publish_after` ms after the start and the
/// receiver expects the state at 200 ms (approach from 189.5 ms, spin 199.5..201 ms), and which
/// part of the wait found the sample in that exchange. Five tries, so that one preemption on a
/// loaded machine does not decide a test.
fn best_unnotified_lag(tag: &str, publish_after: u64) -> (u64, FoundBy) {
    let lags: Vec<(u64, FoundBy)> = (0..5)
        .map(|i| {
            let (published, received, found_by) = exchange(
                &format!("{tag}-{i}"),
                Wake::Poll,
                200,
                100_000,
                publish_after,
            );
            (received - published, found_by)
        })
        .collect();
    println!(
        "{tag}: lags {:?} us",
        lags.iter().map(|l| l.0 / 1000).collect::<Vec<_>>()
    );
    *lags.iter().min_by_key(|l| l.0).unwrap()
}

#[test]
fn a_sample_inside_the_spin_window_is_found_without_a_notification() {
    // Without the spin, the receiver would find it only at its next 20 ms wake-up slice.
    let (best, found_by) = best_unnotified_lag("inside", 200);
    assert!(best < 2 * MS, "best lag {} us", best / 1000);
    assert_eq!(found_by, FoundBy::Spin);
}

#[test]
fn a_sample_during_the_approach_is_found_within_an_approach_step() {
    // Published 4.5 ms before the spin starts: without the approach's 200 us sleeps, the
    // receiver would find it only at a later wake-up (0.74-0.83 ms later when measured with
    // the approach disabled, and never before the spin in most phases).
    let (best, found_by) = best_unnotified_lag("approach", 195);
    assert!(best < 400_000, "best lag {} us", best / 1000);
    assert_eq!(found_by, FoundBy::Approach);
}
