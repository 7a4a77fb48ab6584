//! What a policy sees of an episode: the team's shared view, never the true
//! state of nodes no vehicle has seen (a full-information reference gets
//! the true state in the same shape, `Episode::full_information`).

use runtime::spread::ignition_probabilities;
use runtime::world::{
    Action, ActionKind, Assignment, AssignmentStatus, Node, NodeId, NodeState, VehicleState,
};

use crate::scenario::Scenario;

/// The information a policy may use: the team's shared view, never the true
/// state of nodes no vehicle has seen.
pub struct Observation<'a> {
    /// The scenario (map, rules and constants are known in advance).
    pub scenario: &'a Scenario,
    /// Current step.
    pub t: u16,
    /// The vehicles, indexed by vehicle id.
    pub vehicles: &'a [VehicleState],
    /// The team's view of every node (last seen state; assets from the map
    /// and from the team's own salvages).
    pub view: &'a [Node],
    /// Step at which each node was last seen (`u16::MAX`: never).
    pub last_seen: &'a [u16],
    /// The primary assignment sequence O.
    pub assignments: &'a [Assignment],
    /// omega(t): the status of every assignment.
    pub status: &'a [AssignmentStatus],
    /// How many incidents the episode started with (the configuration is
    /// known; where they are is not).
    pub initial_incidents: usize,
}

impl Observation<'_> {
    /// Number of vehicles.
    pub fn agents(&self) -> usize {
        self.vehicles.len()
    }

    /// Nodes the team knows to be on incident (V^f as shared).
    pub fn known_incidents(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.view
            .iter()
            .enumerate()
            .filter(|(_, n)| n.state == NodeState::Incident)
            .map(|(i, _)| NodeId(i as u16))
    }

    /// Pending assignments: `(index, assignment)`.
    pub fn pending(&self) -> impl Iterator<Item = (usize, &Assignment)> + '_ {
        self.assignments
            .iter()
            .enumerate()
            .filter(|(k, _)| matches!(self.status.get(*k), Some(AssignmentStatus::Pending)))
    }

    /// Pending assignments that are released: the ones that can be served now.
    pub fn open(&self) -> impl Iterator<Item = (usize, &Assignment)> + '_ {
        self.pending().filter(|(_, a)| a.release <= self.t)
    }

    /// Route length in cells from where vehicle `v` is to `node`: a vehicle on
    /// a lane first finishes it.
    pub fn distance(&self, v: &VehicleState, node: NodeId) -> u16 {
        let paths = &self.scenario.paths;
        match v.heading {
            None => paths.distance(v.at, node).unwrap_or(u16::MAX),
            Some(h) => {
                let lane = self
                    .scenario
                    .site
                    .operation
                    .lane_length(v.at, h)
                    .unwrap_or(0);
                let rest = lane.saturating_sub(v.travelled);
                rest.saturating_add(paths.distance(h, node).unwrap_or(u16::MAX))
            }
        }
    }

    /// P_j of every node from the team's view (Eq. Pj).
    pub fn ignition_probabilities(&self) -> Vec<f32> {
        let mut p = vec![0.0; self.view.len()];
        ignition_probabilities(
            &self.scenario.site,
            self.view,
            &self.scenario.incident,
            &mut p,
        );
        p
    }

    /// Whether `action` is valid for a vehicle now (the paper's valid nodes,
    /// [`ActionKind::allows`]: a pending assignment, an incident node,
    /// salvage of a node with assets, guard of a normal node).
    pub fn is_valid(&self, action: &Action) -> bool {
        let Some(node) = self.view.get(action.target.index()) else {
            return false;
        };
        let open =
            action.kind == ActionKind::Serve && self.open().any(|(_, a)| a.node == action.target);
        action.kind.allows(node, open)
    }
}
