//! The conflict-free assignment baseline: every step, an optimal matching of
//! vehicles to valid nodes (Kuhn-Munkres, from the `pathfinding` crate); with
//! guard columns from the analytic prediction (`assignment-guard`); and the
//! same planner on the true state (`oracle`, a full-information reference).

use pathfinding::kuhn_munkres::kuhn_munkres;
use pathfinding::matrix::Matrix;
use runtime::world::{Action, ActionKind, NodeId, NodeState};

use runtime::belief::HORIZON;
use runtime::candidates::GUARD_RISK;

use super::belief::Belief;
use super::{Policy, candidates};
use crate::observation::Observation;

/// Assignment: each step the vehicles that are not busy at their target are
/// matched to targets so that the summed weight is largest, one vehicle per
/// target (two per incident, as n vehicles finish in CT/n). A target's weight
/// for a vehicle is the value it secures, in units of the mean assignment
/// value, per step it costs:
///
/// * serve: the assignment's value, more when the node burns or is exposed
///   (P_j from the team's view) or its deadline is close; only if the vehicle
///   can finish before the deadline;
/// * rescue: the assets at the node, its pending assignments, and the assets
///   the incident is expected to spread to (sum over G' of g_ij w_j); only if
///   the vehicle can arrive before the node is destroyed;
/// * salvage: a carry-load of assets from a node that would be lost before
///   one vehicle could put its incident out.
///
/// With guard (`assignment-guard`, `oracle`) it also plans the pre-emptive
/// actions on the nodes P_j predicts: guard (the stake of the node times its
/// chance to ignite within `HORIZON` (30) steps, for the steps spent there) and
/// pre-emptive salvage of a node likely to ignite. A vehicle may also stay
/// idle (weight 0).
#[derive(Clone, Debug)]
pub struct AssignmentPolicy {
    guard: bool,
    full_information: bool,
    belief: Belief,
}

/// Weight units per mean assignment value.
const VALUE: f64 = 1000.0;
/// Slack (steps) at which an assignment's urgency bonus has halved.
const SLACK: f64 = 10.0;
/// Factor on the weight of a vehicle's current target, against dithering.
const KEEP: f64 = 1.3;
/// Share of the assets an incident is expected to spread to that a rescue
/// is credited with.
const SPREAD_SHARE: f64 = 0.5;
/// Chance of ignition within [`HORIZON`] steps above which the assets of a
/// normal node are worth carrying away pre-emptively.
const SALVAGE_RISK: f64 = 0.5;
/// Guard columns per vehicle planned (the most valuable ones).
const GUARDS_PER_VEHICLE: usize = 3;

impl AssignmentPolicy {
    /// The plain planner (`assignment`): no pre-emptive action.
    pub fn plain() -> Self {
        Self {
            guard: false,
            full_information: false,
            belief: Belief::default(),
        }
    }

    /// With guard and pre-emptive salvage on the team's analytic P_j
    /// (`assignment-guard`).
    pub fn guarding() -> Self {
        Self {
            guard: true,
            full_information: false,
            belief: Belief::default(),
        }
    }

    /// The full-information reference (`oracle`): `assignment-guard` given
    /// the true state (every incident, its true severity, the true P_j).
    pub fn oracle() -> Self {
        Self {
            guard: true,
            full_information: true,
            belief: Belief::default(),
        }
    }
}

/// One target column of the matching.
struct Column {
    action: Action,
    /// Value secured, in assets (or assignment value).
    value: f64,
    /// Steps of work at the target.
    work: f64,
    /// Last step the work is of use (serve: finish by; others: arrive before).
    deadline: Option<u16>,
}

/// What every column is computed from, once per step.
struct Plan<'o, 'a> {
    observation: &'o Observation<'a>,
    belief: &'o Belief,
    actions: &'o [Option<Action>],
    free: Vec<usize>,
    p: Vec<f32>,
    mean_value: f64,
}

impl Policy for AssignmentPolicy {
    fn name(&self) -> &'static str {
        match (self.guard, self.full_information) {
            (_, true) => "oracle",
            (true, false) => "assignment-guard",
            (false, false) => "assignment",
        }
    }

    fn full_information(&self) -> bool {
        self.full_information
    }

    fn reset(&mut self, _seed: u64) {
        self.belief = Belief::default();
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        if self.guard {
            self.belief.update(observation);
        }
        let free = free_vehicles(observation, actions);
        if free.is_empty() {
            return;
        }
        let mean_value = observation
            .assignments
            .iter()
            .map(|a| f64::from(a.value))
            .sum::<f64>()
            / observation.assignments.len().max(1) as f64;
        let plan = Plan {
            observation,
            belief: &self.belief,
            actions,
            free,
            p: observation.ignition_probabilities(),
            mean_value: mean_value.max(1.0),
        };
        let mut columns = plan.incident_and_serve_columns();
        if self.guard {
            columns.extend(plan.pre_emptive_columns());
        }
        let chosen = plan.matching(&columns);
        for (v, action) in chosen {
            actions[v] = action;
        }
    }
}

/// Vehicles to plan: all but those at work at their target (serving,
/// rescuing, loading) and those carrying a load. A guard is planned again
/// every step (it never finishes), with the bonus of a current target.
fn free_vehicles(observation: &Observation<'_>, actions: &[Option<Action>]) -> Vec<usize> {
    (0..actions.len())
        .filter(|&v| {
            let vehicle = &observation.vehicles[v];
            let working = actions[v].is_some_and(|a| {
                a.kind != ActionKind::Guard
                    && a.target == vehicle.at
                    && vehicle.heading.is_none()
                    && observation.is_valid(&a)
            });
            vehicle.load == 0 && !working
        })
        .collect()
}

impl Plan<'_, '_> {
    fn pending_value(&self, node: NodeId) -> f64 {
        self.observation
            .pending()
            .filter(|(_, a)| a.node == node)
            .map(|(_, a)| f64::from(a.value))
            .sum()
    }

    /// Vehicles not being planned that already rescue `node`.
    fn busy_rescuers(&self, node: NodeId) -> usize {
        let rescue = Some(Action {
            target: node,
            kind: ActionKind::Rescue,
        });
        (0..self.actions.len())
            .filter(|v| !self.free.contains(v) && self.actions[*v] == rescue)
            .count()
    }

    fn salvage_work(&self) -> f64 {
        2.0 * f64::from(self.observation.scenario.load_steps) + 6.0
    }

    /// Serve, rescue and salvage columns of the valid candidates.
    fn incident_and_serve_columns(&self) -> Vec<Column> {
        let mut columns = Vec::new();
        for c in candidates(self.observation) {
            match c.action.kind {
                ActionKind::Serve => columns.push(self.serve_column(c.action, c.deadline)),
                ActionKind::Rescue => self.rescue_columns(c.action, &mut columns),
                ActionKind::Salvage | ActionKind::Guard => {}
            }
        }
        columns
    }

    fn serve_column(&self, action: Action, deadline: u16) -> Column {
        let observation = self.observation;
        let node = action.target;
        let burning = observation.view[node.index()].state == NodeState::Incident;
        let exposure = 1.0 + f64::from(self.p[node.index()]) + if burning { 0.5 } else { 0.0 };
        let value = observation
            .open()
            .find(|(_, a)| a.node == node && a.deadline == deadline)
            .map_or(0.0, |(_, a)| f64::from(a.value));
        Column {
            action,
            value: value * exposure,
            work: f64::from(observation.scenario.service_steps),
            deadline: Some(deadline),
        }
    }

    /// Rescue columns (one per rescuer slot still open, two at most) and a
    /// salvage column when one vehicle could not put the incident out in
    /// time.
    fn rescue_columns(&self, action: Action, columns: &mut Vec<Column>) {
        let observation = self.observation;
        let scenario = observation.scenario;
        let params = &scenario.incident;
        let node = action.target;
        let view = &observation.view[node.index()];
        let lasts = params.steps_to_destruction(view.severity);
        // Assets are only lost if the node is destroyed before the episode
        // ends; spread damage likewise needs time to land.
        let left = f64::from(scenario.steps.saturating_sub(observation.t));
        let direct = if f64::from(lasts) < left {
            f64::from(view.assets) + self.pending_value(node)
        } else {
            0.0
        };
        let stake = direct + self.spread_stake(node, lasts) * (left / f64::from(scenario.steps));
        // Steps n rescuers need (the incident grows while fought, so it may
        // outrun one vehicle or both).
        let work = |n: u16| match params.steps_to_extinguish(view.severity, n) {
            u16::MAX => None,
            steps => Some(f64::from(steps)),
        };
        let deadline = Some(observation.t.saturating_add(lasts));
        for slot in self.busy_rescuers(node)..2 {
            let share = if slot == 0 { 1.0 } else { 0.5 };
            // A first rescuer that cannot put it out alone counts on a second.
            let Some(steps) = work(slot as u16 + 1).or_else(|| work(2).map(|w| 2.0 * w)) else {
                continue;
            };
            columns.push(Column {
                action,
                value: stake * share,
                work: steps,
                deadline,
            });
        }
        if view.assets > 0 && work(1).is_none_or(|w| f64::from(lasts) < w) {
            columns.push(Column {
                action: Action {
                    target: node,
                    kind: ActionKind::Salvage,
                },
                value: f64::from(view.assets.min(scenario.carry_capacity)),
                work: self.salvage_work(),
                deadline,
            });
        }
    }

    /// Assets of the normal G' neighbours of `node` expected to catch fire
    /// before it burns out, counted at [`SPREAD_SHARE`] (they can be rescued
    /// in turn).
    fn spread_stake(&self, node: NodeId, lasts: u16) -> f64 {
        let observation = self.observation;
        let site = &observation.scenario.site;
        let params = &observation.scenario.incident;
        let severity = observation.view[node.index()].severity;
        site.spread
            .out_edges(node)
            .filter(|(to, _)| observation.view[to.index()].state == NodeState::Normal)
            .map(|(to, coupling)| {
                let g = params.spread_probability(severity, coupling, site.flammability(to));
                let caught = 1.0 - (1.0 - f64::from(g)).powf(f64::from(lasts.min(HORIZON)));
                SPREAD_SHARE * caught * f64::from(observation.view[to.index()].assets)
            })
            .sum()
    }

    /// Guard and pre-emptive salvage columns at the normal nodes the team's
    /// belief puts at risk ([`runtime::belief::Belief::risk`]): the most
    /// valuable [`GUARDS_PER_VEHICLE`] per planned vehicle whose chance to
    /// burn within [`HORIZON`] steps is at least [`GUARD_RISK`].
    fn pre_emptive_columns(&self) -> Vec<Column> {
        let observation = self.observation;
        let scenario = observation.scenario;
        let horizon = HORIZON.min(scenario.steps.saturating_sub(observation.t));
        let rescuers = |node: NodeId| {
            let rescue = Some(Action {
                target: node,
                kind: ActionKind::Rescue,
            });
            self.actions.iter().filter(|a| **a == rescue).count() as u16
        };
        let risk = self.belief.risk(observation, horizon, rescuers);
        let mut guards: Vec<(f64, Column)> = Vec::new();
        let mut columns = Vec::new();
        for (i, node) in observation.view.iter().enumerate() {
            if node.state != NodeState::Normal {
                continue;
            }
            let target = NodeId(i as u16);
            // Burning unseen already (found on arrival), or catching fire
            // within the horizon (caught by the guard).
            let r = f64::from(risk[i]);
            if r < f64::from(GUARD_RISK) {
                continue;
            }
            let future = (r - f64::from(self.belief.hidden(i))).max(0.0);
            let stake = f64::from(node.assets) + self.pending_value(target);
            let guard = Column {
                action: Action {
                    target,
                    kind: ActionKind::Guard,
                },
                value: r * stake,
                work: f64::from(horizon) * future / r,
                deadline: None,
            };
            guards.push((guard.value, guard));
            if r > SALVAGE_RISK && node.assets > 0 {
                columns.push(Column {
                    action: Action {
                        target,
                        kind: ActionKind::Salvage,
                    },
                    value: r * f64::from(node.assets.min(scenario.carry_capacity)),
                    work: self.salvage_work(),
                    deadline: None,
                });
            }
        }
        guards.sort_by(|a, b| b.0.total_cmp(&a.0));
        let keep = GUARDS_PER_VEHICLE * self.free.len();
        columns.extend(guards.into_iter().take(keep).map(|(_, c)| c));
        columns
    }

    /// Vehicle `v`'s weight for `column` (None when infeasible).
    fn weight(&self, v: usize, column: &Column) -> Option<i64> {
        let observation = self.observation;
        let vehicle = &observation.vehicles[v];
        let d = observation.distance(vehicle, column.action.target);
        if d == u16::MAX {
            return None;
        }
        let finish = f64::from(observation.t) + f64::from(d) + column.work;
        let feasible = match (column.action.kind, column.deadline) {
            (ActionKind::Serve, Some(deadline)) => finish <= f64::from(deadline),
            (_, Some(deadline)) => observation.t.saturating_add(d) < deadline,
            (_, None) => true,
        };
        if !feasible {
            return None;
        }
        // Value secured per step spent; an assignment is worth up to twice
        // as much as its slack runs out.
        let urgency = match (column.action.kind, column.deadline) {
            (ActionKind::Serve, Some(deadline)) => {
                1.0 + 1.0 / (1.0 + (f64::from(deadline) - finish).max(0.0) / SLACK)
            }
            _ => 1.0,
        };
        let rate =
            VALUE * urgency * column.value / self.mean_value / (f64::from(d) + column.work + 1.0);
        let keep = if self.actions[v] == Some(column.action) {
            KEEP
        } else {
            1.0
        };
        Some((rate * keep).round() as i64)
    }

    /// The best matching of the free vehicles to `columns` (one idle
    /// column per vehicle): each free vehicle's new decision.
    fn matching(&self, columns: &[Column]) -> Vec<(usize, Option<Action>)> {
        let rows = self.free.len();
        let width = columns.len() + rows;
        let mut weights = Vec::with_capacity(rows * width);
        for &v in &self.free {
            weights.extend(
                columns
                    .iter()
                    .map(|c| self.weight(v, c).unwrap_or(-1_000_000_000)),
            );
            weights.extend(std::iter::repeat_n(0i64, rows));
        }
        let Ok(matrix) = Matrix::from_vec(rows, width, weights) else {
            return Vec::new();
        };
        let (_, chosen) = kuhn_munkres(&matrix);
        self.free
            .iter()
            .enumerate()
            .map(|(row, &v)| {
                let column = chosen.get(row).copied().unwrap_or(usize::MAX);
                let weight = matrix.get((row, column)).copied().unwrap_or(0);
                (
                    v,
                    columns.get(column).filter(|_| weight > 0).map(|c| c.action),
                )
            })
            .collect()
    }
}
