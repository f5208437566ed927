//! `Wake::Hybrid` (issue #6): the receiver sleeps on the event outside the spin window that
//! `Endpoint::expect_next_at` sets and spins inside it. A sample that comes before the window or
//! after it still wakes the receiver (by its event); a sample inside the window is found by the
//! spin even when its sender sends no notification.

use kmpc_shared::ipc::{ControllerEndpoint, PlantEndpoint, Received, Side, Wake};
use kmpc_shared::rt::monotonic_ns;
use kmpc_shared::sample::StateSample;
use kmpc_shared::vehicle::{Control, State};
use std::sync::mpsc;
use std::time::Duration;

const MS: u64 = 1_000_000;

/// Runs one exchange: the receiver (`Wake::Hybrid`) expects the next state at `due_after` ms
/// after the start, one `period` ms after the last; the sender (`sender_wake`) publishes it at
/// `publish_after` ms. Returns (publish time, receive time) [ns since the start].
fn exchange(
    tag: &str,
    sender_wake: Wake,
    due_after: u64,
    period: u64,
    publish_after: u64,
) -> (u64, u64) {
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
    let received = match controller.wait_latest(timeout).unwrap() {
        Received::Sample(s, 0) => {
            assert_eq!(s.sequence, 0);
            monotonic_ns() - start
        }
        other => panic!("{tag}: expected the sample, got {other:?}"),
    };
    ready_tx.send(()).unwrap();
    let published = sender.join().unwrap();
    println!(
        "{tag}: published at {:.3} ms, received at {:.3} ms",
        published as f64 / 1e6,
        received as f64 / 1e6
    );
    (published, received)
}

#[test]
fn a_sample_before_the_spin_window_wakes_the_receiver_by_its_event() {
    // Due in 3 s, published after 50 ms: the receiver must not sleep until the window.
    let (published, received) = exchange("early", Wake::Event, 3000, 3000, 50);
    assert!(received >= published);
    assert!(
        received < 1500 * MS,
        "received at {} ms, long before the window opened at 2995 ms",
        received / MS
    );
}

#[test]
fn a_sample_after_the_spin_window_wakes_the_receiver_by_its_event() {
    // Due after 20 ms (window 15..21 ms), published after 300 ms.
    let (published, received) = exchange("late", Wake::Event, 20, 100, 300);
    assert!(received >= published && published >= 300 * MS);
    assert!(
        received < published + 1000 * MS,
        "received {} ms after publication",
        (received - published) / MS
    );
}

#[test]
fn a_sample_inside_the_spin_window_is_found_without_a_notification() {
    // The sender does not notify (`Wake::Poll`): without the spin, the receiver would only find
    // the sample at its next 20 ms wake-up slice. Due and published after 200 ms (window
    // 195..201 ms). Several tries, so that one preemption of the spinning thread on a loaded
    // machine does not decide the test.
    let lags: Vec<u64> = (0..5)
        .map(|i| {
            let (published, received) =
                exchange(&format!("inside-{i}"), Wake::Poll, 200, 100_000, 200);
            received - published
        })
        .collect();
    let best = *lags.iter().min().unwrap();
    assert!(
        best < 2 * MS,
        "the spin found the sample {:?} us after publication (best {} us)",
        lags.iter().map(|l| l / 1000).collect::<Vec<_>>(),
        best / 1000
    );
}
