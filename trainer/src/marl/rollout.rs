//! Episodes of the simulator driven by the actor through the runtime's own
//! step preparation, recorded as the paper's transitions.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use runtime::decision::Prediction;
use runtime::weights::GruWeights;
use runtime::world::Action;
use sim_host::Episode;
use sim_host::metrics::EpisodeMetrics;
use sim_host::scenario::Scenario;

use sim_host::episode::Tally;
use sim_host::policy::{AssignmentPolicy, Policy};

use super::policy::float_scores;
use crate::UnknownName;
use crate::team::{Choice, Row, Team, best};
use crate::tflite::Dense;

/// How the behaviour policy departs from the actor's argmax.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Explore {
    /// Probability of a uniformly random candidate at a decision; the
    /// random choice is then held (see [`HOLD_STEPS`]), so exploration does
    /// not break a long action into pieces.
    pub epsilon: f32,
    /// Otherwise sample from the softmax of the scores (Gumbel-max), not
    /// the argmax.
    pub sample: bool,
    /// Probability that a vehicle takes the teacher's choice instead (the
    /// DAgger mixture; needs a teacher in the [`Env`]).
    pub beta: f32,
}

/// Steps a randomly explored action is held at most while it stays a
/// candidate.
pub const HOLD_STEPS: u16 = 30;

/// How a rollout's transitions are recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record {
    /// Probability that a step's transition is kept.
    pub keep: f32,
    /// Discount per step.
    pub gamma: f32,
    /// Steps of the n-step return (1: one-step TD).
    pub n_step: usize,
    /// Keep every decision with more than one candidate in
    /// [`Rollout::decisions`] (for imitation and quantization checks).
    pub decisions: bool,
}

impl Record {
    /// Metrics only: no transition, no decision.
    pub const NOTHING: Record = Record {
        keep: 0.0,
        gamma: 1.0,
        n_step: 1,
        decisions: false,
    };

    /// Every decision, no transition.
    pub const DECISIONS: Record = Record {
        keep: 0.0,
        gamma: 1.0,
        n_step: 1,
        decisions: true,
    };
}

/// One step of the team: the paper's (s, u, r, s') with the shared V^f and
/// omega folded into each vehicle's candidate rows, and T_{t+1} in them for
/// P-MADDPG. With n-step returns `reward` sums n discounted rewards and
/// `next` is the state n steps on.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// Each vehicle's candidates and choice at t.
    pub choices: Vec<Choice>,
    /// The team's (credited, see [`credited_reward`]) return over the
    /// transition's steps.
    pub reward: f32,
    /// Each vehicle's candidates at the bootstrap state (their choice is
    /// not used).
    pub next: Vec<Choice>,
    /// Discount of the bootstrap value: gamma^n, 0 when the episode ended
    /// before the bootstrap state.
    pub discount: f32,
    /// The discounted return from t to the end of the episode (for the
    /// critic-quality figures).
    pub return_to_go: f32,
}

/// One recorded episode.
pub struct Rollout {
    /// The kept transitions, in time order.
    pub transitions: Vec<Transition>,
    /// Every decision with more than one candidate, with the teacher's label
    /// when the [`Env`] has a teacher (only with [`Record::decisions`]).
    pub decisions: Vec<Choice>,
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

/// A hand-written policy whose choices label the learner's states.
#[derive(Clone, Copy, Debug)]
pub struct Teacher {
    /// Its name in the simulator's policy registry.
    pub name: &'static str,
    make: fn() -> AssignmentPolicy,
}

impl PartialEq for Teacher {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl Teacher {
    /// The teachers a warm start may imitate: `assignment` and
    /// `assignment-guard` (guard needs the prediction's candidates).
    pub const ALL: [Teacher; 2] = [
        Teacher {
            name: "assignment",
            make: AssignmentPolicy::plain,
        },
        Teacher {
            name: "assignment-guard",
            make: AssignmentPolicy::guarding,
        },
    ];

    /// The teacher called `name`.
    pub fn of(name: &str) -> Result<Teacher, UnknownName> {
        Self::ALL
            .iter()
            .find(|t| t.name == name)
            .copied()
            .ok_or_else(|| UnknownName {
                kind: "teacher",
                name: name.to_string(),
                known: Self::ALL.iter().map(|t| t.name).collect(),
            })
    }

    /// A fresh instance.
    pub fn policy(&self) -> AssignmentPolicy {
        (self.make)()
    }
}

/// What every episode of a run shares: the site, the team, the predictor
/// the vehicles run, whether the actor sees its output, and the teacher
/// that labels the states (if any).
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
    /// Where the vehicles' prediction comes from (MADDPG: off).
    pub prediction: Prediction,
    /// The teacher asked in every state.
    pub teacher: Option<Teacher>,
}

impl Env<'_> {
    /// Runs one episode with `actor` choosing (and `explore` departing from
    /// it); `record` says what is kept. `seed` fixes both the episode and
    /// the exploration.
    pub fn rollout(
        &self,
        actor: &[Dense],
        explore: Option<Explore>,
        record: Record,
        seed: u64,
    ) -> Rollout {
        rollout(self, actor, explore, record, seed)
    }
}

/// The reward of one step as the learner is given it: the step's W_succ and
/// W_is, and the whole W_r of assets lost in the step, charged at once.
/// The episode's W_r charges every lost asset again on each later step
/// (Eq. reward), so a destruction's cost arrives thin and late; charging it
/// when it happens gives the same undiscounted return. `before` and `after`
/// are the tallies around the step, `remaining` the steps from this one to
/// the end (this one included).
pub fn credited_reward(before: &Tally, after: &Tally, remaining: u16) -> f64 {
    let part = |i: usize| after.reward_parts[i] - before.reward_parts[i];
    let lost = after.assets_lost;
    let charge = if lost == 0 {
        0.0
    } else {
        // W_r of this step is -c * lost; the new losses are charged for
        // every step they will be charged for.
        part(2) / lost as f64
            * lost.saturating_sub(before.assets_lost) as f64
            * f64::from(remaining)
    };
    part(0) + part(1) + charge
}

/// Per vehicle, a randomly explored action and the steps it is held for.
type Held = Vec<Option<(Action, u16)>>;

/// The behaviour's choice among `targets`.
fn behave(
    actor: &[Dense],
    explore: Option<Explore>,
    label: Option<usize>,
    rows: &[Row],
    targets: &[Action],
    held: &mut Option<(Action, u16)>,
    rng: &mut ChaCha8Rng,
) -> usize {
    let Some(e) = explore else {
        return best(&float_scores(actor, rows));
    };
    if let Some(l) = label
        && e.beta > 0.0
        && uniform(rng) < e.beta
    {
        *held = None;
        return l;
    }
    if let Some((action, left)) = *held {
        if let Some(k) = targets.iter().position(|t| *t == action)
            && left > 0
        {
            *held = Some((action, left - 1));
            return k;
        }
        *held = None;
    }
    if uniform(rng) < e.epsilon {
        let k = (rng.next_u64() % targets.len().max(1) as u64) as usize;
        *held = targets.get(k).map(|a| (*a, HOLD_STEPS));
        return k;
    }
    let s = float_scores(actor, rows);
    if e.sample {
        let noisy: Vec<f32> = s.iter().map(|v| v + gumbel(rng)).collect();
        best(&noisy)
    } else {
        best(&s)
    }
}

fn rollout(
    env: &Env<'_>,
    actor: &[Dense],
    explore: Option<Explore>,
    record: Record,
    seed: u64,
) -> Rollout {
    let Env {
        scenario,
        agents,
        incidents,
        weights,
        prediction,
        teacher,
    } = *env;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_e8b1_0e00_0000);
    let mut episode = Episode::new(scenario, agents, incidents, seed, false);
    let mut teacher = teacher.map(|t| t.policy());
    let mut team: Option<Team> = None;
    let mut held: Held = vec![None; agents];
    let mut steps: Vec<(Vec<Choice>, f32)> = Vec::new();
    let mut decisions = Vec::new();
    while !episode.is_done() {
        episode.perceive();
        let observation = episode.observation();
        let mut actions: Vec<Option<Action>> =
            observation.vehicles.iter().map(|v| v.action).collect();
        let advice = teacher.as_mut().map(|t| {
            let mut advice = actions.clone();
            t.decide(&observation, &mut advice);
            advice
        });
        let mut labels: Vec<Option<usize>> = vec![None; agents];
        let team = team.get_or_insert_with(|| Team::new(&observation, weights, prediction));
        if prediction == Prediction::Given {
            team.give_prediction(&episode.true_ignition_probabilities());
        }
        let mut choose = |v: usize, rows: &[Row], targets: &[Action]| -> usize {
            let label = advice
                .as_ref()
                .and_then(|a| a.get(v).copied().flatten())
                .and_then(|a| targets.iter().position(|t| *t == a));
            if let Some(slot) = labels.get_mut(v) {
                *slot = label;
            }
            let hold = held.get_mut(v);
            let mut none = None;
            behave(
                actor,
                explore,
                label,
                rows,
                targets,
                hold.unwrap_or(&mut none),
                &mut rng,
            )
        };
        let mut choices = team.decide(&observation, &mut actions, &mut choose);
        for (c, l) in choices.iter_mut().zip(labels) {
            c.label = l;
        }
        if record.decisions {
            decisions.extend(choices.iter().filter(|c| c.rows.len() > 1).cloned());
        }
        let before = episode.tally().clone();
        let remaining = scenario.steps.saturating_sub(episode.t());
        episode.apply(&actions);
        let reward = credited_reward(&before, episode.tally(), remaining) as f32;
        // The rows are kept only when transitions are recorded.
        steps.push((
            if record.keep > 0.0 {
                choices
            } else {
                Vec::new()
            },
            reward,
        ));
    }
    Rollout {
        transitions: transitions(&steps, agents, record, &mut rng),
        decisions,
        metrics: EpisodeMetrics::of(&episode, seed),
        steps: steps.len() as u64,
    }
}

/// The kept n-step transitions of an episode's steps.
fn transitions(
    steps: &[(Vec<Choice>, f32)],
    agents: usize,
    record: Record,
    rng: &mut ChaCha8Rng,
) -> Vec<Transition> {
    let n = record.n_step.max(1);
    let mut to_go = vec![0.0f32; steps.len() + 1];
    for t in (0..steps.len()).rev() {
        to_go[t] = steps[t].1 + record.gamma * to_go[t + 1];
    }
    let mut out = Vec::new();
    for t in 0..steps.len() {
        if record.keep <= 0.0 || uniform(rng) >= record.keep {
            continue;
        }
        let (mut reward, mut discount) = (0.0f32, 1.0f32);
        let end = (t + n).min(steps.len());
        for (_, r) in &steps[t..end] {
            reward += discount * r;
            discount *= record.gamma;
        }
        let (next, discount) = match steps.get(end) {
            Some((next, _)) => (next.clone(), discount),
            None => (vec![Choice::default(); agents], 0.0),
        };
        out.push(Transition {
            choices: steps[t].0.clone(),
            reward,
            next,
            discount,
            return_to_go: to_go[t],
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn credited_rewards_sum_to_the_episode_reward() {
        // Airport, where assets are lost in most episodes.
        let site = sim_host::builtin::resolve("airport").unwrap();
        let mut checked_losses = false;
        for seed in 0..4 {
            let mut episode = Episode::new(&site, 2, 4, seed, false);
            let mut policy = sim_host::policy::by_name("greedy").unwrap();
            let mut credited = 0.0;
            while !episode.is_done() {
                episode.perceive();
                let observation = episode.observation();
                let mut actions: Vec<Option<Action>> =
                    observation.vehicles.iter().map(|v| v.action).collect();
                policy.decide(&observation, &mut actions);
                let before = episode.tally().clone();
                let remaining = site.steps - episode.t();
                episode.apply(&actions);
                credited += credited_reward(&before, episode.tally(), remaining);
            }
            let total: f64 = episode.tally().reward_parts.iter().sum();
            assert!(
                (credited - total).abs() < 1e-6 * total.abs().max(1.0),
                "seed {seed}: credited {credited}, episode {total}"
            );
            checked_losses |= episode.tally().assets_lost > 0;
        }
        assert!(checked_losses, "no episode lost assets");
    }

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
