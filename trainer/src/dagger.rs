//! Warm starts by DAgger (Ross, Gordon and Bagnell 2011): the actor is
//! fitted to a teacher's choices in the states the actor itself reaches, so
//! its mistakes do not take it to states it never learnt from.
//!
//! * Iteration 0: the teacher drives (its choice taken wherever it is one of
//!   the runtime's candidates); every later iteration the actor drives and
//!   the teacher only labels. The data of all iterations are kept and the
//!   actor is fitted further on them after each one.
//! * One actor per site, fitted over the site's three team sizes.
//! * The teacher fits the algorithm's own features: MADDPG has no
//!   prediction and so no guard candidate, its teacher is `assignment`;
//!   P-MADDPG's is `assignment` or `assignment-guard`, whichever has the
//!   better mean reward on the validation seeds.
//! * The iteration whose actor has the best mean validation reward (paired:
//!   the same seeds every time) is the result.
//!
//! Episodes use seeds from [`crate::seeds::DAGGER`]; validation uses the
//! validation seeds, never the held-out evaluation seeds 0..

use rayon::prelude::*;
use runtime::actor::ACTOR_SIZES;
use runtime::weights::GruWeights;
use sim_host::paper::CONFIGURATIONS;
use sim_host::run::{Progress, run_seeds};
use sim_host::scenario::Scenario;

use crate::imitate::{ChoiceSample, fit_actor_into};
use crate::marl::rollout::{Env, Explore, Record, Teacher};
use crate::marl::train::{Algo, mean};
use crate::mlp::Mlp;
use crate::seeds::{DAGGER_MAX_EPISODES, DAGGER_MAX_ITERATIONS, VALIDATION};
use crate::tflite::Dense;
use crate::{SimulatorError, UnknownName};

/// Validation episodes per team size.
pub const VALIDATION_EPISODES: u64 = 16;
/// Decoupled weight decay of the fits (times the learning rate per step):
/// smaller weights quantize better per tensor (without it the storage
/// P-MADDPG warm start agreed with its int8 form on 98.2% of held-out
/// decisions, with it on 99.4%).
pub const WEIGHT_DECAY: f32 = 0.1;

/// Why a warm start could not be fitted.
#[derive(Debug, thiserror::Error)]
pub enum WarmStartError {
    /// More iterations or episodes than the DAgger seed range numbers.
    #[error(
        "at most {DAGGER_MAX_ITERATIONS} iterations and {DAGGER_MAX_EPISODES} episodes per team size (their seeds are numbered within the DAgger range); asked for {iterations} and {episodes}"
    )]
    TooLong {
        /// The iterations asked for.
        iterations: usize,
        /// The episodes asked for.
        episodes: u64,
    },
    /// No episode or no epoch.
    #[error("a warm start needs at least one episode and one epoch")]
    Empty,
    /// A guarding teacher for MADDPG, which has no guard candidates.
    #[error("MADDPG has no guard candidates: its teacher is assignment, not {teacher}")]
    GuardForMaddpg {
        /// The teacher asked for.
        teacher: &'static str,
    },
    /// A teacher the simulator does not know.
    #[error(transparent)]
    Teacher(#[from] UnknownName),
    /// The simulator's validation episodes failed.
    #[error(transparent)]
    Simulator(#[from] SimulatorError),
    /// No teacher to choose from.
    #[error("no teacher")]
    NoTeacher,
    /// No iteration ran.
    #[error("no iteration ran")]
    NoIteration,
}

/// How a warm start is fitted.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// The algorithm the warm start is for.
    pub algo: Algo,
    /// The teacher (`None`: chosen on the validation seeds).
    pub teacher: Option<Teacher>,
    /// Iterations after the teacher's own (iteration 0).
    pub iterations: usize,
    /// Episodes per team size and iteration.
    pub episodes: u64,
    /// Epochs of each fit over the data so far.
    pub epochs: usize,
    /// Seed of the fits (the episodes' seeds are fixed).
    pub seed: u64,
}

/// What one iteration did.
#[derive(Clone, Debug, PartialEq)]
pub struct Iteration {
    /// Share of the choices the teacher made.
    pub beta: f32,
    /// Labelled decisions gathered so far.
    pub samples: usize,
    /// Share of this iteration's decisions the teacher's choice was a
    /// candidate in (the others cannot be imitated).
    pub coverage: f64,
    /// Share of them on which the fitted actor picks the teacher's row.
    pub agreement: f64,
    /// Mean validation reward of the fitted actor (over the team sizes).
    pub validation: f64,
}

/// Each teacher considered and its mean validation reward.
pub type TeacherScores = Vec<(&'static str, f64)>;

/// A fitted warm start.
#[derive(Clone, Debug)]
pub struct WarmStart {
    /// The teacher imitated.
    pub teacher: Teacher,
    /// Mean validation reward of each teacher considered.
    pub teachers: TeacherScores,
    /// The chosen actor.
    pub actor: Vec<Dense>,
    /// Its iteration.
    pub best: usize,
    /// Every iteration.
    pub iterations: Vec<Iteration>,
}

/// Mean of the per-team mean validation rewards of a registered policy.
fn policy_validation(scenario: &Scenario, name: &str) -> Result<f64, SimulatorError> {
    let mut total = 0.0;
    for &(agents, incidents) in &CONFIGURATIONS {
        let seeds = VALIDATION..VALIDATION + VALIDATION_EPISODES;
        let runs = run_seeds(
            scenario,
            agents,
            incidents,
            name,
            seeds,
            &Progress::silent(),
        )
        .map_err(SimulatorError::new)?;
        total += mean(runs.iter().filter_map(|m| m.get("reward")));
    }
    Ok(total / CONFIGURATIONS.len() as f64)
}

/// The teacher of `settings` for `algo`, with every candidate's validation
/// reward.
pub fn choose_teacher(
    scenario: &Scenario,
    settings: &Settings,
) -> Result<(Teacher, TeacherScores), WarmStartError> {
    let candidates: Vec<Teacher> = match (settings.teacher, settings.algo) {
        (Some(t), _) => vec![t],
        (None, Algo::Maddpg) => vec![Teacher::of("assignment")?],
        (None, _) => Teacher::ALL.to_vec(),
    };
    if settings.algo == Algo::Maddpg
        && let Some(t) = candidates.iter().find(|t| t.name != "assignment")
    {
        return Err(WarmStartError::GuardForMaddpg { teacher: t.name });
    }
    let mut scored = Vec::new();
    for t in &candidates {
        scored.push((t.name, policy_validation(scenario, t.name)?));
    }
    let best = candidates
        .iter()
        .zip(&scored)
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
        .map(|(t, _)| *t)
        .ok_or(WarmStartError::NoTeacher)?;
    Ok((best, scored))
}

/// An environment of `scenario` for a team, with `teacher` labelling.
fn env<'a>(
    scenario: &'a Scenario,
    weights: &'a GruWeights,
    algo: Algo,
    team: (usize, usize),
    teacher: Option<Teacher>,
) -> Env<'a> {
    Env {
        scenario,
        agents: team.0,
        incidents: team.1,
        weights,
        prediction: algo.prediction(),
        teacher,
    }
}

/// Labelled decisions of `actor` driving (the teacher's share `beta`), and
/// the number of decisions (labelled or not: the teacher's choice may be no
/// candidate of the runtime's).
fn gather(
    scenario: &Scenario,
    weights: &GruWeights,
    settings: &Settings,
    teacher: Teacher,
    actor: &[Dense],
    (iteration, beta): (usize, f32),
) -> (Vec<ChoiceSample>, usize) {
    let jobs: Vec<(usize, u64)> = (0..CONFIGURATIONS.len())
        .flat_map(|c| (0..settings.episodes).map(move |e| (c, e)))
        .collect();
    jobs.into_par_iter()
        .map(|(c, e)| {
            let env = env(
                scenario,
                weights,
                settings.algo,
                CONFIGURATIONS[c],
                Some(teacher),
            );
            let explore = Explore {
                epsilon: 0.0,
                sample: false,
                beta,
            };
            let seed = crate::seeds::DAGGER + iteration as u64 * 10_000 + c as u64 * 1_000 + e;
            let decisions = env
                .rollout(actor, Some(explore), Record::DECISIONS, seed)
                .decisions;
            let total = decisions.len();
            let samples: Vec<ChoiceSample> = decisions
                .into_iter()
                .filter_map(|d| {
                    let label = d.label?;
                    Some((d.rows.iter().map(|r| r.to_vec()).collect(), label))
                })
                .collect();
            (samples, total)
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold((Vec::new(), 0), |(mut all, n), (samples, total)| {
            all.extend(samples);
            (all, n + total)
        })
}

/// Mean validation reward of `actor` over the team sizes (greedy).
pub fn actor_validation(
    scenario: &Scenario,
    weights: &GruWeights,
    algo: Algo,
    actor: &[Dense],
) -> f64 {
    let jobs: Vec<(usize, u64)> = (0..CONFIGURATIONS.len())
        .flat_map(|c| (0..VALIDATION_EPISODES).map(move |e| (c, e)))
        .collect();
    let rewards: Vec<f64> = jobs
        .into_par_iter()
        .map(|(c, e)| {
            let env = env(scenario, weights, algo, CONFIGURATIONS[c], None);
            env.rollout(actor, None, Record::NOTHING, VALIDATION + e)
                .metrics
                .get("reward")
                .unwrap_or(f64::NAN)
        })
        .collect();
    mean(rewards.into_iter())
}

fn agreement(mlp: &Mlp, samples: &[ChoiceSample]) -> f64 {
    let agree = samples
        .iter()
        .filter(|(rows, label)| {
            let scores: Vec<f32> = rows.iter().map(|r| mlp.score(r)).collect();
            crate::team::best(&scores) == *label
        })
        .count();
    agree as f64 / samples.len().max(1) as f64
}

/// Fits the warm start; `progress` hears of each iteration.
pub fn warm_start(
    scenario: &Scenario,
    weights: &GruWeights,
    settings: &Settings,
    progress: &mut dyn FnMut(&str),
) -> Result<WarmStart, WarmStartError> {
    if settings.iterations > DAGGER_MAX_ITERATIONS || settings.episodes > DAGGER_MAX_EPISODES {
        return Err(WarmStartError::TooLong {
            iterations: settings.iterations,
            episodes: settings.episodes,
        });
    }
    if settings.episodes == 0 || settings.epochs == 0 {
        return Err(WarmStartError::Empty);
    }
    let (teacher, teachers) = choose_teacher(scenario, settings)?;
    progress(&format!(
        "teacher {} (validation reward {})",
        teacher.name,
        teachers
            .iter()
            .map(|(n, r)| format!("{n} {r:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let mut mlp = Mlp::new(&ACTOR_SIZES, settings.seed);
    let mut data: Vec<ChoiceSample> = Vec::new();
    let mut iterations = Vec::new();
    let mut best: Option<(usize, f64, Vec<Dense>)> = None;
    for iteration in 0..=settings.iterations {
        let beta = if iteration == 0 { 1.0 } else { 0.0 };
        let actor = mlp.layers.clone();
        let (samples, total) = gather(
            scenario,
            weights,
            settings,
            teacher,
            &actor,
            (iteration, beta),
        );
        let coverage = samples.len() as f64 / total.max(1) as f64;
        data.extend(samples);
        let seed = settings.seed ^ (iteration as u64 + 1).wrapping_mul(0x9e37_79b9);
        fit_actor_into(&mut mlp, &data, (seed, settings.epochs), WEIGHT_DECAY);
        let validation = actor_validation(scenario, weights, settings.algo, &mlp.layers);
        let step = Iteration {
            beta,
            samples: data.len(),
            coverage,
            agreement: agreement(&mlp, &data),
            validation,
        };
        progress(&format!(
            "iteration {iteration}: {} decisions ({:.1}% of this iteration's labelled), agrees with the teacher on {:.1}%, validation reward {validation:.2}",
            step.samples,
            100.0 * coverage,
            100.0 * step.agreement
        ));
        iterations.push(step);
        if best.as_ref().is_none_or(|b| validation > b.1) {
            best = Some((iteration, validation, mlp.layers.clone()));
        }
    }
    let (best, _, actor) = best.ok_or(WarmStartError::NoIteration)?;
    Ok(WarmStart {
        teacher,
        teachers,
        actor,
        best,
        iterations,
    })
}
