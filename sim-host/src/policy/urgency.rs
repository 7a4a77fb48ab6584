//! The urgency baseline: the paper's W_is rule (Sec. V-C, Eq. eqV-3 and its
//! Cartesian-product figure) used as a decision rule.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use runtime::world::{Action, ActionKind};

use super::{Candidate, Policy, candidates, still_valid};
use crate::observation::Observation;

/// Urgency: valid nodes are ranked three ways (deadline et ascending,
/// severity f descending, distance d ascending). Each pair of rankings is a
/// Cartesian-product matrix whose (0, 0) cell is the most urgent; a node's
/// urgency in a matrix is the Euclidean distance of its cell from (0, 0), and
/// the vehicle takes the node with the least sum over the three matrices.
/// Ties go to the node with more assets, then to a random one (seeded).
///
/// Teammates' decisions are shared (Algorithm 1, u_{t+1}), so a vehicle skips
/// an assignment a teammate already took and an incident two teammates
/// already fight; it also skips assignments it cannot finish before their
/// deadline.
#[derive(Clone, Debug)]
pub struct UrgencyPolicy {
    rng: ChaCha8Rng,
}

impl Default for UrgencyPolicy {
    fn default() -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }
}

/// Dense ranks (0 = most urgent) of `keys`, smaller key = more urgent.
fn dense_ranks(keys: &[f64]) -> Vec<f64> {
    let mut sorted: Vec<f64> = keys.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted.dedup();
    keys.iter()
        .map(|k| sorted.partition_point(|s| s.total_cmp(k).is_lt()) as f64)
        .collect()
}

impl UrgencyPolicy {
    fn pick(
        &mut self,
        observation: &Observation<'_>,
        vehicle: usize,
        taken: &[Option<Action>],
    ) -> Option<Action> {
        let v = observation.vehicles.get(vehicle)?;
        let service = observation.scenario.service_steps;
        let options: Vec<(Candidate, u16)> = candidates(observation)
            .into_iter()
            .map(|c| (c, observation.distance(v, c.action.target)))
            .filter(|(c, d)| match c.action.kind {
                ActionKind::Serve => {
                    let free = !taken.iter().flatten().any(|a| *a == c.action);
                    free && observation.t.saturating_add(*d).saturating_add(service) <= c.deadline
                }
                _ => taken.iter().flatten().filter(|a| **a == c.action).count() < 2,
            })
            .collect();
        if options.is_empty() {
            return None;
        }
        let deadline: Vec<f64> = options.iter().map(|(c, _)| f64::from(c.deadline)).collect();
        let severity: Vec<f64> = options
            .iter()
            .map(|(c, _)| -f64::from(c.severity))
            .collect();
        let distance: Vec<f64> = options.iter().map(|(_, d)| f64::from(*d)).collect();
        let (re, rf, rd) = (
            dense_ranks(&deadline),
            dense_ranks(&severity),
            dense_ranks(&distance),
        );
        let score = |k: usize| {
            let cell = |a: f64, b: f64| (a * a + b * b).sqrt();
            cell(re[k], rf[k]) + cell(re[k], rd[k]) + cell(rd[k], rf[k])
        };
        let best = (0..options.len()).map(score).fold(f64::INFINITY, f64::min);
        let top: Vec<usize> = (0..options.len()).filter(|&k| score(k) == best).collect();
        let most_assets = top.iter().map(|&k| options[k].0.assets).max().unwrap_or(0);
        let tied: Vec<usize> = top
            .into_iter()
            .filter(|&k| options[k].0.assets == most_assets)
            .collect();
        let chosen = match tied.len() {
            0 => return None,
            1 => tied[0],
            n => tied[(self.rng.next_u64() % n as u64) as usize],
        };
        Some(options[chosen].0.action)
    }
}

impl Policy for UrgencyPolicy {
    fn name(&self) -> &'static str {
        "urgency"
    }

    fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_0f0a_9ec7);
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        for vehicle in 0..actions.len() {
            let loaded = observation
                .vehicles
                .get(vehicle)
                .is_some_and(|v| v.load > 0);
            if loaded || still_valid(observation, &actions[vehicle]) {
                continue;
            }
            actions[vehicle] = None;
            let choice = self.pick(observation, vehicle, actions);
            actions[vehicle] = choice;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::dense_ranks;

    #[test]
    fn ties_share_a_rank() {
        assert_eq!(dense_ranks(&[3.0, 1.0, 3.0, 2.0]), vec![2.0, 0.0, 2.0, 1.0]);
    }
}
