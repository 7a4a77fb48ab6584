//! `trainer`: makes the weights the on-vehicle runtime holds.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use trainer::imitate;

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
        /// Seed of the initialization.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where to write gru.bin.
        #[arg(long, default_value = "runtime/models")]
        out: PathBuf,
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
        /// Where to write the files (the runtime embeds `runtime/models`).
        #[arg(long, default_value = "runtime/models")]
        out: PathBuf,
    },
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a
/// reader never sees half a file.
fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let temp = path.with_extension("partial");
    std::fs::write(&temp, bytes)?;
    std::fs::rename(&temp, path)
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

fn train_predictor(
    episodes: u64,
    held_out: u64,
    epochs: usize,
    learning_rate: f64,
    seed: u64,
    out: &Path,
) -> Result<(), String> {
    use runtime::weights::{Provenance, WeightKind};
    use trainer::predictor;
    let started = std::time::Instant::now();
    let scenarios = sites().map_err(|e| e.to_string())?;
    let mut training = Vec::new();
    let mut held = Vec::new();
    for (s, scenario) in scenarios.iter().enumerate() {
        for (c, &(agents, incidents)) in sim_host::paper::CONFIGURATIONS.iter().enumerate() {
            for e in 0..episodes {
                training.push(predictor::rollout(
                    scenario,
                    agents,
                    incidents,
                    predictor::TRAINING_SEEDS + (s as u64 * 10 + c as u64) * 1000 + e,
                ));
            }
        }
        let (agents, incidents) = scenario.default_team;
        for e in 0..held_out {
            held.push(predictor::rollout(
                scenario,
                agents,
                incidents,
                predictor::HELD_OUT_SEEDS + s as u64 * 1000 + e,
            ));
        }
    }
    eprintln!(
        "{} training and {} held-out episodes recorded",
        training.len(),
        held.len()
    );
    let (model, curve) =
        predictor::train(&training, epochs, learning_rate, seed, &|epoch, loss| {
            eprintln!("epoch {epoch}: loss {loss:.5}")
        });
    let float = model.to_float();
    let note = format!("trained on rollouts (trainer train-predictor, {epochs} epochs)");
    let provenance = Provenance {
        kind: WeightKind::Trained,
        seed,
        episodes: u32::try_from(training.len()).unwrap_or(u32::MAX),
        wall_seconds: started.elapsed().as_secs() as u32,
        commit: heapless::String::try_from(&commit()[..]).unwrap_or_default(),
        note: heapless::String::try_from(&note[..note.len().min(96)]).unwrap_or_default(),
    };
    let weights = float.quantize(
        provenance,
        trainer::imitate::THRESHOLD,
        trainer::imitate::ASSETS_SCALE,
    );
    let [float_samples, int8, analytic] = predictor::evaluate(&float, &weights, &held);
    let threshold = weights.threshold;
    println!(
        "loss by epoch: {}",
        curve
            .iter()
            .map(|l| format!("{l:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "held-out ({} episodes, {} samples, {} ignitions), threshold {threshold}:",
        held.len(),
        float_samples.len(),
        float_samples.positives()
    );
    for (name, s) in [
        ("GRU float", &float_samples),
        ("GRU int8 (runtime)", &int8),
        ("P_j from the team's view", &analytic),
    ] {
        let score = s.score(threshold);
        println!(
            "  {name:<26} precision {:.3} recall {:.3} AUC {:.4}",
            score.precision, score.recall, score.auc
        );
    }
    let drop = float_samples.score(threshold).auc - int8.score(threshold).auc;
    println!("quantization AUC drop {drop:.4} (at most 0.01 expected)");
    let mut buffer = vec![0u8; 4096];
    let n = weights.to_bytes(&mut buffer).map_err(|e| e.to_string())?;
    let path = out.join("gru.bin");
    write_atomically(&path, &buffer[..n])
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    println!(
        "wrote {} (trained predictor, {:.0} s); rebuild to embed it",
        path.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn sites() -> Result<Vec<sim_host::Scenario>, sim_host::scenario::ScenarioError> {
    ["storage", "factory", "airport"]
        .iter()
        .map(|s| sim_host::builtin::resolve(s))
        .collect()
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::TrainPredictor {
            episodes,
            held_out,
            epochs,
            learning_rate,
            seed,
            out,
        } => match train_predictor(episodes, held_out, epochs, learning_rate, seed, &out) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Imitate {
            episodes,
            seed,
            epochs,
            out,
        } => {
            let scenarios = match sites() {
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
                        if let Err(e) = write_atomically(path, bytes) {
                            eprintln!("error: cannot write {}: {e}", path.display());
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
