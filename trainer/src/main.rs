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

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Imitate {
            episodes,
            seed,
            epochs,
            out,
        } => {
            let scenarios: Result<Vec<_>, _> = ["storage", "factory", "airport"]
                .iter()
                .map(|s| sim_host::builtin::resolve(s))
                .collect();
            let scenarios = match scenarios {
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
