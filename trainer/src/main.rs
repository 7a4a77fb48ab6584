//! `trainer`: makes the weights the on-vehicle runtime holds.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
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
    TrainPredictor(TrainPredictorArgs),
    /// Train the actor with MADDPG or P-MADDPG on one site and team; writes
    /// checkpoint.bin (resumable), actor.float, actor.tflite (int8) and the
    /// curve (curve.csv, curve.svg) into the run directory.
    Train(TrainArgs),
    /// Fit a warm start by DAgger: the actor imitates a teacher in the
    /// states it reaches itself, over the site's three team sizes; the
    /// teacher (for P-MADDPG: assignment or assignment-guard, for MADDPG:
    /// assignment) and the iteration are chosen on validation seeds. Writes
    /// actor.float and actor.tflite into the run directory.
    WarmStart(WarmStartArgs),
    /// Quantize a run's float actor to the runtime's int8 TFLite file
    /// (activation ranges calibrated on rollouts).
    Export(ExportArgs),
    /// Compare the baselines and trained actors (float and int8) on held-out
    /// seeds never used in training.
    Eval(EvalArgs),
    /// Fit imitation weights (not trained): the predictor to the analytic
    /// P_j, the actor to the assignment baseline; write gru.bin and
    /// actor.tflite.
    Imitate(ImitateArgs),
}

// The arguments of `trainer train-predictor`.
#[derive(Args)]
struct TrainPredictorArgs {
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
}

// The arguments of `trainer train`.
#[derive(Args)]
struct TrainArgs {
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
    /// Train one actor on the site's three team sizes (the paper's
    /// configurations), the episodes taking them in turn, instead of on one
    /// team.
    #[arg(long, conflicts_with_all = ["agents", "incidents"])]
    all_teams: bool,
    /// Training episodes.
    #[arg(long, default_value_t = defaults::EPISODES)]
    episodes: u64,
    /// Seed of the run.
    #[arg(long, default_value_t = defaults::SEED)]
    seed: u64,
    /// Run directory (default runs/<site>-<algo>-<agents>x<incidents>, or
    /// runs/<site>-<algo>-all with --all-teams).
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
}

// The arguments of `trainer warm-start`.
#[derive(Args)]
struct WarmStartArgs {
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
}

// The arguments of `trainer export`.
#[derive(Args)]
struct ExportArgs {
    /// The run directory (its actor.float).
    #[arg(long)]
    run: PathBuf,
    /// Where to write the model (default: the run's actor.tflite).
    #[arg(long)]
    out: Option<PathBuf>,
}

// The arguments of `trainer eval`.
#[derive(Args)]
struct EvalArgs {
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
}

// The arguments of `trainer imitate`.
#[derive(Args)]
struct ImitateArgs {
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

/// Why a subcommand failed: its message and the exit code.
enum Failure {
    /// A site or scenario file that does not resolve (exit 2).
    Input(Box<dyn std::error::Error>),
    /// Anything else (exit 1).
    Run(Box<dyn std::error::Error>),
}

impl<E: std::error::Error + 'static> From<E> for Failure {
    fn from(error: E) -> Self {
        Failure::Run(Box::new(error))
    }
}

/// The scenario of a site name or file; a bad one exits 2.
fn site(name: &str) -> Result<sim_host::Scenario, Failure> {
    sim_host::builtin::resolve(name).map_err(|e| Failure::Input(Box::new(e)))
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Train(args) => train(args),
        Command::WarmStart(args) => warm_start(args),
        Command::Export(args) => export(&args),
        Command::Eval(args) => eval(args),
        Command::TrainPredictor(args) => train_predictor(&args),
        Command::Imitate(args) => imitate(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `trainer train`.
fn train(args: TrainArgs) -> Result<(), Failure> {
    let site = site(&args.scenario)?;
    let algo = Algo::of(&args.algo)?;
    let (agents, incidents) = (
        args.agents.unwrap_or(site.default_team.0),
        args.incidents.unwrap_or(site.default_team.1),
    );
    let mut config = Config::new(
        algo,
        (agents, incidents),
        site.steps,
        args.episodes,
        args.seed,
    );
    if args.all_teams {
        config.teams = sim_host::paper::CONFIGURATIONS.to_vec();
    }
    config.teacher = args.teacher.as_deref().map(Teacher::of).transpose()?;
    config.hyper.imitation = args.imitation;
    config.hyper.entropy = args.entropy;
    config.n_step = args.n_step;
    config.validate_every = args.validate_every;
    config.validation_episodes = args.validation_episodes;
    config.critic_only_rounds = args.critic_only_rounds;
    config.updates_per_round = args.updates;
    config.checkpoint_every = args.checkpoint_every;
    config.hyper.actor_lr = args.actor_lr;
    config.epsilon.0 = args.epsilon;
    if let Some(path) = &args.init {
        config.initial_actor = Some(commands::initial_actor(path)?);
    }
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/{}-{}-{}",
            site.name,
            algo.name(),
            if args.all_teams {
                "all".to_string()
            } else {
                format!("{agents}x{incidents}")
            }
        ))
    });
    let train = commands::TrainArgs {
        config,
        scenario: args.scenario,
        out,
        resume: args.resume,
        commit: commit(),
    };
    Ok(commands::run_train(&train, &site)?)
}

/// `trainer warm-start`.
fn warm_start(args: WarmStartArgs) -> Result<(), Failure> {
    let site = site(&args.scenario)?;
    let settings = trainer::dagger::Settings {
        algo: Algo::of(&args.algo)?,
        teacher: args.teacher.as_deref().map(Teacher::of).transpose()?,
        iterations: args.iterations,
        episodes: args.episodes,
        epochs: args.epochs,
        seed: args.seed,
    };
    Ok(commands::run_warm_start(
        &site,
        &settings,
        &args.out,
        &commit(),
    )?)
}

/// `trainer export`: the run's site is the one its actor was trained on.
fn export(args: &ExportArgs) -> Result<(), Failure> {
    let float = trainer::marl::files::FloatActor::load(&args.run.join("actor.float"))?;
    let site = sim_host::builtin::resolve(&float.scenario)?;
    Ok(commands::run_export(
        &args.run,
        args.out.as_deref(),
        &site,
        &commit(),
    )?)
}

/// `trainer eval`.
fn eval(args: EvalArgs) -> Result<(), Failure> {
    let site = site(&args.scenario)?;
    let mut runs = Vec::new();
    if let Some(dir) = args.maddpg {
        runs.push((Some(Algo::Maddpg), dir));
    }
    if let Some(dir) = args.p_maddpg {
        runs.push((Some(Algo::PMaddpg), dir));
    }
    runs.extend(args.run.into_iter().map(|dir| (None, dir)));
    let teams = commands::teams(&args.teams)?;
    let table = commands::run_eval(&site, &teams, &runs, args.seeds, args.markdown)?;
    print!("{table}");
    Ok(())
}

/// `trainer train-predictor`.
fn train_predictor(args: &TrainPredictorArgs) -> Result<(), Failure> {
    let recording = trainer::predictor::Recording {
        runtime: args.runtime_episodes,
        horizon: usize::from(args.horizon),
    };
    let schedule = trainer::predictor::Schedule {
        epochs: args.epochs,
        learning_rate: args.learning_rate,
        nodes_per_step: args.nodes_per_step,
        seed: args.seed,
    };
    let targets = if args.targets == "ignitions" {
        trainer::predictor::Targets::Ignitions
    } else {
        trainer::predictor::Targets::Probabilities
    };
    Ok(commands::run_train_predictor(
        args.episodes,
        args.held_out,
        schedule,
        targets,
        recording,
        &args.out,
        &commit(),
    )?)
}

/// `trainer imitate`.
fn imitate(args: &ImitateArgs) -> Result<(), Failure> {
    let scenarios = commands::sites().map_err(|e| Failure::Input(Box::new(e)))?;
    let settings = imitate::Settings {
        episodes: args.episodes,
        seed: args.seed,
        epochs: args.epochs,
        commit: commit(),
    };
    let made = imitate::run(&scenarios, &settings, &|stage| eprintln!("{stage}..."))?;
    let gru = args.out.join("gru.bin");
    let actor = args.out.join("actor.tflite");
    for (path, bytes) in [(&gru, &made.gru), (&actor, &made.actor)] {
        trainer::write_atomically(path, bytes)?;
    }
    println!("{}", made.report);
    println!(
        "wrote {} and {} (imitation weights, not trained); rebuild to embed them",
        gru.display(),
        actor.display()
    );
    Ok(())
}
