//! Decision policies behind one trait: the baselines here, and later the
//! learned policies and the on-vehicle runtime.

mod assignment;
mod belief;
mod greedy;
pub mod onboard;
mod urgency;

pub use assignment::AssignmentPolicy;
pub use greedy::GreedyPolicy;
pub use onboard::RuntimePolicy;
pub use urgency::UrgencyPolicy;

use runtime::actor::ActorModel;
use runtime::world::{Action, ActionKind, NodeId};

use crate::observation::Observation;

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

    /// Whether the policy is a full-information reference: it is then given
    /// the true state instead of the team's view. Such a policy is labelled
    /// as such wherever it appears and never trains a team-view policy.
    fn full_information(&self) -> bool {
        false
    }

    /// Whether the policy is given, beside the team's view, the true
    /// probability of an incident at t+1 per node (the ablation ladder's
    /// top rung). That makes it a full-information reference too, labelled
    /// as one.
    fn true_prediction(&self) -> bool {
        false
    }

    /// Before each [`Policy::decide`] of a policy with
    /// [`Policy::true_prediction`]: the true probability of an incident at
    /// t+1 per node, in node order.
    fn give_true_prediction(&mut self, p: &[f32]) {
        let _ = p;
    }

    /// Sets the decisions for this step.
    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]);
}

/// What a registered policy is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyKind {
    /// A hand-written policy on the team's view.
    Baseline,
    /// A reference given the true state (labelled "full information").
    FullInformation,
    /// The on-vehicle runtime, each vehicle through its own frames.
    Runtime,
}

/// One registered policy.
pub struct PolicyEntry {
    /// Name on the command line and in tables.
    pub name: &'static str,
    /// What it is.
    pub kind: PolicyKind,
    /// One line of help.
    pub help: &'static str,
    make: fn() -> Result<Box<dyn Policy>, PolicyError>,
}

/// Every policy by name, in the order the comparison prints them: the one
/// place a policy is added.
pub const POLICIES: &[PolicyEntry] = &[
    PolicyEntry {
        name: "greedy",
        kind: PolicyKind::Baseline,
        help: "the paper's greedy rule: nearest valid node no teammate holds",
        make: || Ok(Box::new(GreedyPolicy)),
    },
    PolicyEntry {
        name: "urgency",
        kind: PolicyKind::Baseline,
        help: "the paper's W_is ranking of deadline, severity and distance",
        make: || Ok(Box::new(UrgencyPolicy::default())),
    },
    PolicyEntry {
        name: "assignment",
        kind: PolicyKind::Baseline,
        help: "Kuhn-Munkres matching of vehicles to serve, rescue and salvage",
        make: || Ok(Box::new(AssignmentPolicy::plain())),
    },
    PolicyEntry {
        name: "assignment-guard",
        kind: PolicyKind::Baseline,
        help: "assignment plus guard of nodes the team's analytic P_j predicts",
        make: || Ok(Box::new(AssignmentPolicy::guarding())),
    },
    PolicyEntry {
        name: "oracle",
        kind: PolicyKind::FullInformation,
        help: "FULL INFORMATION reference: assignment-guard on the true state",
        make: || Ok(Box::new(AssignmentPolicy::oracle())),
    },
    PolicyEntry {
        name: "maddpg",
        kind: PolicyKind::Runtime,
        help: "the shipped MADDPG actor through the runtime, without prediction",
        make: || {
            let policy = RuntimePolicy::embedded(false)?;
            Ok(Box::new(policy.with_actor(ActorModel::Maddpg, "maddpg")))
        },
    },
    PolicyEntry {
        name: "p-maddpg",
        kind: PolicyKind::Runtime,
        help: "the shipped P-MADDPG actor through the runtime, with its predictor",
        make: || {
            let policy = RuntimePolicy::embedded(true)?;
            Ok(Box::new(policy.with_actor(ActorModel::PMaddpg, "p-maddpg")))
        },
    },
    PolicyEntry {
        name: "runtime",
        kind: PolicyKind::Runtime,
        help: "the runtime as deployed: its predictor and the deployed actor",
        make: || Ok(Box::new(RuntimePolicy::embedded(true)?)),
    },
    PolicyEntry {
        name: "runtime-nopred",
        kind: PolicyKind::Runtime,
        help: "the deployed runtime without its predictor's output (ablation)",
        make: || Ok(Box::new(RuntimePolicy::embedded(false)?)),
    },
];

/// The names of the registered policies of one kind, in table order.
pub fn names(kind: PolicyKind) -> impl Iterator<Item = &'static str> {
    POLICIES
        .iter()
        .filter(move |e| e.kind == kind)
        .map(|e| e.name)
}

/// The policies that run on the host without the runtime (the baselines
/// and the full-information reference), in table order: what `sim-host run`
/// runs by default.
pub fn host_policies() -> Vec<&'static str> {
    POLICIES
        .iter()
        .filter(|e| e.kind != PolicyKind::Runtime)
        .map(|e| e.name)
        .collect()
}

/// The registered policy called `name`.
pub fn entry(name: &str) -> Option<&'static PolicyEntry> {
    POLICIES.iter().find(|e| e.name == name)
}

/// Why a policy could not be made ([`by_name`]).
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// No registered policy has the name.
    #[error("unknown policy `{name}` (known: {})", known.join(", "))]
    Unknown {
        /// The name asked for.
        name: String,
        /// The registered names, in table order.
        known: Vec<&'static str>,
    },
    /// The runtime's predictor weights compiled in were refused.
    #[error("the embedded predictor weights: {0}")]
    Weights(#[from] runtime::weights::WeightError),
}

/// A fresh policy by name.
pub fn by_name(name: &str) -> Result<Box<dyn Policy>, PolicyError> {
    match entry(name) {
        Some(e) => (e.make)(),
        None => Err(PolicyError::Unknown {
            name: name.to_string(),
            known: POLICIES.iter().map(|e| e.name).collect(),
        }),
    }
}

/// The name as tables print it: a full-information reference is marked.
pub fn label(name: &str) -> String {
    match entry(name) {
        Some(e) if e.kind == PolicyKind::FullInformation => format!("{name} (full information)"),
        _ => name.to_string(),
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
