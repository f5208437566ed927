//! Where a received sample comes from (`Origin`), over real iceoryx2 services that admit an
//! injector: the controller's samples are the stream the plant follows, an injector's are
//! foreign while the controller lives, and stay foreign after it is gone; a restarted controller
//! (a new publisher once the old one left) starts a new stream.

use kmpc_link::ipc::{Admit, ControllerEndpoint, InjectInto, Injector, PlantEndpoint, Side, Wake};
use kmpc_link::sample::PlanSample;
use kmpc_link::sample_check::Origin;
use kmpc_vehicle::plan::{Plan, MAX_PLAN_LEN};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn plan(sequence: u64) -> PlanSample {
    let plan = Plan {
        t_start: 0.0,
        dt: 0.1,
        len: 1,
        controls: [[0.0; 2]; MAX_PLAN_LEN],
    };
    PlanSample::new(sequence, 0, &plan, 0, 0.0)
}

/// The origins of the plans the plant receives within `wait`, by sequence number.
fn origins(plant: &PlantEndpoint, wait: Duration) -> Vec<(u64, Origin)> {
    let mut seen = Vec::new();
    let until = Instant::now() + wait;
    while Instant::now() < until {
        plant
            .try_receive_accepted(&mut |p, origin| {
                seen.push((p.sequence, origin));
                true
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    seen
}

/// A controller in its own thread (ports are !Send) that connects, publishes plans numbered
/// `first..first + 3` when told, and leaves when told again.
fn controller(id: &str, first: u64) -> (mpsc::Sender<()>, std::thread::JoinHandle<()>) {
    let (go, told) = mpsc::channel::<()>();
    let id = id.to_string();
    let thread = std::thread::spawn(move || {
        let timeout = Duration::from_secs(20);
        let c = ControllerEndpoint::connect_admitting(
            Side::Controller,
            &id,
            Wake::Event,
            timeout,
            Admit::Injector,
        )
        .unwrap();
        told.recv().unwrap();
        for s in first..first + 3 {
            c.publish(plan(s)).unwrap();
        }
        told.recv().unwrap();
    });
    (go, thread)
}

#[test]
fn an_injector_is_foreign_while_the_peer_lives_and_after_it_left() {
    let id = format!("ipc-origin-{}", std::process::id());
    let timeout = Duration::from_secs(20);
    let (go, first) = controller(&id, 0);
    let plant =
        PlantEndpoint::connect_admitting(Side::Plant, &id, Wake::Event, timeout, Admit::Injector)
            .unwrap();
    go.send(()).unwrap();
    let seen = origins(&plant, Duration::from_millis(100));
    assert_eq!(
        seen,
        [
            (0, Origin::NewStream),
            (1, Origin::Stream),
            (2, Origin::Stream)
        ]
    );
    let injector = Injector::connect(&id, InjectInto::Plans).unwrap();
    injector.send_plan(plan(40)).unwrap();
    assert_eq!(
        origins(&plant, Duration::from_millis(50)),
        [(40, Origin::Foreign)]
    );
    // The controller leaves; the injector, once found foreign, is not followed.
    go.send(()).unwrap();
    first.join().unwrap();
    injector.send_plan(plan(41)).unwrap();
    assert_eq!(
        origins(&plant, Duration::from_millis(50)),
        [(41, Origin::Foreign)]
    );
    // A new controller is a new stream.
    let (go, second) = controller(&id, 100);
    plant.update_connections().unwrap();
    go.send(()).unwrap();
    let seen = origins(&plant, Duration::from_millis(100));
    assert_eq!(seen[0], (100, Origin::NewStream), "{seen:?}");
    assert!(
        seen[1..].iter().all(|(_, o)| *o == Origin::Stream),
        "{seen:?}"
    );
    go.send(()).unwrap();
    second.join().unwrap();
}
