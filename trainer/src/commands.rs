//! The `trainer` subcommands for MADDPG / P-MADDPG: train, export, eval.
//! The binary parses arguments; the work is here.

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use runtime::decision::Prediction;
use runtime::weights::{GruWeights, WeightError};
use sim_host::metrics::{EpisodeMetrics, Summary};
use sim_host::run::{Progress, run_seeds, run_seeds_of};
use sim_host::scenario::{Scenario, ScenarioError};

use crate::dagger::WarmStartError;
use crate::marl::files::{FloatActor, FloatActorError, PlotError, curve_svg, dequantize};
use crate::marl::policy::{ActorPolicy, Scorer};
use crate::marl::rollout::{Env, Record};
use crate::marl::train::{
    Algo, Checkpoints, Config, CurvePoint, TrainError, Trained, curve_csv, train,
};
use crate::{SimulatorError, WriteError, tflite, write_atomically};

/// Why a subcommand failed.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// The predictor weights the runtime embeds do not read.
    #[error("the embedded predictor weights: {0}")]
    EmbeddedWeights(WeightError),
    /// Trained predictor weights did not encode.
    #[error("cannot encode the predictor weights: {0}")]
    EncodeWeights(WeightError),
    /// A float actor did not encode.
    #[error("cannot encode the float actor: {0}")]
    EncodeActor(postcard::Error),
    /// A directory could not be created.
    #[error("cannot create {}: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A TFLite file is not an actor model.
    #[error("{}: {source}", path.display())]
    Model {
        /// The file.
        path: PathBuf,
        /// Why.
        source: tflite::ReadError,
    },
    /// A new run would overwrite a checkpoint.
    #[error("{} exists: pass --resume to continue it, or choose another --out", path.display())]
    RunExists {
        /// The checkpoint file.
        path: PathBuf,
    },
    /// A run directory holds another algorithm's actor than the one named.
    #[error("{} holds a {} actor, not {}", dir.display(), found.name(), expected.name())]
    WrongAlgo {
        /// The run directory.
        dir: PathBuf,
        /// The algorithm of its actor.
        found: Algo,
        /// The algorithm named.
        expected: Algo,
    },
    /// A team size does not parse.
    #[error(transparent)]
    Team(#[from] TeamError),
    /// A float actor file does not read.
    #[error(transparent)]
    FloatActor(#[from] FloatActorError),
    /// A file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The curve could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Training failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// The warm start failed.
    #[error(transparent)]
    WarmStart(#[from] WarmStartError),
    /// The quantized actor could not be written as a model.
    #[error(transparent)]
    Export(#[from] tflite::ShapeError),
    /// A built-in site does not build.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The simulator failed.
    #[error(transparent)]
    Simulator(#[from] SimulatorError),
}

/// Why a team size does not parse.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum TeamError {
    /// Not two parts around an `x`.
    #[error("team `{text}` is not AGENTSxINCIDENTS, e.g. 4x8")]
    Form {
        /// The text given.
        text: String,
    },
    /// A part that is not a number.
    #[error("team `{text}`: `{part}` is not a number")]
    Number {
        /// The text given.
        text: String,
        /// The part that does not parse.
        part: String,
        /// Why.
        source: std::num::ParseIntError,
    },
}

/// The settings of `trainer train` beyond the [`Config`].
pub struct TrainArgs {
    /// The run's configuration.
    pub config: Config,
    /// Site name or scenario file.
    pub scenario: String,
    /// Run directory.
    pub out: PathBuf,
    /// Continue from the checkpoint.
    pub resume: bool,
    /// Revision for the model header.
    pub commit: String,
}

/// The runtime's embedded predictor weights.
fn predictor() -> Result<GruWeights, CommandError> {
    GruWeights::embedded().map_err(CommandError::EmbeddedWeights)
}

/// The bytes of the file at `path`.
fn read(path: &Path) -> Result<Vec<u8>, CommandError> {
    std::fs::read(path).map_err(|source| CommandError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// The actor model in the TFLite file at `path`.
fn read_model(path: &Path) -> Result<tflite::QuantizedMlp, CommandError> {
    tflite::read(&read(path)?).map_err(|source| CommandError::Model {
        path: path.to_path_buf(),
        source,
    })
}

/// Creates the directory `path` and its parents.
fn create_dir(path: &Path) -> Result<(), CommandError> {
    std::fs::create_dir_all(path).map_err(|source| CommandError::CreateDir {
        path: path.to_path_buf(),
        source,
    })
}

/// Warm-start layers from a float actor file (`actor.float`, as
/// `trainer warm-start` and `trainer train` write) or a TFLite actor file
/// (dequantized).
pub fn initial_actor(path: &Path) -> Result<Vec<tflite::Dense>, CommandError> {
    if read(path)?.starts_with(FloatActor::MAGIC) {
        return Ok(FloatActor::load(path)?.dense());
    }
    Ok(dequantize(&read_model(path)?))
}

/// The progress bar of a training run.
fn progress_bar(config: &Config, scenario: &Scenario) -> ProgressBar {
    let bar = ProgressBar::new(config.rounds());
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix} [{bar:24}] {pos}/{len} rounds {elapsed} (eta {eta}) {msg}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(format!(
        "{} {} {}",
        config.algo.name(),
        scenario.name,
        config.teams_text()
    ));
    bar
}

/// A curve point as the progress bar's message.
fn curve_message(p: &CurvePoint) -> String {
    format!(
        "reward {:.2} rate_s {:.1}% rate_f {:.1}% td {:.4} q {:.2} eps {:.2} {:.0} steps/s{}",
        p.reward,
        100.0 * p.rate_s,
        100.0 * p.rate_f,
        p.critic_loss,
        p.q,
        p.epsilon,
        p.env_steps as f64 / p.wall_seconds.max(1e-9),
        if p.validation_reward.is_finite() {
            format!(
                " | validation reward {:.2} rate_s {:.1}%",
                p.validation_reward,
                100.0 * p.validation_rate_s
            )
        } else {
            String::new()
        }
    )
}

/// `trainer train`.
pub fn run_train(args: &TrainArgs, scenario: &Scenario) -> Result<(), CommandError> {
    let weights = predictor()?;
    create_dir(&args.out)?;
    let config = &args.config;
    let bar = progress_bar(config, scenario);
    let checkpoints = Checkpoints {
        path: args.out.join("checkpoint.bin"),
        resume: args.resume,
        stop_after: None,
    };
    if !args.resume && checkpoints.path.exists() {
        return Err(CommandError::RunExists {
            path: checkpoints.path,
        });
    }
    let started = Instant::now();
    let lines = bar.is_hidden();
    let mut log = |p: &CurvePoint| {
        bar.set_position(p.round);
        let message = curve_message(p);
        // Without a terminal the bar is hidden: a line per validation.
        if lines && p.validation_reward.is_finite() {
            eprintln!("round {}/{}: {message}", p.round, config.rounds());
        }
        bar.set_message(message);
    };
    let trained = train(scenario, &weights, config, Some(&checkpoints), &mut log)?;
    bar.finish();
    write_run_files(args, scenario, &trained)?;
    let wall = trained.curve.last().map_or(0.0, |p| p.wall_seconds);
    let steps = trained.curve.last().map_or(0, |p| p.env_steps);
    println!(
        "trained {} rounds here ({} in all), {} episodes, {steps} environment steps in {wall:.0} s ({:.0} steps/s); this process {:.0} s; the actor of round {} validated best",
        trained.rounds_run,
        trained.curve.len(),
        config.episodes,
        steps as f64 / wall.max(1e-9),
        started.elapsed().as_secs_f64(),
        trained.best_round
    );
    run_export(&args.out, None, scenario, &args.commit)
}

/// A float actor's file bytes.
fn float_bytes(float: &FloatActor) -> Result<Vec<u8>, CommandError> {
    float.to_bytes().map_err(CommandError::EncodeActor)
}

/// Writes a trained run's actor.float (the best validated actor),
/// actor-last.float, curve.csv and curve.svg into its directory.
fn write_run_files(
    args: &TrainArgs,
    scenario: &Scenario,
    trained: &Trained,
) -> Result<(), CommandError> {
    let config = &args.config;
    let wall = trained.curve.last().map_or(0.0, |p| p.wall_seconds);
    let (agents, incidents) = config.largest_team();
    let float = FloatActor {
        algo: config.algo,
        scenario: scenario.name.clone(),
        agents,
        incidents,
        seed: config.seed,
        episodes: config.episodes,
        wall_seconds: wall as u64,
        round: trained.best_round,
        layers: trained.actor.clone(),
    };
    write_atomically(&args.out.join("actor.float"), &float_bytes(&float)?)?;
    let last = FloatActor {
        round: trained.curve.len() as u64,
        layers: trained.last_actor.clone(),
        ..float.clone()
    };
    write_atomically(&args.out.join("actor-last.float"), &float_bytes(&last)?)?;
    write_atomically(
        &args.out.join("curve.csv"),
        curve_csv(&trained.curve).as_bytes(),
    )?;
    let title = format!(
        "{} on {} (teams of vehicles x incidents: {})",
        config.algo.name(),
        scenario.name,
        config.teams_text()
    );
    curve_svg(&trained.curve, &title, &args.out.join("curve.svg"))?;
    Ok(())
}

/// `trainer warm-start`: fits the warm start by DAgger and writes it as a
/// run directory (actor.float, actor.tflite, warm-start.txt).
pub fn run_warm_start(
    scenario: &Scenario,
    settings: &crate::dagger::Settings,
    out: &Path,
    commit: &str,
) -> Result<(), CommandError> {
    let weights = predictor()?;
    create_dir(out)?;
    let started = Instant::now();
    let mut lines = Vec::new();
    let mut progress = |line: &str| {
        eprintln!("{} {}: {line}", settings.algo.name(), scenario.name);
        lines.push(line.to_string());
    };
    let made = crate::dagger::warm_start(scenario, &weights, settings, &mut progress)?;
    let wall = started.elapsed().as_secs();
    let samples = made.iterations.last().map_or(0, |i| i.samples);
    lines.push(format!(
        "chose iteration {} of {}; {samples} decisions; {wall} s",
        made.best,
        made.iterations.len()
    ));
    let float = FloatActor {
        algo: settings.algo,
        scenario: scenario.name.clone(),
        agents: scenario.default_team.0,
        incidents: scenario.default_team.1,
        seed: settings.seed,
        episodes: (settings.iterations as u64 + 1)
            * settings.episodes
            * sim_host::paper::CONFIGURATIONS.len() as u64,
        wall_seconds: wall,
        round: made.best as u64,
        layers: made.actor.clone(),
    };
    write_atomically(&out.join("actor.float"), &float_bytes(&float)?)?;
    let mut report = format!(
        "warm start of {} on {} by DAgger, teacher {}\n",
        settings.algo.name(),
        scenario.name,
        made.teacher.name
    );
    for line in &lines {
        report.push_str(line);
        report.push('\n');
    }
    write_atomically(&out.join("warm-start.txt"), report.as_bytes())?;
    println!("{report}");
    run_export(out, None, scenario, commit)
}

/// `trainer export`: quantizes the run's float actor, checks it against the
/// float one on held-out states, writes the TFLite file.
pub fn run_export(
    run: &Path,
    out: Option<&Path>,
    scenario: &Scenario,
    commit: &str,
) -> Result<(), CommandError> {
    let float = FloatActor::load(&run.join("actor.float"))?;
    let weights = predictor()?;
    let actor = float.dense();
    let env = Env {
        scenario,
        agents: float.agents,
        incidents: float.incidents,
        weights: &weights,
        prediction: float.algo.prediction(),
        teacher: None,
    };
    let states = |first: u64| -> Vec<Vec<crate::team::Row>> {
        (0..2u64)
            .into_par_iter()
            .map(|e| env.rollout(&actor, None, Record::DECISIONS, first + e))
            .collect::<Vec<_>>()
            .into_iter()
            .flat_map(|r| r.decisions)
            .map(|c| c.rows)
            .collect()
    };
    let decisions = states(crate::seeds::INT8_CALIBRATION);
    let (centred, range) = centre_scores(&actor, &decisions);
    let actor = tflite::equalize(&centred);
    let calibration: Vec<Vec<f32>> = decisions
        .iter()
        .flatten()
        .step_by(7)
        .map(|r| r.to_vec())
        .collect();
    let quantized = tflite::quantize_with_output(
        &actor,
        &calibration,
        runtime::actor::ACTOR_ROWS,
        Some(range),
    );
    let held_out = states(crate::seeds::INT8_AGREEMENT);
    let (agree, total) = agreement(&actor, &quantized, &held_out);
    let bytes = tflite::write(&quantized, &trained_description(&float, commit))?;
    let path = out.map_or_else(|| run.join("actor.tflite"), Path::to_path_buf);
    write_atomically(&path, &bytes)?;
    println!(
        "wrote {}: int8 agrees with float on {agree} of {total} held-out decisions ({:.2}%)",
        path.display(),
        100.0 * agree as f64 / total.max(1) as f64
    );
    Ok(())
}

/// The description a trained actor's TFLite file carries.
fn trained_description(float: &FloatActor, commit: &str) -> String {
    format!(
        "edei-actor kind=trained algo={} scenario={} agents={} incidents={} seed={} episodes={} round={} wall_seconds={} commit={commit}",
        float.algo.name(),
        float.scenario,
        float.agents,
        float.incidents,
        float.seed,
        float.episodes,
        float.round,
        float.wall_seconds
    )
}

/// How many of the best scores of a decision must stay apart in int8.
const CONTESTED: usize = 4;

/// The lowest of the [`CONTESTED`] best scores and the highest score, over
/// the decisions: the range the int8 output must resolve.
fn contested_range(actor: &[tflite::Dense], decisions: &[Vec<crate::team::Row>]) -> (f32, f32) {
    let float = Scorer::Float(actor.to_vec());
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for rows in decisions {
        let mut s = float.scores(rows);
        s.sort_by(|a, b| b.total_cmp(a));
        if let (Some(best), Some(low)) = (s.first(), s.get(CONTESTED.min(s.len()) - 1)) {
            hi = hi.max(*best);
            lo = lo.min(*low);
        }
    }
    if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (-1.0, 1.0)
    }
}

/// The actor with its output bias shifted so the contested scores centre on
/// zero (the int8 output range must hold zero; a shift of every score
/// leaves each decision unchanged), and the contested range after the shift.
fn centre_scores(
    actor: &[tflite::Dense],
    decisions: &[Vec<crate::team::Row>],
) -> (Vec<tflite::Dense>, (f32, f32)) {
    let (lo, hi) = contested_range(actor, decisions);
    let centre = (lo + hi) / 2.0;
    let mut out = actor.to_vec();
    if let Some(last) = out.last_mut() {
        last.bias.iter_mut().for_each(|b| *b -= centre);
    }
    (out, (lo - centre, hi - centre))
}

/// Decisions on which the int8 network picks the float network's
/// candidate, and the decisions counted.
pub fn agreement(
    actor: &[tflite::Dense],
    quantized: &tflite::QuantizedMlp,
    states: &[Vec<crate::team::Row>],
) -> (usize, usize) {
    let float = Scorer::Float(actor.to_vec());
    let int8 = Scorer::Int8(quantized.clone());
    let agree = states
        .iter()
        .filter(|rows| {
            let f = float.scores(rows);
            let q = int8.scores(rows);
            let (bf, bq) = (crate::team::best(&f), crate::team::best(&q));
            bf == bq
        })
        .count();
    (agree, states.len())
}

/// Parses `AxK` team sizes.
pub fn teams(texts: &[String]) -> Result<Vec<(usize, usize)>, TeamError> {
    if texts.is_empty() {
        return Ok(sim_host::paper::CONFIGURATIONS.to_vec());
    }
    texts
        .iter()
        .map(|t| {
            let (a, k) = t
                .split_once('x')
                .ok_or_else(|| TeamError::Form { text: t.clone() })?;
            let parse = |s: &str| {
                s.parse::<usize>().map_err(|source| TeamError::Number {
                    text: t.clone(),
                    part: s.to_string(),
                    source,
                })
            };
            Ok((parse(a)?, parse(k)?))
        })
        .collect()
}

/// A trained policy of `trainer eval`: its table name, its scorer (float
/// or int8), where its prediction comes from and the float actor it comes
/// from.
struct EvalPolicy {
    name: &'static str,
    scorer: Scorer,
    prediction: Prediction,
    float: FloatActor,
}

/// The float and int8 policies of each run directory (its actor.float
/// and actor.tflite, each read once); a run given with an algorithm must
/// hold that algorithm's actor.
fn eval_policies(runs: &[(Option<Algo>, PathBuf)]) -> Result<Vec<EvalPolicy>, CommandError> {
    let mut policies = Vec::new();
    for (expected, dir) in runs {
        let float = FloatActor::load(&dir.join("actor.float"))?;
        let algo = float.algo;
        if let Some(expected) = *expected
            && expected != algo
        {
            return Err(CommandError::WrongAlgo {
                dir: dir.clone(),
                found: algo,
                expected,
            });
        }
        let model = read_model(&dir.join("actor.tflite"))?;
        let (name, int8_name) = algo.table_names();
        let scorers = [
            (name, Scorer::Float(float.dense())),
            (int8_name, Scorer::Int8(model)),
        ];
        for (name, scorer) in scorers {
            policies.push(EvalPolicy {
                name,
                scorer,
                prediction: algo.prediction(),
                float: float.clone(),
            });
        }
    }
    Ok(policies)
}

/// `trainer eval`: one table per team size. `runs` are the run
/// directories, each with the algorithm it must hold (`None`: the one its
/// actor.float names).
pub fn run_eval(
    scenario: &Scenario,
    teams: &[(usize, usize)],
    runs: &[(Option<Algo>, PathBuf)],
    seeds: u64,
    markdown: bool,
) -> Result<String, CommandError> {
    let weights = predictor()?;
    let policies = eval_policies(runs)?;
    let mut out = String::new();
    for &team in teams {
        let started = Instant::now();
        let episodes = team_episodes(scenario, team, &policies, &weights, seeds)?;
        out.push_str(&team_tables(scenario, team, &episodes, seeds, markdown));
        eprintln!(
            "{} {}x{}: {:.0} s",
            scenario.name,
            team.0,
            team.1,
            started.elapsed().as_secs_f64()
        );
    }
    for EvalPolicy { name, float, .. } in policies.iter().step_by(2) {
        out.push_str(&format!(
            "{name}: trained on {} {}x{}, seed {}, {} episodes, {} s; actor of round {}\n",
            float.scenario,
            float.agents,
            float.incidents,
            float.seed,
            float.episodes,
            float.wall_seconds,
            float.round
        ));
    }
    Ok(out)
}

/// Every policy's episodes on seeds 0..`seeds` with `agents` vehicles and
/// `incidents` initial incidents: the simulator's policies, then the
/// trained ones.
fn team_episodes(
    scenario: &Scenario,
    (agents, incidents): (usize, usize),
    policies: &[EvalPolicy],
    weights: &GruWeights,
    seeds: u64,
) -> Result<Vec<(&'static str, Vec<EpisodeMetrics>)>, CommandError> {
    let mut episodes = Vec::new();
    for name in sim_host::policy::host_policies() {
        let metrics = run_seeds(
            scenario,
            agents,
            incidents,
            name,
            0..seeds,
            &Progress::silent(),
        )
        .map_err(SimulatorError::new)?;
        episodes.push((name, metrics));
    }
    for policy in policies {
        let make = || -> Box<dyn sim_host::policy::Policy> {
            Box::new(ActorPolicy::new(
                policy.name,
                policy.scorer.clone(),
                weights.clone(),
                policy.prediction,
            ))
        };
        let metrics = run_seeds_of(
            scenario,
            agents,
            incidents,
            &make,
            0..seeds,
            &Progress::silent(),
        );
        episodes.push((policy.name, metrics));
    }
    Ok(episodes)
}

/// The table of one team size's episodes (Markdown or text) and the paired
/// differences below it.
fn team_tables(
    scenario: &Scenario,
    (agents, incidents): (usize, usize),
    episodes: &[(&str, Vec<EpisodeMetrics>)],
    seeds: u64,
    markdown: bool,
) -> String {
    let summary = |name: &str, metrics: &[EpisodeMetrics]| {
        Summary::of(
            &scenario.name,
            scenario.metrics,
            agents,
            incidents,
            name,
            metrics,
        )
    };
    let summaries: Vec<Summary> = episodes.iter().map(|(n, m)| summary(n, m)).collect();
    let paired = paired_summaries(episodes, &|name, m| summary(name, m));
    let mut out = if markdown {
        format!(
            "**{} with {agents} vehicles, {incidents} initial incidents** (seeds 0..{seeds}, mean ± 95% CI)\n\n{}",
            scenario.name,
            sim_host::report::markdown(&summaries)
        )
    } else {
        sim_host::report::table(&summaries)
    };
    out.push('\n');
    if !paired.is_empty() {
        out.push_str("Paired on the same seeds (mean difference [95% CI]):\n\n");
        for line in sim_host::report::paired_lines(&paired).lines() {
            out.push_str(&format!("{}{line}\n", if markdown { "- " } else { "  " }));
        }
        out.push('\n');
    }
    out
}

/// The trained policies' paired differences: each int8 actor against
/// `assignment`, every P-MADDPG rung against `assignment-guard` (the
/// teacher of the factory's and the airport's P-MADDPG) and against MADDPG,
/// and each rung of the ablation ladder against the rung below it (int8
/// all).
fn paired_summaries(
    episodes: &[(&str, Vec<EpisodeMetrics>)],
    summary: &dyn Fn(&str, &[EpisodeMetrics]) -> Summary,
) -> Vec<Summary> {
    let find = |name: &str| episodes.iter().find(|(n, _)| *n == name).map(|(_, m)| m);
    let int8: Vec<&str> = Algo::ALL.iter().map(|a| a.table_names().1).collect();
    let maddpg = Algo::Maddpg.table_names().1;
    let mut pairs: Vec<(&str, &str)> = int8.iter().map(|name| (*name, "assignment")).collect();
    let rungs = || int8.iter().filter(|n| **n != maddpg);
    pairs.extend(rungs().map(|name| (*name, "assignment-guard")));
    pairs.extend(rungs().map(|name| (*name, maddpg)));
    // Each rung of the ladder against the one below it (above MADDPG's).
    pairs.extend(int8.windows(2).skip(1).map(|w| (w[1], w[0])));
    pairs.retain(|(a, b)| find(a).is_some() && find(b).is_some());
    pairs
        .into_iter()
        .filter_map(|(name, against)| {
            let (mine, theirs) = (find(name)?, find(against)?);
            let mut s = summary(name, mine);
            s.pair_with(mine, against, theirs);
            Some(s)
        })
        .collect()
}

/// `trainer train-predictor`: trains the GRU on rollouts of every site and
/// configuration, scores it on held-out seeds beside the analytic P_j and
/// writes `gru.bin` into `out`; `commit` goes into its header.
pub fn run_train_predictor(
    episodes: u64,
    held_out: u64,
    schedule: crate::predictor::Schedule,
    targets: crate::predictor::Targets,
    recording: crate::predictor::Recording,
    out: &Path,
    commit: &str,
) -> Result<(), CommandError> {
    use crate::predictor;
    let started = std::time::Instant::now();
    let scenarios = sites()?;
    let (training, held) = predictor_episodes(&scenarios, episodes, held_out, recording)?;
    eprintln!(
        "{} training and {} held-out episodes recorded",
        training.len(),
        held.len()
    );
    let (model, curve) = predictor::train(&training, targets, schedule, &|epoch, loss| {
        eprintln!(
            "epoch {epoch}: loss {loss:.5} ({:.0} s)",
            started.elapsed().as_secs_f64()
        )
    });
    let float = model.to_float();
    let trained = TrainedPredictor {
        episodes: training.len(),
        schedule,
        targets,
        recording,
        started,
    };
    let weights = float.quantize(
        trained.provenance(commit),
        crate::predictor::THRESHOLD,
        crate::predictor::ASSETS_SCALE,
    );
    println!(
        "loss by epoch: {}",
        curve
            .iter()
            .map(|l| format!("{l:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    let held_out = held.chunks(held_out.max(1) as usize);
    score_predictor(&scenarios, held_out, &float, &weights)?;
    let mut buffer = vec![0u8; 4096];
    let n = weights
        .to_bytes(&mut buffer)
        .map_err(CommandError::EncodeWeights)?;
    let path = out.join("gru.bin");
    write_atomically(&path, &buffer[..n])?;
    println!(
        "wrote {} (trained predictor, {:.0} s); rebuild to embed it",
        path.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The training and held-out episodes of `trainer train-predictor`:
/// `episodes` per site and configuration, `held_out` per site on its
/// default team.
fn predictor_episodes(
    scenarios: &[Scenario],
    episodes: u64,
    held_out: u64,
    recording: crate::predictor::Recording,
) -> Result<
    (
        Vec<crate::predictor::Sequence>,
        Vec<crate::predictor::Sequence>,
    ),
    CommandError,
> {
    use crate::predictor;
    let mut training = Vec::new();
    let mut held = Vec::new();
    for scenario in scenarios {
        let s = crate::seeds::site_slot(scenario);
        for (c, &(agents, incidents)) in sim_host::paper::CONFIGURATIONS.iter().enumerate() {
            for e in 0..episodes {
                training.push(predictor::rollout_with(
                    scenario,
                    agents,
                    incidents,
                    crate::seeds::PREDICTOR_TRAINING + (s * 10 + c as u64) * 1000 + e,
                    recording,
                )?);
            }
        }
        let (agents, incidents) = scenario.default_team;
        for e in 0..held_out {
            held.push(predictor::rollout_with(
                scenario,
                agents,
                incidents,
                crate::seeds::PREDICTOR_HELD_OUT + s * 1000 + e,
                recording,
            )?);
        }
    }
    Ok((training, held))
}

/// How a predictor was trained, for its weights' header.
struct TrainedPredictor {
    episodes: usize,
    schedule: crate::predictor::Schedule,
    targets: crate::predictor::Targets,
    recording: crate::predictor::Recording,
    started: Instant,
}

impl TrainedPredictor {
    /// The header of the trained weights; `commit` is the revision.
    fn provenance(&self, commit: &str) -> runtime::weights::Provenance {
        use runtime::weights::{Provenance, WeightKind};
        let Self {
            recording, targets, ..
        } = self;
        let note = format!(
            "{} rollouts, {targets:?} within {} steps, {} epochs",
            if recording.runtime {
                "runtime"
            } else {
                "assignment"
            },
            recording.horizon,
            self.schedule.epochs
        );
        Provenance {
            kind: WeightKind::Trained,
            seed: self.schedule.seed,
            episodes: u32::try_from(self.episodes).unwrap_or(u32::MAX),
            wall_seconds: self.started.elapsed().as_secs() as u32,
            commit: heapless::String::try_from(commit).unwrap_or_default(),
            note: heapless::String::try_from(&note[..note.len().min(96)]).unwrap_or_default(),
        }
    }
}

/// Prints, for each site, the trained GRU's scores (float and int8) on its
/// held-out episodes beside the embedded GRU's and the analytic P_j's, and
/// the largest AUC the quantization loses.
fn score_predictor<'a>(
    scenarios: &[Scenario],
    held_out: impl Iterator<Item = &'a [crate::predictor::Sequence]>,
    float: &runtime::predictor::FloatGru,
    weights: &GruWeights,
) -> Result<(), CommandError> {
    use crate::predictor;
    let threshold = weights.threshold;
    let embedded = predictor()?;
    let mut worst_drop = f64::NEG_INFINITY;
    for (scenario, held) in scenarios.iter().zip(held_out) {
        let [float_samples, int8, analytic] = predictor::evaluate(float, weights, held);
        let before = predictor::int8_samples(&embedded, held);
        println!(
            "{}: held-out {} episodes, {} samples, {} ignitions, threshold {threshold}",
            scenario.name,
            held.len(),
            float_samples.len(),
            float_samples.positives()
        );
        for (name, s) in [
            ("GRU float", &float_samples),
            ("GRU int8 (runtime)", &int8),
            ("embedded GRU (before)", &before),
            ("P_j from the team's view", &analytic),
        ] {
            let score = s.score(threshold);
            println!(
                "  {name:<26} precision {:.3} recall {:.3} AUC {:.4}",
                score.precision, score.recall, score.auc
            );
        }
        let drop = float_samples.score(threshold).auc - int8.score(threshold).auc;
        worst_drop = worst_drop.max(drop);
    }
    println!("largest quantization AUC drop {worst_drop:.4} (at most 0.01 expected)");
    Ok(())
}

/// Every built-in site (`sim_host::builtin::SITES`).
pub fn sites() -> Result<Vec<sim_host::Scenario>, sim_host::scenario::ScenarioError> {
    sim_host::builtin::all()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_host::scenario::MetricKind;

    fn episodes(rewards: &[f64]) -> Vec<EpisodeMetrics> {
        rewards
            .iter()
            .enumerate()
            .map(|(seed, reward)| EpisodeMetrics {
                seed: seed as u64,
                values: vec![("reward", *reward)],
                completed: 0,
                assignments: 0,
                assets_lost: 0,
                rejected_actions: 0,
                reward_parts: [0.0; 3],
            })
            .collect()
    }

    #[test]
    fn p_maddpg_is_paired_against_its_teacher_and_maddpg() {
        let runs = [
            ("assignment", episodes(&[1.0, 2.0, 3.0])),
            ("assignment-guard", episodes(&[2.0, 2.0, 5.0])),
            ("maddpg-int8", episodes(&[0.0, 1.0, 2.0])),
            ("p-maddpg-int8", episodes(&[3.0, 4.0, 6.0])),
        ];
        let summary = |name: &str, m: &[EpisodeMetrics]| {
            Summary::of("site", MetricKind::Storage, 2, 4, name, m)
        };
        let paired = paired_summaries(&runs, &summary);
        let pairs: Vec<(&str, &str, f64)> = paired
            .iter()
            .filter_map(|s| {
                let p = s.paired.as_ref()?;
                let reward = p.metrics.iter().find(|(n, _)| *n == "reward")?.1.mean;
                Some((s.policy.as_str(), p.against.as_str(), reward))
            })
            .collect();
        assert_eq!(
            pairs,
            [
                ("maddpg-int8", "assignment", -1.0),
                ("p-maddpg-int8", "assignment", 7.0 / 3.0),
                ("p-maddpg-int8", "assignment-guard", 4.0 / 3.0),
                ("p-maddpg-int8", "maddpg-int8", 10.0 / 3.0),
            ]
        );
    }
}
