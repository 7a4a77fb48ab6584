//! Decision policies behind one trait: the baselines here, and later the
//! learned policies and the on-vehicle runtime.

mod assignment;
mod greedy;
pub mod onboard;
mod urgency;

pub use assignment::AssignmentPolicy;
pub use greedy::GreedyPolicy;
pub use onboard::RuntimePolicy;
pub use urgency::UrgencyPolicy;

use runtime::world::{Action, ActionKind, NodeId};

use crate::episode::Observation;

/// A team policy: each step it may change any vehicle's decision.
///
/// `actions[i]` holds vehicle i's current decision when `decide` is called
/// (`None` when it has finished or never had one). The simulator checks
/// every changed decision and rejects invalid ones.
pub trait Policy: Send {
    /// Name as used on the command line.
    fn name(&self) -> &'static str;

    /// Called before each episode with the episode's seed, for policies with
    /// state or random tie-breaking.
    fn reset(&mut self, seed: u64) {
        let _ = seed;
    }

    /// Sets the decisions for this step.
    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]);
}

/// Every built-in baseline, in the order the comparison prints them.
pub const POLICY_NAMES: &[&str] = &["greedy", "urgency", "assignment"];

/// The policies run by the on-vehicle runtime: with its predictor's output
/// in the actor's features, and without.
pub const RUNTIME_POLICY_NAMES: &[&str] = &["runtime", "runtime-nopred"];

/// A fresh policy by name.
pub fn by_name(name: &str) -> Result<Box<dyn Policy>, String> {
    match name {
        "greedy" => Ok(Box::new(GreedyPolicy)),
        "urgency" => Ok(Box::new(UrgencyPolicy::default())),
        "assignment" => Ok(Box::new(AssignmentPolicy)),
        "runtime" => Ok(Box::new(RuntimePolicy::embedded(true)?)),
        "runtime-nopred" => Ok(Box::new(RuntimePolicy::embedded(false)?)),
        other => Err(format!(
            "unknown policy `{other}` (known: {}, {})",
            POLICY_NAMES.join(", "),
            RUNTIME_POLICY_NAMES.join(", ")
        )),
    }
}

/// A target a vehicle could be sent to: the paper's valid nodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Candidate {
    pub action: Action,
    /// Deadline of the earliest open assignment there (for an incident
    /// with no assignment: the step it would be destroyed if left alone).
    pub deadline: u16,
    /// Known severity f_i(t) (0 for a normal node).
    pub severity: f32,
    /// Assets at the node (team view).
    pub assets: u32,
}

/// The valid targets now: one Serve per node with an open (pending and
/// released) assignment, at its earliest deadline; one Rescue per known
/// incident node.
pub(crate) fn candidates(observation: &Observation<'_>) -> Vec<Candidate> {
    let mut earliest: Vec<Option<u16>> = vec![None; observation.view.len()];
    for (_, a) in observation.open() {
        if let Some(slot) = earliest.get_mut(a.node.index()) {
            *slot = Some(slot.map_or(a.deadline, |d| d.min(a.deadline)));
        }
    }
    let params = &observation.scenario.incident;
    let mut out = Vec::new();
    for (i, node) in observation.view.iter().enumerate() {
        let id = NodeId(i as u16);
        if node.state == runtime::world::NodeState::Incident {
            let lasts = params.steps_to_destruction(node.severity);
            out.push(Candidate {
                action: Action {
                    target: id,
                    kind: ActionKind::Rescue,
                },
                deadline: earliest[i].unwrap_or(observation.t.saturating_add(lasts)),
                severity: node.severity,
                assets: node.assets,
            });
        }
        if let Some(deadline) = earliest[i]
            && node.state != runtime::world::NodeState::Scrapped
        {
            {
                out.push(Candidate {
                    action: Action {
                        target: id,
                        kind: ActionKind::Serve,
                    },
                    deadline,
                    severity: node.severity,
                    assets: node.assets,
                });
            }
        }
    }
    out
}

/// Whether a vehicle's current decision is still worth keeping.
pub(crate) fn still_valid(observation: &Observation<'_>, action: &Option<Action>) -> bool {
    action.is_some_and(|a| observation.is_valid(&a))
}
