//! Creating and opening the services and claiming their ports, for [`Endpoint::connect`].

use super::{Admit, IpcError, DEAD_NODE_GRACE, SUBSCRIBER_BUFFER};
use crate::rt::{monotonic_ns, termination_requested};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventService;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;
use std::fmt::Debug;
use std::time::Duration;

/// An error mapper for set-up `step`: keeps the iceoryx2 error's text.
pub(super) fn setup<E: Debug>(step: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let step = step.into();
    move |e| IpcError::Setup {
        step,
        reason: format!("{e:?}"),
    }
}

/// The publish-subscribe service `name`: opened or created when `own` (this side publishes it),
/// else opened (`None` while the peer has not created it). A service this side creates admits
/// `admit`'s publishers; opening one does not ask for more than one.
pub(super) fn pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    own: bool,
    admit: Admit,
) -> Result<Option<PubSubService<ipc::Service, T, ()>>, IpcError> {
    let service_name: ServiceName = name
        .try_into()
        .map_err(setup(format!("service name `{name}`")))?;
    let builder = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .max_publishers(if own { admit.publishers() } else { 1 })
        .max_subscribers(1)
        .history_size(0)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER);
    if own {
        builder
            .open_or_create()
            .map(Some)
            .map_err(setup(format!("open or create service {name}")))
    } else {
        match builder.open() {
            Ok(s) => Ok(Some(s)),
            Err(iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::DoesNotExist) => Ok(None),
            Err(e) => Err(setup(format!("open service {name}"))(e)),
        }
    }
}

/// The event service `name`, opened or created like [`pubsub`].
pub(super) fn event(
    node: &Node<ipc::Service>,
    name: &str,
    own: bool,
) -> Result<Option<EventService<ipc::Service>>, IpcError> {
    let service_name: ServiceName = name
        .try_into()
        .map_err(setup(format!("service name `{name}`")))?;
    let builder = node.service_builder(&service_name).event();
    if own {
        builder
            .max_notifiers(1)
            .max_listeners(1)
            .open_or_create()
            .map(Some)
            .map_err(setup(format!("open or create event {name}")))
    } else {
        match builder.open() {
            Ok(s) => Ok(Some(s)),
            Err(iceoryx2::service::builder::event::EventOpenError::DoesNotExist) => Ok(None),
            Err(e) => Err(setup(format!("open event {name}"))(e)),
        }
    }
}

/// Who wants a port: for [`IpcError::Occupied`].
pub(super) struct Claim<'a> {
    pub(super) node: &'a Node<ipc::Service>,
    pub(super) run_id: &'a str,
}

impl Claim<'_> {
    /// Creates a port with `create`; while its slot is taken (`full`), removes dead nodes and
    /// retries for [`DEAD_NODE_GRACE`], then refuses with [`IpcError::Occupied`].
    pub(super) fn port<T, E: Debug>(
        &self,
        service: &str,
        port: &'static str,
        side: &'static str,
        full: impl Fn(&E) -> bool,
        mut create: impl FnMut() -> Result<T, E>,
    ) -> Result<T, IpcError> {
        let start = monotonic_ns();
        loop {
            match create() {
                Ok(p) => return Ok(p),
                Err(e) if full(&e) => {
                    if monotonic_ns() - start > DEAD_NODE_GRACE.as_nanos() as u64 {
                        return Err(IpcError::Occupied {
                            service: service.to_string(),
                            port,
                            side,
                            run_id: self.run_id.to_string(),
                        });
                    }
                    let _ = self.node.try_cleanup_dead_nodes();
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => return Err(setup(format!("{port} on {service}"))(e)),
            }
        }
    }
}

/// Calls `ready` every 2 ms until it yields a value; `missing()` after `deadline_ns` (monotonic
/// clock) or on a termination request. For start-up only (it sleeps).
pub(super) fn poll_until<T>(
    deadline_ns: u64,
    missing: &impl Fn() -> IpcError,
    mut ready: impl FnMut() -> Result<Option<T>, IpcError>,
) -> Result<T, IpcError> {
    loop {
        if termination_requested() {
            return Err(missing());
        }
        if let Some(value) = ready()? {
            return Ok(value);
        }
        if monotonic_ns() > deadline_ns {
            return Err(missing());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
