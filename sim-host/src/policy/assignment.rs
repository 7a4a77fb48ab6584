//! The conflict-free assignment baseline: every step, an optimal matching of
//! vehicles to valid nodes (Kuhn-Munkres, from the `pathfinding` crate).

use pathfinding::kuhn_munkres::kuhn_munkres;
use pathfinding::matrix::Matrix;
use runtime::world::{Action, ActionKind, NodeId, NodeState};

use super::{Policy, candidates};
use crate::episode::Observation;

/// Assignment: each step the vehicles that are not busy at their target are
/// matched to targets so that the summed weight is largest, one vehicle per
/// target (two per incident, as n vehicles finish in CT/n). A target's weight
/// for a vehicle is the value it secures, in units of the mean assignment
/// value, minus the steps it costs:
///
/// * serve: the assignment's value, more when the node burns or is exposed
///   (P_j from the team's view) or its deadline is close; only if the vehicle
///   can finish before the deadline;
/// * rescue: the assets at the node, its pending assignments, and the assets
///   the incident is expected to spread to (sum over G' of g_ij w_j); only if
///   the vehicle can arrive before the node is destroyed;
/// * salvage: a carry-load of assets from a node that would be lost before
///   the team could put its incident out, or from an exposed node.
///
/// A vehicle may also stay idle (weight 0).
#[derive(Clone, Debug, Default)]
pub struct AssignmentPolicy;

/// Weight units per mean assignment value.
const VALUE: f64 = 1000.0;
/// Slack (steps) at which an assignment's urgency bonus has halved.
const SLACK: f64 = 10.0;
/// Factor on the weight of a vehicle's current target, against dithering.
const KEEP: f64 = 1.3;
/// Steps of spread looked ahead when valuing a rescue.
const HORIZON: u16 = 30;
/// Share of the assets an incident is expected to spread to that a rescue
/// is credited with.
const SPREAD_SHARE: f64 = 0.5;

impl Policy for AssignmentPolicy {
    fn name(&self) -> &'static str {
        "assignment"
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        let scenario = observation.scenario;
        let params = &scenario.incident;
        let site = &scenario.site;
        // Vehicles busy at their target keep working; the rest are planned.
        let free: Vec<usize> = (0..actions.len())
            .filter(|&v| {
                let vehicle = &observation.vehicles[v];
                let working = actions[v].is_some_and(|a| {
                    a.target == vehicle.at && vehicle.heading.is_none() && observation.is_valid(&a)
                });
                vehicle.load == 0 && !working
            })
            .collect();
        if free.is_empty() {
            return;
        }
        let p = observation.ignition_probabilities();
        let mean_value = observation
            .assignments
            .iter()
            .map(|a| f64::from(a.value))
            .sum::<f64>()
            / observation.assignments.len().max(1) as f64;
        let mean_value = mean_value.max(1.0);
        let pending_value = |node: NodeId| -> f64 {
            observation
                .pending()
                .filter(|(_, a)| a.node == node)
                .map(|(_, a)| f64::from(a.value))
                .sum()
        };
        let busy_rescuers = |node: NodeId| {
            (0..actions.len())
                .filter(|v| !free.contains(v))
                .filter(|&v| {
                    actions[v]
                        == Some(Action {
                            target: node,
                            kind: ActionKind::Rescue,
                        })
                })
                .count()
        };

        // Columns: (action, per-vehicle weight function inputs).
        struct Column {
            action: Action,
            value: f64,
            work: f64,
            deadline: Option<u16>,
        }
        let mut columns: Vec<Column> = Vec::new();
        for c in candidates(observation) {
            let node = c.action.target;
            let view = &observation.view[node.index()];
            match c.action.kind {
                ActionKind::Serve => {
                    let exposure = 1.0
                        + f64::from(p[node.index()])
                        + if view.state == NodeState::Incident {
                            0.5
                        } else {
                            0.0
                        };
                    let value = observation
                        .open()
                        .filter(|(_, a)| a.node == node && a.deadline == c.deadline)
                        .map(|(_, a)| f64::from(a.value))
                        .next()
                        .unwrap_or(0.0);
                    columns.push(Column {
                        action: c.action,
                        value: value * exposure,
                        work: f64::from(scenario.service_steps),
                        deadline: Some(c.deadline),
                    });
                }
                ActionKind::Rescue => {
                    let lasts = params.steps_to_destruction(view.severity);
                    // Assets of the normal G' neighbours expected to catch fire
                    // before this one burns out, counted at half (they can be
                    // rescued in turn).
                    let spread: f64 = site
                        .spread
                        .out_edges(node)
                        .iter()
                        .filter(|(to, _)| observation.view[to.index()].state == NodeState::Normal)
                        .map(|&(to, coupling)| {
                            let g = params.spread_probability(
                                view.severity,
                                coupling,
                                site.flammability(to),
                            );
                            let caught =
                                1.0 - (1.0 - f64::from(g)).powf(f64::from(lasts.min(HORIZON)));
                            SPREAD_SHARE * caught * f64::from(observation.view[to.index()].assets)
                        })
                        .sum();
                    // Assets are only lost if the node is destroyed before the
                    // episode ends; spread damage likewise needs time to land.
                    let left = f64::from(scenario.steps.saturating_sub(observation.t));
                    let direct = if f64::from(lasts) < left {
                        f64::from(view.assets) + pending_value(node)
                    } else {
                        0.0
                    };
                    let stake = direct + spread * (left / f64::from(scenario.steps));
                    let helpers = busy_rescuers(node);
                    let work = f64::from(params.steps_to_extinguish(view.severity, 1));
                    let deadline = Some(observation.t.saturating_add(lasts));
                    for slot in helpers..2 {
                        let share = if slot == 0 { 1.0 } else { 0.5 };
                        columns.push(Column {
                            action: c.action,
                            value: stake * share,
                            work: work / (slot as f64 + 1.0),
                            deadline,
                        });
                    }
                    // Salvage when one vehicle could not put it out in time.
                    if view.assets > 0 && f64::from(lasts) < work {
                        let amount = f64::from(view.assets.min(scenario.carry_capacity));
                        let action = Action {
                            target: node,
                            kind: ActionKind::Salvage,
                        };
                        columns.push(Column {
                            action,
                            value: amount,
                            work: f64::from(2 * scenario.load_steps) + 6.0,
                            deadline,
                        });
                    }
                }
                ActionKind::Salvage => {}
            }
        }
        // Pre-emptive salvage from exposed normal nodes.
        for (i, node) in observation.view.iter().enumerate() {
            let risk = f64::from(p[i]);
            if node.state == NodeState::Normal && risk > 2.0 && node.assets > 0 {
                let amount = f64::from(node.assets.min(scenario.carry_capacity));
                let action = Action {
                    target: NodeId(i as u16),
                    kind: ActionKind::Salvage,
                };
                columns.push(Column {
                    action,
                    value: amount * risk,
                    work: f64::from(2 * scenario.load_steps) + 6.0,
                    deadline: None,
                });
            }
        }

        let rows = free.len();
        let width = columns.len() + rows; // one idle column per vehicle
        let mut weights = Vec::with_capacity(rows * width);
        for &v in &free {
            let vehicle = &observation.vehicles[v];
            for column in &columns {
                let d = observation.distance(vehicle, column.action.target);
                let finish = f64::from(observation.t) + f64::from(d) + column.work;
                let feasible = match (column.action.kind, column.deadline) {
                    (ActionKind::Serve, Some(deadline)) => finish <= f64::from(deadline),
                    (_, Some(deadline)) => observation.t.saturating_add(d) < deadline,
                    (_, None) => true,
                };
                let weight = if feasible && d != u16::MAX {
                    // Value secured per step spent; an assignment is worth up
                    // to twice as much as its slack runs out.
                    let urgency = match (column.action.kind, column.deadline) {
                        (ActionKind::Serve, Some(deadline)) => {
                            1.0 + 1.0 / (1.0 + (f64::from(deadline) - finish).max(0.0) / SLACK)
                        }
                        _ => 1.0,
                    };
                    let rate = VALUE * urgency * column.value
                        / mean_value
                        / (f64::from(d) + column.work + 1.0);
                    let keep = if actions[v] == Some(column.action) {
                        KEEP
                    } else {
                        1.0
                    };
                    (rate * keep).round() as i64
                } else {
                    -1_000_000_000
                };
                weights.push(weight);
            }
            weights.extend(std::iter::repeat_n(0i64, rows));
        }
        let Ok(matrix) = Matrix::from_vec(rows, width, weights) else {
            return;
        };
        let (_, chosen) = kuhn_munkres(&matrix);
        for (row, &v) in free.iter().enumerate() {
            let column = chosen.get(row).copied().unwrap_or(usize::MAX);
            let weight = matrix.get((row, column)).copied().unwrap_or(0);
            actions[v] = columns.get(column).filter(|_| weight > 0).map(|c| c.action);
        }
    }
}
