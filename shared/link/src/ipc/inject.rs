//! A third publisher on a service of a running pair, for the chaos soak: it sends samples
//! from outside both processes (bad ones, replayed ones, forged ones), without notifying, so the
//! receivers find them the next time they look. Only a pair whose services admit it
//! ([`Admit::Injector`]) takes one.

use super::setup::{pubsub, setup};
use super::{Admit, IpcError};
use crate::sample::{PlanSample, StateSample};
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;
use std::fmt::Debug;

/// An injector's publisher on one service, with the service it belongs to.
struct Port<T: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
    _service: PubSubService<ipc::Service, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Port<T> {
    fn open(node: &Node<ipc::Service>, run_id: &str, topic: &str) -> Result<Self, IpcError> {
        let name = super::service_name(run_id, topic);
        let service = pubsub::<T>(node, &name, false, Admit::PeerOnly)?.ok_or_else(|| {
            setup(format!("open service {name}"))("it does not exist: is the pair running?")
        })?;
        let publisher = service.publisher_builder().create().map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => IpcError::NoInjectorSlot {
                service: name.clone(),
                run_id: run_id.to_string(),
            },
            e => setup(format!("publisher on {name}"))(e),
        })?;
        publisher
            .update_connections()
            .map_err(setup(format!("connect publisher on {name}")))?;
        Ok(Self {
            publisher,
            _service: service,
        })
    }

    fn send(&self, sample: T) -> Result<(), IpcError> {
        let slot = self.publisher.loan_uninit().map_err(IpcError::Loan)?;
        slot.write_payload(sample).send().map_err(IpcError::Send)?;
        Ok(())
    }
}

/// Which service an [`Injector`] publishes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectInto {
    /// The state service: samples reach the controller.
    States,
    /// The plan service: samples reach the plant.
    Plans,
}

/// A publisher of states or of plans on a running pair's service, beside the plant's or the
/// controller's own (only the targeted side sees a new publisher).
pub struct Injector {
    states: Option<Port<StateSample>>,
    plans: Option<Port<PlanSample>>,
    _node: Node<ipc::Service>,
}

impl Injector {
    /// Joins run `run_id` as a second publisher of the service `into`; fails with
    /// [`IpcError::NoInjectorSlot`] when the pair does not admit one. Sets iceoryx2's log level
    /// of this process to errors only (as every endpoint does).
    pub fn connect(run_id: &str, into: InjectInto) -> Result<Self, IpcError> {
        // iceoryx2 warns that it runs on its default configuration (as intended); errors remain.
        set_log_level(LogLevel::Error);
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(setup("create node"))?;
        let (states, plans) = match into {
            InjectInto::States => (Some(Port::open(&node, run_id, "state")?), None),
            InjectInto::Plans => (None, Some(Port::open(&node, run_id, "plan")?)),
        };
        Ok(Self {
            states,
            plans,
            _node: node,
        })
    }

    /// Sends `state` to the controller (ignored by an injector of plans).
    pub fn send_state(&self, state: StateSample) -> Result<(), IpcError> {
        self.states.as_ref().map_or(Ok(()), |p| p.send(state))
    }

    /// Sends `plan` to the plant (ignored by an injector of states).
    pub fn send_plan(&self, plan: PlanSample) -> Result<(), IpcError> {
        self.plans.as_ref().map_or(Ok(()), |p| p.send(plan))
    }
}
