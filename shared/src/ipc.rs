//! The plant-controller link over iceoryx2 shared memory, used by both processes.
//!
//! Per run (the run id is part of every service name) there are two publish-subscribe services,
//! `kmpc/<run>/state` ([`StateSample`], published by the plant) and `kmpc/<run>/plan`
//! ([`PlanSample`], published by the controller), each with `max_publishers(1)`,
//! `max_subscribers(1)`, no history, and an event service beside it (`.../state-ready`,
//! `.../plan-ready`) whose notification wakes the receiver. Each side creates the service it
//! publishes and opens the peer's, then waits until the peer subscribed to its own: after
//! [`Endpoint::connect`] returns on both sides no sample can be lost.
//!
//! iceoryx2's own signal handling is disabled (it takes a lock on every check); the processes use
//! [`crate::rt::termination_requested`] instead.

use crate::rt::{monotonic_ns, termination_requested};
use crate::sample::{PlanSample, StateSample};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventService;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;
use std::fmt::Debug;
use std::time::Duration;

/// Samples a subscriber buffers before the oldest is overwritten.
pub const SUBSCRIBER_BUFFER: usize = 8;

/// How a receiver waits for the next sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Wake {
    /// Sleep on the iceoryx2 event the sender notifies after each sample (one way p50 about
    /// 30 us, p99 50-80 us across the two cores of this loaded machine, `kmpc bench-ipc`; the
    /// core is free while waiting).
    Event,
    /// Spin on the subscriber, no notification (one way p50 about 4 us, p99 about 7 us here;
    /// burns the whole core: under SCHED_FIFO the kernel's real-time throttling stalls a thread
    /// that spins more than 0.95 s per second for about 50 ms, so use it without SCHED_FIFO or
    /// only for short runs).
    Poll,
}

/// Which side of the pair an endpoint is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Publishes states, receives plans.
    Plant,
    /// Publishes plans, receives states.
    Controller,
}

impl Side {
    fn topics(self) -> (&'static str, &'static str) {
        match self {
            Side::Plant => ("state", "plan"),
            Side::Controller => ("plan", "state"),
        }
    }
}

/// Why setting up or using the link failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// A set-up step failed.
    #[error("iceoryx2 set-up, {step}: {reason}")]
    Setup {
        /// The step (e.g. `create service kmpc/run/state`).
        step: String,
        /// The iceoryx2 error.
        reason: String,
    },
    /// The peer did not appear in time.
    #[error("the {peer} did not connect within {timeout:?} (run id `{run_id}`): is it running?")]
    PeerMissing {
        /// `plant` or `controller`.
        peer: &'static str,
        /// The run id.
        run_id: String,
        /// How long we waited.
        timeout: Duration,
    },
    /// Publishing a sample failed.
    #[error("publishing a sample failed: {0:?}")]
    Send(iceoryx2::port::SendError),
    /// Loaning a sample failed.
    #[error("loaning a sample failed: {0:?}")]
    Loan(iceoryx2::port::LoanError),
    /// Notifying the peer failed.
    #[error("notifying the peer failed: {0:?}")]
    Notify(iceoryx2::port::notifier::NotifierNotifyError),
    /// Receiving a sample failed.
    #[error("receiving a sample failed: {0:?}")]
    Receive(iceoryx2::port::ReceiveError),
    /// Waiting on the wake-up event failed.
    #[error("waiting for the peer's event failed: {0:?}")]
    Wait(ListenerWaitError),
}

fn setup<E: Debug>(step: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let step = step.into();
    move |e| IpcError::Setup {
        step,
        reason: format!("{e:?}"),
    }
}

/// The service name `kmpc/<run_id>/<topic>`.
pub fn service_name(run_id: &str, topic: &str) -> String {
    format!("kmpc/{run_id}/{topic}")
}

/// What waiting for a sample ended with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Received<T> {
    /// The newest sample, and how many older ones were skipped to get to it.
    Sample(T, u64),
    /// Nothing arrived within the timeout.
    Timeout,
    /// SIGINT or SIGTERM arrived.
    Terminated,
}

/// A wait that a signal interrupted counts as a wake-up (the caller then checks for a termination
/// request); other failures are errors.
fn interruptible(result: Result<u64, ListenerWaitError>) -> Result<(), IpcError> {
    match result {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(IpcError::Wait(e)),
    }
}

/// One side of the link: publishes `Out`, receives `In`.
pub struct Endpoint<In: Debug + ZeroCopySend + Copy + 'static, Out: Debug + ZeroCopySend + 'static>
{
    publisher: Publisher<ipc::Service, Out, ()>,
    notifier: Notifier<ipc::Service>,
    subscriber: Subscriber<ipc::Service, In, ()>,
    listener: Listener<ipc::Service>,
    wake: Wake,
    // The services outlive the ports; the node outlives everything.
    _out_service: PubSubService<ipc::Service, Out, ()>,
    _in_service: PubSubService<ipc::Service, In, ()>,
    _events: [EventService<ipc::Service>; 2],
    node: Node<ipc::Service>,
}

/// The plant's endpoint.
pub type PlantEndpoint = Endpoint<PlanSample, StateSample>;
/// The controller's endpoint.
pub type ControllerEndpoint = Endpoint<StateSample, PlanSample>;

fn pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    create: bool,
) -> Result<Option<PubSubService<ipc::Service, T, ()>>, IpcError> {
    let service_name: ServiceName = name
        .try_into()
        .map_err(setup(format!("service name `{name}`")))?;
    let builder = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .max_subscribers(1)
        .history_size(0)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER);
    if create {
        builder
            .create()
            .map(Some)
            .map_err(setup(format!("create service {name}")))
    } else {
        match builder.open() {
            Ok(s) => Ok(Some(s)),
            Err(iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::DoesNotExist) => Ok(None),
            Err(e) => Err(setup(format!("open service {name}"))(e)),
        }
    }
}

fn event(
    node: &Node<ipc::Service>,
    name: &str,
    create: bool,
) -> Result<Option<EventService<ipc::Service>>, IpcError> {
    let service_name: ServiceName = name
        .try_into()
        .map_err(setup(format!("service name `{name}`")))?;
    let builder = node.service_builder(&service_name).event();
    if create {
        builder
            .max_notifiers(1)
            .max_listeners(1)
            .create()
            .map(Some)
            .map_err(setup(format!("create event {name}")))
    } else {
        match builder.open() {
            Ok(s) => Ok(Some(s)),
            Err(iceoryx2::service::builder::event::EventOpenError::DoesNotExist) => Ok(None),
            Err(e) => Err(setup(format!("open event {name}"))(e)),
        }
    }
}

impl<In: Debug + ZeroCopySend + Copy + 'static, Out: Debug + ZeroCopySend + Copy + 'static>
    Endpoint<In, Out>
{
    /// Connects `side` of run `run_id`: creates the service this side publishes, opens the peer's
    /// (retrying until `timeout`), then waits until the peer subscribed to ours. Fails if the
    /// run id is in use (a service of that name exists) or the peer does not come.
    ///
    /// Both sides must use the same `wake`: with [`Wake::Poll`] samples are sent without an
    /// event notification (no system call on either side).
    pub fn connect(
        side: Side,
        run_id: &str,
        wake: Wake,
        timeout: Duration,
    ) -> Result<Self, IpcError> {
        let (out_topic, in_topic) = side.topics();
        let peer = match side {
            Side::Plant => "controller",
            Side::Controller => "plant",
        };
        let missing = || IpcError::PeerMissing {
            peer,
            run_id: run_id.to_string(),
            timeout,
        };
        // iceoryx2 warns that it runs on its default configuration (as intended); errors remain.
        set_log_level(LogLevel::Error);
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(setup("create node"))?;
        // Resources a crashed earlier run left behind would block the names.
        let _ = node.try_cleanup_dead_nodes();
        let out_name = service_name(run_id, out_topic);
        let out_event_name = service_name(run_id, &format!("{out_topic}-ready"));
        let out_service = pubsub::<Out>(&node, &out_name, true)?.expect("created");
        let out_event = event(&node, &out_event_name, true)?.expect("created");
        let publisher = out_service
            .publisher_builder()
            .create()
            .map_err(setup(format!("publisher on {out_name}")))?;
        let notifier = out_event
            .notifier_builder()
            .create()
            .map_err(setup(format!("notifier on {out_event_name}")))?;

        let in_name = service_name(run_id, in_topic);
        let in_event_name = service_name(run_id, &format!("{in_topic}-ready"));
        let start = monotonic_ns();
        let expired = || monotonic_ns() - start > timeout.as_nanos() as u64;
        let poll = Duration::from_millis(2);
        let (in_service, in_event) = loop {
            if termination_requested() {
                return Err(missing());
            }
            if let Some(s) = pubsub::<In>(&node, &in_name, false)? {
                // The peer creates its event service right after its pub-sub service.
                if let Some(e) = event(&node, &in_event_name, false)? {
                    break (s, e);
                }
            }
            if expired() {
                return Err(missing());
            }
            std::thread::sleep(poll);
        };
        let subscriber = in_service
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(setup(format!("subscriber on {in_name}")))?;
        let listener = in_event
            .listener_builder()
            .create()
            .map_err(setup(format!("listener on {in_event_name}")))?;
        while out_service.dynamic_config().number_of_subscribers() < 1
            || in_service.dynamic_config().number_of_publishers() < 1
            || out_event.dynamic_config().number_of_listeners() < 1
        {
            if expired() || termination_requested() {
                return Err(missing());
            }
            std::thread::sleep(poll);
        }
        // Establish both connections now: the first send or receive would otherwise map the
        // peer's segment (and allocate) inside the control loop.
        publisher
            .update_connections()
            .map_err(setup(format!("connect publisher on {out_name}")))?;
        subscriber
            .update_connections()
            .map_err(setup(format!("connect subscriber on {in_name}")))?;
        // The notifier connects to the peer's listener on its first notification: send it now
        // (the peer's first wait wakes, finds no sample, and waits on).
        notifier
            .notify()
            .map_err(setup(format!("connect notifier on {out_event_name}")))?;
        Ok(Self {
            publisher,
            notifier,
            subscriber,
            listener,
            wake,
            _out_service: out_service,
            _in_service: in_service,
            _events: [out_event, in_event],
            node,
        })
    }

    /// Publishes `sample` and (with [`Wake::Event`]) notifies the peer. No allocation of ours; iceoryx2 0.10's
    /// `loan_uninit` itself makes exactly one small heap allocation per sample (an `Rc` for the
    /// loaned sample's shared state, freed at send), which `tests/tests/pair_no_alloc.rs` counts.
    pub fn publish(&self, sample: Out) -> Result<(), IpcError> {
        let slot = self.publisher.loan_uninit().map_err(IpcError::Loan)?;
        slot.write_payload(sample).send().map_err(IpcError::Send)?;
        if self.wake == Wake::Event {
            self.notifier.notify().map_err(IpcError::Notify)?;
        }
        Ok(())
    }

    /// The newest pending sample and how many older pending ones it skipped, without waiting.
    pub fn try_receive_latest(&self) -> Result<Option<(In, u64)>, IpcError> {
        let mut latest = None;
        let mut skipped = 0u64;
        while let Some(sample) = self.subscriber.receive().map_err(IpcError::Receive)? {
            if latest.is_some() {
                skipped += 1;
            }
            latest = Some(*sample.payload());
        }
        Ok(latest.map(|s| (s, skipped)))
    }

    /// Waits up to `timeout` for a sample and returns the newest one. With [`Wake::Event`] it
    /// sleeps on the peer's notifications; the event is level-triggered, so its pending
    /// notifications are drained before the subscriber is, and a sample that arrives meanwhile
    /// still wakes the next wait. With [`Wake::Poll`] it spins on the subscriber. Returns early
    /// on SIGINT/SIGTERM.
    pub fn wait_latest(&self, timeout: Duration) -> Result<Received<In>, IpcError> {
        let start = monotonic_ns();
        let timeout_ns = timeout.as_nanos() as u64;
        // Wake-up slices short enough to notice a termination request promptly.
        let slice = Duration::from_millis(20);
        loop {
            if termination_requested() {
                return Ok(Received::Terminated);
            }
            if self.wake == Wake::Event {
                interruptible(self.listener.try_wait(|_| {}))?;
            }
            if let Some((sample, skipped)) = self.try_receive_latest()? {
                return Ok(Received::Sample(sample, skipped));
            }
            let waited = monotonic_ns() - start;
            if waited >= timeout_ns {
                return Ok(Received::Timeout);
            }
            match self.wake {
                Wake::Event => {
                    let left = Duration::from_nanos(timeout_ns - waited).min(slice);
                    interruptible(self.listener.timed_wait(|_| {}, left))?;
                }
                Wake::Poll => {
                    while !self.subscriber.has_samples().unwrap_or(true)
                        && monotonic_ns() - start < timeout_ns
                        && !termination_requested()
                    {
                        std::hint::spin_loop();
                    }
                }
            }
        }
    }

    /// The iceoryx2 node of this endpoint.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }
}
