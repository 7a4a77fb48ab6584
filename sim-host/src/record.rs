//! Recorded episodes: what each vehicle's serial link carried when the
//! on-board runtime drove an episode, for replay on a controller (the
//! firmware's parity test) or a hardware-in-the-loop target.
//!
//! A recording directory holds:
//!
//! ```text
//! mission.bin   the mission file every vehicle holds (runtime::mission)
//! v<i>.in       vehicle i's input frames, COBS-encoded, each ending in 0x00
//! v<i>.out      the output frames the host runtime answered with
//! ```

use std::path::Path;

use crate::link::{append_frame, mission_file};
use crate::policy::RuntimePolicy;
use crate::policy::onboard::Recording;
use crate::run::run_episode;
use crate::scenario::Scenario;

/// Why an episode could not be recorded, written, or made into a
/// worst-case stream.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The runtime's predictor weights compiled in were refused.
    #[error("the embedded predictor weights: {0}")]
    Weights(#[from] runtime::weights::WeightError),
    /// The episode ended before its first step.
    #[error("the episode ended before the vehicles got their mission")]
    NoMission,
    /// The mission could not be written as a mission file.
    #[error("mission file: {0}")]
    MissionFile(#[from] runtime::mission::MissionError),
    /// A file of the recording could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// The file or folder.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The recorded stream has no input frame to start from.
    #[error("no recorded input frame")]
    NoInputFrame,
    /// The first recorded frame does not decode.
    #[error("the first recorded frame: {0}")]
    FirstFrame(runtime::frame::FrameError),
    /// The recorded position is not a node of the mission's site.
    #[error("the recorded position is off the site")]
    OffSite,
    /// A worst-case frame could not be encoded.
    #[error("worst-case frame: {0}")]
    Frame(runtime::frame::FrameError),
}

/// One recorded episode.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// The mission file.
    pub mission: Vec<u8>,
    /// Per vehicle, the frames of its link.
    pub vehicles: Vec<Recording>,
}

/// Runs one episode with the embedded runtime on every vehicle and keeps
/// every frame.
pub fn record(
    scenario: &Scenario,
    agents: usize,
    incidents: usize,
    seed: u64,
) -> Result<Recorded, RecordError> {
    let mut policy = RuntimePolicy::embedded(true)?.recorded();
    // `run_episode` resets the policy first, so the recording is of this episode only.
    let _ = run_episode(scenario, agents, incidents, &mut policy, seed, false);
    let mission = policy.mission().ok_or(RecordError::NoMission)?;
    let mission = mission_file(mission)?;
    let vehicles = (0..agents)
        .map(|v| policy.recording(v).cloned().unwrap_or_default())
        .collect();
    Ok(Recorded { mission, vehicles })
}

impl Recorded {
    /// Writes `mission.bin`, `v<i>.in` and `v<i>.out` into `dir` (created
    /// if needed).
    pub fn write(&self, dir: &Path) -> Result<(), RecordError> {
        let fail = |path: &Path, source| RecordError::Write {
            path: path.to_path_buf(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(|e| fail(dir, e))?;
        let path = dir.join("mission.bin");
        std::fs::write(&path, &self.mission).map_err(|e| fail(&path, e))?;
        for (v, recording) in self.vehicles.iter().enumerate() {
            for (suffix, bytes) in [("in", &recording.inputs), ("out", &recording.outputs)] {
                let path = dir.join(format!("v{v}.{suffix}"));
                std::fs::write(&path, bytes).map_err(|e| fail(&path, e))?;
            }
        }
        Ok(())
    }
}

/// `frames` input frames for vehicle `vehicle` in the worst case the
/// runtime is sized for: every node of `mission` on incident (V^f holds them
/// all, so the candidate list is full), the nearest [`MAX_PERCEIVED`] nodes
/// perceived, no assignment finished. Position and teammates come from the
/// first frame of `inputs` (a recorded stream); the steps follow on from it.
/// For cost measurements.
///
/// [`MAX_PERCEIVED`]: runtime::message::MAX_PERCEIVED
pub fn worst_case(
    mission: &runtime::mission::Mission,
    inputs: &[u8],
    vehicle: usize,
    frames: u16,
) -> Result<Vec<u8>, RecordError> {
    use runtime::frame::{FrameKind, MAX_FRAME, Receiver};
    use runtime::message::{AssignmentSet, MAX_PERCEIVED, NodeReport, VehicleInput};
    use runtime::world::{NodeId, NodeState};

    let first = inputs
        .split_inclusive(|b| *b == 0)
        .next()
        .ok_or(RecordError::NoInputFrame)?;
    let mut scratch = vec![0u8; MAX_FRAME];
    let (template, _) = Receiver::new(FrameKind::Input, vehicle as u8)
        .receive_cobs::<VehicleInput>(first, &mut scratch)
        .map_err(RecordError::FirstFrame)?;
    let site = &mission.site;
    let here = site
        .node(template.position.at)
        .ok_or(RecordError::OffSite)?
        .cell;
    let mut nearest: Vec<usize> = (0..site.node_count()).collect();
    nearest.sort_by_key(|&i| (site.nodes[i].cell.manhattan(here), i));
    let mut stream = Vec::new();
    for k in 0..frames {
        let t = template.t.saturating_add(k);
        let report = |i: usize| NodeReport {
            node: NodeId(i as u16),
            state: NodeState::Incident,
            // Severities differ from node to node and step to step, below tau.
            severity: mission.incident.tau
                * (0.2 + 0.6 * ((i * 7 + usize::from(k)) % 13) as f32 / 13.0),
            assets: site.nodes[i].assets,
            seen_at: t,
        };
        let mut input = template.clone();
        input.t = t;
        input.finished = AssignmentSet::default();
        input.incidents = (0..site.node_count()).map(report).collect();
        input.perceived = nearest
            .iter()
            .take(MAX_PERCEIVED)
            .map(|&i| report(i))
            .collect();
        append_frame(FrameKind::Input, vehicle, u32::from(t), &input, &mut stream)
            .map_err(RecordError::Frame)?;
    }
    Ok(stream)
}
