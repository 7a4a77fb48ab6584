//! One vehicle's runtime on a recorded mission: reads the mission file and
//! the vehicle's input frames that `sim-host record` wrote, decides each
//! step as the vehicle would, and checks the answers against the recorded
//! ones (the host runtime's) byte for byte.
//!
//! ```text
//! sim-host record --scenario airport --seed 0 --out rec
//! cargo run -p runtime --example replay -- rec 0
//! ```
//!
//! With `--parts RUNS` it then decides the inputs RUNS times more and
//! prints where a decision's time goes on this machine, part by part
//! ([`runtime::probe::Part`]): per part, each decision's least time over
//! the runs, averaged over the decisions (the least, because a run is
//! slowed by whatever else the machine does, never sped up). Build it
//! with `--release` for figures worth reading.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use runtime::decision::{Options, Runtime};
use runtime::frame::{self, FrameKind, Header, MAX_ENCODED, MAX_FRAME, Receiver};
use runtime::message::VehicleInput;
use runtime::mission::Mission;
use runtime::probe::{PARTS, Part, Probe};
use runtime::weights::GruWeights;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (dir, vehicle, runs) = match args.as_slice() {
        [dir, vehicle, rest @ ..] => {
            let Ok(vehicle) = vehicle.parse::<u8>() else {
                return usage(&format!("`{vehicle}` is not a vehicle id (0..255)"));
            };
            let runs = match rest {
                [] => 0,
                [flag, runs] if flag == "--parts" => match runs.parse::<u32>() {
                    Ok(runs) if runs > 0 => runs,
                    _ => return usage(&format!("`{runs}` is not a number of runs (1 or more)")),
                },
                _ => return usage("after the vehicle id only `--parts RUNS` is known"),
            };
            (PathBuf::from(dir), vehicle, runs)
        }
        _ => return usage("expected a recording folder and a vehicle id"),
    };
    let timed = replay(&dir, vehicle).and_then(|(mission, inputs)| match runs {
        0 => Ok(()),
        runs => part_times(&mission, &inputs, vehicle, runs),
    });
    match timed {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn usage(problem: &str) -> ExitCode {
    eprintln!("error: {problem}\nusage: replay RECORDING_DIR VEHICLE_ID [--parts RUNS]");
    ExitCode::from(2)
}

fn read(path: &Path) -> Result<Vec<u8>, String> {
    std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// A runtime of `vehicle` on `mission` before its first step, with the
/// embedded predictor weights.
fn fresh(mission: &Mission, vehicle: u8) -> Result<Box<Runtime<&Mission>>, String> {
    let weights = GruWeights::embedded().map_err(|e| format!("the predictor weights: {e}"))?;
    Ok(Box::new(Runtime::new(
        mission,
        weights,
        Options::deployed(vehicle),
    )))
}

/// The recorded input frames of `vehicle`, decoded.
fn inputs(dir: &Path, vehicle: u8) -> Result<Vec<VehicleInput>, String> {
    let encoded = read(&dir.join(format!("v{vehicle}.in")))?;
    let mut receiver = Receiver::new(FrameKind::Input, vehicle);
    let mut scratch = vec![0u8; MAX_FRAME];
    let frames = encoded.split_inclusive(|b| *b == 0).enumerate();
    frames
        .map(|(seq, frame)| {
            receiver
                .receive_cobs::<VehicleInput>(frame, &mut scratch)
                .map(|(input, _lost)| input)
                .map_err(|e| format!("input frame {seq}: {e}"))
        })
        .collect()
}

/// Decides every recorded input of `vehicle` and compares the output
/// frames with the recorded ones; the mission and the inputs, for more
/// runs.
fn replay(dir: &Path, vehicle: u8) -> Result<(Box<Mission>, Vec<VehicleInput>), String> {
    let mission = Box::new(
        Mission::from_bytes(&read(&dir.join("mission.bin"))?)
            .map_err(|e| format!("mission.bin: {e}"))?,
    );
    let mut runtime = fresh(&mission, vehicle)?;
    let inputs = inputs(dir, vehicle)?;
    let (mut scratch, mut wire) = (vec![0u8; MAX_FRAME], vec![0u8; MAX_ENCODED]);
    let mut answers = Vec::new();
    let mut decided = 0usize;
    for (seq, input) in inputs.iter().enumerate() {
        let output = runtime.step(input);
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
    let steps = inputs.len();
    println!(
        "vehicle {vehicle}: {steps} steps on a site of {} nodes, a target chosen in {decided}",
        mission.site.node_count()
    );
    let recorded = dir.join(format!("v{vehicle}.out"));
    match std::fs::read(&recorded) {
        Ok(expected) if expected == answers => {
            println!("the answers are byte-identical to {}", recorded.display());
            Ok((mission, inputs))
        }
        Ok(_) => Err(format!("the answers differ from {}", recorded.display())),
        Err(_) => Ok((mission, inputs)),
    }
}

/// The time of each part of a step since the last mark.
struct PartClock {
    last: Instant,
    nanos: [u64; PARTS],
}

impl Probe for PartClock {
    fn done(&mut self, part: Part) {
        let now = Instant::now();
        if let Some(slot) = self.nanos.get_mut(part as usize) {
            *slot += (now - self.last).as_nanos() as u64;
        }
        self.last = now;
    }
}

/// Decides `vehicle`'s inputs `runs` times, each run a fresh runtime, and
/// prints per part the mean over the decisions of each one's least time.
fn part_times(
    mission: &Mission,
    inputs: &[VehicleInput],
    vehicle: u8,
    runs: u32,
) -> Result<(), String> {
    let fresh = fresh(mission, vehicle)?;
    let mut least = vec![[u64::MAX; PARTS]; inputs.len()];
    for _ in 0..runs {
        let mut runtime = fresh.clone();
        for (input, least) in inputs.iter().zip(least.iter_mut()) {
            let mut clock = PartClock {
                last: Instant::now(),
                nanos: [0; PARTS],
            };
            std::hint::black_box(runtime.step_probed(input, &mut clock));
            for (least, nanos) in least.iter_mut().zip(clock.nanos) {
                *least = (*least).min(nanos);
            }
        }
    }
    let decisions = inputs.len().max(1) as f64;
    let mean = |part: usize| least.iter().map(|l| l[part] as f64).sum::<f64>() / decisions / 1e3;
    let total: f64 = (0..PARTS).map(mean).sum();
    println!("us a decision, the least of {runs} runs (the marks' own time included):");
    for (k, part) in Part::ALL.iter().enumerate() {
        let us = mean(k);
        println!(
            "  {:<10} {us:7.2}  {:4.1}%",
            part.name(),
            100.0 * us / total.max(f64::MIN_POSITIVE)
        );
    }
    println!("  {:<10} {total:7.2}", "total");
    Ok(())
}
