//! The candidate targets a vehicle may choose from, and the feature row the
//! actor scores for each.
//!
//! The paper's action directs a vehicle to a valid node: a pending primary
//! assignment (serve) or an incident node (rescue, or salvage of its assets),
//! and, with a prediction, a node of T_{t+1} that is still normal (guard: be
//! there before the incident arrives, Sec. V-B), or one of the
//! [`MAX_GUARDS`] normal nodes with the most assets at risk by the team's
//! belief (risk at least [`GUARD_RISK`] times assets and pending value):
//! there an incident may burn unseen, or arrive within the horizon.
//! One set of actor weights serves every site because the actor scores each
//! candidate from its own features with shared weights; at most
//! [`MAX_CANDIDATES`] candidates are scored: the nearest ones, and among
//! them the [`FAR_SERVES`] serves of most value per step of travel and
//! service that can be made in time, however far (so that a full list of
//! nearby work does not hide an assignment worth the trip).
//!
//! Feature row (all about [0, 1] or [-1, 1]):
//!
//! | index | feature |
//! |---|---|
//! | 0, 1, 2 | kind: serve, rescue, salvage (one-hot) |
//! | 3 | route distance / (grid width + height) |
//! | 4 | slack / 100, clamped to [-1, 1]: serve: deadline - t - d - Delta t; rescue and salvage: steps to destruction - d |
//! | 5 | severity f / tau |
//! | 6 | assets, min(1, w / assets_scale) |
//! | 7 | value: the assignment's (serve) or the node's pending assignments' (rescue, salvage), min(1, v / assets_scale) |
//! | 8 | predicted probability of an incident at the node at t+1 (0 without prediction) |
//! | 9 | predicted spread: min(1, sum over G' out-neighbours of p_j w_j / assets_scale) (0 without prediction) |
//! | 10 | kind: guard (one-hot with 0, 1, 2) |
//! | 11 | teammates heading for the node, / 2, clamped to 1 |
//! | 12 | 1 if it is the vehicle's current decision |
//! | 13 | share of the episode left, (t_max - t) / t_max |
//! | 14 | work: steps at the node / 100, clamped to 1 (rescue: to put it out alone) |
//! | 15 | sqrt(risk), risk: the chance the node burns within the belief's horizon (unseen now, or caught), by the team's analytic belief ([`crate::belief`]); 0 on nodes that are not normal and without prediction |

use heapless::Vec;

use crate::float::{max, min};
use crate::message::{AssignmentSet, NodeSet};
use crate::mission::Mission;
use crate::route::Routes;
use crate::spread::IncidentClock;
use crate::world::{
    Action, ActionKind, Assignment, MAX_NODES, MAX_VEHICLES, Node, NodeId, NodeState,
};

/// Features per candidate.
pub const ACTOR_FEATURES: usize = 16;
/// Most candidates scored per decision: the nearest, and the
/// [`FAR_SERVES`] among them when the list is full.
///
/// 16, where it was 32: the deployed actor's choices were the same or as
/// good (paired on seeds 0..100 of every site and team size of the
/// evaluation, docs/RUNTIME.md), at half the actor's and the rows' cost.
pub const MAX_CANDIDATES: usize = 16;
/// Most far serves kept beside the nearest candidates: the serves of most
/// value per step of travel and service that can be made before their
/// deadline.
pub const FAR_SERVES: usize = 8;
/// Most guard candidates taken from the belief's risk per decision.
pub const MAX_GUARDS: usize = 12;
/// Least risk (chance to burn within the horizon) of a guard candidate
/// taken from the belief.
pub const GUARD_RISK: f32 = 0.02;

/// One candidate and its feature row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Where to go and what to do.
    pub action: Action,
    /// Route length to it.
    pub distance: u16,
    /// The actor's input row.
    pub features: [f32; ACTOR_FEATURES],
}

/// What the candidate features are computed from.
pub struct Context<'a> {
    /// The site and its rules.
    pub mission: &'a Mission,
    /// The vehicle's view of every node.
    pub view: &'a [Node],
    /// omega_t: finished assignments.
    pub finished: &'a AssignmentSet,
    /// The step.
    pub t: u16,
    /// Routes from the vehicle.
    pub routes: &'a Routes,
    /// Predicted probability per node (ignored without prediction).
    pub predicted: &'a [f32],
    /// T_{t+1}: the union of this vehicle's and its teammates' predicted
    /// sets (guard candidates come from it when prediction is used).
    pub predicted_set: &'a NodeSet,
    /// This vehicle's id.
    pub vehicle: u8,
    /// Teammates' next decisions, indexed by vehicle id (own slot `None`).
    pub teammates: &'a TeamDecisions,
    /// The vehicle's current decision.
    pub current: Option<Action>,
    /// Per node, the chance to burn within the belief's horizon
    /// ([`crate::belief::Belief::risk`]; empty without prediction).
    pub risk: &'a [f32],
    /// Whether the prediction features are used (P-MADDPG) or zero (MADDPG).
    pub use_prediction: bool,
    /// Assets that map to feature value 1.
    pub assets_scale: f32,
    /// The timing tables of the mission's incident model, when made
    /// ([`crate::belief::Belief::clock`]; the caller checks that they are
    /// the mission's model's); without them each call computes.
    pub clock: Option<&'a IncidentClock>,
}

/// Offers the entry `item` of order `key` (`key_of` reads an entry's) to
/// the list of the nearest candidates, ranked by key: a full list whose
/// last entry does not come after it keeps it out with no search (the
/// search would find the end).
#[inline(always)]
fn offer_nearest<T: Copy, const N: usize>(
    list: &mut Vec<T, N>,
    key: u64,
    item: T,
    key_of: impl Fn(&T) -> u64,
) {
    if list.is_full() && list.last().is_some_and(|b| key_of(b) <= key) {
        return;
    }
    insert_ranked(list, item, |b| key_of(b) > key);
}

/// Whether a far serve of `(rate, key)` ranks below one of rate `rate`
/// and order `key`: a lower rate, or the same rate and a later key.
#[inline(always)]
fn far_ranks_below((b_rate, b_key): (f32, u64), rate: f32, key: u64) -> bool {
    b_rate < rate || (b_rate == rate && b_key > key)
}

/// Inserts `item` into the ranked `list` before its first entry that
/// `ranks_below` says ranks below the item (at the end if none does); a
/// full list drops its last entry to make room, and stays as it is when
/// the item would come last. The bounded sorted insert of every ranked
/// list here (the candidates, the far serves, the belief's guards).
fn insert_ranked<T: Copy, const N: usize>(
    list: &mut Vec<T, N>,
    item: T,
    ranks_below: impl Fn(&T) -> bool,
) {
    let position = list.iter().position(ranks_below).unwrap_or(list.len());
    if position < N {
        if list.is_full() {
            list.pop();
        }
        // The entries from `position` on move up one place each, the item
        // takes its place: for lists this short cheaper than the
        // library's insert, which calls `memmove` (about 180 instructions
        // a call on the Cortex-M4).
        if list.push(item).is_ok() {
            let entries = list.as_mut_slice();
            for k in (position + 1..entries.len()).rev() {
                if let Some([before, at]) = entries.get_mut(k - 1..=k) {
                    *at = *before;
                }
            }
            if let Some(slot) = entries.get_mut(position) {
                *slot = item;
            }
        }
    }
}

impl Context<'_> {
    /// [`crate::spread::IncidentParams::steps_to_destruction`] of the
    /// mission's incident model, by its clock when there is one.
    fn steps_to_destruction(&self, severity: f32) -> u16 {
        match self.clock {
            Some(clock) => clock.steps_to_destruction(severity),
            None => self.mission.incident.steps_to_destruction(severity),
        }
    }

    /// `steps_to_destruction(severity).min(cap)`.
    fn steps_to_destruction_within(&self, severity: f32, cap: u16) -> u16 {
        match self.clock {
            Some(clock) => clock.steps_to_destruction_within(severity, cap),
            None => self
                .mission
                .incident
                .steps_to_destruction(severity)
                .min(cap),
        }
    }

    fn node(&self, id: NodeId) -> Option<&Node> {
        self.view.get(id.index())
    }

    /// Index and assignment of the earliest-deadline open assignment at `node`.
    fn open_assignment(&self, node: NodeId) -> Option<(usize, u16, u32)> {
        self.mission
            .assignments
            .iter()
            .enumerate()
            .filter(|(k, a)| {
                a.node == node
                    && a.release <= self.t
                    && a.deadline >= self.t
                    && !self.finished.contains(*k)
            })
            .map(|(k, a)| (k, a.deadline, a.value))
            .min_by_key(|(_, deadline, _)| *deadline)
    }

    /// Whether `action` is valid in this view (the rules of the simulator).
    pub fn is_valid(&self, action: &Action) -> bool {
        let Some(node) = self.node(action.target) else {
            return false;
        };
        let open =
            action.kind == ActionKind::Serve && self.open_assignment(action.target).is_some();
        action.kind.allows(node, open)
    }

    /// Per node: the earliest open assignment (its index) and the value of
    /// all pending assignments, in one pass over O.
    fn fill_tables(&self, tables: &mut Tables<'_>) {
        for (k, a) in self.mission.assignments.iter().enumerate() {
            if a.deadline < self.t || self.finished.contains(k) {
                continue;
            }
            if let Some(p) = tables.pending.get_mut(a.node.index()) {
                *p = p.saturating_add(a.value);
            }
            let earlier = tables.open(a.node).is_none_or(|(d, _)| a.deadline < d);
            if a.release <= self.t
                && earlier
                && let Some(open) = tables.open.get_mut(a.node.index())
            {
                *open = k as u16;
                tables.open_nodes.insert(a.node);
            }
        }
    }

    /// The belief's risk at a normal node (0 elsewhere and without
    /// prediction).
    fn risk_at(&self, id: NodeId, node: &Node) -> f32 {
        if !self.use_prediction || node.state != NodeState::Normal {
            return 0.0;
        }
        self.risk
            .get(id.index())
            .copied()
            .unwrap_or(0.0)
            .clamp(0.0, 1.0)
    }

    /// Feature 15: the square root of the risk, so that the small risks that
    /// tell guard candidates apart keep their resolution in the actor's
    /// int8 input (a risk of 0.02 is 18 of 127 steps, not 3).
    fn risk_feature(&self, id: NodeId, node: &Node) -> f32 {
        runtime_dsp::sqrt(self.risk_at(id, node))
    }

    /// The [`MAX_GUARDS`] normal nodes with the most at stake (risk times
    /// assets and pending value) whose risk is at least [`GUARD_RISK`];
    /// ties by node id.
    fn belief_guards(&self, tables: &Tables<'_>) -> NodeSet {
        let mut best: Vec<(f32, u16), MAX_GUARDS> = Vec::new();
        for (i, node) in self.view.iter().enumerate() {
            let risk = self.risk_at(NodeId(i as u16), node);
            if risk < GUARD_RISK {
                continue;
            }
            let pending = tables.pending.get(i).copied().unwrap_or(0);
            let stake = risk * (node.assets as f32 + pending as f32);
            // A full list whose last entry is at least this stake keeps it
            // out, as the search would find: no search. (The numbers of
            // the list descend, wherever a NaN lies among them, so its last
            // entry, when a number, is their least.)
            if best.is_full() && best.last().is_some_and(|b| b.0 >= stake) {
                continue;
            }
            insert_ranked(&mut best, (stake, i as u16), |b| b.0 < stake);
        }
        let mut set = NodeSet::default();
        for (_, i) in best {
            set.insert(NodeId(i));
        }
        set
    }

    fn features(
        &self,
        action: Action,
        distance: u16,
        tables: &Tables<'_>,
    ) -> [f32; ACTOR_FEATURES] {
        let mission = self.mission;
        let site = &mission.site;
        let params = &mission.incident;
        let node = self.node(action.target).copied().unwrap_or_default();
        let scale = if self.assets_scale > 0.0 {
            self.assets_scale
        } else {
            1.0
        };
        let d = f32::from(distance);
        let pending = tables
            .pending
            .get(action.target.index())
            .copied()
            .unwrap_or(0);
        let (slack, value, work) = match action.kind {
            ActionKind::Serve => {
                let (deadline, value) = tables.open(action.target).unwrap_or((self.t, 0));
                let slack =
                    f32::from(deadline) - f32::from(self.t) - d - f32::from(mission.service_steps);
                (slack, value as f32, f32::from(mission.service_steps))
            }
            ActionKind::Rescue => {
                let lasts = f32::from(self.steps_to_destruction(node.severity));
                let work = f32::from(params.steps_to_extinguish(node.severity, 1));
                (lasts - d, pending as f32, work)
            }
            ActionKind::Salvage => {
                let lasts = f32::from(self.steps_to_destruction(node.severity));
                let work = 2.0 * f32::from(mission.load_steps);
                (lasts - d, pending as f32, work)
            }
            // A guard has no deadline: the sooner it is there the better.
            ActionKind::Guard => (-d, pending as f32, 0.0),
        };
        let (p, spread) = if self.use_prediction {
            let p = self
                .predicted
                .get(action.target.index())
                .copied()
                .unwrap_or(0.0);
            let spread: f32 = site
                .spread
                .out_edges(action.target)
                .filter(|(to, _)| self.node(*to).is_some_and(|n| n.state == NodeState::Normal))
                .map(|(to, _)| {
                    let w = self.node(to).map_or(0.0, |n| n.assets as f32);
                    self.predicted.get(to.index()).copied().unwrap_or(0.0) * w / scale
                })
                .sum();
            (p, min(spread, 1.0))
        } else {
            (0.0, 0.0)
        };
        let heading = self
            .teammates
            .iter()
            .flatten()
            .filter(|a| a.target == action.target)
            .count();
        let steps = f32::from(mission.steps.max(1));
        let kind = |k: ActionKind| if action.kind == k { 1.0 } else { 0.0 };
        [
            kind(ActionKind::Serve),
            kind(ActionKind::Rescue),
            kind(ActionKind::Salvage),
            d / max(f32::from(site.width) + f32::from(site.height), 1.0),
            (slack / 100.0).clamp(-1.0, 1.0),
            (node.severity / params.tau).clamp(0.0, 1.0),
            min(node.assets as f32 / scale, 1.0),
            min(value / scale, 1.0),
            p,
            spread,
            kind(ActionKind::Guard),
            min(heading as f32 / 2.0, 1.0),
            if self.current == Some(action) {
                1.0
            } else {
                0.0
            },
            max(steps - f32::from(self.t), 0.0) / steps,
            min(work / 100.0, 1.0),
            self.risk_feature(action.target, &node),
        ]
    }

    /// The valid candidates, nearest first (ties: serve, rescue, salvage,
    /// guard, then node id), at most [`MAX_CANDIDATES`]. An assignment or a
    /// guard a teammate of lower id heads for is left out (vehicles decide in
    /// id order, so two never keep swapping one task); incidents stay (n
    /// vehicles rescue in CT / n). Salvage is offered where one vehicle could
    /// not put the incident out before the node is destroyed. Guard is
    /// offered only with prediction, at the normal nodes of T_{t+1} and at
    /// the belief's guards ([`MAX_GUARDS`] at most). When more candidates
    /// are valid than the list holds, the [`FAR_SERVES`] serves of most
    /// value per step (assignment value over route length plus service
    /// steps; among those that can be done by the deadline; ties nearest
    /// first) take the places of the farthest others.
    ///
    /// Cost: one pass over the nodes, one over the assignments per node with
    /// an open assignment, an insertion into a list of at most
    /// [`MAX_CANDIDATES`] per valid candidate and one into a list of at most
    /// [`FAR_SERVES`] per serve that can be made in time.
    pub fn candidates(&self) -> Vec<Candidate, MAX_CANDIDATES> {
        let mut out = Vec::new();
        self.candidates_into(&mut out);
        out
    }

    /// [`Context::candidates`], written into `out` (cleared first): where
    /// the step keeps them, so that the list is not built on the stack and
    /// copied there.
    pub fn candidates_into(&self, out: &mut Vec<Candidate, MAX_CANDIDATES>) {
        out.clear();
        self.each_candidate(&mut |action, distance, features| {
            let _ = out.push(Candidate {
                action,
                distance,
                features: *features,
            });
        });
    }

    /// The candidates of [`Context::candidates`], in their order, each
    /// given to `emit` as it is made (action, distance, feature row): for
    /// a caller that keeps less of each than the whole candidate. One body
    /// for every caller (`dyn`): a copy per caller took 7 KB of flash.
    pub fn each_candidate(&self, emit: &mut dyn FnMut(Action, u16, &[f32; ACTOR_FEATURES])) {
        // Filled where it lies (1.5 KB at 256 nodes), not returned by value.
        let mut tables = Tables {
            assignments: &self.mission.assignments,
            open: [NO_ASSIGNMENT; MAX_NODES],
            pending: [0; MAX_NODES],
            open_nodes: NodeSet::default(),
        };
        self.fill_tables(&mut tables);
        let guards = if self.use_prediction {
            self.predicted_set.union(&self.belief_guards(&tables))
        } else {
            NodeSet::default()
        };
        let params = &self.mission.incident;
        // The list in order of (distance, kind, node), that triple packed
        // into one u64 (`order`): one comparison per entry passed.
        let mut best: Vec<(u64, u16, Action), MAX_CANDIDATES> = Vec::new();
        let mut offer = |action: Action, distance: u16| {
            let key = order(distance, action);
            offer_nearest(&mut best, key, (key, distance, action), |b| b.0);
        };
        // The serves of most value per step that can still be made in
        // time, kept apart so that a far assignment worth the trip stays a
        // candidate when the nearest list is full.
        let mut far: Vec<(f32, u64, u16, Action), FAR_SERVES> = Vec::new();
        let service = f32::from(self.mission.service_steps);
        let t = self.t;
        let mut offer_far = |action: Action, distance: u16, deadline: u16, value: u32| {
            let steps = f32::from(distance) + service;
            if f32::from(deadline) - f32::from(t) < steps {
                return;
            }
            let rate = value as f32 / max(steps, 1.0);
            let key = order(distance, action);
            insert_ranked(&mut far, (rate, key, distance, action), |b| {
                far_ranks_below((b.0, b.1), rate, key)
            });
        };
        let taken = |action: &Action| {
            self.teammates
                .iter()
                .take(usize::from(self.vehicle))
                .flatten()
                .any(|a| a == action)
        };
        // Only a node with an incident, an open assignment or a guard
        // gives a candidate. The list is the same in any order of the
        // offers (each candidate's key is its own, and the lists keep the
        // first of a total order), so those nodes alone are visited.
        let mut visit = guards.union(&tables.open_nodes);
        for (i, node) in self.view.iter().enumerate() {
            if node.state == NodeState::Incident {
                visit.insert(NodeId(i as u16));
            }
        }
        for id in visit.iter() {
            let Some(node) = self.view.get(id.index()) else {
                continue;
            };
            let Some(distance) = self.routes.distance(id) else {
                continue;
            };
            if node.state == NodeState::Incident {
                offer(
                    Action {
                        target: id,
                        kind: ActionKind::Rescue,
                    },
                    distance,
                );
                // Only whether it lasts less than the work: its steps
                // capped at the work, which the clock's table answers
                // without a logarithm when the work is short.
                let work = params.steps_to_extinguish(node.severity, 1);
                if node.assets > 0 && self.steps_to_destruction_within(node.severity, work) < work {
                    offer(
                        Action {
                            target: id,
                            kind: ActionKind::Salvage,
                        },
                        distance,
                    );
                }
            }
            let serve = Action {
                target: id,
                kind: ActionKind::Serve,
            };
            if let Some((deadline, value)) = tables.open(id)
                && node.state != NodeState::Scrapped
                && !taken(&serve)
            {
                offer(serve, distance);
                offer_far(serve, distance, deadline, value);
            }
            let guard = Action {
                target: id,
                kind: ActionKind::Guard,
            };
            if guards.contains(id) && node.state == NodeState::Normal && !taken(&guard) {
                offer(guard, distance);
            }
        }
        // The far serves not among the nearest take the places of the
        // farthest of the nearest; the list stays in (distance, kind, node)
        // order. A list that is not full holds every candidate offered, the
        // far serves among them: nothing to do.
        if best.is_full() {
            best.retain(|b| !far.iter().any(|f| f.1 == b.0));
            best.truncate(MAX_CANDIDATES - far.len());
            for (_, key, distance, action) in far {
                insert_ranked(&mut best, (key, distance, action), |b| b.0 > key);
            }
        }
        for (_, distance, action) in best {
            emit(action, distance, &self.features(action, distance, &tables));
        }
    }
}

/// A candidate's place in the list as one number: its distance, then its
/// kind (serve, rescue, salvage, guard), then its node, from the most
/// significant bits down, so that the numbers order as those triples do.
fn order(distance: u16, action: Action) -> u64 {
    (u64::from(distance) << 24) | (u64::from(action.kind as u8) << 16) | u64::from(action.target.0)
}

/// Per-node assignment facts for one step: the earliest open assignment
/// of each node, and the value of all its pending assignments. Kept as
/// plain arrays (1.5 KB at 256 nodes, where an array of
/// `Option<(u16, u32)>` takes 3 KB of the step's stack; each node's open
/// assignment as its index, 0.5 KB, where its deadline and value took 1.5).
struct Tables<'a> {
    assignments: &'a [Assignment],
    /// Per node, the index of its open assignment with the earliest
    /// deadline (the first of them), [`NO_ASSIGNMENT`] where none is open:
    /// 2 bytes a node, where its deadline and value took 6.
    open: [u16; MAX_NODES],
    pending: [u32; MAX_NODES],
    /// The nodes with an open assignment.
    open_nodes: NodeSet,
}

/// [`Tables::open`]'s mark of a node without an open assignment (above
/// every index: there are at most [`crate::world::MAX_ASSIGNMENTS`]).
const NO_ASSIGNMENT: u16 = u16::MAX;

impl Tables<'_> {
    /// The earliest open assignment at `node`: (deadline, value).
    fn open(&self, node: NodeId) -> Option<(u16, u32)> {
        let k = *self.open.get(node.index())?;
        let a = self.assignments.get(usize::from(k))?;
        Some((a.deadline, a.value))
    }
}

/// Teammates' decisions by vehicle id (`None` where unknown or own).
pub type TeamDecisions = [Option<Action>; MAX_VEHICLES];

#[cfg(test)]
mod tests {
    use super::*;

    /// The ranked lists keep the first entries of a total order whatever
    /// the order of the insertions (what lets `each_candidate` visit only
    /// the nodes that give candidates): the candidates' list (by key, with
    /// its full-list shortcut) and the far serves' (by rate, then key),
    /// over many orders of the same unique entries, ties of rate among them.
    #[test]
    fn a_ranked_list_does_not_depend_on_the_order_of_insertion() {
        let mut next = crate::testing::xorshift_from(0x0bad_cafe_u32);
        for round in 0..200 {
            let count = 1 + (round % 40) as usize;
            let entries: heapless::Vec<(f32, u64), 64> = (0..count)
                .map(|k| {
                    (
                        (next() % 7) as f32,
                        (k as u64) << 8 | u64::from(next() % 200),
                    )
                })
                .collect();
            let ranked = |order: &[usize]| {
                let mut best: Vec<u64, MAX_CANDIDATES> = Vec::new();
                let mut far: Vec<(f32, u64), FAR_SERVES> = Vec::new();
                for &k in order {
                    let (rate, key) = entries[k];
                    offer_nearest(&mut best, key, key, |b| *b);
                    insert_ranked(&mut far, (rate, key), |b| far_ranks_below(*b, rate, key));
                }
                (best, far)
            };
            let forward: heapless::Vec<usize, 64> = (0..count).collect();
            let want = ranked(&forward);
            for _ in 0..10 {
                let mut order = forward.clone();
                for i in (1..count).rev() {
                    order.swap(i, next() as usize % (i + 1));
                }
                assert_eq!(ranked(&order), want, "round {round}: {order:?}");
            }
        }
    }

    #[test]
    fn candidates_order_by_distance_then_kind_then_node() {
        let kinds = [
            ActionKind::Serve,
            ActionKind::Rescue,
            ActionKind::Salvage,
            ActionKind::Guard,
        ];
        let values = [0u16, 1, 255, 256, 65_534, u16::MAX];
        let all: Vec<(u16, Action), 144> = values
            .iter()
            .flat_map(|&d| {
                kinds.iter().flat_map(move |&kind| {
                    values.map(move |n| {
                        (
                            d,
                            Action {
                                target: NodeId(n),
                                kind,
                            },
                        )
                    })
                })
            })
            .collect();
        for a in &all {
            for b in &all {
                let pair = |(d, x): &(u16, Action)| (*d, x.kind as u8, x.target.0);
                assert_eq!(
                    order(a.0, a.1).cmp(&order(b.0, b.1)),
                    pair(a).cmp(&pair(b)),
                    "{a:?} {b:?}"
                );
            }
        }
    }
}
