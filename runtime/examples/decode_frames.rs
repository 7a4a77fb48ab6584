//! Decodes a recorded frame stream (`v<i>.in` or `v<i>.out` of a
//! `sim-host record` folder, or bytes captured off a serial link): COBS
//! frames, each ending in 0x00, checked and decoded as `docs/PROTOCOL.md`
//! specifies, one line per frame.
//!
//! ```text
//! sim-host record --scenario airport --seed 0 --out rec
//! cargo run -p runtime --example decode_frames -- rec/v0.in
//! cargo run -p runtime --example decode_frames -- rec/v0.out
//! ```

use std::io::Write;
use std::process::ExitCode;

use runtime::frame::{self, FrameKind, MAX_FRAME};
use runtime::message::{VehicleInput, VehicleOutput};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [path] = args.as_slice() else {
        eprintln!("error: expected one frame file\nusage: decode_frames FILE");
        return ExitCode::from(2);
    };
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: {path}: {e}");
            return ExitCode::from(2);
        }
    };
    let mut scratch = vec![0u8; MAX_FRAME];
    let (mut good, mut bad) = (0usize, 0usize);
    let mut out = std::io::stdout().lock();
    for (k, encoded) in bytes.split_inclusive(|b| *b == 0).enumerate() {
        let line = match describe(encoded, &mut scratch) {
            Ok(line) => {
                good += 1;
                line
            }
            Err(e) => {
                bad += 1;
                format!("frame {k}: refused: {e}")
            }
        };
        // A closed pipe (`| head`) ends the listing quietly.
        if writeln!(out, "{line}").is_err() {
            return ExitCode::SUCCESS;
        }
    }
    let _ = writeln!(out, "{good} frames decoded, {bad} refused");
    if bad == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// One frame as a line: its header and what its message says.
fn describe(encoded: &[u8], scratch: &mut [u8]) -> Result<String, frame::FrameError> {
    let raw = frame::unstuff(encoded, scratch)?;
    let (header, _) = frame::parse(raw)?;
    let who = format!("seq {:>4} vehicle {}", header.seq, header.vehicle);
    Ok(match header.kind {
        FrameKind::Input | FrameKind::Correction => {
            let (_, m) = frame::decode::<VehicleInput>(raw)?;
            let kind = if header.kind == FrameKind::Input {
                "input "
            } else {
                "correction"
            };
            format!(
                "{who} {kind} t {:>3}: at node {}, {} perceived, {} known incidents, {} teammates",
                m.t,
                m.position.at.0,
                m.perceived.len(),
                m.incidents.len(),
                m.teammates.len()
            )
        }
        FrameKind::Output | FrameKind::CorrectedOutput => {
            let (_, m) = frame::decode::<VehicleOutput>(raw)?;
            let decision = m.decision.map_or("none".to_string(), |a| {
                format!("{:?} node {}", a.kind, a.target.0)
            });
            let kind = if header.kind == FrameKind::Output {
                "output"
            } else {
                "corrected output"
            };
            format!(
                "{who} {kind} t {:>3}: {decision} ({:?}), next {:?}, {} predicted",
                m.t,
                m.reason,
                m.next.map(|n| n.0),
                m.predicted.len()
            )
        }
    })
}
