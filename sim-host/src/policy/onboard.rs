//! The on-vehicle runtime as a policy: every vehicle is driven by its own
//! `runtime::decision::Runtime`, fed through real frames (encoded, checked
//! and decoded each step, both ways).

use std::sync::Arc;

use runtime::actor::ActorModel;
use runtime::decision::{Options, Prediction, Runtime};
use runtime::frame::{FrameKind, Header, MAX_ENCODED, MAX_FRAME, Receiver, encode, encode_cobs};
use runtime::message::{
    AssignmentSet, NodeReport, NodeSet, Position, TeammateReport, VehicleInput, VehicleOutput,
};
use runtime::mission::Mission;
use runtime::weights::GruWeights;
use runtime::world::{Action, AssignmentStatus, NodeId, NodeState};

use super::Policy;
use crate::episode::Observation;
use crate::scenario::Scenario;

/// One vehicle's runtime and the links to it.
struct Vehicle {
    runtime: Runtime<Arc<Mission>>,
    inbox: Receiver,
    outbox: Receiver,
    last: Option<VehicleOutput>,
    recording: Recording,
}

/// The frames one vehicle received and sent, each COBS-encoded and ending
/// in 0x00, in step order: exactly the byte streams of its serial link.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Recording {
    /// Input frames (simulator to vehicle).
    pub inputs: Vec<u8>,
    /// Output frames (vehicle to simulator).
    pub outputs: Vec<u8>,
}

/// Drives every vehicle through the runtime: with prediction and the
/// P-MADDPG actor by default; [`RuntimePolicy::with_actor`] picks the other
/// compiled actor.
pub struct RuntimePolicy {
    name: &'static str,
    weights: GruWeights,
    use_prediction: bool,
    actor: ActorModel,
    vehicles: Vec<Vehicle>,
    mission: Option<Arc<Mission>>,
    frame_errors: u64,
    record: bool,
}

impl RuntimePolicy {
    /// The runtime with the given predictor weights and the deployed
    /// (P-MADDPG) actor, named `runtime` or, without prediction,
    /// `runtime-nopred`.
    pub fn new(weights: GruWeights, use_prediction: bool) -> Self {
        Self {
            name: if use_prediction {
                "runtime"
            } else {
                "runtime-nopred"
            },
            weights,
            use_prediction,
            actor: ActorModel::PMaddpg,
            vehicles: Vec::new(),
            mission: None,
            frame_errors: 0,
            record: false,
        }
    }

    /// The same runtime scoring with compiled actor `actor`, reported as
    /// `name`.
    pub fn with_actor(mut self, actor: ActorModel, name: &'static str) -> Self {
        self.actor = actor;
        self.name = name;
        self
    }

    /// Keeps every frame each vehicle receives and sends ([`Self::recording`]).
    pub fn recorded(mut self) -> Self {
        self.record = true;
        self
    }

    /// Vehicle `v`'s frames so far (empty unless [`Self::recorded`]).
    pub fn recording(&self, v: usize) -> Option<&Recording> {
        self.vehicles.get(v).map(|vehicle| &vehicle.recording)
    }

    /// The mission the vehicles hold, once the episode has started.
    pub fn mission(&self) -> Option<&Mission> {
        self.mission.as_deref()
    }

    /// The runtime with its embedded default weights.
    pub fn embedded(use_prediction: bool) -> Result<Self, String> {
        let weights =
            GruWeights::embedded().map_err(|e| format!("the embedded predictor weights: {e}"))?;
        Ok(Self::new(weights, use_prediction))
    }

    /// Vehicle `v`'s predicted probability per node, from its last step.
    pub fn predicted(&self, v: usize) -> Option<&[f32]> {
        self.vehicles
            .get(v)
            .map(|vehicle| vehicle.runtime.predicted())
    }

    /// Vehicle `v`'s view of every node, from its last step.
    pub fn view(&self, v: usize) -> Option<&[runtime::world::Node]> {
        self.vehicles.get(v).map(|vehicle| vehicle.runtime.view())
    }

    /// Vehicle `v`'s last output.
    pub fn last_output(&self, v: usize) -> Option<&VehicleOutput> {
        self.vehicles
            .get(v)
            .and_then(|vehicle| vehicle.last.as_ref())
    }

    /// Frames that failed their checks (should stay 0 in process).
    pub fn frame_errors(&self) -> u64 {
        self.frame_errors
    }

    fn start(&mut self, observation: &Observation<'_>) {
        let mission = Arc::new(mission(
            observation.scenario,
            observation.assignments,
            initial_incidents(observation),
        ));
        self.vehicles = (0..observation.agents())
            .map(|v| {
                let options = Options {
                    prediction: if self.use_prediction {
                        Prediction::Gru
                    } else {
                        Prediction::Off
                    },
                    actor: self.actor,
                    ..Options::deployed(v as u8)
                };
                Vehicle {
                    runtime: Runtime::new(Arc::clone(&mission), self.weights.clone(), options),
                    inbox: Receiver::new(FrameKind::Input, v as u8),
                    outbox: Receiver::new(FrameKind::Output, v as u8),
                    last: None,
                    recording: Recording::default(),
                }
            })
            .collect();
        self.mission = Some(mission);
    }
}

/// One line on where the runtime's embedded weights come from, for every
/// report that uses them (imitation weights must never pass for trained).
pub fn provenance_line() -> String {
    let gru = match GruWeights::embedded() {
        Ok(w) => {
            let p = &w.provenance;
            format!(
                "{:?} (seed {}, {} episodes, commit {}: {})",
                p.kind, p.seed, p.episodes, p.commit, p.note
            )
        }
        Err(e) => format!("unreadable ({e})"),
    };
    format!(
        "runtime weights: predictor {gru}; actor {}; MADDPG actor {}",
        runtime::actor::ACTOR_PROVENANCE,
        runtime::actor::MADDPG_ACTOR_PROVENANCE
    )
}

/// K of the episode `observation` belongs to, as a mission carries it
/// (saturating at `u16::MAX`; a mission holds at most `MAX_NODES` sites, so
/// a larger K is refused anyway).
pub fn initial_incidents(observation: &Observation<'_>) -> u16 {
    u16::try_from(observation.initial_incidents).unwrap_or(u16::MAX)
}

/// The nodes where `scenario` may draw an initial incident, as a set.
pub fn incident_sites(scenario: &Scenario) -> NodeSet {
    let mut sites = NodeSet::default();
    for &node in &scenario.incident_candidates {
        sites.insert(node);
    }
    sites
}

/// The runtime's mission for a scenario, its assignment sequence and the
/// number of initial incidents K of the episode.
pub fn mission(
    scenario: &Scenario,
    assignments: &[runtime::world::Assignment],
    initial_incidents: u16,
) -> Mission {
    let mut list = heapless::Vec::new();
    for a in assignments {
        let _ = list.push(*a);
    }
    let incident_sites = incident_sites(scenario);
    Mission {
        site: (*scenario.site).clone(),
        assignments: list,
        incident: scenario.incident,
        steps: scenario.steps,
        service_steps: scenario.service_steps,
        carry_capacity: scenario.carry_capacity,
        load_steps: scenario.load_steps,
        perception_radius: scenario.perception_radius,
        initial_incidents,
        incident_sites,
    }
}

/// `mission` as a mission file (`runtime::mission`), as a vehicle is sent it.
pub fn mission_file(mission: &Mission) -> Result<Vec<u8>, String> {
    let mut bytes = vec![0u8; 64 * 1024];
    let n = mission
        .to_bytes(&mut bytes)
        .map_err(|e| format!("mission file: {e}"))?;
    bytes.truncate(n);
    Ok(bytes)
}

/// Vehicle `v`'s inputs for this step, from the team's shared view and the
/// teammates' broadcasts: vehicles decide in id order, so a teammate of
/// lower id has already sent this step's decision (`decided[u]`); the others
/// are known by their current decision. Predicted sets are last step's.
pub fn vehicle_input(
    observation: &Observation<'_>,
    v: usize,
    last: &[Option<VehicleOutput>],
    decided: &[Option<Action>],
) -> VehicleInput {
    let site = &observation.scenario.site;
    let vehicle = &observation.vehicles[v];
    let here = vehicle.cell(site);
    let report = |i: usize| NodeReport {
        node: NodeId(i as u16),
        state: observation.view[i].state,
        severity: observation.view[i].severity,
        assets: observation.view[i].assets,
        seen_at: observation.last_seen[i].min(observation.t),
    };
    // The nodes the vehicle perceives, nearest first (ties by id), as many
    // as a frame holds (`MAX_PERCEIVED`).
    let mut seen: Vec<(u16, usize)> = observation
        .view
        .iter()
        .enumerate()
        .filter(|(_, node)| observation.scenario.perceives(here, node))
        .map(|(i, node)| (here.manhattan(node.cell), i))
        .collect();
    seen.sort_unstable();
    let mut perceived = heapless::Vec::new();
    for &(_, i) in seen.iter().take(runtime::message::MAX_PERCEIVED) {
        let _ = perceived.push(report(i));
    }
    let mut incidents = heapless::Vec::new();
    for (i, node) in observation.view.iter().enumerate() {
        if node.state != NodeState::Normal {
            let _ = incidents.push(report(i));
        }
    }
    let mut teammates = heapless::Vec::new();
    for (u, other) in observation.vehicles.iter().enumerate() {
        if u == v {
            continue;
        }
        let out = last.get(u).and_then(Option::as_ref);
        let _ = teammates.push(TeammateReport {
            vehicle: u as u8,
            at: other.at,
            decision: if u < v {
                decided.get(u).copied().flatten()
            } else {
                other.action
            },
            predicted: out.map_or(NodeSet::default(), |o| o.predicted),
        });
    }
    let mut finished = AssignmentSet::default();
    for (k, status) in observation.status.iter().enumerate() {
        if *status != AssignmentStatus::Pending {
            finished.insert(k);
        }
    }
    VehicleInput {
        t: observation.t,
        position: Position {
            at: vehicle.at,
            heading: vehicle.heading,
            travelled: vehicle.travelled,
            load: vehicle.load,
            work_done: vehicle.work_done,
            current: vehicle.action,
        },
        perceived,
        incidents,
        teammates,
        finished,
    }
}

/// Appends `message` as a COBS frame (ending in 0x00) to a byte stream.
pub fn append_frame<T: serde::Serialize>(
    kind: FrameKind,
    vehicle: usize,
    seq: u32,
    message: &T,
    stream: &mut Vec<u8>,
) -> Result<(), runtime::frame::FrameError> {
    let header = Header {
        kind,
        vehicle: vehicle as u8,
        seq,
    };
    let mut scratch = vec![0u8; MAX_FRAME];
    let mut out = vec![0u8; MAX_ENCODED];
    let n = encode_cobs(header, message, &mut scratch, &mut out)?;
    stream.extend_from_slice(&out[..n]);
    Ok(())
}

/// Sends `message` through a frame (encode, then check and decode with
/// `receiver`), as it would cross a link; `None` if either side fails.
fn through_frames<T: serde::Serialize + serde::de::DeserializeOwned>(
    kind: FrameKind,
    vehicle: usize,
    seq: u32,
    message: &T,
    receiver: &mut Receiver,
    raw: &mut [u8],
) -> Option<T> {
    let header = Header {
        kind,
        vehicle: vehicle as u8,
        seq,
    };
    let n = encode(header, message, raw).ok()?;
    receiver.receive::<T>(raw.get(..n)?).ok().map(|(m, _)| m)
}

impl Policy for RuntimePolicy {
    fn name(&self) -> &'static str {
        self.name
    }

    fn reset(&mut self, _seed: u64) {
        self.vehicles.clear();
        self.mission = None;
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        if self.vehicles.len() != observation.agents() {
            self.start(observation);
        }
        let last: Vec<Option<VehicleOutput>> =
            self.vehicles.iter().map(|v| v.last.clone()).collect();
        let mut raw = vec![0u8; MAX_FRAME];
        for v in 0..actions.len() {
            let input = vehicle_input(observation, v, &last, actions);
            let seq = u32::from(observation.t);
            let vehicle = &mut self.vehicles[v];
            let Some(received) = through_frames(
                FrameKind::Input,
                v,
                seq,
                &input,
                &mut vehicle.inbox,
                &mut raw,
            ) else {
                self.frame_errors += 1;
                continue;
            };
            if self.record {
                let _ = append_frame(
                    FrameKind::Input,
                    v,
                    seq,
                    &input,
                    &mut vehicle.recording.inputs,
                );
            }
            let output = vehicle.runtime.step(&received);
            if self.record {
                let _ = append_frame(
                    FrameKind::Output,
                    v,
                    seq,
                    &output,
                    &mut vehicle.recording.outputs,
                );
            }
            let Some(output) = through_frames(
                FrameKind::Output,
                v,
                seq,
                &output,
                &mut vehicle.outbox,
                &mut raw,
            ) else {
                self.frame_errors += 1;
                continue;
            };
            actions[v] = output.decision;
            vehicle.last = Some(output);
        }
    }
}
