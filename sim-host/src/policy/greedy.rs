//! The paper's greedy baseline (Sec. VI): each vehicle on its own goes to the
//! nearest valid node.

use runtime::world::{Action, ActionKind};

use super::{Policy, candidates, still_valid};
use crate::episode::Observation;

/// Greedy: a vehicle without a valid decision takes the nearest valid node (a
/// pending assignment or a known incident), ties to rescue, then to the lower
/// node id. Vehicles do not coordinate; several may pick the same node.
#[derive(Clone, Copy, Debug, Default)]
pub struct GreedyPolicy;

impl Policy for GreedyPolicy {
    fn name(&self) -> &'static str {
        "greedy"
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        let mut options = None;
        for (vehicle, action) in observation.vehicles.iter().zip(actions.iter_mut()) {
            if vehicle.load > 0 || still_valid(observation, action) {
                continue;
            }
            let options = options.get_or_insert_with(|| candidates(observation));
            *action = options
                .iter()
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
