//! Scoring the runtime's incident predictions against what really ignites.
//!
//! At every step, for every node that is normal, the score is a predicted
//! probability of an incident at t+1 and the label is whether the node did
//! ignite at t+1. Three predictors are scored on the same samples: the
//! runtime's GRU (vehicle 0's), the analytic P_j (Eq. Pj) from the team's
//! view (what a vehicle could compute), and the analytic P_j from the true
//! state (an oracle: the very probability the simulator draws with).

use std::ops::Range;

use runtime::world::NodeState;
use serde::Serialize;

use crate::episode::Episode;
use crate::policy::{Policy, RuntimePolicy};
use crate::scenario::Scenario;

/// Precision, recall (at a threshold) and AUC of one predictor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Score {
    /// Of the nodes predicted above the threshold, the share that ignited.
    pub precision: f64,
    /// Of the nodes that ignited, the share predicted above the threshold.
    pub recall: f64,
    /// Area under the ROC curve (ties counted half).
    pub auc: f64,
}

/// Samples of one predictor: (score, label).
#[derive(Clone, Debug, Default)]
pub struct Samples(Vec<(f32, bool)>);

impl Samples {
    /// Adds one sample.
    pub fn push(&mut self, score: f32, ignited: bool) {
        self.0.push((score, ignited));
    }

    /// Appends another set of samples.
    pub fn extend(&mut self, other: Samples) {
        self.0.extend(other.0);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Positives (nodes that ignited).
    pub fn positives(&self) -> usize {
        self.0.iter().filter(|(_, y)| *y).count()
    }

    /// The score at `threshold` (a node is predicted when its score is above
    /// it). Precision is 0 when nothing is predicted; recall and AUC are NaN
    /// without positives.
    pub fn score(&self, threshold: f32) -> Score {
        let predicted = self.0.iter().filter(|(p, _)| *p > threshold).count();
        let hits = self.0.iter().filter(|(p, y)| *p > threshold && *y).count();
        let positives = self.positives();
        let negatives = self.0.len() - positives;
        Score {
            precision: if predicted == 0 {
                0.0
            } else {
                hits as f64 / predicted as f64
            },
            recall: if positives == 0 {
                f64::NAN
            } else {
                hits as f64 / positives as f64
            },
            auc: auc(&self.0, positives, negatives),
        }
    }
}

/// AUC by ranks (Mann-Whitney U), ties given their mean rank.
fn auc(samples: &[(f32, bool)], positives: usize, negatives: usize) -> f64 {
    if positives == 0 || negatives == 0 {
        return f64::NAN;
    }
    let mut sorted: Vec<(f32, bool)> = samples.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank_sum = 0.0f64;
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j < sorted.len() && sorted[j].0 == sorted[i].0 {
            j += 1;
        }
        let mean_rank = (i + 1 + j) as f64 / 2.0;
        rank_sum += mean_rank * sorted[i..j].iter().filter(|(_, y)| *y).count() as f64;
        i = j;
    }
    let p = positives as f64;
    (rank_sum - p * (p + 1.0) / 2.0) / (p * negatives as f64)
}

/// The three predictors' samples over some episodes.
#[derive(Clone, Debug, Default)]
pub struct PredictionSamples {
    /// The runtime's GRU (vehicle 0).
    pub runtime: Samples,
    /// P_j from the team's view.
    pub view: Samples,
    /// P_j from the true state.
    pub oracle: Samples,
}

/// Runs `seeds` episodes driven by `policy` (a runtime policy) and collects
/// the samples.
pub fn collect(
    scenario: &Scenario,
    agents: usize,
    incidents: usize,
    seeds: Range<u64>,
    policy: &mut RuntimePolicy,
) -> PredictionSamples {
    let mut out = PredictionSamples::default();
    let n = scenario.site.node_count();
    for seed in seeds {
        policy.reset(seed);
        let mut episode = Episode::new(scenario, agents, incidents, seed, false);
        while !episode.is_done() {
            episode.perceive();
            let observation = episode.observation();
            let mut actions: Vec<_> = observation.vehicles.iter().map(|v| v.action).collect();
            policy.decide(&observation, &mut actions);
            let from_view = observation.ignition_probabilities();
            let truth = episode.true_ignition_probabilities();
            let before: Vec<NodeState> = episode.nodes().iter().map(|node| node.state).collect();
            let gru: Vec<f32> = policy.predicted(0).map(<[f32]>::to_vec).unwrap_or_default();
            episode.apply(&actions);
            for i in 0..n {
                if before[i] != NodeState::Normal {
                    continue;
                }
                let ignited = episode.nodes()[i].state == NodeState::Incident;
                out.runtime
                    .push(gru.get(i).copied().unwrap_or(0.0), ignited);
                out.view.push(from_view[i], ignited);
                out.oracle.push(truth[i], ignited);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auc_counts_ranks_and_ties() {
        let mut s = Samples::default();
        for (p, y) in [(0.9, true), (0.8, false), (0.7, true), (0.1, false)] {
            s.push(p, y);
        }
        // Pairs (pos, neg): (0.9,0.8) (0.9,0.1) (0.7,0.8)x (0.7,0.1): 3 of 4.
        assert!((s.score(0.5).auc - 0.75).abs() < 1e-12);
        let score = s.score(0.75);
        assert_eq!((score.precision, score.recall), (0.5, 0.5));
        let mut ties = Samples::default();
        ties.push(0.5, true);
        ties.push(0.5, false);
        assert!((ties.score(0.1).auc - 0.5).abs() < 1e-12);
    }
}
