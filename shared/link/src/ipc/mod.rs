//! The plant-controller link over iceoryx2 shared memory, used by both processes.
//!
//! Per run (the run id is part of every service name) there are two publish-subscribe services,
//! `kmpc/<run>/state` ([`StateSample`], published by the plant) and `kmpc/<run>/plan`
//! ([`PlanSample`], published by the controller), each with `max_publishers(1)`,
//! `max_subscribers(1)`, no history, and an event service beside it (`.../state-ready`,
//! `.../plan-ready`) whose notification wakes the receiver. Each side opens or creates the
//! service it publishes (open: a restarted controller finds its plan service still held by the
//! running plant) and opens the peer's, then waits until the peer subscribed to its own: after
//! [`Endpoint::connect`] returns on both sides no sample can be lost.
//!
//! Who may join: one publisher, subscriber, notifier and listener per service, so a second
//! process of the same side and run id is refused ([`IpcError::Occupied`]); a process of another
//! run id looks for other service names and never meets this run ([`IpcError::PeerMissing`]).
//! Ports of a killed process stay registered until a node removes the dead node's resources:
//! [`Endpoint::connect`] does that first, and retries a full port slot for [`DEAD_NODE_GRACE`]
//! while a just-killed peer is being recognised as dead.
//!
//! iceoryx2's own signal handling is disabled (it takes a lock on every check); the processes use
//! [`crate::rt::termination_requested`] instead.

mod inject;
mod setup;
mod wait;

pub use inject::{InjectInto, Injector};

pub use wait::{
    FoundBy, Wake, HYBRID_APPROACH, HYBRID_APPROACH_STEP, HYBRID_SPIN_AFTER, HYBRID_SPIN_BEFORE,
};

use crate::rt::monotonic_ns;
use crate::sample::{PlanSample, StateSample};
use crate::sample_check::Origin;
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::port_factory::event::PortFactory as EventService;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;
use setup::{event, poll_until, pubsub, setup, Claim};
use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::time::Duration;

/// Foreign publishers an endpoint remembers (the oldest is forgotten first).
const FOREIGN_REMEMBERED: usize = 4;

/// Samples a subscriber buffers before the oldest is overwritten.
pub const SUBSCRIBER_BUFFER: usize = 8;

/// How long [`Endpoint::connect`] retries a port slot that is taken, cleaning up dead nodes
/// between tries, before it refuses ([`IpcError::Occupied`]): a peer killed a moment ago holds
/// its slot until iceoryx2 sees its node dead (its parent must have reaped it).
pub const DEAD_NODE_GRACE: Duration = Duration::from_secs(1);

/// Who may publish on the pair's two services.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Admit {
    /// The peer only (one publisher per service): the product's setting.
    #[default]
    PeerOnly,
    /// The peer and one [`Injector`] (two publishers per service): for the chaos soak, which
    /// injects bad samples from outside both processes. The receivers follow their peer's
    /// stream and reject the injector's samples ([`crate::sample_check::Origin::Foreign`]).
    Injector,
}

impl Admit {
    /// Publishers per service.
    pub fn publishers(self) -> usize {
        match self {
            Admit::PeerOnly => 1,
            Admit::Injector => 2,
        }
    }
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
    /// The service already has its one port of this kind: another process of the same side
    /// and run id is connected.
    #[error(
        "{service} already has its {port} (one is allowed): another {side} of run id `{run_id}` \
         is connected, so this one is refused"
    )]
    Occupied {
        /// The service name.
        service: String,
        /// `publisher`, `subscriber`, `notifier` or `listener`.
        port: &'static str,
        /// `plant` or `controller`: who holds it.
        side: &'static str,
        /// The run id.
        run_id: String,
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
    /// An [`Injector`] found no second publisher slot.
    #[error(
        "{service} admits no second publisher: the pair of run `{run_id}` was not started to \
         admit an injector (pair.toml `admit_injector = true`; `kmpc soak --chaos` sets it)"
    )]
    NoInjectorSlot {
        /// The service name.
        service: String,
        /// The run id.
        run_id: String,
    },
}

/// The service name `kmpc/<run_id>/<topic>`.
pub fn service_name(run_id: &str, topic: &str) -> String {
    format!("kmpc/{run_id}/{topic}")
}

/// How a received sample was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Found {
    /// Older accepted samples skipped to get to it (0: it was the only one).
    pub skipped: u64,
    /// Which part of the wait found it ([`FoundBy::Pending`] without a wait).
    pub by: FoundBy,
}

/// What waiting for a sample ended with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Received<T> {
    /// The newest sample, and how it was found.
    Sample(T, Found),
    /// Nothing arrived within the timeout.
    Timeout,
    /// SIGINT or SIGTERM arrived.
    Terminated,
}

/// One side of the link: publishes `Out`, receives `In`.
pub struct Endpoint<In: Debug + ZeroCopySend + Copy + 'static, Out: Debug + ZeroCopySend + 'static>
{
    // A slot loaned ahead of its publication (`Endpoint::loan_ahead`).
    loaned: std::cell::Cell<Option<SampleMutUninit<ipc::Service, MaybeUninit<Out>, ()>>>,
    publisher: Publisher<ipc::Service, Out, ()>,
    notifier: Notifier<ipc::Service>,
    subscriber: Subscriber<ipc::Service, In, ()>,
    listener: Listener<ipc::Service>,
    wake: Wake,
    // [`Wake::Hybrid`]: the next wait's approach, spin start and spin end [monotonic ns].
    spin_window: std::cell::Cell<Option<[u64; 3]>>,
    // The publisher of the stream followed: a new one starts a new stream once it is gone.
    stream_origin: std::cell::Cell<Option<UniquePublisherId>>,
    // Publishers once found foreign: never followed, even after the stream's own is gone.
    foreign: std::cell::Cell<[Option<UniquePublisherId>; FOREIGN_REMEMBERED]>,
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

impl<In: Debug + ZeroCopySend + Copy + 'static, Out: Debug + ZeroCopySend + Copy + 'static>
    Endpoint<In, Out>
{
    /// Connects `side` of run `run_id`: opens or creates the service this side publishes, opens
    /// the peer's (retrying until `timeout`), then waits until the peer subscribed to ours. Fails
    /// with [`IpcError::Occupied`] if this side of the run is already connected (a live process
    /// holds the publisher, subscriber, notifier or listener), with [`IpcError::PeerMissing`] if
    /// the peer does not come. A restarted side rejoins a running peer: the dead predecessor's
    /// ports are removed first (dead-node cleanup).
    ///
    /// Both sides must use the same `wake`: with [`Wake::Poll`] samples are sent without an
    /// event notification (no system call on either side).
    pub fn connect(
        side: Side,
        run_id: &str,
        wake: Wake,
        timeout: Duration,
    ) -> Result<Self, IpcError> {
        Self::connect_admitting(side, run_id, wake, timeout, Admit::PeerOnly)
    }

    /// [`Endpoint::connect`], the service this side creates admitting `admit`'s publishers
    /// (both sides of a run must pass the same).
    pub fn connect_admitting(
        side: Side,
        run_id: &str,
        wake: Wake,
        timeout: Duration,
        admit: Admit,
    ) -> Result<Self, IpcError> {
        let (out_topic, in_topic) = side.topics();
        let (me, peer) = match side {
            Side::Plant => ("plant", "controller"),
            Side::Controller => ("controller", "plant"),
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
        let claim = Claim {
            node: &node,
            run_id,
        };
        use iceoryx2::port::listener::ListenerCreateError as ListenerFull;
        use iceoryx2::port::notifier::NotifierCreateError as NotifierFull;
        use iceoryx2::port::publisher::PublisherCreateError as PublisherFull;
        use iceoryx2::port::subscriber::SubscriberCreateError as SubscriberFull;
        let out_service = pubsub::<Out>(&node, &out_name, true, admit)?.expect("opened or created");
        let out_event = event(&node, &out_event_name, true)?.expect("opened or created");
        let publisher = claim.port(
            &out_name,
            "publisher",
            me,
            |e| matches!(e, PublisherFull::ExceedsMaxSupportedPublishers),
            || out_service.publisher_builder().create(),
        )?;
        let notifier = claim.port(
            &out_event_name,
            "notifier",
            me,
            |e| matches!(e, NotifierFull::ExceedsMaxSupportedNotifiers),
            || out_event.notifier_builder().create(),
        )?;

        let in_name = service_name(run_id, in_topic);
        let in_event_name = service_name(run_id, &format!("{in_topic}-ready"));
        let deadline = monotonic_ns() + timeout.as_nanos() as u64;
        let (in_service, in_event) = poll_until(deadline, &missing, || {
            Ok(match pubsub::<In>(&node, &in_name, false, admit)? {
                // The peer creates its event service right after its pub-sub service.
                Some(s) => event(&node, &in_event_name, false)?.map(|e| (s, e)),
                None => None,
            })
        })?;
        let subscriber = claim.port(
            &in_name,
            "subscriber",
            me,
            |e| matches!(e, SubscriberFull::ExceedsMaxSupportedSubscribers),
            || {
                in_service
                    .subscriber_builder()
                    .buffer_size(SUBSCRIBER_BUFFER)
                    .create()
            },
        )?;
        let listener = claim.port(
            &in_event_name,
            "listener",
            me,
            |e| matches!(e, ListenerFull::ExceedsMaxSupportedListeners),
            || in_event.listener_builder().create(),
        )?;
        poll_until(deadline, &missing, || {
            Ok((out_service.dynamic_config().number_of_subscribers() >= 1
                && in_service.dynamic_config().number_of_publishers() >= 1
                && out_event.dynamic_config().number_of_listeners() >= 1)
                .then_some(()))
        })?;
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
            loaned: std::cell::Cell::new(None),
            publisher,
            notifier,
            subscriber,
            listener,
            wake,
            spin_window: std::cell::Cell::new(None),
            stream_origin: std::cell::Cell::new(None),
            foreign: std::cell::Cell::new([None; FOREIGN_REMEMBERED]),
            _out_service: out_service,
            _in_service: in_service,
            _events: [out_event, in_event],
            node,
        })
    }

    /// Publishes `sample` and (unless [`Wake::Poll`]) notifies the peer; returns when the sample
    /// was sent, before the notification (monotonic clock) [ns]. No allocation of ours; iceoryx2
    /// 0.10's `loan_uninit` itself makes exactly one small heap allocation per sample (an `Rc`
    /// for the loaned sample's shared state, freed at send), which `tests/tests/system/pair_no_alloc.rs`
    /// counts.
    pub fn publish(&self, sample: Out) -> Result<u64, IpcError> {
        let slot = self.take_slot()?;
        slot.write_payload(sample).send().map_err(IpcError::Send)?;
        let sent_ns = monotonic_ns();
        if self.wake != Wake::Poll {
            self.notifier.notify().map_err(IpcError::Notify)?;
        }
        Ok(sent_ns)
    }

    /// Loans the slot of the next publication now, off its critical path ([`Endpoint::publish`]
    /// then fills and sends it). A publisher that last ran 100 ms ago runs cold: its loan alone
    /// took 13 us instead of 2 us (`kmpc bench-ipc --period-us 100000`), and a loan a step
    /// early also warms the publisher's state for the send. No-op while a slot is loaned.
    pub fn loan_ahead(&self) -> Result<(), IpcError> {
        let slot = self.take_slot()?;
        self.loaned.set(Some(slot));
        Ok(())
    }

    /// The slot loaned ahead, or a freshly loaned one.
    fn take_slot(&self) -> Result<SampleMutUninit<ipc::Service, MaybeUninit<Out>, ()>, IpcError> {
        match self.loaned.take() {
            Some(slot) => Ok(slot),
            None => self.publisher.loan_uninit().map_err(IpcError::Loan),
        }
    }

    /// The newest pending sample and how many older pending ones it skipped, without waiting.
    pub fn try_receive_latest(&self) -> Result<Option<(In, Found)>, IpcError> {
        self.try_receive_accepted(&mut |_, _| true)
    }

    /// Offers every pending sample, oldest first, to `accept` (the receiver's validation, which
    /// counts what it rejects) and returns the newest accepted one with the number of older
    /// accepted ones it skipped ([`FoundBy::Pending`]); without waiting. `accept`'s second
    /// argument says where the sample came from ([`Origin`]): the stream's publisher; a new
    /// publisher after the stream's one is gone (a restarted peer: its sequence numbers start
    /// again); or a second publisher while the stream's one is alive (an injector, on a service
    /// that admits one). Allocation-free while the publishers stay the same.
    pub fn try_receive_accepted(
        &self,
        accept: &mut impl FnMut(&In, Origin) -> bool,
    ) -> Result<Option<(In, Found)>, IpcError> {
        let mut latest = None;
        let mut skipped = 0u64;
        while let Some(sample) = self.subscriber.receive().map_err(IpcError::Receive)? {
            let s = *sample.payload();
            if !accept(&s, self.origin_of(sample.origin())) {
                continue;
            }
            if latest.is_some() {
                skipped += 1;
            }
            latest = Some(s);
        }
        let by = FoundBy::Pending;
        Ok(latest.map(|s| (s, Found { skipped, by })))
    }

    /// Where a sample of publisher `origin` comes from; a new stream is followed from now on.
    /// A publisher once found foreign stays foreign. The service's publisher list is read only
    /// for a publisher not seen before (iceoryx2 allocates for that read: it happens when a peer
    /// restarts or an injector joins, never in the steady state).
    fn origin_of(&self, origin: UniquePublisherId) -> Origin {
        let mut foreign = self.foreign.get();
        if foreign.contains(&Some(origin)) {
            return Origin::Foreign;
        }
        match self.stream_origin.get() {
            Some(stream) if stream == origin => Origin::Stream,
            Some(stream) if self.publisher_alive(stream) => {
                foreign.rotate_right(1);
                foreign[0] = Some(origin);
                self.foreign.set(foreign);
                Origin::Foreign
            }
            _ => {
                self.stream_origin.set(Some(origin));
                Origin::NewStream
            }
        }
    }

    /// True while publisher `id` is registered on the service this endpoint receives from (a
    /// killed peer's stays registered until a node removes the dead node's resources, as a
    /// restarting peer does first).
    fn publisher_alive(&self, id: UniquePublisherId) -> bool {
        let mut alive = false;
        self._in_service.dynamic_config().list_publishers(|p| {
            alive = p.publisher_id == id;
            if alive {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        alive
    }

    /// Re-reads who is connected to both services and their events, so a restarted peer's new
    /// ports are connected now rather than inside the next send or receive. Cheap when nothing
    /// changed; when something did, iceoryx2 maps the new peer's data segment and allocates its
    /// connection records (a few small allocations): call it outside the steady state (the plant
    /// does, while its watchdog is active).
    pub fn update_connections(&self) -> Result<(), IpcError> {
        // The step names are formatted only on failure.
        let fail =
            |what: &'static str| move |e| setup(format!("update the {what}'s connections"))(e);
        self.publisher
            .update_connections()
            .map_err(fail("publisher"))?;
        self.subscriber
            .update_connections()
            .map_err(fail("subscriber"))?;
        self.notifier.update_connections().map_err(fail("notifier"))
    }

    /// Number of publishers on the service this endpoint receives from (0 while the peer is
    /// gone and cleaned up, 1 with a live or not yet cleaned-up peer).
    pub fn peer_publishers(&self) -> usize {
        self._in_service.dynamic_config().number_of_publishers()
    }

    /// The iceoryx2 node of this endpoint.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }
}
