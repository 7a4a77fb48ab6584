//! Episodes of the simulator driven by the actor through the runtime's own
//! step preparation, recorded as the paper's transitions.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use runtime::weights::GruWeights;
use runtime::world::Action;
use sim_host::Episode;
use sim_host::metrics::EpisodeMetrics;
use sim_host::scenario::Scenario;

use super::policy::float_scores;
use crate::team::{Choice, Team, best};
use crate::tflite::Dense;

/// How the behaviour policy departs from the actor's argmax.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Explore {
    /// Probability of a uniformly random candidate.
    pub epsilon: f32,
    /// Otherwise sample from the softmax of the scores (Gumbel-max), not
    /// the argmax.
    pub sample: bool,
}

/// One step of the team: the paper's (s, u, r, s') with the shared V^f and
/// omega folded into each vehicle's candidate rows, and T_{t+1} in them for
/// P-MADDPG.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// Each vehicle's candidates and choice at t.
    pub choices: Vec<Choice>,
    /// The team's reward for the step (W_succ + W_is + W_r).
    pub reward: f32,
    /// Each vehicle's candidates at t+1 (their choice is not used).
    pub next: Vec<Choice>,
    /// Whether t+1 is the end of the episode.
    pub done: bool,
}

/// One recorded episode.
pub struct Rollout {
    /// The kept transitions, in time order.
    pub transitions: Vec<Transition>,
    /// The episode's metrics.
    pub metrics: EpisodeMetrics,
    /// Environment steps run.
    pub steps: u64,
}

/// A raw 64-bit draw as a number in (0, 1), never 0 or 1: the largest
/// draws would round to 1 (in f32 one in 2^25, in f64 one in 2^53), so they
/// are held just below it.
fn unit(raw: u64) -> f64 {
    let below_one = f64::from_bits(1.0f64.to_bits() - 1);
    (((raw >> 11) as f64 + 0.5) / (1u64 << 53) as f64).min(below_one)
}

fn uniform64(rng: &mut ChaCha8Rng) -> f64 {
    unit(rng.next_u64())
}

fn uniform(rng: &mut ChaCha8Rng) -> f32 {
    uniform64(rng) as f32
}

/// A standard Gumbel draw (always finite).
pub fn gumbel(rng: &mut ChaCha8Rng) -> f32 {
    -(-uniform64(rng).ln()).ln() as f32
}

/// What every episode of a run shares: the site, the team, the predictor
/// the vehicles run and whether the actor sees its output.
#[derive(Clone, Copy)]
pub struct Env<'a> {
    /// The site.
    pub scenario: &'a Scenario,
    /// Vehicles.
    pub agents: usize,
    /// Initial incidents.
    pub incidents: usize,
    /// The vehicles' GRU weights.
    pub weights: &'a GruWeights,
    /// P-MADDPG (true) or MADDPG.
    pub use_prediction: bool,
}

impl Env<'_> {
    /// Runs one episode with `actor` choosing; keeps each transition with
    /// probability `keep` (all with 1). `seed` fixes both the episode and
    /// the exploration.
    pub fn rollout(
        &self,
        actor: &[Dense],
        explore: Option<Explore>,
        keep: f32,
        seed: u64,
    ) -> Rollout {
        rollout(self, actor, explore, keep, seed)
    }
}

fn rollout(
    env: &Env<'_>,
    actor: &[Dense],
    explore: Option<Explore>,
    keep: f32,
    seed: u64,
) -> Rollout {
    let Env {
        scenario,
        agents,
        incidents,
        weights,
        use_prediction,
    } = *env;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_e8b1_0e00_0000);
    let mut episode = Episode::new(scenario, agents, incidents, seed, false);
    let mut team: Option<Team> = None;
    let mut transitions = Vec::new();
    let mut pending: Option<(Vec<Choice>, f32)> = None;
    let mut steps = 0u64;
    let total = |e: &Episode<'_>| e.tally().reward_parts.iter().sum::<f64>();
    while !episode.is_done() {
        episode.perceive();
        let observation = episode.observation();
        let mut actions: Vec<Option<Action>> =
            observation.vehicles.iter().map(|v| v.action).collect();
        let mut choose = |_: usize, rows: &[crate::team::Row]| -> usize {
            let s = float_scores(actor, rows);
            match explore {
                Some(e) if uniform(&mut rng) < e.epsilon => {
                    (rng.next_u64() % rows.len() as u64) as usize
                }
                Some(Explore { sample: true, .. }) => {
                    let noisy: Vec<f32> = s.iter().map(|v| v + gumbel(&mut rng)).collect();
                    best(&noisy)
                }
                _ => best(&s),
            }
        };
        let team = team.get_or_insert_with(|| Team::new(&observation, weights, use_prediction));
        let choices = team.decide(&observation, &mut actions, &mut choose);
        if let Some((previous, reward)) = pending.take()
            && uniform(&mut rng) < keep
        {
            transitions.push(Transition {
                choices: previous,
                reward,
                next: choices.clone(),
                done: false,
            });
        }
        let before = total(&episode);
        episode.apply(&actions);
        steps += 1;
        pending = Some((choices, (total(&episode) - before) as f32));
    }
    if let Some((previous, reward)) = pending.take()
        && uniform(&mut rng) < keep
    {
        transitions.push(Transition {
            choices: previous,
            reward,
            next: vec![Choice::default(); agents],
            done: true,
        });
    }
    Rollout {
        transitions,
        metrics: EpisodeMetrics::of(&episode, seed),
        steps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gumbel_draws_are_finite_at_the_extremes() {
        // The largest and smallest draws of the generator.
        for raw in [u64::MAX, 0u64] {
            let u = unit(raw);
            assert!(u > 0.0 && u < 1.0, "{u}");
            assert!((-(-u.ln()).ln()).is_finite());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        assert!((0..100_000).all(|_| gumbel(&mut rng).is_finite()));
    }
}
