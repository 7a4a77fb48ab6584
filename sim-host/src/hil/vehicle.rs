//! A vehicle process: the firmware's controller (`firmware::Controller`,
//! the same code as on the Cortex-M4F) with its link on shared memory.
//!
//! It waits for the run's mission (kept by the mission service for late
//! joiners, so a restarted vehicle gets it too), then answers frames until
//! the simulator is gone.

use iceoryx2::service::port_factory::PortFactory as _;
use std::cell::Cell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use embedded_hal_nb::serial;
use firmware::host::{Micros, NoStatusLine};
use firmware::{Buffers, Controller, Settings, Step};
use runtime::decision::Options;
use runtime::mission::Mission;
use runtime::weights::GruWeights;

use super::HilError;
use super::transport::{self, Link, MissionPacket, PACKET_BYTES, Payload, Service};
use iceoryx2::prelude::Node;

/// How long a vehicle waits for its run's mission.
pub const MISSION_WAIT: Duration = Duration::from_secs(30);
/// How long a vehicle waiting for its mission goes on without a simulator
/// once one has been there (a simulator killed before it sent the mission).
pub const ORPHAN_WAIT: Duration = Duration::from_secs(1);
/// The vehicle's own deadline for an input: after it, it sends the safe
/// output and checks that the simulator is still there.
pub const VEHICLE_DEADLINE: Duration = Duration::from_secs(1);
/// How long a vehicle polls its link after an answer, yielding its core
/// between polls, before it sleeps on the link's wake-up event: a
/// correction (`docs/PROTOCOL.md`) comes within tens of microseconds of
/// the answer when it comes, in most steps of a team of four, and is read
/// without a wake-up's latency (storage, 4 vehicles: 3,271-5,955 steps/s
/// without the poll, 3,717-7,866 with it, ten runs each alternating;
/// docs/HIL.md).
pub const CORRECTION_POLL: Duration = Duration::from_micros(100);

/// The link as a byte stream for the controller.
struct Serial {
    link: Rc<Link>,
    /// When the last answer was sent.
    answered: Rc<Cell<Option<Instant>>>,
    delay: Duration,
    received: Box<[u8; PACKET_BYTES]>,
    at: usize,
    len: usize,
    sent: Vec<u8>,
    closed: bool,
}

/// Why the link stopped.
#[derive(Debug)]
struct Closed;

impl serial::Error for Closed {
    fn kind(&self) -> serial::ErrorKind {
        serial::ErrorKind::Other
    }
}

impl serial::ErrorType for Serial {
    type Error = Closed;
}

impl serial::Read<u8> for Serial {
    fn read(&mut self) -> nb::Result<u8, Closed> {
        if self.closed {
            return Err(nb::Error::Other(Closed));
        }
        if self.at == self.len {
            match self.link.receive(&mut self.received[..]) {
                Ok(Some(n)) => {
                    self.at = 0;
                    self.len = n;
                }
                Ok(None) => return Err(nb::Error::WouldBlock),
                Err(_) => return Err(nb::Error::Other(Closed)),
            }
        }
        let byte = self.received.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        Ok(byte)
    }
}

impl serial::Write<u8> for Serial {
    fn write(&mut self, word: u8) -> nb::Result<(), Closed> {
        self.sent.push(word);
        Ok(())
    }

    fn flush(&mut self) -> nb::Result<(), Closed> {
        if self.sent.is_empty() {
            return Ok(());
        }
        if !self.delay.is_zero() {
            std::thread::sleep(self.delay);
        }
        let result = self.link.send(&self.sent);
        self.answered.set(Some(Instant::now()));
        self.sent.clear();
        result.map_err(|_| nb::Error::Other(Closed))
    }
}

/// Waits between polls on the link's wake-up event, so a frame is read as
/// soon as it is announced; within `poll` of an answer
/// ([`Timing::poll`]) it yields its core instead.
struct WakeUp {
    link: Rc<Link>,
    answered: Rc<Cell<Option<Instant>>>,
    poll: Duration,
}

impl embedded_hal::delay::DelayNs for WakeUp {
    fn delay_ns(&mut self, ns: u32) {
        if self
            .answered
            .get()
            .is_some_and(|at| at.elapsed() < self.poll)
        {
            std::thread::yield_now();
            return;
        }
        let _ = self.link.wait(Duration::from_nanos(u64::from(ns)));
    }
}

/// Counts of a vehicle process's life.
#[derive(Clone, Copy, Debug, Default)]
pub struct VehicleReport {
    /// Frames decided.
    pub decided: u32,
    /// Steps with no input by the vehicle's own deadline.
    pub missed: u32,
    /// Frames that failed their checks.
    pub bad_frames: u32,
}

/// How a vehicle process paces its answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Timing {
    /// Every answer held back this long (a fault to inject: a slow
    /// vehicle).
    pub delay: Duration,
    /// How long to poll the link after an answer ([`CORRECTION_POLL`]
    /// for a speculative lockstep, zero for a sequential one).
    pub poll: Duration,
}

/// Runs vehicle `id` of run `run` until the simulator is gone, its answers
/// paced by `timing`.
pub fn run(run: &str, id: u8, timing: Timing) -> Result<VehicleReport, HilError> {
    let node = transport::node(&transport::node_name(&format!("vehicle-{id}"), run))?;
    let mission = wait_for_mission(&node, run)?;
    let link = Rc::new(Link::vehicle(&node, run, usize::from(id))?);
    let weights = GruWeights::embedded().map_err(HilError::Weights)?;
    let options = Options::deployed(id);
    let settings = Settings {
        step_ticks: VEHICLE_DEADLINE.as_micros() as u32,
        poll_us: 5_000,
    };
    let answered = Rc::new(Cell::new(None));
    let serial = Serial {
        link: Rc::clone(&link),
        answered: Rc::clone(&answered),
        delay: timing.delay,
        received: Box::new([0; PACKET_BYTES]),
        at: 0,
        len: 0,
        sent: Vec::new(),
        closed: false,
    };
    let board = (
        serial,
        NoStatusLine,
        Micros::new(),
        WakeUp {
            link: Rc::clone(&link),
            answered,
            poll: timing.poll,
        },
    );
    let mut buffers = Box::new(Buffers::new());
    let mut controller =
        Controller::new(&*mission, weights, options, settings, board, &mut buffers);
    loop {
        match controller.step() {
            Ok(Step::Decided { .. } | Step::Corrected { .. }) => {}
            Ok(Step::Missed { .. }) => {
                link.clean_dead();
                if !link.connected() {
                    break;
                }
            }
            Err(_) => break,
        }
    }
    let c = controller.counters();
    Ok(VehicleReport {
        decided: c.decided,
        missed: c.missed,
        bad_frames: c.bad_frames,
    })
}

/// The mission of run `run`, from its mission service (which keeps it for
/// late joiners), waiting up to [`MISSION_WAIT`] for it. A vehicle may
/// start before its simulator (attached runs); once a simulator has been
/// there, [`ORPHAN_WAIT`] without one ends the wait.
pub fn wait_for_mission(node: &Node<Service>, run: &str) -> Result<Box<Mission>, HilError> {
    let mission_name = format!("edei/{run}/mission");
    // A mission service that exists already was made by the run's
    // simulator (a vehicle that comes first makes it itself).
    let mut seen_simulator = transport::exists(&mission_name);
    let missions = transport::pubsub::<MissionPacket>(node, &mission_name, 1)?;
    let subscriber = missions
        .subscriber_builder()
        .create()
        .map_err(|e| HilError::Ipc {
            what: "mission subscriber".to_string(),
            detail: format!("{e:?}"),
        })?;
    let started = Instant::now();
    let mut alone_since: Option<Instant> = None;
    loop {
        if let Some(sample) = subscriber.receive().map_err(|e| HilError::Ipc {
            what: "mission".to_string(),
            detail: format!("{e:?}"),
        })? {
            let mission =
                Mission::from_bytes(sample.payload().used()).map_err(HilError::ReceivedMission)?;
            return Ok(Box::new(mission));
        }
        let _ = missions.try_cleanup_dead_nodes();
        if missions.dynamic_config().number_of_publishers() > 0 {
            seen_simulator = true;
            alone_since = None;
        } else if seen_simulator
            && alone_since.get_or_insert_with(Instant::now).elapsed() > ORPHAN_WAIT
        {
            return Err(HilError::SimulatorGone {
                run: run.to_string(),
            });
        }
        if started.elapsed() > MISSION_WAIT {
            return Err(HilError::NoMission {
                run: run.to_string(),
                waited: MISSION_WAIT,
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
