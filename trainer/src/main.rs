//! `trainer`: makes the weights the on-vehicle runtime holds.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use trainer::marl::rollout::Teacher;
use trainer::marl::train::{Algo, Config, defaults};

use trainer::{commands, imitate};

#[derive(Parser)]
#[command(
    name = "trainer",
    version,
    about = "Makes the predictor and actor weights of the EDEI runtime"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train the GRU incident predictor on simulator rollouts (binary
    /// cross-entropy through whole episodes), quantize it, score it on
    /// held-out seeds beside the analytic P_j, and write gru.bin.
    TrainPredictor {
        /// Training episodes per site and configuration.
        #[arg(long, default_value_t = 2)]
        episodes: u64,
        /// Held-out episodes per site (seeds never used in training).
        #[arg(long, default_value_t = 4)]
        held_out: u64,
        /// Passes over the training episodes.
        #[arg(long, default_value_t = 12)]
        epochs: usize,
        /// Adam learning rate.
        #[arg(long, default_value_t = 0.02)]
        learning_rate: f64,
        /// Nodes per Adam step (each episode is cut into blocks of nodes).
        #[arg(long, default_value_t = 16)]
        nodes_per_step: usize,
        /// Seed of the initialization.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Fit to `ignitions` (0/1 at t+1) or to `probabilities` (the
        /// simulator's P_j from the true state, the same target in
        /// expectation without the draw's noise).
        #[arg(long, default_value = "probabilities", value_parser = ["ignitions", "probabilities"])]
        targets: String,
        /// Steps ahead: fit "ignites within this many steps" (1: at t+1).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=200))]
        horizon: u16,
        /// Record the episodes driven by the runtime itself (the embedded
        /// actor and GRU, vehicle 0's own view) instead of by `assignment`.
        #[arg(long)]
        runtime_episodes: bool,
        /// Where to write gru.bin.
        #[arg(long, default_value = "runtime/models")]
        out: PathBuf,
    },
    /// Train the actor with MADDPG or P-MADDPG on one site and team; writes
    /// checkpoint.bin (resumable), actor.float, actor.tflite (int8) and the
    /// curve (curve.csv, curve.svg) into the run directory.
    Train {
        /// maddpg or p-maddpg; the ablation ladder's rungs: p-maddpg-belief,
        /// p-maddpg-analytic, p-maddpg-true (full information).
        #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(Algo::ALL.map(Algo::name)))]
        algo: String,
        /// A built-in site (storage, factory, airport) or a scenario file.
        #[arg(long)]
        scenario: String,
        /// Vehicles (default: the site's default team).
        #[arg(long)]
        agents: Option<usize>,
        /// Initial incidents (default: the site's default team).
        #[arg(long)]
        incidents: Option<usize>,
        /// Training episodes.
        #[arg(long, default_value_t = defaults::EPISODES)]
        episodes: u64,
        /// Seed of the run.
        #[arg(long, default_value_t = defaults::SEED)]
        seed: u64,
        /// Run directory (default runs/<site>-<algo>-<agents>x<incidents>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue from the run directory's checkpoint.
        #[arg(long)]
        resume: bool,
        /// Start the actor from this TFLite file (dequantized), e.g. the
        /// imitation actor; the critic then learns alone for
        /// --critic-only-rounds rounds.
        #[arg(long)]
        init: Option<PathBuf>,
        /// Rounds in which only the critic learns.
        #[arg(long, default_value_t = defaults::CRITIC_ONLY_ROUNDS)]
        critic_only_rounds: u64,
        /// Updates per round (a round is 2 parallel episodes).
        #[arg(long, default_value_t = defaults::UPDATES_PER_ROUND)]
        updates: usize,
        /// Rounds between checkpoints.
        #[arg(long, default_value_t = defaults::CHECKPOINT_EVERY)]
        checkpoint_every: u64,
        /// Actor learning rate.
        #[arg(long, default_value_t = defaults::ACTOR_LR)]
        actor_lr: f64,
        /// Exploration epsilon at the start.
        #[arg(long, default_value_t = defaults::EPSILON)]
        epsilon: f32,
        /// A teacher (assignment, assignment-guard) whose choices in the
        /// learner's states anchor the actor by cross-entropy.
        #[arg(long)]
        teacher: Option<String>,
        /// Weight of that cross-entropy in the actor loss.
        #[arg(long, default_value_t = defaults::IMITATION)]
        imitation: f32,
        /// Weight of the policy's entropy in the actor loss.
        #[arg(long, default_value_t = defaults::ENTROPY)]
        entropy: f32,
        /// Steps of the critic's n-step return.
        #[arg(long, default_value_t = defaults::N_STEP)]
        n_step: usize,
        /// Rounds between validations.
        #[arg(long, default_value_t = defaults::VALIDATE_EVERY)]
        validate_every: u64,
        /// Validation episodes (the same seeds each time).
        #[arg(long, default_value_t = defaults::VALIDATION_EPISODES)]
        validation_episodes: u64,
    },
    /// Fit a warm start by DAgger: the actor imitates a teacher in the
    /// states it reaches itself, over the site's three team sizes; the
    /// teacher (for P-MADDPG: assignment or assignment-guard, for MADDPG:
    /// assignment) and the iteration are chosen on validation seeds. Writes
    /// actor.float and actor.tflite into the run directory.
    WarmStart {
        /// maddpg or p-maddpg; the ablation ladder's rungs: p-maddpg-belief,
        /// p-maddpg-analytic, p-maddpg-true (full information).
        #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(Algo::ALL.map(Algo::name)))]
        algo: String,
        /// A built-in site (storage, factory, airport) or a scenario file.
        #[arg(long)]
        scenario: String,
        /// The teacher (default: chosen on validation seeds).
        #[arg(long)]
        teacher: Option<String>,
        /// DAgger iterations after the teacher's own episodes.
        #[arg(long, default_value_t = 4)]
        iterations: usize,
        /// Episodes per team size and iteration.
        #[arg(long, default_value_t = 3)]
        episodes: u64,
        /// Epochs of each fit over the data so far.
        #[arg(long, default_value_t = 8)]
        epochs: usize,
        /// Seed of the fits and episodes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Run directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// Quantize a run's float actor to the runtime's int8 TFLite file
    /// (activation ranges calibrated on rollouts).
    Export {
        /// The run directory (its actor.float).
        #[arg(long)]
        run: PathBuf,
        /// Where to write the model (default: the run's actor.tflite).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Compare the baselines and trained actors (float and int8) on held-out
    /// seeds never used in training.
    Eval {
        /// A built-in site or a scenario file.
        #[arg(long)]
        scenario: String,
        /// Team sizes as AGENTSxINCIDENTS (default: the paper's three).
        #[arg(long, value_delimiter = ',')]
        teams: Vec<String>,
        /// A run directory of MADDPG.
        #[arg(long)]
        maddpg: Option<PathBuf>,
        /// A run directory of P-MADDPG.
        #[arg(long)]
        p_maddpg: Option<PathBuf>,
        /// A run directory of any algorithm, read from its actor.float
        /// (repeat it: the ablation ladder's rungs).
        #[arg(long)]
        run: Vec<PathBuf>,
        /// Seeds 0..N.
        #[arg(long, default_value_t = 50)]
        seeds: u64,
        /// Print Markdown tables.
        #[arg(long)]
        markdown: bool,
    },
    /// Fit imitation weights (not trained): the predictor to the analytic
    /// P_j, the actor to the assignment baseline; write gru.bin and
    /// actor.tflite.
    Imitate {
        /// Episodes per site and configuration for each of the two fits.
        #[arg(long, default_value_t = 2)]
        episodes: u64,
        /// Seed of the fits.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Epochs of the actor fit.
        #[arg(long, default_value_t = 30)]
        epochs: usize,
        /// Where to write the files (the runtime embeds `runtime/models`:
        /// writing there replaces the embedded trained actor; the training
        /// warm start lives in `models/imitation`).
        #[arg(long, default_value = "runtime/models")]
        out: PathBuf,
    },
}

fn commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string())
}

/// The scenario of a site name or file; a bad one is reported and exits 2.
fn site(name: &str) -> Result<sim_host::Scenario, ExitCode> {
    sim_host::builtin::resolve(name).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })
}

fn finish(result: Result<(), String>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Train {
            algo,
            scenario,
            agents,
            incidents,
            episodes,
            seed,
            out,
            resume,
            init,
            critic_only_rounds,
            updates,
            checkpoint_every,
            actor_lr,
            epsilon,
            teacher,
            imitation,
            entropy,
            n_step,
            validate_every,
            validation_episodes,
        } => {
            let site = match site(&scenario) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let result = Algo::of(&algo).and_then(|algo| {
                let (agents, incidents) = (
                    agents.unwrap_or(site.default_team.0),
                    incidents.unwrap_or(site.default_team.1),
                );
                let mut config = Config::new(algo, (agents, incidents), site.steps, episodes, seed);
                config.teacher = teacher.as_deref().map(Teacher::of).transpose()?;
                config.hyper.imitation = imitation;
                config.hyper.entropy = entropy;
                config.n_step = n_step;
                config.validate_every = validate_every;
                config.validation_episodes = validation_episodes;
                config.critic_only_rounds = critic_only_rounds;
                config.updates_per_round = updates;
                config.checkpoint_every = checkpoint_every;
                config.hyper.actor_lr = actor_lr;
                config.epsilon.0 = epsilon;
                if let Some(path) = &init {
                    config.initial_actor = Some(commands::initial_actor(path)?);
                }
                let out = out.unwrap_or_else(|| {
                    PathBuf::from(format!(
                        "runs/{}-{}-{agents}x{incidents}",
                        site.name,
                        algo.name()
                    ))
                });
                commands::run_train(
                    &commands::TrainArgs {
                        config,
                        scenario,
                        out,
                        resume,
                        commit: commit(),
                    },
                    &site,
                )
            });
            finish(result)
        }
        Command::WarmStart {
            algo,
            scenario,
            teacher,
            iterations,
            episodes,
            epochs,
            seed,
            out,
        } => {
            let site = match site(&scenario) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let result = Algo::of(&algo).and_then(|algo| {
                let settings = trainer::dagger::Settings {
                    algo,
                    teacher: teacher.as_deref().map(Teacher::of).transpose()?,
                    iterations,
                    episodes,
                    epochs,
                    seed,
                };
                commands::run_warm_start(&site, &settings, &out, &commit())
            });
            finish(result)
        }
        Command::Export { run, out } => {
            let result = trainer::marl::files::FloatActor::load(&run.join("actor.float"))
                .and_then(|float| {
                    sim_host::builtin::resolve(&float.scenario).map_err(|e| e.to_string())
                })
                .and_then(|site| commands::run_export(&run, out.as_deref(), &site, &commit()));
            finish(result)
        }
        Command::Eval {
            scenario,
            teams,
            maddpg,
            p_maddpg,
            run,
            seeds,
            markdown,
        } => {
            let site = match site(&scenario) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let mut runs = Vec::new();
            if let Some(dir) = maddpg {
                runs.push((Algo::Maddpg, dir));
            }
            if let Some(dir) = p_maddpg {
                runs.push((Algo::PMaddpg, dir));
            }
            let result = run
                .into_iter()
                .try_for_each(|dir| {
                    let float = trainer::marl::files::FloatActor::load(&dir.join("actor.float"))?;
                    runs.push((float.algo, dir));
                    Ok(())
                })
                .and_then(|()| commands::teams(&teams))
                .and_then(|teams| commands::run_eval(&site, &teams, &runs, seeds, markdown))
                .map(|table| print!("{table}"));
            finish(result)
        }
        Command::TrainPredictor {
            episodes,
            held_out,
            epochs,
            learning_rate,
            nodes_per_step,
            seed,
            targets,
            horizon,
            runtime_episodes,
            out,
        } => {
            let recording = trainer::predictor::Recording {
                runtime: runtime_episodes,
                horizon: usize::from(horizon),
            };
            let schedule = trainer::predictor::Schedule {
                epochs,
                learning_rate,
                nodes_per_step,
                seed,
            };
            let targets = if targets == "ignitions" {
                trainer::predictor::Targets::Ignitions
            } else {
                trainer::predictor::Targets::Probabilities
            };
            finish(commands::run_train_predictor(
                episodes,
                held_out,
                schedule,
                targets,
                recording,
                &out,
                &commit(),
            ))
        }
        Command::Imitate {
            episodes,
            seed,
            epochs,
            out,
        } => {
            let scenarios = match commands::sites() {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let settings = imitate::Settings {
                episodes,
                seed,
                epochs,
                commit: commit(),
            };
            let result = imitate::run(&scenarios, &settings, &|stage| eprintln!("{stage}..."));
            match result {
                Ok(made) => {
                    let gru = out.join("gru.bin");
                    let actor = out.join("actor.tflite");
                    for (path, bytes) in [(&gru, &made.gru), (&actor, &made.actor)] {
                        if let Err(e) = trainer::write_atomically(path, bytes) {
                            eprintln!("error: {e}");
                            return ExitCode::FAILURE;
                        }
                    }
                    println!("{}", made.report);
                    println!(
                        "wrote {} and {} (imitation weights, not trained); rebuild to embed them",
                        gru.display(),
                        actor.display()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
