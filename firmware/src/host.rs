//! The controller as a host process: frames on standard input and output.

use std::io::{Read, Write};
use std::process::ExitCode;

use firmware::host::{Micros, NoStatusLine};
use firmware::{Controller, Settings};
use runtime::decision::Options;
use runtime::mission::Mission;
use runtime::weights::GruWeights;

/// Standard input and output as a serial link (blocking reads).
struct Stdio {
    input: std::io::Bytes<std::io::StdinLock<'static>>,
    output: std::io::BufWriter<std::io::StdoutLock<'static>>,
}

#[derive(Debug)]
struct Closed;

impl embedded_hal_nb::serial::Error for Closed {
    fn kind(&self) -> embedded_hal_nb::serial::ErrorKind {
        embedded_hal_nb::serial::ErrorKind::Other
    }
}

impl embedded_hal_nb::serial::ErrorType for Stdio {
    type Error = Closed;
}

impl embedded_hal_nb::serial::Read<u8> for Stdio {
    fn read(&mut self) -> nb::Result<u8, Closed> {
        match self.input.next() {
            Some(Ok(byte)) => Ok(byte),
            _ => Err(nb::Error::Other(Closed)),
        }
    }
}

impl embedded_hal_nb::serial::Write<u8> for Stdio {
    fn write(&mut self, word: u8) -> nb::Result<(), Closed> {
        self.output
            .write_all(&[word])
            .map_err(|_| nb::Error::Other(Closed))
    }

    fn flush(&mut self) -> nb::Result<(), Closed> {
        self.output.flush().map_err(|_| nb::Error::Other(Closed))
    }
}

struct Sleep;

impl embedded_hal::delay::DelayNs for Sleep {
    fn delay_ns(&mut self, ns: u32) {
        std::thread::sleep(std::time::Duration::from_nanos(u64::from(ns)));
    }
}

pub fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(vehicle)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: firmware MISSION_FILE VEHICLE_ID < input-frames > output-frames");
        return ExitCode::from(2);
    };
    let vehicle = match firmware::vehicle_id(vehicle.as_bytes()) {
        Ok(id) => id,
        Err(e) => {
            eprintln!("vehicle id {vehicle:?}: {e}");
            return ExitCode::from(2);
        }
    };
    let mut bytes = Vec::new();
    if let Err(e) = std::fs::File::open(path).and_then(|mut f| f.read_to_end(&mut bytes)) {
        eprintln!("{path}: {e}");
        return ExitCode::from(2);
    }
    let mission = match Mission::from_bytes(&bytes) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{path}: {e}");
            return ExitCode::from(2);
        }
    };
    let weights = match GruWeights::embedded() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("the embedded predictor weights: {e}");
            return ExitCode::from(1);
        }
    };
    let options = Options::deployed(vehicle);
    let link = Stdio {
        input: std::io::stdin().lock().bytes(),
        output: std::io::BufWriter::new(std::io::stdout().lock()),
    };
    let settings = Settings {
        step_ticks: u32::MAX,
        poll_us: 10,
    };
    let board = (link, NoStatusLine, Micros::new(), Sleep);
    let mut buffers = Box::new(firmware::Buffers::new());
    let mut controller = Controller::new(&mission, weights, options, settings, board, &mut buffers);
    // Until standard input ends.
    while controller.step().is_ok() {}
    let c = controller.counters();
    eprintln!(
        "decided {} (policy {}), missed {}, bad frames {}, lost frames {}",
        c.decided, c.by_policy, c.missed, c.bad_frames, c.lost_frames
    );
    ExitCode::SUCCESS
}
