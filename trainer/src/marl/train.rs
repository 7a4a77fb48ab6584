//! The training loop: rounds of parallel rollouts and updates, with
//! checkpoints a killed run resumes from exactly.
//!
//! Every random draw of round r comes from seeds derived from (seed, r):
//! the episodes' seeds, the exploration and the batches. A checkpoint holds
//! everything else that changes (networks, optimizer states, replay buffer,
//! curve), so a run resumed from the checkpoint after round r computes the
//! same rounds r+1.. as a run that never stopped.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use runtime::candidates::ACTOR_FEATURES;
use runtime::decision::Prediction;
use runtime::weights::GruWeights;
use serde::{Deserialize, Serialize};
use sim_host::scenario::Scenario;

use super::learner::{Hyper, Learner, Losses, StateError, glorot, round_rng};
use super::replay::Replay;
use super::rollout::{Env, Explore, Record, Rollout, Teacher};
use crate::tflite::Dense;
use crate::{UnknownName, WriteError};

use runtime::actor::ACTOR_SIZES;
/// Standard deviation the per-step rewards are scaled to (the scale is set
/// from the first round's transitions and kept for the run), so one set of
/// learning rates serves sites whose rewards differ by 20 times.
const REWARD_STD: f64 = 0.1;
/// Version of the checkpoint layout. 3: the replay buffer holds each
/// vehicle's candidate rows at the runtime's
/// [`runtime::candidates::MAX_CANDIDATES`] (16; format 2 held 32). A
/// buffer of another layout is refused when read
/// ([`CheckpointError::ReplayLayout`]).
const CHECKPOINT_FORMAT: u32 = 3;
/// Share of a validation episode's steps whose transitions the
/// critic-quality figure is computed on.
const QUALITY_KEEP: f32 = 0.05;

/// The discount of a site whose episodes last `steps`: an effective horizon
/// of a fifth of the episode (storage 700 steps: 0.9929; factory 500: 0.99;
/// airport 180: 0.972), so one setting spans episodes of 180 to 700 steps.
pub fn site_gamma(steps: u16) -> f32 {
    (1.0 - 5.0 / f32::from(steps.max(1))).clamp(0.9, 0.999)
}

/// MADDPG, or P-MADDPG with the predictor's T_{t+1} in every observation;
/// the `PMaddpg*` variants past the GRU are the rungs of the ablation
/// ladder (each its own warm start and run). New variants go at the end:
/// run files store the variant's index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Algo {
    /// Prediction features zero (the ladder's bottom rung).
    Maddpg,
    /// Prediction features from the runtime's GRU (Algorithm 3).
    PMaddpg,
    /// P-MADDPG with the team's belief only: no probability at t+1.
    PMaddpgBelief,
    /// P-MADDPG with the analytic P_j of the vehicle's view instead of the GRU.
    PMaddpgAnalytic,
    /// P-MADDPG with the true P_j (full information: a reference, labelled).
    PMaddpgTrue,
}

impl Algo {
    /// Every algorithm, in ladder order: none, belief, analytic, GRU, true.
    pub const ALL: [Algo; 5] = [
        Algo::Maddpg,
        Algo::PMaddpgBelief,
        Algo::PMaddpgAnalytic,
        Algo::PMaddpg,
        Algo::PMaddpgTrue,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Maddpg => "maddpg",
            Algo::PMaddpg => "p-maddpg",
            Algo::PMaddpgBelief => "p-maddpg-belief",
            Algo::PMaddpgAnalytic => "p-maddpg-analytic",
            Algo::PMaddpgTrue => "p-maddpg-true",
        }
    }

    /// The names of its float and int8 actors in tables; the true-P_j
    /// rung is marked as a full-information reference.
    pub fn table_names(self) -> (&'static str, &'static str) {
        match self {
            Algo::Maddpg => ("maddpg", "maddpg-int8"),
            Algo::PMaddpg => ("p-maddpg", "p-maddpg-int8"),
            Algo::PMaddpgBelief => ("p-maddpg-belief", "p-maddpg-belief-int8"),
            Algo::PMaddpgAnalytic => ("p-maddpg-analytic", "p-maddpg-analytic-int8"),
            Algo::PMaddpgTrue => (
                "p-maddpg-true (full information)",
                "p-maddpg-true-int8 (full information)",
            ),
        }
    }

    /// The algorithm of a command-line name.
    pub fn of(name: &str) -> Result<Algo, UnknownName> {
        Self::ALL
            .into_iter()
            .find(|a| a.name() == name)
            .ok_or_else(|| UnknownName {
                kind: "algorithm",
                name: name.to_string(),
                known: Self::ALL.iter().map(|a| a.name()).collect(),
            })
    }

    /// Where the runtime's prediction comes from.
    pub fn prediction(self) -> Prediction {
        match self {
            Algo::Maddpg => Prediction::Off,
            Algo::PMaddpg => Prediction::Gru,
            Algo::PMaddpgBelief => Prediction::Belief,
            Algo::PMaddpgAnalytic => Prediction::Analytic,
            Algo::PMaddpgTrue => Prediction::Given,
        }
    }

    /// Whether the actor sees the prediction features.
    pub fn uses_prediction(self) -> bool {
        self.prediction().is_on()
    }
}

/// The defaults of [`Config::new`] a command line can change (the one home
/// of each: `trainer train`'s flags show these).
pub mod defaults {
    /// Training episodes.
    pub const EPISODES: u64 = 400;
    /// Seed of a run.
    pub const SEED: u64 = 1;
    /// Updates per round.
    pub const UPDATES_PER_ROUND: usize = 32;
    /// Rounds between checkpoints.
    pub const CHECKPOINT_EVERY: u64 = 25;
    /// Actor learning rate.
    pub const ACTOR_LR: f64 = 1e-4;
    /// Exploration epsilon at the start.
    pub const EPSILON: f32 = 0.1;
    /// Weight of the teacher's cross-entropy.
    pub const IMITATION: f32 = 0.0;
    /// Weight of the policy's entropy.
    pub const ENTROPY: f32 = 0.01;
    /// Steps of the critic's n-step return.
    pub const N_STEP: usize = 8;
    /// Rounds between validations.
    pub const VALIDATE_EVERY: u64 = 20;
    /// Validation episodes.
    pub const VALIDATION_EPISODES: u64 = 32;
    /// Rounds in which only the critic learns.
    pub const CRITIC_ONLY_ROUNDS: u64 = 0;
}

/// Everything a training run depends on.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// The algorithm.
    pub algo: Algo,
    /// The teams (vehicles, initial incidents) the episodes cycle through:
    /// training episode i and validation episode i play team i mod their
    /// number. The critic and the replay buffer are sized for the largest;
    /// a smaller team's missing vehicles enter them as vehicles without
    /// candidates (zero rows, masked out of the actor's loss).
    pub teams: Vec<(usize, usize)>,
    /// Training episodes in all.
    pub episodes: u64,
    /// Seed of the initialization, episodes and draws.
    pub seed: u64,
    /// Episodes per round (run in parallel).
    pub episodes_per_round: usize,
    /// Updates per round.
    pub updates_per_round: usize,
    /// Transitions per update.
    pub batch: usize,
    /// Transitions the buffer holds.
    pub capacity: usize,
    /// Probability that a step's transition is kept.
    pub keep: f32,
    /// Discount per step (see [`site_gamma`]).
    pub gamma: f32,
    /// Steps of the critic's n-step return.
    pub n_step: usize,
    /// The teacher that labels every state (the actor's imitation anchor).
    pub teacher: Option<Teacher>,
    /// Update hyper-parameters.
    pub hyper: Hyper,
    /// Exploration epsilon at the start and at the end of the schedule.
    pub epsilon: (f32, f32),
    /// Sample from the softmax of the scores when not exploring uniformly
    /// (otherwise take the argmax).
    pub sample: bool,
    /// Share of the rounds over which epsilon falls linearly.
    pub epsilon_share: f32,
    /// Rounds in which only the critic learns (with a warm-started actor).
    pub critic_only_rounds: u64,
    /// Hidden width of the critic.
    pub critic_hidden: usize,
    /// The actor to start from (`None`: Glorot from the seed).
    pub initial_actor: Option<Vec<Dense>>,
    /// Rounds between checkpoints.
    pub checkpoint_every: u64,
    /// Rounds between validations (greedy episodes on validation seeds; the
    /// actor with the best mean validation reward is the run's result, the
    /// starting actor included).
    pub validate_every: u64,
    /// Episodes per validation (the same seeds each time, so validations
    /// are paired).
    pub validation_episodes: u64,
}

impl Config {
    /// The defaults for `algo` on one team of `agents` with `incidents`, on
    /// a site whose episodes last `steps`.
    pub fn new(
        algo: Algo,
        (agents, incidents): (usize, usize),
        steps: u16,
        episodes: u64,
        seed: u64,
    ) -> Self {
        Self {
            algo,
            teams: vec![(agents, incidents)],
            episodes,
            seed,
            episodes_per_round: 2,
            updates_per_round: defaults::UPDATES_PER_ROUND,
            batch: 128,
            capacity: 16_384,
            keep: 0.25,
            gamma: site_gamma(steps),
            n_step: defaults::N_STEP,
            teacher: None,
            hyper: Hyper {
                tau: 0.01,
                actor_lr: defaults::ACTOR_LR,
                critic_lr: 1e-3,
                entropy: defaults::ENTROPY,
                imitation: defaults::IMITATION,
                score_penalty: 0.0,
            },
            epsilon: (defaults::EPSILON, 0.02),
            sample: false,
            epsilon_share: 0.5,
            critic_only_rounds: defaults::CRITIC_ONLY_ROUNDS,
            critic_hidden: 64,
            initial_actor: None,
            checkpoint_every: defaults::CHECKPOINT_EVERY,
            validate_every: defaults::VALIDATE_EVERY,
            validation_episodes: defaults::VALIDATION_EPISODES,
        }
    }

    /// The largest team (vehicles, initial incidents): the one the run is
    /// named by and its files describe.
    pub fn largest_team(&self) -> (usize, usize) {
        self.teams.iter().copied().max().unwrap_or((1, 1))
    }

    /// The vehicles of the largest team: the critic's and the buffer's width.
    pub fn agents(&self) -> usize {
        self.largest_team().0
    }

    /// The team of episode `i` (training or validation).
    fn team_of(&self, i: u64) -> (usize, usize) {
        let count = self.teams.len().max(1) as u64;
        self.teams
            .get((i % count) as usize)
            .copied()
            .unwrap_or_else(|| self.largest_team())
    }

    /// The teams as a short text, e.g. `2x4,3x6,4x8`.
    pub fn teams_text(&self) -> String {
        let teams: Vec<String> = self.teams.iter().map(|(a, i)| format!("{a}x{i}")).collect();
        teams.join(",")
    }

    /// Rounds the run has.
    pub fn rounds(&self) -> u64 {
        self.episodes
            .div_ceil(self.episodes_per_round.max(1) as u64)
    }

    fn epsilon_at(&self, round: u64) -> f32 {
        let span = (self.rounds() as f32 * self.epsilon_share).max(1.0);
        let x = (round as f32 / span).min(1.0);
        self.epsilon.0 + (self.epsilon.1 - self.epsilon.0) * x
    }

    /// A text that changes when anything the results depend on changes
    /// (the episode count aside: a run may be extended).
    fn fingerprint(&self, scenario: &Scenario) -> String {
        let mut c = self.clone();
        c.episodes = 0;
        let teacher = c.teacher.take().map(|t| t.name);
        c.checkpoint_every = 0;
        // The warm start by a hash of its weights, not the weights.
        let start = c.initial_actor.take().map(|layers| {
            format!("{layers:?}")
                .bytes()
                .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                    (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
                })
        });
        format!(
            "{} {c:?} teacher {teacher:?} initial actor {start:x?}",
            scenario.name
        )
    }
}

/// One row of the training curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Rounds done.
    pub round: u64,
    /// Training episodes done.
    pub episodes: u64,
    /// Environment steps done.
    pub env_steps: u64,
    /// Wall seconds of training so far (across resumes).
    pub wall_seconds: f64,
    /// Mean reward of the round's episodes.
    pub reward: f64,
    /// Mean rate_s of the round's episodes.
    pub rate_s: f64,
    /// Mean rate_f of the round's episodes.
    pub rate_f: f64,
    /// Mean critic loss of the round's updates (NaN without updates).
    pub critic_loss: f32,
    /// Mean actor loss of the round's updates (NaN without actor updates).
    pub actor_loss: f32,
    /// Mean Q of the round's batches.
    pub q: f32,
    /// Exploration epsilon of the round.
    pub epsilon: f32,
    /// Mean reward of the greedy validation episodes (NaN when the round
    /// did not validate).
    pub validation_reward: f64,
    /// Mean rate_s of the validation episodes (NaN likewise).
    pub validation_rate_s: f64,
    /// R^2 of the critic's Q against the realised discounted returns of the
    /// validation episodes (NaN likewise).
    pub critic_r2: f64,
}

/// Everything a resumed run needs.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    format: u32,
    fingerprint: String,
    round: u64,
    nets: [Vec<Vec<f32>>; 4],
    optimizers: [Vec<u8>; 2],
    replay: Replay,
    curve: Vec<CurvePoint>,
    reward_scale: Option<f32>,
    best: Option<Best>,
}

/// The best validated actor so far.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Best {
    round: u64,
    reward: f64,
    actor: Vec<Vec<f32>>,
}

/// The outcome of a run.
pub struct Trained {
    /// The actor with the best validation reward (the last one when no
    /// round validated).
    pub actor: Vec<Dense>,
    /// The round it comes from.
    pub best_round: u64,
    /// The actor after the last round.
    pub last_actor: Vec<Dense>,
    /// The curve, one point per round.
    pub curve: Vec<CurvePoint>,
    /// Rounds this process ran (the rest came from a checkpoint).
    pub rounds_run: u64,
}

/// Where a run keeps its checkpoint, and whether it starts from it.
pub struct Checkpoints {
    /// The checkpoint file.
    pub path: PathBuf,
    /// Start from the file if it exists.
    pub resume: bool,
    /// Stop (as if killed) after this many rounds of this process; for tests.
    pub stop_after: Option<u64>,
}

/// Why a run's checkpoint could not be read, restored or written.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The checkpoint file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file does not decode as a checkpoint.
    #[error("{} is not a training checkpoint: {source}", path.display())]
    NotCheckpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// Why.
        source: postcard::Error,
    },
    /// A checkpoint of another layout version.
    #[error("{} has checkpoint format {found}, this trainer writes {CHECKPOINT_FORMAT}", path.display())]
    Format {
        /// The checkpoint file.
        path: PathBuf,
        /// The version in the file.
        found: u32,
    },
    /// A checkpoint of a run with other settings (another fingerprint).
    #[error("{} was written by a run with other settings:\n  it has  {theirs}\n  this is {ours}", path.display())]
    OtherSettings {
        /// The checkpoint file.
        path: PathBuf,
        /// The fingerprint in the file.
        theirs: String,
        /// This run's fingerprint.
        ours: String,
    },
    /// The replay buffer is not laid out for this run: other vehicles or
    /// capacity, or rows of another number of candidates than the
    /// runtime's.
    #[error(
        "{} holds a replay buffer of another layout than this run's ({agents} vehicles, {capacity} transitions, at most {} candidates a vehicle)",
        path.display(),
        runtime::candidates::MAX_CANDIDATES
    )]
    ReplayLayout {
        /// The checkpoint file.
        path: PathBuf,
        /// This run's vehicles.
        agents: usize,
        /// This run's buffer capacity.
        capacity: usize,
    },
    /// The learner's state could not be restored or saved.
    #[error(transparent)]
    State(#[from] StateError),
    /// The checkpoint did not encode.
    #[error("cannot encode the checkpoint: {0}")]
    Encode(postcard::Error),
    /// The checkpoint could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Why a run could not train.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The initial actor's inputs or outputs are not the runtime actor's.
    #[error(
        "the initial actor is not shaped as the runtime's actor: {inputs} inputs and {outputs} outputs, not {ACTOR_FEATURES} and 1"
    )]
    InitialActor {
        /// Inputs of its first layer (0 without layers).
        inputs: usize,
        /// Outputs of its last layer (0 without layers).
        outputs: usize,
    },
    /// The checkpoint could not be read, restored or written.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
}

fn load(path: &Path, fingerprint: &str) -> Result<Checkpoint, CheckpointError> {
    let path_buf = || path.to_path_buf();
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path_buf(),
        source,
    })?;
    let checkpoint: Checkpoint =
        postcard::from_bytes(&bytes).map_err(|source| CheckpointError::NotCheckpoint {
            path: path_buf(),
            source,
        })?;
    if checkpoint.format != CHECKPOINT_FORMAT {
        return Err(CheckpointError::Format {
            path: path_buf(),
            found: checkpoint.format,
        });
    }
    if checkpoint.fingerprint != fingerprint {
        return Err(CheckpointError::OtherSettings {
            path: path_buf(),
            theirs: checkpoint.fingerprint,
            ours: fingerprint.to_string(),
        });
    }
    Ok(checkpoint)
}

/// The mean of `xs`; NaN when there are none.
pub(crate) fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// What a run changes from round to round: all of it goes into a
/// checkpoint (with the round).
struct RunState {
    learner: Learner,
    replay: Replay,
    curve: Vec<CurvePoint>,
    reward_scale: Option<f32>,
    best: Option<Best>,
}

/// What one round did.
struct Round {
    /// The round (0-based).
    round: u64,
    rollouts: Vec<Rollout>,
    losses: Vec<Losses>,
    epsilon: f32,
    validation: Validation,
}

impl Round {
    /// The curve point after the round, with the run's `env_steps` and
    /// `wall_seconds` so far.
    fn point(&self, episodes_per_round: u64, env_steps: u64, wall_seconds: f64) -> CurvePoint {
        let metric = |name: &str| mean(self.rollouts.iter().filter_map(|r| r.metrics.get(name)));
        let losses = &self.losses;
        CurvePoint {
            round: self.round + 1,
            episodes: (self.round + 1) * episodes_per_round,
            env_steps,
            wall_seconds,
            reward: metric("reward"),
            rate_s: metric("rate_s"),
            rate_f: metric("rate_f"),
            critic_loss: mean(losses.iter().map(|l| f64::from(l.critic))) as f32,
            actor_loss: mean(
                losses
                    .iter()
                    .filter(|l| !l.actor.is_nan())
                    .map(|l| f64::from(l.actor)),
            ) as f32,
            q: mean(losses.iter().map(|l| f64::from(l.q))) as f32,
            epsilon: self.epsilon,
            validation_reward: self.validation.reward,
            validation_rate_s: self.validation.rate_s,
            critic_r2: self.validation.critic_r2,
        }
    }
}

/// The starting actor of `config` (its initial actor, or Glorot from the
/// seed), checked against the runtime's shape.
fn starting_actor(config: &Config) -> Result<Vec<Dense>, TrainError> {
    let actor = config
        .initial_actor
        .clone()
        .unwrap_or_else(|| glorot(&ACTOR_SIZES, config.seed));
    if actor.first().map(|l| l.inputs) != Some(ACTOR_FEATURES)
        || actor.last().map(|l| l.outputs) != Some(1)
    {
        return Err(TrainError::InitialActor {
            inputs: actor.first().map_or(0, |l| l.inputs),
            outputs: actor.last().map_or(0, |l| l.outputs),
        });
    }
    Ok(actor)
}

impl RunState {
    /// A fresh run of `config`, or the checkpoint's when resuming; and the
    /// first round to run.
    fn start(
        config: &Config,
        checkpoints: Option<&Checkpoints>,
        fingerprint: &str,
    ) -> Result<(RunState, u64), TrainError> {
        let actor = starting_actor(config)?;
        let critic = glorot(
            &Learner::critic_sizes(config.agents(), config.critic_hidden),
            config.seed ^ 0xc417,
        );
        let mut state = RunState {
            learner: Learner::new(&actor, &critic, config.hyper),
            replay: Replay::new(config.agents(), config.capacity),
            curve: Vec::new(),
            reward_scale: None,
            best: None,
        };
        let mut first_round = 0;
        if let Some(c) = checkpoints.filter(|c| c.resume && c.path.exists()) {
            let checkpoint = load(&c.path, fingerprint)?;
            state
                .learner
                .restore(&checkpoint.nets, &checkpoint.optimizers)
                .map_err(CheckpointError::from)?;
            if !checkpoint.replay.fits(config.agents(), config.capacity) {
                return Err(CheckpointError::ReplayLayout {
                    path: c.path.clone(),
                    agents: config.agents(),
                    capacity: config.capacity,
                }
                .into());
            }
            state.replay = checkpoint.replay;
            state.curve = checkpoint.curve;
            first_round = checkpoint.round;
            state.reward_scale = checkpoint.reward_scale;
            state.best = checkpoint.best;
        }
        Ok((state, first_round))
    }

    /// Adds the rollouts' transitions, rewards and returns times `scale`, to
    /// the replay buffer; the environment steps the rollouts ran.
    fn store(&mut self, rollouts: &[Rollout], scale: f32) -> u64 {
        let mut steps = 0;
        for r in rollouts {
            steps += r.steps;
            for t in &r.transitions {
                let mut t = t.clone();
                t.reward *= scale;
                t.return_to_go *= scale;
                self.replay.push(&t);
            }
        }
        steps
    }

    /// The round's updates on batches drawn from the round's seed (none
    /// until the buffer holds four batches); the actor learns once the
    /// critic-only rounds are over.
    fn update(&mut self, config: &Config, round: u64) -> Vec<Losses> {
        let mut rng = round_rng(config.seed, round);
        let mut losses: Vec<Losses> = Vec::new();
        if self.replay.len() >= 4 * config.batch {
            for _ in 0..config.updates_per_round {
                let batch = self.replay.sample(config.batch, &mut rng);
                losses.push(
                    self.learner
                        .update(&batch, round >= config.critic_only_rounds),
                );
            }
        }
        losses
    }

    /// Validates after `round` when one is due and keeps the actor when it
    /// is the best so far (only an actor that has learnt this round
    /// competes: `updated`).
    fn validate_after(
        &mut self,
        env: &Env<'_>,
        config: &Config,
        (round, scale): (u64, f32),
        updated: bool,
    ) -> Validation {
        if (round + 1) % config.validate_every.max(1) != 0 && round + 1 != config.rounds() {
            return Validation::NONE;
        }
        let validation = validate(env, &self.learner, config, scale);
        let trained = round >= config.critic_only_rounds && updated;
        if trained
            && self
                .best
                .as_ref()
                .is_none_or(|b| validation.reward > b.reward)
        {
            self.best = Some(Best {
                round: round + 1,
                reward: validation.reward,
                actor: self.learner.actor.flat(),
            });
        }
        validation
    }

    /// Writes the checkpoint after `round` rounds (nothing without
    /// `checkpoints`).
    fn save(
        &self,
        checkpoints: Option<&Checkpoints>,
        fingerprint: &str,
        round: u64,
    ) -> Result<(), CheckpointError> {
        let Some(c) = checkpoints else {
            return Ok(());
        };
        let checkpoint = Checkpoint {
            format: CHECKPOINT_FORMAT,
            fingerprint: fingerprint.to_string(),
            round,
            nets: self.learner.nets(),
            optimizers: self.learner.optimizer_bytes()?,
            replay: self.replay.clone(),
            curve: self.curve.clone(),
            reward_scale: self.reward_scale,
            best: self.best.clone(),
        };
        let bytes = postcard::to_allocvec(&checkpoint).map_err(CheckpointError::Encode)?;
        Ok(crate::write_atomically(&c.path, &bytes)?)
    }

    /// The run's outcome: the best validated actor (the last one when none
    /// validated) and the last one.
    fn into_trained(self, rounds_run: u64) -> Trained {
        let last_actor = self.learner.actor.to_dense();
        let (actor, best_round) = match &self.best {
            Some(b) => (
                self.learner
                    .actor
                    .with_values(&b.actor, false)
                    .map_or_else(|| last_actor.clone(), |net| net.to_dense()),
                b.round,
            ),
            None => (last_actor.clone(), self.curve.len() as u64),
        };
        Trained {
            actor,
            best_round,
            last_actor,
            curve: self.curve,
            rounds_run,
        }
    }
}

/// The factor that gives the rollouts' per-step rewards a standard
/// deviation of [`REWARD_STD`] (1 when they do not vary).
fn reward_scale(rollouts: &[Rollout]) -> f32 {
    let rewards: Vec<f64> = rollouts
        .iter()
        .flat_map(|r| r.transitions.iter().map(|t| f64::from(t.reward)))
        .collect();
    let m = mean(rewards.iter().copied());
    let var = mean(rewards.iter().map(|r| (r - m) * (r - m)));
    if var.is_finite() && var > 0.0 {
        (REWARD_STD / var.sqrt()) as f32
    } else {
        1.0
    }
}

/// Round `round`'s episodes, played in parallel by the current actor
/// exploring with `epsilon`, on seeds from (seed, round).
fn play_round(
    env: &Env<'_>,
    learner: &Learner,
    config: &Config,
    round: u64,
    epsilon: f32,
) -> Vec<Rollout> {
    let explore = Explore {
        epsilon,
        sample: config.sample,
        beta: 0.0,
    };
    let record = Record {
        keep: config.keep,
        gamma: config.gamma,
        n_step: config.n_step,
        decisions: false,
    };
    let actor = learner.actor.to_dense();
    let per = config.episodes_per_round as u64;
    (0..per)
        .into_par_iter()
        .map(|e| {
            let (agents, incidents) = config.team_of(round * per + e);
            let env = Env {
                agents,
                incidents,
                ..*env
            };
            env.rollout(
                &actor,
                Some(explore),
                record,
                crate::seeds::MARL_TRAINING + config.seed * 1_000_000_000 + round * per + e,
            )
        })
        .collect()
}

/// Trains on `scenario`; `weights` is the predictor the vehicles run.
/// `progress` sees every curve point as it is made.
pub fn train(
    scenario: &Scenario,
    weights: &GruWeights,
    config: &Config,
    checkpoints: Option<&Checkpoints>,
    progress: &mut dyn FnMut(&CurvePoint),
) -> Result<Trained, TrainError> {
    let started = Instant::now();
    let fingerprint = config.fingerprint(scenario);
    let (agents, incidents) = config.largest_team();
    let env = Env {
        scenario,
        agents,
        incidents,
        weights,
        prediction: config.algo.prediction(),
        teacher: config.teacher,
    };
    let (mut state, first_round) = RunState::start(config, checkpoints, &fingerprint)?;
    let wall_before = state.curve.last().map_or(0.0, |p| p.wall_seconds);
    let mut env_steps = state.curve.last().map_or(0, |p| p.env_steps);
    let mut rounds_run = 0;
    for round in first_round..config.rounds() {
        if checkpoints
            .and_then(|c| c.stop_after)
            .is_some_and(|n| rounds_run >= n)
        {
            break;
        }
        if round == 0 && state.best.is_none() {
            // The starting actor is a candidate of the selection.
            let v = validate(&env, &state.learner, config, 1.0);
            state.best = Some(Best {
                round: 0,
                reward: v.reward,
                actor: state.learner.actor.flat(),
            });
        }
        let epsilon = config.epsilon_at(round);
        let rollouts = play_round(&env, &state.learner, config, round, epsilon);
        let scale = *state
            .reward_scale
            .get_or_insert_with(|| reward_scale(&rollouts));
        env_steps += state.store(&rollouts, scale);
        let losses = state.update(config, round);
        let validation = state.validate_after(&env, config, (round, scale), !losses.is_empty());
        let done = Round {
            round,
            rollouts,
            losses,
            epsilon,
            validation,
        };
        let wall = wall_before + started.elapsed().as_secs_f64();
        let point = done.point(config.episodes_per_round as u64, env_steps, wall);
        progress(&point);
        state.curve.push(point);
        rounds_run += 1;
        let last = round + 1 == config.rounds();
        if last || (round + 1) % config.checkpoint_every.max(1) == 0 {
            state.save(checkpoints, &fingerprint, round + 1)?;
        }
    }
    Ok(state.into_trained(rounds_run))
}

/// What a validation measured.
struct Validation {
    reward: f64,
    rate_s: f64,
    critic_r2: f64,
}

impl Validation {
    const NONE: Validation = Validation {
        reward: f64::NAN,
        rate_s: f64::NAN,
        critic_r2: f64::NAN,
    };
}

/// Greedy episodes of the current actor on the validation seeds (the same
/// ones every time), and the critic's R^2 on their returns (rewards times
/// `scale`, as the critic learns them).
fn validate(env: &Env<'_>, learner: &Learner, config: &Config, scale: f32) -> Validation {
    let actor = learner.actor.to_dense();
    let record = Record {
        keep: QUALITY_KEEP,
        gamma: config.gamma,
        n_step: config.n_step,
        decisions: false,
    };
    let env = Env {
        teacher: None,
        ..*env
    };
    let runs: Vec<Rollout> = (0..config.validation_episodes)
        .into_par_iter()
        .map(|e| {
            let (agents, incidents) = config.team_of(e);
            let env = Env {
                agents,
                incidents,
                ..env
            };
            env.rollout(&actor, None, record, crate::seeds::VALIDATION + e)
        })
        .collect();
    let mut held = Replay::new(
        config.agents(),
        runs.iter().map(|r| r.transitions.len()).sum(),
    );
    for t in runs.iter().flat_map(|r| &r.transitions) {
        let mut t = t.clone();
        t.reward *= scale;
        t.return_to_go *= scale;
        held.push(&t);
    }
    let batch = held.everything();
    let critic_r2 = if batch.size == 0 {
        f64::NAN
    } else {
        r_squared(&learner.q_taken(&batch), &batch.return_to_go)
    };
    Validation {
        reward: mean(runs.iter().filter_map(|r| r.metrics.get("reward"))),
        rate_s: mean(runs.iter().filter_map(|r| r.metrics.get("rate_s"))),
        critic_r2,
    }
}

/// 1 - SS_res / SS_tot of `predicted` against `actual` (NaN when empty or
/// constant).
pub fn r_squared(predicted: &[f32], actual: &[f32]) -> f64 {
    let m = mean(actual.iter().map(|a| f64::from(*a)));
    let total: f64 = actual.iter().map(|a| (f64::from(*a) - m).powi(2)).sum();
    let residual: f64 = predicted
        .iter()
        .zip(actual)
        .map(|(p, a)| (f64::from(*p) - f64::from(*a)).powi(2))
        .sum();
    if actual.is_empty() || total <= 0.0 {
        f64::NAN
    } else {
        1.0 - residual / total
    }
}

/// The curve as CSV, with a header.
pub fn curve_csv(curve: &[CurvePoint]) -> String {
    let mut out = String::from(
        "round,episodes,env_steps,wall_seconds,reward,rate_s,rate_f,critic_loss,actor_loss,q,epsilon,validation_reward,validation_rate_s,critic_r2\n",
    );
    for p in curve {
        out.push_str(&format!(
            "{},{},{},{:.1},{:.4},{:.4},{:.4},{:.6},{:.6},{:.4},{:.3},{:.4},{:.4},{:.4}\n",
            p.round,
            p.episodes,
            p.env_steps,
            p.wall_seconds,
            p.reward,
            p.rate_s,
            p.rate_f,
            p.critic_loss,
            p.actor_loss,
            p.q,
            p.epsilon,
            p.validation_reward,
            p.validation_rate_s,
            p.critic_r2
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run on several teams plays them in turn and sizes its critic and
    /// buffer for the largest; one team is the default.
    #[test]
    fn episodes_take_the_teams_in_turn() {
        let mut config = Config::new(Algo::PMaddpg, (3, 6), 500, 400, 1);
        assert_eq!(config.teams, vec![(3, 6)]);
        assert_eq!((config.team_of(0), config.team_of(7)), ((3, 6), (3, 6)));
        config.teams = sim_host::paper::CONFIGURATIONS.to_vec();
        let played: Vec<_> = (0..4).map(|i| config.team_of(i)).collect();
        assert_eq!(played, vec![(2, 4), (3, 6), (4, 8), (2, 4)]);
        assert_eq!((config.agents(), config.largest_team()), (4, (4, 8)));
        assert_eq!(config.teams_text(), "2x4,3x6,4x8");
    }

    /// Every algorithm is found by its name, and the ladder's rungs differ
    /// in their prediction source only.
    #[test]
    fn algorithms_round_trip_by_name_and_each_has_its_own_prediction() {
        for algo in Algo::ALL {
            assert_eq!(Algo::of(algo.name()), Ok(algo));
        }
        let sources: std::collections::HashSet<_> = Algo::ALL
            .iter()
            .map(|a| format!("{:?}", a.prediction()))
            .collect();
        assert_eq!(sources.len(), Algo::ALL.len());
        assert!(!Algo::Maddpg.uses_prediction());
        assert!(
            Algo::of("ppo")
                .unwrap_err()
                .to_string()
                .contains("p-maddpg-true")
        );
        assert!(
            Algo::PMaddpgTrue
                .table_names()
                .1
                .contains("full information")
        );
    }
}
