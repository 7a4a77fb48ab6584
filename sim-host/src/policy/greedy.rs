//! The paper's greedy baseline (Sec. VI): each vehicle on its own goes to the
//! nearest valid node.

use runtime::world::{Action, ActionKind};

use super::{Policy, candidates, still_valid};
use crate::observation::Observation;

/// Greedy: a vehicle without a valid decision takes the nearest valid node (an
/// open assignment or a known incident) that no teammate has taken (decisions
/// are shared, Algorithm 1), ties to rescue, then to the lower node id. There
/// is no other coordination and no look-ahead: deadlines, severities and
/// values are ignored.
#[derive(Clone, Copy, Debug, Default)]
pub struct GreedyPolicy;

impl Policy for GreedyPolicy {
    fn name(&self) -> &'static str {
        "greedy"
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        let mut options = None;
        for v in 0..actions.len() {
            let vehicle = &observation.vehicles[v];
            if vehicle.load > 0 || still_valid(observation, &actions[v]) {
                continue;
            }
            let options = options.get_or_insert_with(|| candidates(observation));
            let taken = |a: &Action| actions.iter().flatten().any(|b| b == a);
            actions[v] = options
                .iter()
                .filter(|c| !taken(&c.action))
                .min_by_key(|c| {
                    let rescue_first = c.action.kind != ActionKind::Rescue;
                    (
                        observation.distance(vehicle, c.action.target),
                        rescue_first,
                        c.action.target,
                    )
                })
                .map(|c| c.action);
        }
    }
}
