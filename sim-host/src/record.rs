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

use crate::policy::RuntimePolicy;
use crate::policy::onboard::Recording;
use crate::run::run_episode;
use crate::scenario::Scenario;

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
) -> Result<Recorded, String> {
    let mut policy = RuntimePolicy::embedded(true)?.recorded();
    // `run_episode` resets the policy first, so the recording is of this episode only.
    let _ = run_episode(scenario, agents, incidents, &mut policy, seed, false);
    let mission = policy
        .mission()
        .ok_or("the episode ended before the vehicles got their mission")?;
    let mut buffer = vec![0u8; 64 * 1024];
    let n = mission
        .to_bytes(&mut buffer)
        .map_err(|e| format!("mission file: {e}"))?;
    buffer.truncate(n);
    let vehicles = (0..agents)
        .map(|v| policy.recording(v).cloned().unwrap_or_default())
        .collect();
    Ok(Recorded {
        mission: buffer,
        vehicles,
    })
}

impl Recorded {
    /// Writes `mission.bin`, `v<i>.in` and `v<i>.out` into `dir` (created
    /// if needed).
    pub fn write(&self, dir: &Path) -> Result<(), String> {
        let fail = |path: &Path, e: std::io::Error| format!("{}: {e}", path.display());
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
