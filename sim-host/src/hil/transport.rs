//! The shared-memory transport of one run: per vehicle a publish-subscribe
//! service each way and an event service each way for wake-ups, plus one
//! mission service that keeps its last sample for late joiners.
//!
//! ```text
//! edei/<run>/mission      simulator -> vehicles   MissionPacket, history 1
//! edei/<run>/v<i>/in      simulator -> vehicle i  Packet (one COBS input frame)
//! edei/<run>/v<i>/out     vehicle i -> simulator  Packet (one COBS output frame)
//! edei/<run>/v<i>/wake_in, edei/<run>/v<i>/wake_out   events: "a packet is waiting"
//! ```
//!
//! Both ends build every service with the same settings ([`pubsub`],
//! [`events`]); iceoryx2 refuses to open a service with other settings or
//! another payload type (`type_name`).

use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use runtime::frame::MAX_ENCODED;

use super::HilError;

/// The iceoryx2 service flavour: shared memory between processes (the
/// thread-safe one, as a policy may move between threads).
pub type Service = ipc_threadsafe::Service;

/// Bytes a [`Packet`] holds: one COBS-encoded frame.
pub const PACKET_BYTES: usize = MAX_ENCODED;
/// Bytes a [`MissionPacket`] holds: any mission file (at most
/// [`runtime::mission::MAX_FILE_LEN`]). A wire layout constant: changing it
/// changes the packet's type.
pub const MISSION_BYTES: usize = 48 * 1024;
const _: () = assert!(runtime::mission::MAX_FILE_LEN <= MISSION_BYTES);

/// One frame on the wire. The type name changes whenever the layout does.
#[repr(C)]
#[derive(ZeroCopySend)]
#[type_name("edei::hil::Packet::v1")]
pub struct Packet {
    /// Bytes used.
    pub len: u32,
    /// The COBS-encoded frame, ending in 0x00.
    pub bytes: [u8; PACKET_BYTES],
}

/// The mission file, once per run.
#[repr(C)]
#[derive(ZeroCopySend)]
#[type_name("edei::hil::MissionPacket::v1")]
pub struct MissionPacket {
    /// Bytes used.
    pub len: u32,
    /// The mission file (`runtime::mission`).
    pub bytes: [u8; MISSION_BYTES],
}

/// A payload that carries one run of bytes (a frame, a mission file).
pub trait Payload: ZeroCopySend + core::fmt::Debug + 'static {
    /// The bytes it carries.
    fn used(&self) -> &[u8];
    /// Carries `bytes` (as many as fit; the caller checks the length).
    fn fill(&mut self, bytes: &[u8]);
    /// How many bytes it can carry.
    const CAPACITY: usize;
}

macro_rules! bytes_payload {
    ($name:ident, $capacity:expr) => {
        impl Payload for $name {
            const CAPACITY: usize = $capacity;

            fn used(&self) -> &[u8] {
                &self.bytes[..(self.len as usize).min($capacity)]
            }

            fn fill(&mut self, bytes: &[u8]) {
                let n = bytes.len().min($capacity);
                self.len = n as u32;
                self.bytes[..n].copy_from_slice(&bytes[..n]);
            }
        }

        impl core::fmt::Debug for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "{}({} bytes)", stringify!($name), self.len)
            }
        }
    };
}

bytes_payload!(Packet, PACKET_BYTES);
bytes_payload!(MissionPacket, MISSION_BYTES);

/// Sends `bytes` as one sample of `publisher`.
pub fn publish<T: Payload>(
    publisher: &Publisher<Service, T, ()>,
    bytes: &[u8],
) -> Result<(), HilError> {
    if bytes.len() > T::CAPACITY {
        return Err(HilError::TooLarge {
            len: bytes.len(),
            capacity: T::CAPACITY,
        });
    }
    let mut sample = publisher.loan_uninit().map_err(|e| err("loan")(&e))?;
    // SAFETY: the payload is zeroed whole, then filled, before `assume_init`.
    let sample = unsafe {
        let p = sample.payload_mut().as_mut_ptr();
        core::ptr::write_bytes(p, 0, 1);
        (*p).fill(bytes);
        sample.assume_init()
    };
    sample.send().map_err(|e| err("send")(&e))?;
    Ok(())
}

fn err(what: &str) -> impl Fn(&dyn core::fmt::Debug) -> HilError + '_ {
    move |e| {
        let detail = format!("{e:?}");
        if detail.contains("HangsInCreation") {
            HilError::HalfMade {
                service: what.to_string(),
                detail,
                root: Config::global_config().global.root_path().to_string(),
            }
        } else {
            HilError::Ipc {
                what: what.to_string(),
                detail,
            }
        }
    }
}

/// A process's iceoryx2 node, without iceoryx2's own signal handlers.
pub fn node(name: &str) -> Result<Node<Service>, HilError> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| err("node name")(&e))?)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Service>()
        .map_err(|e| err("iceoryx2 node")(&e))
}

/// The node name of a process of run `run`: `edei-<role>@<run>`, so the
/// nodes a run leaves behind (if any) can be found by its id.
pub fn node_name(role: &str, run: &str) -> String {
    format!("edei-{role}@{run}")
}

/// How many iceoryx2 nodes of run `run` exist, alive or dead (a clean run
/// leaves none once it has ended).
pub fn nodes_of_run(run: &str) -> usize {
    let marker = format!("@{run}");
    let mut count = 0;
    let _ = Node::<Service>::list(Config::global_config(), |state| {
        let details = match &state {
            NodeState::Alive(view) => view.details().clone(),
            NodeState::Dead(view) => view.details().clone(),
            _ => None,
        };
        if details.is_some_and(|d| {
            let name = d.name().as_str();
            name.starts_with("edei-") && name.ends_with(&marker)
        }) {
            count += 1;
        }
        CallbackProgression::Continue
    });
    count
}

/// Removes what dead processes of earlier runs left in shared memory;
/// returns how many dead nodes were cleaned.
pub fn clean_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = Node::<Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Whether a publish-subscribe service called `name` exists.
pub fn exists(name: &str) -> bool {
    ServiceName::new(name).is_ok_and(|service| {
        <Service as iceoryx2::service::Service>::does_exist(
            &service,
            Config::global_config(),
            MessagingPattern::PublishSubscribe,
        )
        .unwrap_or(false)
    })
}

/// The names of vehicle `v`'s services in run `run`: in, out, wake_in, wake_out.
pub fn names(run: &str, v: usize) -> [String; 4] {
    ["in", "out", "wake_in", "wake_out"].map(|s| format!("edei/{run}/v{v}/{s}"))
}

/// Outside processes (monitors, recorders, a Python client) that may
/// subscribe to or listen on each of a vehicle's services beside the run's
/// own two ends.
pub const OBSERVERS: usize = 4;

/// Opens or creates a publish-subscribe service of `T` with the run's
/// settings: two ports of each side (room for a restarted process before
/// the dead one is cleaned) and [`OBSERVERS`] more subscribers, no history,
/// a small buffer.
pub fn pubsub<T: Payload>(
    node: &Node<Service>,
    name: &str,
    history: usize,
) -> Result<publish_subscribe::PortFactory<Service, T, ()>, HilError> {
    let builder = node
        .service_builder(&ServiceName::new(name).map_err(|e| err(name)(&e))?)
        .publish_subscribe::<T>()
        .max_publishers(2)
        .max_subscribers(if history > 0 { 16 } else { 2 + OBSERVERS })
        .max_nodes(if history > 0 { 20 } else { 4 + OBSERVERS })
        .history_size(history)
        .subscriber_max_buffer_size(4)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(true);
    builder.open_or_create().map_err(|e| err(name)(&e))
}

/// Opens or creates an event service with the run's settings (room for
/// [`OBSERVERS`] more listeners).
pub fn events(node: &Node<Service>, name: &str) -> Result<event::PortFactory<Service>, HilError> {
    node.service_builder(&ServiceName::new(name).map_err(|e| err(name)(&e))?)
        .event()
        .max_notifiers(2)
        .max_listeners(2 + OBSERVERS)
        .max_nodes(4 + OBSERVERS)
        .open_or_create()
        .map_err(|e| err(name)(&e))
}

/// A vehicle's four services: in, out, wake_in, wake_out.
type Services = (
    publish_subscribe::PortFactory<Service, Packet, ()>,
    publish_subscribe::PortFactory<Service, Packet, ()>,
    event::PortFactory<Service>,
    event::PortFactory<Service>,
);

/// One end of a vehicle's link: it sends on one service and receives on the
/// other, with wake-ups both ways.
pub struct Link {
    services: Services,
    publisher: Publisher<Service, Packet, ()>,
    subscriber: Subscriber<Service, Packet, ()>,
    notifier: Notifier<Service>,
    listener: Listener<Service>,
    simulator_side: bool,
}

impl Link {
    /// The simulator's end (sends on `in`, receives on `out`).
    pub fn simulator(node: &Node<Service>, run: &str, v: usize) -> Result<Self, HilError> {
        Self::open(node, run, v, true)
    }

    /// The vehicle's end (receives on `in`, sends on `out`).
    pub fn vehicle(node: &Node<Service>, run: &str, v: usize) -> Result<Self, HilError> {
        Self::open(node, run, v, false)
    }

    fn open(
        node: &Node<Service>,
        run: &str,
        v: usize,
        simulator_side: bool,
    ) -> Result<Self, HilError> {
        let service_names = names(run, v);
        let [input_name, output_name, wake_in_name, wake_out_name] = &service_names;
        let input = pubsub::<Packet>(node, input_name, 0)?;
        let output = pubsub::<Packet>(node, output_name, 0)?;
        let wake_in = events(node, wake_in_name)?;
        let wake_out = events(node, wake_out_name)?;
        let (send, receive, notify, listen) = if simulator_side {
            (&input, &output, &wake_in, &wake_out)
        } else {
            (&output, &input, &wake_out, &wake_in)
        };
        let [send_name, receive_name, notify_name, listen_name] = if simulator_side {
            [input_name, output_name, wake_in_name, wake_out_name]
        } else {
            [output_name, input_name, wake_out_name, wake_in_name]
        };
        let publisher = send
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| err(&format!("publisher on {send_name}"))(&e))?;
        let subscriber = receive
            .subscriber_builder()
            .buffer_size(4)
            .create()
            .map_err(|e| err(&format!("subscriber on {receive_name}"))(&e))?;
        let notifier = notify
            .notifier_builder()
            .create()
            .map_err(|e| err(&format!("notifier on {notify_name}"))(&e))?;
        let listener = listen
            .listener_builder()
            .create()
            .map_err(|e| err(&format!("listener on {listen_name}"))(&e))?;
        Ok(Self {
            services: (input, output, wake_in, wake_out),
            publisher,
            subscriber,
            notifier,
            listener,
            simulator_side,
        })
    }

    /// Whether the other end has all its ports open (so nothing sent is lost).
    pub fn connected(&self) -> bool {
        let (input, output, wake_in, wake_out) = &self.services;
        if self.simulator_side {
            input.dynamic_config().number_of_subscribers() >= 1
                && output.dynamic_config().number_of_publishers() >= 1
                && wake_in.dynamic_config().number_of_listeners() >= 1
                && wake_out.dynamic_config().number_of_notifiers() >= 1
        } else {
            input.dynamic_config().number_of_publishers() >= 1
        }
    }

    /// Cleans the dead processes registered on this link's services.
    pub fn clean_dead(&self) {
        let (input, output, wake_in, wake_out) = &self.services;
        let _ = input.try_cleanup_dead_nodes();
        let _ = output.try_cleanup_dead_nodes();
        let _ = wake_in.try_cleanup_dead_nodes();
        let _ = wake_out.try_cleanup_dead_nodes();
    }

    /// Sends one frame and wakes the other end.
    pub fn send(&self, frame: &[u8]) -> Result<(), HilError> {
        publish(&self.publisher, frame)?;
        self.notifier.notify().map_err(|e| err("notify")(&e))?;
        Ok(())
    }

    /// The next frame waiting, copied into `out`; its length.
    pub fn receive(&self, out: &mut [u8]) -> Result<Option<usize>, HilError> {
        let Some(sample) = self.subscriber.receive().map_err(|e| err("receive")(&e))? else {
            return Ok(None);
        };
        let frame = sample.payload().used();
        let n = frame.len().min(out.len());
        out[..n].copy_from_slice(&frame[..n]);
        Ok(Some(n))
    }

    /// Waits for a wake-up, at most `timeout`; consumes every wake-up waiting.
    pub fn wait(&self, timeout: Duration) -> Result<(), HilError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(|e| err("wait")(&e))
    }
}
