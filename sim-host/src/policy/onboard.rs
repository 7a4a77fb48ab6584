//! The on-vehicle runtime as a policy: every vehicle is driven by its own
//! `runtime::decision::Runtime`, fed through real frames (encoded, checked
//! and decoded each step, both ways).

use std::sync::Arc;

use runtime::actor::ActorModel;
use runtime::decision::{Options, Prediction, Runtime};
use runtime::frame::{FrameKind, MAX_FRAME, Receiver};
use runtime::message::VehicleOutput;
use runtime::mission::Mission;
use runtime::weights::GruWeights;
use runtime::world::Action;

use super::Policy;
use crate::link::{append_frame, initial_incidents, mission, through_frames, vehicle_input};
use crate::observation::Observation;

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
    pub fn embedded(use_prediction: bool) -> Result<Self, runtime::weights::WeightError> {
        let weights = GruWeights::embedded()?;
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
