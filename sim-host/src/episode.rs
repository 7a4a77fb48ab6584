//! One episode of the EDEI dynamics: incidents grow, spread and destroy;
//! vehicles move, serve assignments, rescue and salvage. Every rule is stated
//! in `docs/MODEL.md` with the part of the paper it comes from.
//!
//! One step, in order:
//! 1. perception: every vehicle sees the nodes within the perception radius
//!    and the shared view (V^f as the team knows it) is updated;
//! 2. the policy decides (it sees only the [`Observation`]);
//! 3. vehicles move one cell or work at their target;
//! 4. incidents are fought, grow, are destroyed above tau, and spread;
//! 5. assignments past their deadline fail; metrics and reward are added up.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use runtime::spread::{IncidentParams, ignition_probabilities};
use runtime::world::{
    Action, ActionKind, Assignment, AssignmentStatus, Cell, Node, NodeId, NodeState, VehicleId,
    VehicleState,
};

use crate::draws::IgnitionDraws;
use crate::observation::Observation;
use crate::scenario::Scenario;

/// What happened, for traces and for the determinism tests.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum EventKind {
    /// An incident started at a node (initial or by spread).
    Ignited {
        /// The node.
        node: u16,
    },
    /// A vehicle first saw an incident that the team did not know of.
    Discovered {
        /// The node.
        node: u16,
        /// The vehicle.
        vehicle: u8,
        /// The incident's severity when it was found.
        severity: f32,
    },
    /// An ignition at a guarded node was put out in the step it started.
    Caught {
        /// The node.
        node: u16,
        /// Vehicles guarding it.
        guards: u8,
    },
    /// A rescue brought an incident below m.
    Extinguished {
        /// The node.
        node: u16,
    },
    /// Severity passed tau: the node is scrapped and its assets lost.
    Destroyed {
        /// The node.
        node: u16,
        /// Assets lost with it.
        assets_lost: u32,
    },
    /// A primary assignment was finished in time.
    Completed {
        /// Index into the assignment sequence.
        assignment: u16,
        /// The vehicle that finished it.
        vehicle: u8,
    },
    /// A primary assignment failed (deadline passed or node destroyed).
    Failed {
        /// Index into the assignment sequence.
        assignment: u16,
    },
    /// A vehicle loaded assets for a salvage.
    Loaded {
        /// Source node.
        node: u16,
        /// The vehicle.
        vehicle: u8,
        /// Assets taken.
        amount: u32,
    },
    /// A vehicle unloaded salvaged assets at a safe node.
    Unloaded {
        /// Destination node.
        node: u16,
        /// The vehicle.
        vehicle: u8,
        /// Assets delivered.
        amount: u32,
    },
    /// The policy gave a vehicle an action that is not valid now; the vehicle
    /// got no action instead.
    Rejected {
        /// The vehicle.
        vehicle: u8,
        /// The target it was given.
        target: u16,
    },
}

/// An event and the step it happened in.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Event {
    /// Step (0-based).
    pub t: u16,
    /// What happened.
    #[serde(flatten)]
    pub kind: EventKind,
}

/// Running totals from which the paper's metrics are computed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tally {
    /// Node-steps spent on incident or scrapped (numerator of rate_f).
    pub damaged_node_steps: u64,
    /// Assignments completed by each vehicle (n_ai).
    pub completed_by: Vec<u32>,
    /// Assignment value (bags on the airport) delivered by each vehicle.
    pub value_by: Vec<u64>,
    /// Assignments failed.
    pub failed: u32,
    /// Assets destroyed by incidents.
    pub assets_lost: u64,
    /// Assets carried to safety.
    pub assets_salvaged: u64,
    /// Vehicles that worked on an incident at least once (the paper's k).
    pub switched: Vec<bool>,
    /// Actions the policy gave that were not valid.
    pub rejected_actions: u32,
    /// Summed reward parts W_succ, W_is, W_r.
    pub reward_parts: [f64; 3],
}

/// Where a salvage load came from, kept while it is carried.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Cargo {
    from: NodeId,
}

/// The state of one running episode.
pub struct Episode<'s> {
    scenario: &'s Scenario,
    t: u16,
    nodes: Vec<Node>,
    view: Vec<Node>,
    last_seen: Vec<u16>,
    seen_now: Vec<u16>,
    initial_incidents: usize,
    assignments: Vec<Assignment>,
    status: Vec<AssignmentStatus>,
    vehicles: Vec<VehicleState>,
    cargo: Vec<Option<Cargo>>,
    draws: IgnitionDraws,
    tally: Tally,
    trace: Option<Vec<Event>>,
    ignition: Vec<f32>,
    drawn: Vec<f32>,
    rescuers: Vec<u16>,
    guards: Vec<u8>,
    mean_value: f64,
}

impl<'s> Episode<'s> {
    /// A new episode with `agents` vehicles and `incidents` initial incidents,
    /// all randomness drawn from `seed` (the same seed gives the same episode;
    /// the initial incidents and the ignition draws u(seed, t, node) do not
    /// depend on the policy, [`crate::draws`]).
    /// With `record` set, every event is kept in a trace.
    pub fn new(
        scenario: &'s Scenario,
        agents: usize,
        incidents: usize,
        seed: u64,
        record: bool,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut nodes: Vec<Node> = scenario.site.nodes.to_vec();
        let view = nodes.clone();
        let assignments = scenario.assignment_sequence(agents);
        let status = vec![AssignmentStatus::Pending; assignments.len()];
        let vehicles: Vec<VehicleState> = (0..agents)
            .map(|i| {
                let start = scenario.start_nodes[i % scenario.start_nodes.len()];
                VehicleState::parked(start)
            })
            .collect();
        let mut trace = record.then(Vec::new);
        // Initial incidents: a partial Fisher-Yates draw of distinct candidates.
        let mut candidates = scenario.incident_candidates.clone();
        let k = incidents.min(candidates.len());
        for i in 0..k {
            let j = i + uniform_below(&mut rng, candidates.len() - i);
            candidates.swap(i, j);
            let node = &mut nodes[candidates[i].index()];
            node.state = NodeState::Incident;
            node.severity = scenario.incident.initial_severity;
            if let Some(trace) = trace.as_mut() {
                trace.push(Event {
                    t: 0,
                    kind: EventKind::Ignited {
                        node: candidates[i].0,
                    },
                });
            }
        }
        let total_value: u64 = assignments.iter().map(|a| u64::from(a.value)).sum();
        let mean_value = (total_value as f64 / assignments.len().max(1) as f64).max(1.0);
        let n = nodes.len();
        Self {
            scenario,
            t: 0,
            nodes,
            view,
            last_seen: vec![u16::MAX; n],
            seen_now: vec![0; n],
            initial_incidents: k,
            assignments,
            status,
            cargo: vec![None; agents],
            vehicles,
            draws: IgnitionDraws::new(seed),
            tally: Tally {
                completed_by: vec![0; agents],
                value_by: vec![0; agents],
                switched: vec![false; agents],
                ..Tally::default()
            },
            trace,
            ignition: vec![0.0; n],
            drawn: vec![0.0; n],
            rescuers: vec![0; n],
            guards: vec![0; n],
            mean_value,
        }
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &'s Scenario {
        self.scenario
    }

    /// Current step (the number of steps run so far).
    pub fn t(&self) -> u16 {
        self.t
    }

    /// Whether the episode has run all its steps.
    pub fn is_done(&self) -> bool {
        self.t >= self.scenario.steps
    }

    /// True state of every node (for metrics, rendering and tests; policies
    /// get the [`Observation`] instead).
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The vehicles.
    pub fn vehicles(&self) -> &[VehicleState] {
        &self.vehicles
    }

    /// The assignment sequence and omega(t).
    pub fn assignments(&self) -> (&[Assignment], &[AssignmentStatus]) {
        (&self.assignments, &self.status)
    }

    /// Running totals.
    pub fn tally(&self) -> &Tally {
        &self.tally
    }

    /// The events so far, when recording.
    pub fn trace(&self) -> Option<&[Event]> {
        self.trace.as_deref()
    }

    /// The ignition draw u(seed, t, node) of every node in the last step run
    /// (all 0 before the first step): a node ignited when it was normal and
    /// its draw fell below its P_j.
    pub fn last_draws(&self) -> &[f32] {
        &self.drawn
    }

    /// Mean value of an assignment of the sequence (the reward's unit w-bar).
    pub fn mean_value(&self) -> f64 {
        self.mean_value
    }

    /// The cell of every vehicle.
    pub fn vehicle_cells(&self) -> Vec<Cell> {
        self.vehicles
            .iter()
            .map(|v| v.cell(&self.scenario.site))
            .collect()
    }

    /// Phase 1: vehicles perceive, and the shared view is updated. Call before
    /// [`Episode::observation`]; [`Episode::step`] does both.
    pub fn perceive(&mut self) {
        let t = self.t;
        self.seen_now.iter_mut().for_each(|s| *s = t);
        for (v, vehicle) in self.vehicles.iter().enumerate() {
            let here = vehicle.cell(&self.scenario.site);
            for (i, node) in self.nodes.iter().enumerate() {
                if !self.scenario.perceives(here, node) {
                    continue;
                }
                let known = &mut self.view[i];
                if node.state == NodeState::Incident
                    && known.state != NodeState::Incident
                    && let Some(trace) = self.trace.as_mut()
                {
                    {
                        trace.push(Event {
                            t: self.t,
                            kind: EventKind::Discovered {
                                node: i as u16,
                                vehicle: v as u8,
                                severity: node.severity,
                            },
                        });
                    }
                }
                *known = *node;
                self.last_seen[i] = self.t;
            }
        }
    }

    /// What the policy may see now.
    pub fn observation(&self) -> Observation<'_> {
        Observation {
            scenario: self.scenario,
            t: self.t,
            vehicles: &self.vehicles,
            view: &self.view,
            last_seen: &self.last_seen,
            assignments: &self.assignments,
            status: &self.status,
            initial_incidents: self.initial_incidents,
        }
    }

    /// The true state as an observation, for a full-information reference
    /// only ([`crate::policy::Policy::full_information`]): every node as it
    /// is, seen at the step of the last [`Episode::perceive`]. Never given to
    /// a team-view policy.
    pub fn full_information(&self) -> Observation<'_> {
        Observation {
            view: &self.nodes,
            last_seen: &self.seen_now,
            ..self.observation()
        }
    }

    /// The true probability of an incident at t+1 per node (Eq. Pj on the
    /// true state: the very probability the next step draws with). For a
    /// full-information reference only.
    pub fn true_ignition_probabilities(&self) -> Vec<f32> {
        let mut p = vec![0.0f32; self.nodes.len()];
        runtime::spread::ignition_probabilities(
            &self.scenario.site,
            &self.nodes,
            &self.scenario.incident,
            &mut p,
        );
        p
    }

    /// Runs one step with the decisions of `policy`.
    pub fn step(&mut self, policy: &mut dyn crate::policy::Policy) {
        self.perceive();
        let mut actions: Vec<Option<Action>> = self.vehicles.iter().map(|v| v.action).collect();
        if policy.true_prediction() {
            policy.give_true_prediction(&self.true_ignition_probabilities());
        }
        let truth = policy.full_information();
        if truth {
            policy.decide(&self.full_information(), &mut actions);
        } else {
            policy.decide(&self.observation(), &mut actions);
        }
        self.advance(&actions, truth);
    }

    /// Phases 3-5 with the given decisions, one per vehicle. A decision that
    /// is not valid is rejected (the vehicle gets none); a vehicle carrying a
    /// salvage load keeps its delivery.
    pub fn apply(&mut self, actions: &[Option<Action>]) {
        self.advance(actions, false);
    }

    /// [`Episode::apply`], checking the decisions against the true state
    /// instead of the team's view when `truth` is set (the decisions of a
    /// full-information reference).
    fn advance(&mut self, actions: &[Option<Action>], truth: bool) {
        self.set_actions(actions, truth);
        self.rescuers.iter_mut().for_each(|r| *r = 0);
        self.guards.iter_mut().for_each(|g| *g = 0);
        for v in 0..self.vehicles.len() {
            self.move_or_work(v);
        }
        self.evolve_incidents();
        self.expire_assignments();
        self.account();
        self.t = self.t.saturating_add(1);
    }

    fn event(&mut self, kind: EventKind) {
        if let Some(trace) = self.trace.as_mut() {
            trace.push(Event { t: self.t, kind });
        }
    }

    fn set_actions(&mut self, actions: &[Option<Action>], truth: bool) {
        for v in 0..self.vehicles.len() {
            let wanted = actions.get(v).copied().flatten();
            let current = self.vehicles[v].action;
            if self.vehicles[v].load > 0 || wanted == current {
                continue;
            }
            let valid = |a: &Action| {
                if truth {
                    self.full_information().is_valid(a)
                } else {
                    self.observation().is_valid(a)
                }
            };
            let accepted = match wanted {
                Some(a) if valid(&a) => Some(a),
                Some(a) => {
                    self.tally.rejected_actions += 1;
                    self.event(EventKind::Rejected {
                        vehicle: v as u8,
                        target: a.target.0,
                    });
                    None
                }
                None => None,
            };
            let vehicle = &mut self.vehicles[v];
            vehicle.action = accepted;
            vehicle.work_done = 0;
        }
    }

    fn move_or_work(&mut self, v: usize) {
        let site = &self.scenario.site;
        let vehicle = &mut self.vehicles[v];
        // On a lane: one more cell.
        if let Some(next) = vehicle.heading {
            vehicle.travelled += 1;
            if vehicle.travelled >= site.operation.lane_length(vehicle.at, next).unwrap_or(1) {
                vehicle.at = next;
                vehicle.heading = None;
                vehicle.travelled = 0;
            }
            return;
        }
        let Some(action) = vehicle.action else { return };
        if vehicle.at != action.target {
            let Some(next) = self.scenario.paths.next_hop(vehicle.at, action.target) else {
                vehicle.action = None;
                return;
            };
            vehicle.heading = Some(next);
            vehicle.travelled = 1;
            if site.operation.lane_length(vehicle.at, next).unwrap_or(1) <= 1 {
                vehicle.at = next;
                vehicle.heading = None;
                vehicle.travelled = 0;
            }
            return;
        }
        match action.kind {
            ActionKind::Serve => self.serve(v, action.target),
            ActionKind::Rescue => {
                if self.nodes[action.target.index()].state == NodeState::Incident {
                    self.rescuers[action.target.index()] += 1;
                    self.tally.switched[v] = true;
                } else {
                    self.vehicles[v].action = None;
                }
            }
            ActionKind::Salvage => self.salvage(v, action.target),
            ActionKind::Guard => {
                if self.nodes[action.target.index()].state == NodeState::Normal {
                    self.guards[action.target.index()] += 1;
                    self.tally.switched[v] = true;
                } else {
                    self.vehicles[v].action = None;
                }
            }
        }
    }

    fn serve(&mut self, v: usize, node: NodeId) {
        let t = self.t;
        let pending = (0..self.assignments.len()).find(|&k| {
            let a = &self.assignments[k];
            a.node == node && a.release <= t && self.status[k] == AssignmentStatus::Pending
        });
        let Some(k) = pending.filter(|_| self.nodes[node.index()].state != NodeState::Scrapped)
        else {
            self.vehicles[v].action = None;
            return;
        };
        let vehicle = &mut self.vehicles[v];
        vehicle.work_done += 1;
        if vehicle.work_done < self.scenario.service_steps {
            return;
        }
        vehicle.action = None;
        vehicle.work_done = 0;
        if self.t <= self.assignments[k].deadline {
            self.status[k] = AssignmentStatus::Completed {
                by: VehicleId(v as u8),
                at: self.t,
            };
            self.tally.completed_by[v] += 1;
            self.tally.value_by[v] += u64::from(self.assignments[k].value);
            self.tally.reward_parts[0] +=
                self.scenario.reward.succ * f64::from(self.assignments[k].value) / self.mean_value;
            self.event(EventKind::Completed {
                assignment: k as u16,
                vehicle: v as u8,
            });
        }
    }

    fn salvage(&mut self, v: usize, node: NodeId) {
        let load_steps = self.scenario.load_steps;
        let vehicle = &mut self.vehicles[v];
        vehicle.work_done += 1;
        if vehicle.work_done < load_steps.max(1) {
            return;
        }
        vehicle.work_done = 0;
        if vehicle.load == 0 {
            // Loading at the source.
            let at = &mut self.nodes[node.index()];
            let amount = at.assets.min(self.scenario.carry_capacity);
            if at.state == NodeState::Scrapped || amount == 0 {
                vehicle.action = None;
                return;
            }
            at.assets -= amount;
            self.view[node.index()].assets = at.assets;
            vehicle.load = amount;
            self.cargo[v] = Some(Cargo { from: node });
            self.tally.switched[v] = true;
            self.event(EventKind::Loaded {
                node: node.0,
                vehicle: v as u8,
                amount,
            });
            self.send_to_safety(v);
        } else {
            // Unloading at the destination, if it is still safe.
            let at = &mut self.nodes[node.index()];
            if at.state != NodeState::Normal {
                self.send_to_safety(v);
                return;
            }
            let amount = vehicle.load;
            at.assets += amount;
            self.view[node.index()].assets = at.assets;
            vehicle.load = 0;
            vehicle.action = None;
            self.cargo[v] = None;
            self.tally.assets_salvaged += u64::from(amount);
            self.event(EventKind::Unloaded {
                node: node.0,
                vehicle: v as u8,
                amount,
            });
        }
    }

    /// Points a loaded vehicle at the nearest safe node: normal in the team's
    /// view and not on a spread edge from a known incident.
    fn send_to_safety(&mut self, v: usize) {
        let site = &self.scenario.site;
        let from = self.vehicles[v].at;
        let source = self.cargo[v].map(|c| c.from);
        let exposed = |n: NodeId| {
            self.view.iter().enumerate().any(|(i, other)| {
                other.state == NodeState::Incident
                    && site
                        .spread
                        .out_edges(NodeId(i as u16))
                        .any(|(to, _)| to == n)
            })
        };
        let safe = site
            .node_ids()
            .filter(|n| Some(*n) != source && *n != from)
            .filter(|n| self.view[n.index()].state == NodeState::Normal && !exposed(*n))
            .min_by_key(|n| {
                (
                    self.scenario.paths.distance(from, *n).unwrap_or(u16::MAX),
                    n.0,
                )
            });
        // With no safe node anywhere, any normal node will do; failing that, stay.
        let fallback = || {
            site.node_ids()
                .filter(|n| *n != from && self.nodes[n.index()].state == NodeState::Normal)
                .min_by_key(|n| {
                    (
                        self.scenario.paths.distance(from, *n).unwrap_or(u16::MAX),
                        n.0,
                    )
                })
        };
        let target = safe.or_else(fallback).unwrap_or(from);
        self.vehicles[v].action = Some(Action {
            target,
            kind: ActionKind::Salvage,
        });
    }

    fn evolve_incidents(&mut self) {
        let params: IncidentParams = self.scenario.incident;
        ignition_probabilities(
            &self.scenario.site,
            &self.nodes,
            &params,
            &mut self.ignition,
        );
        for i in 0..self.nodes.len() {
            if self.nodes[i].state != NodeState::Incident {
                continue;
            }
            let rescuers = self.rescuers[i];
            let node = &mut self.nodes[i];
            if rescuers > 0 {
                node.severity -= params.rescue_rate * f32::from(rescuers);
                if node.severity < params.extinguish_below {
                    node.severity = 0.0;
                    node.state = NodeState::Normal;
                    self.event(EventKind::Extinguished { node: i as u16 });
                }
                continue;
            }
            node.severity = params.grown(node.severity);
            if node.severity > params.tau {
                let lost = node.assets;
                node.state = NodeState::Scrapped;
                node.assets = 0;
                self.tally.assets_lost += u64::from(lost);
                self.event(EventKind::Destroyed {
                    node: i as u16,
                    assets_lost: lost,
                });
                for k in 0..self.assignments.len() {
                    if self.assignments[k].node.index() == i
                        && self.status[k] == AssignmentStatus::Pending
                    {
                        self.fail(k);
                    }
                }
            }
        }
        // Spread: each normal node ignites with its superposed probability P_j,
        // against its draw u(seed, t, j); at a guarded node it is put out at once.
        self.draws.fill(self.t, &mut self.drawn);
        for j in 0..self.nodes.len() {
            let p = self.ignition[j];
            if p <= 0.0 || self.nodes[j].state != NodeState::Normal || self.drawn[j] >= p {
                continue;
            }
            if self.guards[j] > 0 {
                let guards = self.guards[j];
                self.event(EventKind::Caught {
                    node: j as u16,
                    guards,
                });
                continue;
            }
            self.nodes[j].state = NodeState::Incident;
            self.nodes[j].severity = params.initial_severity;
            self.event(EventKind::Ignited { node: j as u16 });
        }
    }

    fn fail(&mut self, k: usize) {
        self.status[k] = AssignmentStatus::Failed { at: self.t };
        self.tally.failed += 1;
        self.tally.reward_parts[0] -=
            self.scenario.reward.succ * f64::from(self.assignments[k].value) / self.mean_value;
        self.event(EventKind::Failed {
            assignment: k as u16,
        });
    }

    fn expire_assignments(&mut self) {
        for k in 0..self.assignments.len() {
            if self.status[k] == AssignmentStatus::Pending && self.assignments[k].deadline <= self.t
            {
                self.fail(k);
            }
        }
    }

    fn account(&mut self) {
        let n = self.nodes.len() as f64;
        let tau = f64::from(self.scenario.incident.tau);
        let mut damaged = 0u64;
        let mut at_risk = 0.0f64;
        for node in &self.nodes {
            match node.state {
                NodeState::Normal => {}
                NodeState::Incident => {
                    damaged += 1;
                    at_risk += f64::from(node.severity) / tau * f64::from(node.assets);
                }
                NodeState::Scrapped => damaged += 1,
            }
        }
        self.tally.damaged_node_steps += damaged;
        let weights = self.scenario.reward;
        self.tally.reward_parts[1] -= weights.spread * at_risk / (n * self.mean_value);
        self.tally.reward_parts[2] -=
            weights.remaining * self.tally.assets_lost as f64 / (n * self.mean_value);
    }
}

/// A uniform integer in `0..n` (n >= 1) by rejection, so no value is favoured.
fn uniform_below(rng: &mut ChaCha8Rng, n: usize) -> usize {
    let n = n.max(1) as u64;
    let zone = u64::MAX - (u64::MAX % n);
    loop {
        let x = rng.next_u64();
        if x < zone {
            return (x % n) as usize;
        }
    }
}
