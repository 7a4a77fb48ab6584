//! The paper's metrics (Sec. VI), per episode and over seeds.
//!
//! * rate_s = sum_i n_ai / (n_O (n + k)): the team of n + k vehicles holds
//!   n_O assignments per vehicle, so the denominator is |O| and rate_s is the
//!   fraction of O completed in time.
//! * rate_f = n_Vf / (n_V t_max): node-steps on incident or scrapped over all
//!   node-steps.
//! * TP = sum_i n_ai / ((|O| + k - 1) Delta t), k the flow-line segments
//!   (factory).
//! * TE = sum_i n_ai / (n_O (n + k) 2) and IT = sum_i n_ai / (n_a 2), n_ai the
//!   bags vehicle i delivered and n_a the bags of O (airport).
//! * reward: the episode's summed W_succ + W_is + W_r.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::episode::Episode;
use crate::scenario::MetricKind;

/// The metric names a site reports, in table order.
pub fn metric_names(kind: MetricKind) -> &'static [&'static str] {
    match kind {
        MetricKind::Storage => &["rate_s", "rate_f", "reward"],
        MetricKind::Factory => &["TP", "rate_s", "rate_f", "reward"],
        MetricKind::Airport => &["TE", "IT", "rate_s", "rate_f", "reward"],
    }
}

/// One episode's metrics, by name, in [`metric_names`] order.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    /// Seed of the episode.
    pub seed: u64,
    /// `(name, value)` pairs.
    pub values: Vec<(&'static str, f64)>,
    /// Assignments completed in time.
    pub completed: u32,
    /// Assignments in O.
    pub assignments: u32,
    /// Assets destroyed.
    pub assets_lost: u64,
    /// Decisions the simulator rejected as invalid.
    pub rejected_actions: u32,
    /// The episode's summed reward parts W_succ, W_is, W_r ([`REWARD_PARTS`]).
    pub reward_parts: [f64; 3],
}

/// Names of the reward's parts, in `reward_parts` order (Eq. reward).
pub const REWARD_PARTS: [&str; 3] = ["W_succ", "W_is", "W_r"];

impl EpisodeMetrics {
    /// Metrics of a finished (or stopped) episode.
    pub fn of(episode: &Episode<'_>, seed: u64) -> Self {
        let scenario = episode.scenario();
        let tally = episode.tally();
        let (assignments, _) = episode.assignments();
        let n_o_team = assignments.len().max(1) as f64; // n_O (n + k) = |O|
        let completed: u32 = tally.completed_by.iter().sum();
        let delivered: u64 = tally.value_by.iter().sum();
        let t_max = f64::from(scenario.steps);
        let node_steps = scenario.site.node_count() as f64 * t_max;
        let rate_s = f64::from(completed) / n_o_team;
        let rate_f = tally.damaged_node_steps as f64 / node_steps;
        let reward: f64 = tally.reward_parts.iter().sum();
        let values = match scenario.metrics {
            MetricKind::Storage => vec![("rate_s", rate_s), ("rate_f", rate_f), ("reward", reward)],
            MetricKind::Factory => {
                let k = f64::from(scenario.segments);
                let dt = f64::from(scenario.service_steps);
                let tp = f64::from(completed) / ((n_o_team + k - 1.0) * dt);
                vec![
                    ("TP", tp),
                    ("rate_s", rate_s),
                    ("rate_f", rate_f),
                    ("reward", reward),
                ]
            }
            MetricKind::Airport => {
                let bags: u64 = assignments.iter().map(|a| u64::from(a.value)).sum();
                let te = delivered as f64 / (n_o_team * 2.0);
                let it = delivered as f64 / (bags.max(1) as f64 * 2.0);
                vec![
                    ("TE", te),
                    ("IT", it),
                    ("rate_s", rate_s),
                    ("rate_f", rate_f),
                    ("reward", reward),
                ]
            }
        };
        Self {
            seed,
            values,
            completed,
            assignments: assignments.len() as u32,
            assets_lost: tally.assets_lost,
            rejected_actions: tally.rejected_actions,
            reward_parts: tally.reward_parts,
        }
    }

    /// The value of metric `name`, if the site reports it.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.values
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }
}

/// Mean and half-width of the 95% confidence interval of the mean
/// (Student's t with n - 1 degrees of freedom; 0 for fewer than two samples).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// Sample mean.
    pub mean: f64,
    /// Half-width of the 95% confidence interval.
    pub ci95: f64,
}

impl Estimate {
    /// The estimate of a sample.
    pub fn of(samples: &[f64]) -> Self {
        let n = samples.len();
        if n == 0 {
            return Self {
                mean: f64::NAN,
                ci95: f64::NAN,
            };
        }
        let mean = samples.iter().sum::<f64>() / n as f64;
        if n < 2 {
            return Self { mean, ci95: 0.0 };
        }
        let variance = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
            .map(|d| d.inverse_cdf(0.975))
            .unwrap_or(f64::NAN);
        Self {
            mean,
            ci95: t * (variance / n as f64).sqrt(),
        }
    }
}

/// Metrics of many episodes of one policy on one configuration.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Vehicles.
    pub agents: usize,
    /// Initial incidents.
    pub incidents: usize,
    /// Policy name.
    pub policy: String,
    /// Episodes run.
    pub episodes: usize,
    /// Each metric's estimate, in [`metric_names`] order.
    #[serde(serialize_with = "serialize_metrics")]
    pub metrics: Vec<(&'static str, Estimate)>,
    /// The reward's parts W_succ, W_is, W_r.
    #[serde(serialize_with = "serialize_metrics")]
    pub reward_parts: Vec<(&'static str, Estimate)>,
    /// The paired difference against another policy on the same seeds,
    /// when asked for ([`Summary::pair_with`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub paired: Option<Paired>,
}

/// Per metric, the mean paired difference (this policy minus `against`,
/// seed by seed) and its 95% CI.
#[derive(Clone, Debug, Serialize)]
pub struct Paired {
    /// The policy compared against.
    pub against: String,
    /// Each metric's paired difference.
    #[serde(serialize_with = "serialize_metrics")]
    pub metrics: Vec<(&'static str, Estimate)>,
}

fn serialize_metrics<S: serde::Serializer>(
    metrics: &[(&'static str, Estimate)],
    serializer: S,
) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut map = serializer.serialize_map(Some(metrics.len()))?;
    for (name, estimate) in metrics {
        map.serialize_entry(name, estimate)?;
    }
    map.end()
}

impl Summary {
    /// Aggregates episodes (all of the same scenario and configuration).
    pub fn of(
        scenario: &str,
        kind: MetricKind,
        agents: usize,
        incidents: usize,
        policy: &str,
        episodes: &[EpisodeMetrics],
    ) -> Self {
        let metrics = metric_names(kind)
            .iter()
            .map(|name| {
                let samples: Vec<f64> = episodes.iter().filter_map(|e| e.get(name)).collect();
                (*name, Estimate::of(&samples))
            })
            .collect();
        let reward_parts = REWARD_PARTS
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let samples: Vec<f64> = episodes.iter().map(|e| e.reward_parts[i]).collect();
                (*name, Estimate::of(&samples))
            })
            .collect();
        Self {
            scenario: scenario.to_string(),
            agents,
            incidents,
            policy: policy.to_string(),
            episodes: episodes.len(),
            metrics,
            reward_parts,
            paired: None,
        }
    }

    /// Adds the paired difference of `episodes` against `reference`, run on
    /// the same seeds (episodes are matched by seed; a seed missing from
    /// either side is left out).
    pub fn pair_with(
        &mut self,
        episodes: &[EpisodeMetrics],
        against: &str,
        reference: &[EpisodeMetrics],
    ) {
        let metrics = self
            .metrics
            .iter()
            .map(|(name, _)| {
                let diffs: Vec<f64> = episodes
                    .iter()
                    .filter_map(|e| {
                        let r = reference.iter().find(|r| r.seed == e.seed)?;
                        Some(e.get(name)? - r.get(name)?)
                    })
                    .collect();
                (*name, Estimate::of(&diffs))
            })
            .collect();
        self.paired = Some(Paired {
            against: against.to_string(),
            metrics,
        });
    }

    /// The estimate of metric `name`.
    pub fn get(&self, name: &str) -> Option<Estimate> {
        self.metrics
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, e)| *e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confidence_interval_uses_students_t() {
        let e = Estimate::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(e.mean, 2.5);
        // t(0.975, 3) = 3.182446; s = 1.290994; s / 2 * t = 2.054
        assert!((e.ci95 - 2.054).abs() < 1e-3, "{}", e.ci95);
        assert_eq!(Estimate::of(&[5.0]).ci95, 0.0);
    }
}
