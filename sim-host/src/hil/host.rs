//! The simulator's side of a hardware-in-the-loop run: [`HilPolicy`] is a
//! [`Policy`] whose vehicles are other processes.
//!
//! The lockstep is speculative. A vehicle sees the decisions of lower ids
//! of the same step (as in process), which would have each wait for the
//! one before it. Instead every vehicle gets its input at once, the lower
//! ids' decisions guessed as their current actions, and the answers are
//! taken in id order: an answer stands when the guesses in its input were
//! the decisions that lower ids did take; otherwise the vehicle gets a
//! correction with them (`docs/PROTOCOL.md`, Corrections) and decides the
//! step again. Every decision taken is the one the sequential lockstep
//! gives (`tests/hil.rs` holds the two runs' texts equal).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use runtime::frame::{FrameKind, Header, MAX_ENCODED, MAX_FRAME, decode_cobs, encode_cobs};
use runtime::message::{DecisionReason, VehicleOutput};
use runtime::world::Action;

use super::HilError;
use super::serial::SerialLink;
use super::transport::{self, Link, MissionPacket, PACKET_BYTES, Service};
use crate::link::{boot_preamble, initial_incidents, mission, mission_file, vehicle_input};
use crate::observation::Observation;
use crate::policy::Policy;

/// How long a spawned vehicle may take to exit by itself once the
/// simulator has gone (its own deadline is 1 s).
pub const VEHICLE_EXIT_WAIT: Duration = Duration::from_secs(3);

/// How long the simulator polls for a vehicle's answer after sending its
/// input, yielding its core between polls, before it sleeps on the
/// answer's wake-up event. A decision at 224 nodes takes about 40 us on a
/// host, and the event's wake-up takes about 15 us more on a 2-core
/// machine: polling took storage's lockstep with 4 vehicles from
/// 2,380-2,930 to 2,460-3,512 steps/s, the airport's from 3,819-6,107 to
/// 5,629-8,345 (docs/HIL.md). Past it the simulator sleeps: a slow
/// vehicle, or one over a serial link, costs no more than this in polls.
pub const ANSWER_POLL: Duration = Duration::from_micros(200);

/// How a run meets its vehicles.
#[derive(Clone, Debug)]
pub struct HilSettings {
    /// The run id in every service name (`edei/<run>/...`).
    pub run: String,
    /// How long the simulator waits for each vehicle's answer each step.
    pub deadline: Duration,
    /// Start the vehicle processes (`None`: they are started by someone
    /// else, with `sim-host vehicle --run RUN --id I`).
    pub spawn: Option<std::path::PathBuf>,
    /// How long to wait for every vehicle to connect.
    pub connect_timeout: Duration,
    /// Reach the vehicles over byte streams at these `HOST:PORT`
    /// addresses, one per vehicle, instead of shared memory (the serial
    /// bridge).
    pub serial: Vec<String>,
    /// Over serial links, send each vehicle its boot preamble first (its id
    /// and the mission file: a board without files, `docs/PROTOCOL.md`);
    /// otherwise each vehicle holds the mission already.
    pub preamble: bool,
    /// The speculative lockstep (every input at once, guesses corrected:
    /// the module's docs); `false`: each input once the lower ids have
    /// decided, for vehicles that know no corrections. The same decisions
    /// either way.
    pub speculative: bool,
}

/// A vehicle's link: shared memory or a byte stream.
enum VehicleLink {
    Shared(Box<Link>),
    Serial(SerialLink),
}

impl VehicleLink {
    fn send(&mut self, frame: &[u8]) -> Result<(), HilError> {
        match self {
            Self::Shared(link) => link.send(frame),
            Self::Serial(link) => link.send(frame),
        }
    }

    fn receive(&mut self, out: &mut [u8]) -> Result<Option<usize>, HilError> {
        match self {
            Self::Shared(link) => link.receive(out),
            Self::Serial(link) => link.receive(out),
        }
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), HilError> {
        match self {
            Self::Shared(link) => link.wait(timeout),
            Self::Serial(link) => link.wait(timeout),
        }
    }
}

/// Per vehicle: answers, faults and round-trip times.
#[derive(Clone, Debug, Default)]
pub struct VehicleStats {
    /// Steps answered in time.
    pub answered: u64,
    /// Steps with no answer by the deadline (the vehicle stops that step).
    pub missed: u64,
    /// Answers that came after their deadline (dropped).
    pub late: u64,
    /// Frames from the vehicle that failed their checks.
    pub bad_frames: u64,
    /// Corrections sent (answers that were decided again because a lower
    /// id's decision was not the guessed one).
    pub corrected: u64,
    /// Round trips of the answered steps, in microseconds: from the
    /// step's input to the answer that stood.
    pub round_trips_us: Vec<f64>,
}

impl VehicleStats {
    /// The `q` quantile of the round trips (0 when there are none).
    pub fn quantile(&self, q: f64) -> f64 {
        let mut v = self.round_trips_us.clone();
        v.sort_by(f64::total_cmp);
        v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    }
}

/// The simulator's vehicles as processes.
pub struct HilPolicy {
    settings: HilSettings,
    node: Option<Node<Service>>,
    links: Vec<VehicleLink>,
    mission: Option<Publisher<Service, MissionPacket, ()>>,
    children: Vec<Child>,
    last: Vec<Option<VehicleOutput>>,
    stats: Vec<VehicleStats>,
    /// Per vehicle, the sequence number of the last correction sent.
    corrections: Vec<u32>,
    error: Option<HilError>,
    steps: u64,
    stepping: Duration,
    /// Frame buffers, made once: a frame received, a raw frame, a frame to send.
    received: Vec<u8>,
    raw: Vec<u8>,
    sent: Vec<u8>,
}

impl HilPolicy {
    /// A policy for one run.
    pub fn new(settings: HilSettings) -> Self {
        Self {
            settings,
            node: None,
            links: Vec::new(),
            mission: None,
            children: Vec::new(),
            last: Vec::new(),
            stats: Vec::new(),
            corrections: Vec::new(),
            error: None,
            steps: 0,
            stepping: Duration::ZERO,
            received: vec![0; PACKET_BYTES],
            raw: vec![0; MAX_FRAME],
            sent: vec![0; MAX_ENCODED],
        }
    }

    /// Lockstep steps run and the time they took (start-up excluded).
    pub fn stepping(&self) -> (u64, Duration) {
        (self.steps, self.stepping)
    }

    /// Per-vehicle counts so far.
    pub fn stats(&self) -> &[VehicleStats] {
        &self.stats
    }

    /// The first error of the transport, if any (the run then had no vehicles).
    pub fn error(&self) -> Option<&HilError> {
        self.error.as_ref()
    }

    /// The spawned vehicle processes (for tests that kill one).
    pub fn children(&mut self) -> &mut [Child] {
        &mut self.children
    }

    /// Sends every serial link its vehicle's boot preamble.
    fn send_preambles(&mut self, observation: &Observation<'_>) -> Result<(), HilError> {
        let file = mission_file(&mission(
            observation.scenario,
            observation.assignments,
            initial_incidents(observation),
        ))
        .map_err(HilError::MissionFile)?;
        for (v, link) in self.links.iter_mut().enumerate() {
            link.send(&boot_preamble(v, &file)?)?;
        }
        Ok(())
    }

    fn start(&mut self, observation: &Observation<'_>) -> Result<(), HilError> {
        let agents = observation.agents();
        if !self.settings.serial.is_empty() {
            if self.settings.serial.len() != agents {
                return Err(HilError::SerialCount {
                    links: self.settings.serial.len(),
                    agents,
                });
            }
            self.links = self
                .settings
                .serial
                .iter()
                .map(|a| {
                    SerialLink::connect(a, self.settings.connect_timeout).map(VehicleLink::Serial)
                })
                .collect::<Result<_, _>>()?;
            if self.settings.preamble {
                self.send_preambles(observation)?;
            }
            self.last = vec![None; agents];
            self.stats = vec![VehicleStats::default(); agents];
            return Ok(());
        }
        let cleaned = transport::clean_dead_nodes();
        if cleaned > 0 {
            log::info!("cleaned {cleaned} dead iceoryx2 nodes of earlier runs");
        }
        let run = self.settings.run.clone();
        let node = transport::node(&transport::node_name("simulator", &run))?;
        let file = mission_file(&mission(
            observation.scenario,
            observation.assignments,
            initial_incidents(observation),
        ))
        .map_err(HilError::MissionFile)?;
        let missions =
            transport::pubsub::<MissionPacket>(&node, &format!("edei/{run}/mission"), 1)?;
        let publisher = missions
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| HilError::Ipc {
                what: "mission publisher".to_string(),
                detail: format!("{e:?}"),
            })?;
        transport::publish(&publisher, &file)?;
        let links: Vec<Link> = (0..agents)
            .map(|v| Link::simulator(&node, &run, v))
            .collect::<Result<_, _>>()?;
        if let Some(exe) = &self.settings.spawn {
            // A sequential lockstep sends no corrections to poll for.
            let poll = if self.settings.speculative {
                super::vehicle::CORRECTION_POLL.as_micros().to_string()
            } else {
                "0".to_string()
            };
            for v in 0..agents {
                let child = Command::new(exe)
                    .args(["vehicle", "--run", &run, "--id", &v.to_string()])
                    .args(["--poll-us", &poll])
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .spawn()
                    .map_err(|source| HilError::Spawn { vehicle: v, source })?;
                self.children.push(child);
            }
        }
        let started = Instant::now();
        // The mission reaches a subscriber when the publisher updates its
        // connections: keep doing so until every vehicle is there.
        while !links.iter().all(Link::connected) {
            let _ = publisher.update_connections();
            if started.elapsed() > self.settings.connect_timeout {
                let missing: Vec<usize> = (0..agents).filter(|v| !links[*v].connected()).collect();
                return Err(HilError::NotConnected {
                    missing,
                    waited: self.settings.connect_timeout,
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.links = links
            .into_iter()
            .map(|l| VehicleLink::Shared(Box::new(l)))
            .collect();
        self.node = Some(node);
        self.mission = Some(publisher);
        self.last = vec![None; agents];
        self.stats = vec![VehicleStats::default(); agents];
        self.corrections = vec![0; agents];
        Ok(())
    }

    /// Sends vehicle `v` its input of the step of `observation`, the lower
    /// ids' decisions as `decided` gives them; when it was sent.
    fn send_input_of(
        &mut self,
        observation: &Observation<'_>,
        v: usize,
        last: &[Option<VehicleOutput>],
        decided: &[Option<Action>],
    ) -> Option<Instant> {
        let seq = u32::from(observation.t);
        let n = self.encode_input((FrameKind::Input, seq), observation, v, last, decided)?;
        self.send_input(v, n)
    }

    /// Encodes vehicle `v`'s input of the step of `observation` (the lower
    /// ids' decisions as `decided` gives them) into the send buffer as a
    /// `kind` frame numbered `seq`; its length.
    fn encode_input(
        &mut self,
        (kind, seq): (FrameKind, u32),
        observation: &Observation<'_>,
        v: usize,
        last: &[Option<VehicleOutput>],
        decided: &[Option<Action>],
    ) -> Option<usize> {
        let input = vehicle_input(observation, v, last, decided);
        let header = Header {
            kind,
            vehicle: v as u8,
            seq,
        };
        encode_cobs(header, &input, &mut self.raw, &mut self.sent).ok()
    }

    /// Sends vehicle `v` its input frame (the first `length` bytes of the
    /// send buffer), after dropping whatever is waiting from an earlier
    /// step; when it was sent.
    fn send_input(&mut self, v: usize, length: usize) -> Option<Instant> {
        let (link, stats) = (&mut self.links[v], &mut self.stats[v]);
        let (buffer, scratch) = (&mut self.received, &mut self.raw);
        while let Ok(Some(n)) = link.receive(buffer) {
            if let Ok((_, out)) = decode_cobs::<VehicleOutput>(&buffer[..n], scratch)
                && out.reason != DecisionReason::MissingInput
            {
                stats.late += 1;
            }
        }
        let sent = Instant::now();
        link.send(&self.sent[..length]).is_ok().then_some(sent)
    }

    /// Sends vehicle `v` a correction of step `t`: its input again with the
    /// decisions lower ids took (`decided`). Its sequence number, if sent.
    fn send_correction(
        &mut self,
        v: usize,
        observation: &Observation<'_>,
        last: &[Option<VehicleOutput>],
        decided: &[Option<Action>],
    ) -> Option<u32> {
        let seq = self.corrections[v].wrapping_add(1);
        self.corrections[v] = seq;
        let n = self.encode_input((FrameKind::Correction, seq), observation, v, last, decided)?;
        self.stats[v].corrected += 1;
        self.links[v].send(&self.sent[..n]).ok().map(|()| seq)
    }

    /// Waits until the deadline after `sent` (its frame's send) for
    /// vehicle `v`'s answer to step `t`: an output, or (`correction`
    /// given) the corrected output of that correction.
    fn answer(
        &mut self,
        v: usize,
        t: u16,
        correction: Option<u32>,
        sent: Instant,
    ) -> Option<VehicleOutput> {
        let (link, stats) = (&mut self.links[v], &mut self.stats[v]);
        let (buffer, scratch) = (&mut self.received, &mut self.raw);
        let deadline = sent + self.settings.deadline;
        let poll_until = Instant::now() + ANSWER_POLL;
        let expected = |header: &Header| match correction {
            None => header.kind == FrameKind::Output,
            Some(seq) => header.kind == FrameKind::CorrectedOutput && header.seq == seq,
        };
        loop {
            while let Ok(Some(n)) = link.receive(buffer) {
                match decode_cobs::<VehicleOutput>(&buffer[..n], scratch) {
                    Ok((header, out))
                        if expected(&header)
                            && usize::from(header.vehicle) == v
                            && out.t == t
                            && out.reason != DecisionReason::MissingInput =>
                    {
                        return Some(out);
                    }
                    Ok((_, out)) if out.reason == DecisionReason::MissingInput => {}
                    Ok(_) => stats.late += 1,
                    Err(_) => stats.bad_frames += 1,
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            // An answer within the poll is read without a wake-up's latency.
            if now < poll_until {
                std::thread::yield_now();
                continue;
            }
            let _ = link.wait(deadline - now);
        }
    }

    /// Vehicle `v`'s answer that stands for the step of `observation`, its
    /// input sent at `sent` with `guessed` as the lower ids' decisions: the
    /// answer when they are the `decided` ones, else the answer to a
    /// correction.
    fn settle(
        &mut self,
        v: usize,
        observation: &Observation<'_>,
        last: &[Option<VehicleOutput>],
        sent: Instant,
        (guessed, decided): (&[Option<Action>], &[Option<Action>]),
    ) -> Option<VehicleOutput> {
        let t = observation.t;
        let answer = self.answer(v, t, None, sent)?;
        if guessed.iter().take(v).eq(decided.iter().take(v)) {
            return Some(answer);
        }
        let seq = self.send_correction(v, observation, last, decided)?;
        self.answer(v, t, Some(seq), Instant::now())
    }

    /// Ends the run in order: the simulator's ports and node go first, so
    /// each spawned vehicle sees its simulator gone within its own deadline
    /// and exits by itself, removing its node; a vehicle still there after
    /// [`VEHICLE_EXIT_WAIT`] is killed. The spawned vehicles are reaped.
    pub fn shut_down(&mut self) {
        self.links.clear();
        self.mission = None;
        self.node = None;
        let until = Instant::now() + VEHICLE_EXIT_WAIT;
        for child in &mut self.children {
            loop {
                match child.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < until => {
                        std::thread::sleep(Duration::from_millis(5));
                    }
                    _ => {
                        let _ = child.kill();
                        let _ = child.wait();
                        break;
                    }
                }
            }
        }
        self.children.clear();
    }
}

impl Drop for HilPolicy {
    fn drop(&mut self) {
        self.shut_down();
    }
}

impl Policy for HilPolicy {
    fn name(&self) -> &'static str {
        "runtime"
    }

    fn reset(&mut self, _seed: u64) {
        self.shut_down();
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        if self.links.len() != observation.agents()
            && self.error.is_none()
            && let Err(e) = self.start(observation)
        {
            self.error = Some(e);
        }
        if self.error.is_some() {
            return;
        }
        // A vehicle that restarted gets the mission from the history.
        if let Some(publisher) = &self.mission {
            let _ = publisher.update_connections();
        }
        let step_started = Instant::now();
        let last = self.last.clone();
        // Every vehicle's input at once, the lower ids' decisions guessed
        // as their current actions (sequential: each once those are known).
        let guessed: Vec<Option<Action>> = observation.vehicles.iter().map(|x| x.action).collect();
        let mut sent = vec![None; actions.len()];
        if self.settings.speculative {
            for (v, sent) in sent.iter_mut().enumerate() {
                *sent = self.send_input_of(observation, v, &last, &guessed);
            }
        }
        for v in 0..actions.len() {
            let answer = if self.settings.speculative {
                sent[v].and_then(|at| {
                    let out = self.settle(v, observation, &last, at, (&guessed, actions))?;
                    Some((out, at))
                })
            } else {
                self.send_input_of(observation, v, &last, actions)
                    .and_then(|at| Some((self.answer(v, observation.t, None, at)?, at)))
            };
            let stats = &mut self.stats[v];
            match answer {
                Some((output, at)) => {
                    stats.answered += 1;
                    stats.round_trips_us.push(at.elapsed().as_secs_f64() * 1e6);
                    actions[v] = output.decision;
                    self.last[v] = Some(output);
                }
                // The documented safe state of a silent vehicle: it stops.
                None => {
                    stats.missed += 1;
                    actions[v] = None;
                }
            }
        }
        self.steps += 1;
        self.stepping += step_started.elapsed();
    }
}
