//! The `trainer` subcommands for MADDPG / P-MADDPG: train, export, eval.
//! The binary parses arguments; the work is here.

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use runtime::weights::GruWeights;
use sim_host::metrics::{EpisodeMetrics, Summary};
use sim_host::run::{Progress, run_seeds, run_seeds_of};
use sim_host::scenario::Scenario;

use crate::marl::files::{FloatActor, curve_svg, dequantize};
use crate::marl::policy::{ActorPolicy, Scorer};
use crate::marl::rollout::{Env, Record};
use crate::marl::train::{Algo, Checkpoints, Config, curve_csv, train};
use crate::{tflite, write_atomically};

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
fn predictor() -> Result<GruWeights, String> {
    GruWeights::embedded().map_err(|e| format!("the embedded predictor weights: {e}"))
}

/// Warm-start layers from a float actor file (`actor.float`, as
/// `trainer warm-start` and `trainer train` write) or a TFLite actor file
/// (dequantized).
pub fn initial_actor(path: &Path) -> Result<Vec<tflite::Dense>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    if bytes.starts_with(FloatActor::MAGIC) {
        return Ok(FloatActor::load(path)?.dense());
    }
    let model = tflite::read(&bytes).map_err(|e| format!("{}: {}", path.display(), e.0))?;
    Ok(dequantize(&model))
}

/// `trainer train`.
pub fn run_train(args: &TrainArgs, scenario: &Scenario) -> Result<(), String> {
    let weights = predictor()?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let config = &args.config;
    let bar = ProgressBar::new(config.rounds());
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix} [{bar:24}] {pos}/{len} rounds {elapsed} (eta {eta}) {msg}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(format!(
        "{} {} {}x{}",
        config.algo.name(),
        scenario.name,
        config.agents,
        config.incidents
    ));
    let checkpoints = Checkpoints {
        path: args.out.join("checkpoint.bin"),
        resume: args.resume,
        stop_after: None,
    };
    if !args.resume && checkpoints.path.exists() {
        return Err(format!(
            "{} exists: pass --resume to continue it, or choose another --out",
            checkpoints.path.display()
        ));
    }
    let started = Instant::now();
    let lines = bar.is_hidden();
    let mut log = |p: &crate::marl::train::CurvePoint| {
        bar.set_position(p.round);
        let message = format!(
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
        );
        // Without a terminal the bar is hidden: a line per validation.
        if lines && p.validation_reward.is_finite() {
            eprintln!("round {}/{}: {message}", p.round, config.rounds());
        }
        bar.set_message(message);
    };
    let trained = train(scenario, &weights, config, Some(&checkpoints), &mut log)?;
    bar.finish();
    let wall = trained.curve.last().map_or(0.0, |p| p.wall_seconds);
    let float = FloatActor {
        algo: config.algo,
        scenario: scenario.name.clone(),
        agents: config.agents,
        incidents: config.incidents,
        seed: config.seed,
        episodes: config.episodes,
        wall_seconds: wall as u64,
        round: trained.best_round,
        layers: trained.actor.clone(),
    };
    write_atomically(&args.out.join("actor.float"), &float.to_bytes()?)?;
    let last = FloatActor {
        round: trained.curve.len() as u64,
        layers: trained.last_actor.clone(),
        ..float.clone()
    };
    write_atomically(&args.out.join("actor-last.float"), &last.to_bytes()?)?;
    write_atomically(
        &args.out.join("curve.csv"),
        curve_csv(&trained.curve).as_bytes(),
    )?;
    let title = format!(
        "{} on {} ({} vehicles, {} incidents)",
        config.algo.name(),
        scenario.name,
        config.agents,
        config.incidents
    );
    curve_svg(&trained.curve, &title, &args.out.join("curve.svg"))?;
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

/// `trainer warm-start`: fits the warm start by DAgger and writes it as a
/// run directory (actor.float, actor.tflite, warm-start.txt).
pub fn run_warm_start(
    scenario: &Scenario,
    settings: &crate::dagger::Settings,
    out: &Path,
    commit: &str,
) -> Result<(), String> {
    let weights = predictor()?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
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
    write_atomically(&out.join("actor.float"), &float.to_bytes()?)?;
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
) -> Result<(), String> {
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
    let description = format!(
        "edei-actor kind=trained algo={} scenario={} agents={} incidents={} seed={} episodes={} round={} wall_seconds={} commit={commit}",
        float.algo.name(),
        float.scenario,
        float.agents,
        float.incidents,
        float.seed,
        float.episodes,
        float.round,
        float.wall_seconds
    );
    let bytes = tflite::write(&quantized, &description).map_err(|e| e.0)?;
    let path = out.map_or_else(|| run.join("actor.tflite"), Path::to_path_buf);
    write_atomically(&path, &bytes)?;
    println!(
        "wrote {}: int8 agrees with float on {agree} of {total} held-out decisions ({:.2}%)",
        path.display(),
        100.0 * agree as f64 / total.max(1) as f64
    );
    Ok(())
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
pub fn teams(texts: &[String]) -> Result<Vec<(usize, usize)>, String> {
    if texts.is_empty() {
        return Ok(sim_host::paper::CONFIGURATIONS.to_vec());
    }
    texts
        .iter()
        .map(|t| {
            let (a, k) = t
                .split_once('x')
                .ok_or_else(|| format!("team `{t}` is not AGENTSxINCIDENTS, e.g. 4x8"))?;
            let parse = |s: &str| {
                s.parse::<usize>()
                    .map_err(|_| format!("team `{t}`: `{s}` is not a number"))
            };
            Ok((parse(a)?, parse(k)?))
        })
        .collect()
}

/// A run's float actor and its two policies.
type RunPolicies = (FloatActor, [(&'static str, Scorer); 2]);

/// The policies of a run directory: float and int8.
fn run_policies(
    run: &Path,
    name: &'static str,
    int8_name: &'static str,
) -> Result<RunPolicies, String> {
    let float = FloatActor::load(&run.join("actor.float"))?;
    let path = run.join("actor.tflite");
    let bytes = std::fs::read(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let model = tflite::read(&bytes).map_err(|e| format!("{}: {}", path.display(), e.0))?;
    let scorers = [
        (name, Scorer::Float(float.dense())),
        (int8_name, Scorer::Int8(model)),
    ];
    Ok((float, scorers))
}

/// `trainer eval`: one table per team size.
pub fn run_eval(
    scenario: &Scenario,
    teams: &[(usize, usize)],
    runs: &[(Algo, PathBuf)],
    seeds: u64,
    markdown: bool,
) -> Result<String, String> {
    let weights = predictor()?;
    let mut policies = Vec::new();
    for (algo, dir) in runs {
        let (name, int8) = algo.table_names();
        let (float, scorers) = run_policies(dir, name, int8)?;
        if float.algo != *algo {
            return Err(format!(
                "{} holds a {} actor, not {}",
                dir.display(),
                float.algo.name(),
                algo.name()
            ));
        }
        for (name, scorer) in scorers {
            policies.push((name, scorer, algo.prediction(), float.clone()));
        }
    }
    let mut out = String::new();
    for &(agents, incidents) in teams {
        let started = Instant::now();
        let mut summaries = Vec::new();
        let mut episodes: Vec<(&str, Vec<EpisodeMetrics>)> = Vec::new();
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
        for name in sim_host::policy::host_policies() {
            let metrics = run_seeds(
                scenario,
                agents,
                incidents,
                name,
                0..seeds,
                &Progress::silent(),
            )
            .map_err(|e| e.to_string())?;
            summaries.push(summary(name, &metrics));
            episodes.push((name, metrics));
        }
        for (name, scorer, prediction, _) in &policies {
            let make = || -> Box<dyn sim_host::policy::Policy> {
                Box::new(ActorPolicy::new(
                    name,
                    scorer.clone(),
                    weights.clone(),
                    *prediction,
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
            summaries.push(summary(name, &metrics));
            episodes.push((name, metrics));
        }
        let paired = paired_summaries(&episodes, &|name, m| summary(name, m));
        let table = if markdown {
            format!(
                "**{} with {agents} vehicles, {incidents} initial incidents** (seeds 0..{seeds}, mean ± 95% CI)\n\n{}",
                scenario.name,
                sim_host::report::markdown(&summaries)
            )
        } else {
            sim_host::report::table(&summaries)
        };
        out.push_str(&table);
        out.push('\n');
        if !paired.is_empty() {
            out.push_str("Paired on the same seeds (mean difference [95% CI]):\n\n");
            for line in sim_host::report::paired_lines(&paired).lines() {
                out.push_str(&format!("{}{line}\n", if markdown { "- " } else { "  " }));
            }
            out.push('\n');
        }
        eprintln!(
            "{} {agents}x{incidents}: {:.0} s",
            scenario.name,
            started.elapsed().as_secs_f64()
        );
    }
    for (name, _, _, float) in policies.iter().step_by(2) {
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

/// The trained policies' paired differences: each int8 actor against
/// `assignment`, every P-MADDPG rung against MADDPG, and each rung of the
/// ablation ladder against the rung below it (int8 all).
fn paired_summaries(
    episodes: &[(&str, Vec<EpisodeMetrics>)],
    summary: &dyn Fn(&str, &[EpisodeMetrics]) -> Summary,
) -> Vec<Summary> {
    let find = |name: &str| episodes.iter().find(|(n, _)| *n == name).map(|(_, m)| m);
    let int8: Vec<&str> = Algo::ALL.iter().map(|a| a.table_names().1).collect();
    let maddpg = Algo::Maddpg.table_names().1;
    let mut pairs: Vec<(&str, &str)> = int8.iter().map(|name| (*name, "assignment")).collect();
    pairs.extend(
        int8.iter()
            .filter(|n| **n != maddpg)
            .map(|name| (*name, maddpg)),
    );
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
) -> Result<(), String> {
    use crate::predictor;
    use runtime::weights::{Provenance, WeightKind};
    let started = std::time::Instant::now();
    let scenarios = sites().map_err(|e| e.to_string())?;
    let mut training = Vec::new();
    let mut held = Vec::new();
    for scenario in &scenarios {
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
    eprintln!(
        "{} training and {} held-out episodes recorded",
        training.len(),
        held.len()
    );
    let predictor::Schedule { epochs, seed, .. } = schedule;
    let (model, curve) = predictor::train(&training, targets, schedule, &|epoch, loss| {
        eprintln!(
            "epoch {epoch}: loss {loss:.5} ({:.0} s)",
            started.elapsed().as_secs_f64()
        )
    });
    let float = model.to_float();
    let note = format!(
        "{} rollouts, {targets:?} within {} steps, {epochs} epochs",
        if recording.runtime {
            "runtime"
        } else {
            "assignment"
        },
        recording.horizon
    );
    let provenance = Provenance {
        kind: WeightKind::Trained,
        seed,
        episodes: u32::try_from(training.len()).unwrap_or(u32::MAX),
        wall_seconds: started.elapsed().as_secs() as u32,
        commit: heapless::String::try_from(commit).unwrap_or_default(),
        note: heapless::String::try_from(&note[..note.len().min(96)]).unwrap_or_default(),
    };
    let weights = float.quantize(
        provenance,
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
    let threshold = weights.threshold;
    let embedded = runtime::weights::GruWeights::embedded()
        .map_err(|e| format!("the embedded predictor weights: {e}"))?;
    let mut worst_drop = f64::NEG_INFINITY;
    for (scenario, held) in scenarios.iter().zip(held.chunks(held_out.max(1) as usize)) {
        let [float_samples, int8, analytic] = predictor::evaluate(&float, &weights, held);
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
    let mut buffer = vec![0u8; 4096];
    let n = weights.to_bytes(&mut buffer).map_err(|e| e.to_string())?;
    let path = out.join("gru.bin");
    write_atomically(&path, &buffer[..n])?;
    println!(
        "wrote {} (trained predictor, {:.0} s); rebuild to embed it",
        path.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Every built-in site (`sim_host::builtin::SITES`).
pub fn sites() -> Result<Vec<sim_host::Scenario>, sim_host::scenario::ScenarioError> {
    sim_host::builtin::all()
}
