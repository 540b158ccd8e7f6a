//! Service names under the unit prefix, and the one place that opens each service, so that
//! every process asks for the same quality of service.

use std::fmt::Debug;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::{Notifier, NotifierNotifyError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::*;

use crate::bridge_to_controller::ControllerCommand;
use crate::controller_to_bridge::{ActiveGains, CommandReply, Telemetry};
use crate::controller_to_plant::TorqueCommand;
use crate::plant_to_controller::PlantState;

/// The iceoryx2 service flavour: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;

/// What opening failed at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenStep {
    NodeName,
    Node,
    ServiceName,
    Service,
    Event,
    Publisher,
    Subscriber,
    Notifier,
    Listener,
}

/// A node, service or port did not open (iceoryx2's error kept as the source).
#[derive(Debug, thiserror::Error)]
#[error("opening {step:?} `{name}`")]
pub struct LinkOpenError {
    pub step: OpenStep,
    pub name: String,
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

fn open_error(step: OpenStep, name: &str, source: impl std::error::Error + Send + Sync + 'static) -> LinkOpenError {
    LinkOpenError { step, name: name.to_owned(), source: Box::new(source) }
}

/// A sample was not sent. Made without the heap: the loops may meet it every period.
#[derive(Debug, thiserror::Error)]
pub enum LinkSendError {
    #[error("loan")]
    Loan(#[source] LoanError),
    #[error("send")]
    Send(#[source] SendError),
    #[error("notify")]
    Notify(#[source] NotifierNotifyError),
}

/// A sample could not be received.
#[derive(Debug, thiserror::Error)]
#[error("receive")]
pub struct LinkReceiveError(#[source] pub ReceiveError);

/// Waiting for a notification failed (other than by a signal).
#[derive(Debug, thiserror::Error)]
#[error("wait")]
pub struct LinkWaitError(#[source] pub ListenerWaitError);

/// A unit name that breaks its rule.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unit: `{0}` must be 1-48 of a-z 0-9 - _, and not `ais` (the site's AIS node has apdl/ais/)")]
pub struct UnitNameError(pub String);

/// Any of the link's errors, for a loop that ends on the first.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Open(#[from] LinkOpenError),
    #[error(transparent)]
    Send(#[from] LinkSendError),
    #[error(transparent)]
    Receive(#[from] LinkReceiveError),
    #[error(transparent)]
    Wait(#[from] LinkWaitError),
    #[error(transparent)]
    Unit(#[from] UnitNameError),
}

/// One station's name; every service lives under `apdl/<unit>/`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unit(String);

impl Unit {
    /// 1 to 48 characters of `a-z`, `0-9`, `-` and `_`; not `ais`, whose keys are the AIS node's.
    pub fn new(name: &str) -> Result<Self, UnitNameError> {
        let ok = !name.is_empty()
            && name != "ais"
            && name.len() <= 48
            && name.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_');
        if ok { Ok(Self(name.to_owned())) } else { Err(UnitNameError(name.to_owned())) }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `apdl/<unit>/<leaf>`.
    pub fn service(&self, leaf: &str) -> String {
        format!("apdl/{}/{leaf}", self.0)
    }
}

impl Default for Unit {
    fn default() -> Self {
        Self("apdl-1".into())
    }
}

/// Removes what processes killed with SIGKILL left behind in shared memory; returns how
/// many dead nodes were cleaned.
pub fn clean_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::<Ipc>::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// A node for one process, after cleaning up dead nodes. Signals are the process's own
/// business (iceoryx2's handler is disabled).
pub fn node(name: &str) -> Result<Node<Ipc>, LinkOpenError> {
    // iceoryx2 warns that it runs without a config file; that is intended.
    set_log_level(LogLevel::Error);
    clean_dead_nodes();
    let node_name = NodeName::new(name).map_err(|e| open_error(OpenStep::NodeName, name, e))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| open_error(OpenStep::Node, name, e))
}

/// Quality of service of one publish-subscribe service.
struct Qos {
    buffer: usize,
    /// Samples a late subscriber still gets (the latest-value services).
    history: usize,
}

fn open<T: Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
    qos: Qos,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>, LinkOpenError> {
    let service_name = ServiceName::new(name).map_err(|e| open_error(OpenStep::ServiceName, name, e))?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .max_publishers(4)
        .max_subscribers(8)
        .max_nodes(16)
        .history_size(qos.history)
        .subscriber_max_buffer_size(qos.buffer)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_error(OpenStep::Service, name, e))
}

fn event(node: &Node<Ipc>, name: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, LinkOpenError> {
    let service_name = ServiceName::new(name).map_err(|e| open_error(OpenStep::ServiceName, name, e))?;
    node.service_builder(&service_name)
        .event()
        .max_notifiers(8)
        .max_listeners(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| open_error(OpenStep::Event, name, e))
}

/// A publisher with its wake-up notifier.
pub struct Sender<T: Debug + ZeroCopySend + 'static> {
    pub publisher: Publisher<Ipc, T, ()>,
    pub notifier: Notifier<Ipc>,
}

/// A subscriber with its wake-up listener.
pub struct Receiver<T: Debug + ZeroCopySend + 'static> {
    pub subscriber: Subscriber<Ipc, T, ()>,
    pub listener: Listener<Ipc>,
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Sender<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Sender")
    }
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Receiver<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Receiver")
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Sender<T> {
    /// Publishes `value` (loan, write, send) and, if `wake`, notifies listeners.
    #[inline]
    pub fn send(&self, value: T, wake: bool) -> Result<(), LinkSendError> {
        let sample = self.publisher.loan_uninit().map_err(LinkSendError::Loan)?;
        sample.write_payload(value).send().map_err(LinkSendError::Send)?;
        if wake {
            self.notifier.notify().map_err(LinkSendError::Notify)?;
        }
        Ok(())
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Receiver<T> {
    /// The next sample, if any.
    #[inline]
    pub fn try_next(&self) -> Result<Option<T>, LinkReceiveError> {
        Ok(self.subscriber.receive().map_err(LinkReceiveError)?.map(|s| *s))
    }

    /// The newest of all waiting samples, if any (older ones are dropped).
    #[inline]
    pub fn newest(&self) -> Result<Option<T>, LinkReceiveError> {
        let mut last = None;
        while let Some(v) = self.try_next()? {
            last = Some(v);
        }
        Ok(last)
    }

    /// The listener's file descriptor, for a loop that sleeps on it beside others (poll);
    /// [`Self::wait`] with a zero timeout drains it after.
    #[allow(unsafe_code)]
    pub fn raw_fd(&self) -> i32 {
        use iceoryx2::prelude::FileDescriptorBased;
        // SAFETY: the descriptor stays owned by the listener; callers only poll it.
        unsafe { self.listener.file_descriptor().native_handle() }
    }

    /// Blocks until a notification, a signal or `timeout`, then drains the notifications.
    #[inline]
    pub fn wait(&self, timeout: std::time::Duration) -> Result<(), LinkWaitError> {
        // A zero socket timeout would mean "forever": below 10 µs, poll instead.
        if timeout < std::time::Duration::from_micros(10) {
            return self.listener.try_wait(|_| {}).map(|_| ()).map_err(LinkWaitError);
        }
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(LinkWaitError(e)),
        }
    }
}

fn sender<T: Debug + ZeroCopySend + 'static>(node: &Node<Ipc>, unit: &Unit, leaf: &str, buffer: usize) -> Result<Sender<T>, LinkOpenError> {
    let topic = unit.service(leaf);
    let ps = open::<T>(node, &topic, Qos { buffer, history: history_of(leaf) })?;
    let ev = event(node, &format!("{topic}/ready"))?;
    Ok(Sender {
        publisher: ps.publisher_builder().create().map_err(|e| open_error(OpenStep::Publisher, &topic, e))?,
        notifier: ev.notifier_builder().create().map_err(|e| open_error(OpenStep::Notifier, &topic, e))?,
    })
}

fn receiver<T: Debug + ZeroCopySend + 'static>(node: &Node<Ipc>, unit: &Unit, leaf: &str, buffer: usize) -> Result<Receiver<T>, LinkOpenError> {
    let topic = unit.service(leaf);
    let ps = open::<T>(node, &topic, Qos { buffer, history: history_of(leaf) })?;
    let ev = event(node, &format!("{topic}/ready"))?;
    Ok(Receiver {
        subscriber: ps.subscriber_builder().create().map_err(|e| open_error(OpenStep::Subscriber, &topic, e))?,
        listener: ev.listener_builder().create().map_err(|e| open_error(OpenStep::Listener, &topic, e))?,
    })
}

/// The active gains are a latest value: a bridge that starts later still learns them.
fn history_of(leaf: &str) -> usize {
    usize::from(leaf == "gains")
}

/// Buffer depths. State and torque: a few (only the newest counts). Commands and modes: a
/// burst; the bridge keeps fewer than this waiting for replies ([`MAX_PENDING`]), so they
/// never overflow. Replies: all of those.
/// Telemetry: 1024 samples, so a reader that looks every few milliseconds misses nothing
/// even in lockstep; one that falls further behind loses the oldest (safe overflow), and
/// the loop never waits for it.
const STATE_BUFFER: usize = 4;
const TORQUE_BUFFER: usize = 4;
const COMMAND_BUFFER: usize = 64;
const MODE_BUFFER: usize = 64;
const REPLY_BUFFER: usize = 256;
const GAINS_BUFFER: usize = 4;
/// Most commands (and, separately, mode requests) the bridge may have waiting for the
/// controller's reply; more are refused as busy.
pub const MAX_PENDING: usize = 48;
const TELEMETRY_BUFFER: usize = 1024;

pub fn state_sender(node: &Node<Ipc>, unit: &Unit) -> Result<Sender<PlantState>, LinkOpenError> {
    sender(node, unit, "state", STATE_BUFFER)
}
pub fn state_receiver(node: &Node<Ipc>, unit: &Unit) -> Result<Receiver<PlantState>, LinkOpenError> {
    receiver(node, unit, "state", STATE_BUFFER)
}
pub fn torque_sender(node: &Node<Ipc>, unit: &Unit) -> Result<Sender<TorqueCommand>, LinkOpenError> {
    sender(node, unit, "torque", TORQUE_BUFFER)
}
pub fn torque_receiver(node: &Node<Ipc>, unit: &Unit) -> Result<Receiver<TorqueCommand>, LinkOpenError> {
    receiver(node, unit, "torque", TORQUE_BUFFER)
}
pub fn command_sender(node: &Node<Ipc>, unit: &Unit) -> Result<Sender<ControllerCommand>, LinkOpenError> {
    sender(node, unit, "command", COMMAND_BUFFER)
}
pub fn command_receiver(node: &Node<Ipc>, unit: &Unit) -> Result<Receiver<ControllerCommand>, LinkOpenError> {
    receiver(node, unit, "command", COMMAND_BUFFER)
}
pub fn telemetry_sender(node: &Node<Ipc>, unit: &Unit) -> Result<Sender<Telemetry>, LinkOpenError> {
    sender(node, unit, "telemetry", TELEMETRY_BUFFER)
}
pub fn telemetry_receiver(node: &Node<Ipc>, unit: &Unit) -> Result<Receiver<Telemetry>, LinkOpenError> {
    receiver(node, unit, "telemetry", TELEMETRY_BUFFER)
}
pub fn mode_sender(node: &Node<Ipc>, unit: &Unit) -> Result<Sender<ControllerCommand>, LinkOpenError> {
    sender(node, unit, "mode", MODE_BUFFER)
}
pub fn mode_receiver(node: &Node<Ipc>, unit: &Unit) -> Result<Receiver<ControllerCommand>, LinkOpenError> {
    receiver(node, unit, "mode", MODE_BUFFER)
}
pub fn reply_sender(node: &Node<Ipc>, unit: &Unit) -> Result<Sender<CommandReply>, LinkOpenError> {
    sender(node, unit, "reply", REPLY_BUFFER)
}
pub fn reply_receiver(node: &Node<Ipc>, unit: &Unit) -> Result<Receiver<CommandReply>, LinkOpenError> {
    receiver(node, unit, "reply", REPLY_BUFFER)
}
pub fn gains_sender(node: &Node<Ipc>, unit: &Unit) -> Result<Sender<ActiveGains>, LinkOpenError> {
    sender(node, unit, "gains", GAINS_BUFFER)
}
pub fn gains_receiver(node: &Node<Ipc>, unit: &Unit) -> Result<Receiver<ActiveGains>, LinkOpenError> {
    receiver(node, unit, "gains", GAINS_BUFFER)
}
