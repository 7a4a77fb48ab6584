//! What can go wrong on a HIL link, from either end.

use std::time::Duration;

use runtime::mission::MissionError;
use runtime::weights::WeightError;

/// A failure of a hardware-in-the-loop run: of the shared-memory transport,
/// a serial link, the vehicle processes, or the mission they start from.
#[derive(Debug, thiserror::Error)]
pub enum HilError {
    /// An iceoryx2 call failed. iceoryx2's errors are many types, so the
    /// error is kept as its `Debug` text, after what was being done.
    #[error("{what}: {detail}")]
    Ipc {
        /// What was being done (the service or the call).
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A service a killed process left half-created, which iceoryx2 0.10
    /// cannot remove (upstream issue 1584); the message says the way out.
    #[error(
        "{service}: {detail}: the service was left half-created by a process killed while it was \
         creating it, and iceoryx2 0.10 cannot remove such a service (upstream issue 1584). \
         Start the run with another --run id; or, with no run active on this machine, remove \
         iceoryx2's files under {root} and /dev/shm"
    )]
    HalfMade {
        /// The service.
        service: String,
        /// iceoryx2's error.
        detail: String,
        /// iceoryx2's root folder on this machine.
        root: String,
    },
    /// A payload larger than a sample.
    #[error("{len} bytes do not fit a sample of {capacity}")]
    TooLarge {
        /// Bytes to send.
        len: usize,
        /// Bytes a sample holds.
        capacity: usize,
    },
    /// A serial link's address is not `HOST:PORT`.
    #[error("serial link `{address}` is not HOST:PORT: {source}")]
    SerialAddress {
        /// The address given.
        address: String,
        /// Why it does not resolve.
        source: std::io::Error,
    },
    /// A serial link's address resolves to nothing.
    #[error("serial link `{address}`: no address to connect to")]
    NoAddress {
        /// The address given.
        address: String,
    },
    /// Nothing listened at a serial link's address within the timeout.
    #[error("serial link {address}: {source}")]
    Connect {
        /// The address given.
        address: String,
        /// The last connection error.
        source: std::io::Error,
    },
    /// A serial link failed while in use (`what`: `send` or `link`).
    #[error("serial {what}: {source}")]
    Serial {
        /// What failed.
        what: &'static str,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A vehicle's boot preamble could not be made.
    #[error("boot preamble: {0}")]
    Preamble(#[from] crate::link::PreambleError),
    /// The other end closed a serial link.
    #[error("serial link closed")]
    SerialClosed,
    /// Not one serial link per vehicle.
    #[error("{links} serial links for {agents} vehicles")]
    SerialCount {
        /// Links given.
        links: usize,
        /// Vehicles of the episode.
        agents: usize,
    },
    /// The mission could not be written as a mission file.
    #[error("mission file: {0}")]
    MissionFile(MissionError),
    /// The mission file the run's simulator sent was refused.
    #[error("the run's mission file: {0}")]
    ReceivedMission(MissionError),
    /// A vehicle process could not be started.
    #[error("starting vehicle {vehicle}: {source}")]
    Spawn {
        /// The vehicle.
        vehicle: usize,
        /// Why.
        source: std::io::Error,
    },
    /// Vehicles that did not connect in time.
    #[error("vehicles {missing:?} did not connect within {waited:?}")]
    NotConnected {
        /// The vehicles missing.
        missing: Vec<usize>,
        /// How long the simulator waited.
        waited: Duration,
    },
    /// The simulator went away before a vehicle had its mission.
    #[error("the simulator of run {run} went away before it sent the mission")]
    SimulatorGone {
        /// The run.
        run: String,
    },
    /// No mission came in time.
    #[error("no mission for run {run} within {waited:?}")]
    NoMission {
        /// The run.
        run: String,
        /// How long the vehicle waited.
        waited: Duration,
    },
    /// The predictor weights compiled in were refused.
    #[error("the embedded predictor weights: {0}")]
    Weights(WeightError),
}
