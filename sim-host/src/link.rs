//! The link between the simulator and a vehicle: the mission a vehicle is
//! given (and its file), each step's input built from the team's view and
//! the teammates' broadcasts, and frames as they cross a link. The runtime
//! adapter (`policy::onboard`), HIL, recordings and the trainer all go
//! through it, so a vehicle sees the same bytes whichever drives it.

use runtime::frame::{FrameKind, Header, MAX_ENCODED, MAX_FRAME, Receiver, encode, encode_cobs};
use runtime::message::{
    AssignmentSet, NodeReport, NodeSet, Position, TeammateReport, VehicleInput, VehicleOutput,
};
use runtime::mission::Mission;
use runtime::world::{Action, AssignmentStatus, NodeId, NodeState};

use crate::observation::Observation;
use crate::scenario::Scenario;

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

/// The capacities a controller needs for every mission of `scenario` (any
/// team up to `MAX_VEHICLES`), as the `EDEI_CAPACITY` line that sizes a
/// runtime build to it (`runtime::world::CAPACITY` has the same form):
/// the site's nodes, lanes and spread edges, and the longest assignment
/// sequence of any team size.
///
/// ```
/// let storage = sim_host::builtin::resolve("storage").unwrap();
/// assert_eq!(
///     sim_host::link::capacity(&storage),
///     "nodes=224,lanes=418,spread=786,assignments=168"
/// );
/// ```
pub fn capacity(scenario: &Scenario) -> String {
    let assignments = (1..=runtime::world::MAX_VEHICLES)
        .map(|agents| scenario.assignment_sequence(agents).len())
        .max()
        .unwrap_or(0);
    format!(
        "nodes={},lanes={},spread={},assignments={}",
        scenario.site.node_count(),
        scenario.site.operation.edge_count(),
        scenario.site.spread.edge_count(),
        assignments.max(1)
    )
}

/// `mission` as a mission file (`runtime::mission`), as a vehicle is sent it.
pub fn mission_file(mission: &Mission) -> Result<Vec<u8>, runtime::mission::MissionError> {
    let mut bytes = vec![0u8; runtime::mission::MAX_FILE_LEN];
    let n = mission.to_bytes(&mut bytes)?;
    bytes.truncate(n);
    Ok(bytes)
}

/// A boot preamble a vehicle cannot be sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PreambleError {
    /// The id is not below the team limit (`MAX_VEHICLES`).
    #[error("vehicle {vehicle} has no boot preamble: ids go up to {}", runtime::world::MAX_VEHICLES - 1)]
    Vehicle {
        /// The id asked for.
        vehicle: usize,
    },
    /// The mission file is longer than any mission file can be.
    #[error(
        "a mission file of {length} bytes is longer than the largest, {}",
        runtime::mission::MAX_FILE_LEN
    )]
    TooLong {
        /// Its length.
        length: usize,
    },
}

/// The boot preamble that gives a board without files (`docs/PROTOCOL.md`,
/// Boot preamble) its vehicle id and `mission_file`: the id in one byte,
/// the file's length as a u32, little endian, then the file. A board reads
/// it with `firmware::receive_preamble`.
///
/// ```
/// let bytes = sim_host::link::boot_preamble(2, &[0xaa, 0xbb, 0xcc]).unwrap();
/// assert_eq!(bytes, [2, 3, 0, 0, 0, 0xaa, 0xbb, 0xcc]);
/// assert!(sim_host::link::boot_preamble(8, &[]).is_err());
/// ```
pub fn boot_preamble(vehicle: usize, mission_file: &[u8]) -> Result<Vec<u8>, PreambleError> {
    let id = u8::try_from(vehicle)
        .ok()
        .filter(|_| vehicle < runtime::world::MAX_VEHICLES)
        .ok_or(PreambleError::Vehicle { vehicle })?;
    let length = mission_file.len();
    let field = u32::try_from(length)
        .ok()
        .filter(|_| length <= runtime::mission::MAX_FILE_LEN)
        .ok_or(PreambleError::TooLong { length })?;
    let mut out = Vec::with_capacity(5 + length);
    out.push(id);
    out.extend_from_slice(&field.to_le_bytes());
    out.extend_from_slice(mission_file);
    Ok(out)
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
pub fn through_frames<T: serde::Serialize + serde::de::DeserializeOwned>(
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
