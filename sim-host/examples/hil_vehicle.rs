//! A vehicle of a hardware-in-the-loop run written outside the simulator:
//! it opens the run's shared-memory services (`docs/HIL.md`), takes the
//! mission, and answers each input frame with the runtime's decision, and
//! each correction of it (`docs/PROTOCOL.md`, Corrections) with the
//! decision taken again. This
//! is what `sim-host vehicle` does through the firmware's controller, here
//! straight on the transport, as another program would.
//!
//! ```text
//! # terminal 1: a one-vehicle run that waits for its vehicle
//! sim-host hil --scenario airport --agents 1 --incidents 2 --run demo --attach
//! # terminal 2
//! cargo run -p sim-host --example hil_vehicle -- demo 0
//! ```
//!
//! Service lifetimes: the vehicle's node lives for the whole run; its
//! ports are opened once the mission is there and dropped (with the node)
//! when the simulator has gone, so the run leaves nothing behind.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use runtime::decision::{Options, Runtime};
use runtime::frame::{self, FrameKind, Header, MAX_ENCODED, MAX_FRAME, Receiver};
use runtime::message::{VehicleInput, VehicleOutput};
use runtime::weights::GruWeights;
use sim_host::hil::HilError;
use sim_host::hil::transport::{self, Link, PACKET_BYTES};
use sim_host::hil::vehicle::wait_for_mission;

/// Without an input for this long, the vehicle checks its simulator is
/// still there, and ends when it is not.
const QUIET: Duration = Duration::from_secs(1);

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (run, id) = match args.as_slice() {
        [run, id] => match id.parse::<u8>() {
            Ok(id) if usize::from(id) < runtime::world::MAX_VEHICLES => (run.clone(), id),
            _ => return usage(&format!("`{id}` is not a vehicle id of a run")),
        },
        _ => return usage("expected a run id and a vehicle id"),
    };
    match drive(&run, id) {
        Ok(steps) => {
            println!("vehicle {id} of run {run}: answered {steps} frames (inputs and corrections)");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn usage(problem: &str) -> ExitCode {
    eprintln!("error: {problem}\nusage: hil_vehicle RUN_ID VEHICLE_ID");
    ExitCode::from(2)
}

/// Answers run `run`'s inputs and corrections for vehicle `id` until the
/// simulator is gone; returns how many frames it answered.
fn drive(run: &str, id: u8) -> Result<u32, HilError> {
    let node = transport::node(&transport::node_name(&format!("example-vehicle-{id}"), run))?;
    let mission = wait_for_mission(&node, run)?;
    let link = Link::vehicle(&node, run, usize::from(id))?;
    let weights = GruWeights::embedded().map_err(HilError::Weights)?;
    let mut runtime = Box::new(Runtime::new(&*mission, weights, Options::deployed(id)));
    let mut inputs = Receiver::new(FrameKind::Input, id);
    let mut corrections = Receiver::new(FrameKind::Correction, id);
    let mut packet = vec![0u8; PACKET_BYTES];
    let (mut scratch, mut wire) = (vec![0u8; MAX_FRAME], vec![0u8; MAX_ENCODED]);
    let mut answered = 0u32;
    let mut output = VehicleOutput::none(0);
    let mut last_input = Instant::now();
    loop {
        link.wait(QUIET)?;
        while let Some(n) = link.receive(&mut packet)? {
            last_input = Instant::now();
            let bytes = &packet[..n];
            // A frame that fails its checks is dropped: the simulator
            // counts the step as missed.
            let (kind, seq) = if frame::encoded_kind(bytes) == Some(FrameKind::Correction) {
                let Ok((input, _lost)) =
                    corrections.receive_cobs::<VehicleInput>(bytes, &mut scratch)
                else {
                    continue;
                };
                if runtime.correct_into(&input, &mut (), &mut output).is_err() {
                    continue;
                }
                (
                    FrameKind::CorrectedOutput,
                    corrections.last_seq().unwrap_or(0),
                )
            } else {
                let Ok((input, _lost)) = inputs.receive_cobs::<VehicleInput>(bytes, &mut scratch)
                else {
                    continue;
                };
                output = runtime.step(&input);
                (FrameKind::Output, u32::from(output.t))
            };
            let header = Header {
                kind,
                vehicle: id,
                seq,
            };
            if let Ok(m) = frame::encode_cobs(header, &output, &mut scratch, &mut wire) {
                link.send(&wire[..m])?;
                answered += 1;
            }
        }
        if last_input.elapsed() > QUIET {
            link.clean_dead();
            if !link.connected() {
                return Ok(answered);
            }
        }
    }
}
