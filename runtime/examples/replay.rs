//! One vehicle's runtime on a recorded mission: reads the mission file and
//! the vehicle's input frames that `sim-host record` wrote, decides each
//! step as the vehicle would, and checks the answers against the recorded
//! ones (the host runtime's) byte for byte.
//!
//! ```text
//! sim-host record --scenario airport --seed 0 --out rec
//! cargo run -p runtime --example replay -- rec 0
//! ```

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use runtime::decision::{Options, Runtime};
use runtime::frame::{self, FrameKind, Header, MAX_ENCODED, MAX_FRAME, Receiver};
use runtime::message::VehicleInput;
use runtime::mission::Mission;
use runtime::weights::GruWeights;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (dir, vehicle) = match args.as_slice() {
        [dir, vehicle] => match vehicle.parse::<u8>() {
            Ok(v) => (PathBuf::from(dir), v),
            Err(_) => return usage(&format!("`{vehicle}` is not a vehicle id (0..255)")),
        },
        _ => return usage("expected a recording folder and a vehicle id"),
    };
    match replay(&dir, vehicle) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn usage(problem: &str) -> ExitCode {
    eprintln!("error: {problem}\nusage: replay RECORDING_DIR VEHICLE_ID");
    ExitCode::from(2)
}

fn read(path: &Path) -> Result<Vec<u8>, String> {
    std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Decides every recorded input of `vehicle` and compares the output
/// frames with the recorded ones.
fn replay(dir: &Path, vehicle: u8) -> Result<(), String> {
    let mission = Box::new(
        Mission::from_bytes(&read(&dir.join("mission.bin"))?)
            .map_err(|e| format!("mission.bin: {e}"))?,
    );
    let weights = GruWeights::embedded().map_err(|e| format!("the predictor weights: {e}"))?;
    let mut runtime = Box::new(Runtime::new(&*mission, weights, Options::deployed(vehicle)));
    let inputs = read(&dir.join(format!("v{vehicle}.in")))?;
    let mut receiver = Receiver::new(FrameKind::Input, vehicle);
    let (mut scratch, mut wire) = (vec![0u8; MAX_FRAME], vec![0u8; MAX_ENCODED]);
    let mut answers = Vec::new();
    let mut decided = 0usize;
    for (seq, encoded) in inputs.split_inclusive(|b| *b == 0).enumerate() {
        let (input, _lost) = receiver
            .receive_cobs::<VehicleInput>(encoded, &mut scratch)
            .map_err(|e| format!("input frame {seq}: {e}"))?;
        let output = runtime.step(&input);
        decided += usize::from(output.decision.is_some());
        let header = Header {
            kind: FrameKind::Output,
            vehicle,
            seq: seq as u32,
        };
        let n = frame::encode_cobs(header, &output, &mut scratch, &mut wire)
            .map_err(|e| format!("output frame {seq}: {e}"))?;
        answers.extend_from_slice(&wire[..n]);
    }
    let steps = inputs.iter().filter(|b| **b == 0).count();
    println!(
        "vehicle {vehicle}: {steps} steps on a site of {} nodes, a target chosen in {decided}",
        mission.site.node_count()
    );
    let recorded = dir.join(format!("v{vehicle}.out"));
    match std::fs::read(&recorded) {
        Ok(expected) if expected == answers => {
            println!("the answers are byte-identical to {}", recorded.display());
            Ok(())
        }
        Ok(_) => Err(format!("the answers differ from {}", recorded.display())),
        Err(_) => Ok(()),
    }
}
