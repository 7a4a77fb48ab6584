//! The controller against mocked embedded-hal parts: a good frame is decided
//! and answered with the host runtime's bytes and the status line low; a
//! silent link gives the safe output at the deadline with the line high; a
//! damaged or oversized frame is counted and skipped; a link error stops it.
//! A board without files reads its vehicle id and mission over the link at
//! boot (the preamble). A correction of the last input is answered as the
//! host runtime answers the corrected input.

use std::cell::Cell;

use embedded_hal_mock::eh1::delay::NoopDelay;
use embedded_hal_mock::eh1::digital::{Mock as Pin, State, Transaction as PinDoes};
use embedded_hal_mock::eh1::serial::{Mock as Serial, Transaction as LinkDoes};
use embedded_hal_nb::serial::ErrorKind;
use firmware::{
    Buffers, Clock, Controller, Counters, Fault, PreambleError, Settings, Step, receive_preamble,
};
use runtime::decision::{Options, Runtime};
use runtime::frame::decode_cobs;
use runtime::frame::{FrameKind, MAX_ENCODED, MAX_FRAME};
use runtime::message::{DecisionReason, VehicleInput, VehicleOutput};
use runtime::mission::{MAX_FILE_LEN, Mission, MissionError};
use runtime::weights::GruWeights;
use sim_host::builtin::resolve;
use sim_host::link::append_frame;
use sim_host::record::record;

/// A clock that moves on 1,000 ticks each time it is read.
struct Ticking(Cell<u32>);

impl Clock for Ticking {
    fn now(&mut self) -> u32 {
        let now = self.0.get();
        self.0.set(now.wrapping_add(1_000));
        now
    }
}

const SETTINGS: Settings = Settings {
    step_ticks: 5_000,
    poll_us: 50,
};

fn options() -> Options {
    Options::deployed(0)
}

/// The airport's mission and vehicle 0's first two recorded input frames.
fn airport() -> (Mission, Vec<Vec<u8>>) {
    airport_vehicle(0)
}

/// The airport's mission and vehicle `v`'s first two recorded input frames.
fn airport_vehicle(v: usize) -> (Mission, Vec<Vec<u8>>) {
    let scenario = resolve("airport").unwrap();
    let (agents, incidents) = scenario.default_team;
    let recorded = record(&scenario, agents, incidents, 5).unwrap();
    let frames = recorded.vehicles[v]
        .inputs
        .split_inclusive(|b| *b == 0)
        .take(2)
        .map(<[u8]>::to_vec)
        .collect();
    (Mission::from_bytes(&recorded.mission).unwrap(), frames)
}

fn cobs(output: &VehicleOutput) -> Vec<u8> {
    let mut out = Vec::new();
    append_frame(FrameKind::Output, 0, u32::from(output.t), output, &mut out).unwrap();
    out
}

/// What the host runtime answers to `frames`, in order.
fn host_answers(mission: &Mission, frames: &[Vec<u8>]) -> Vec<Vec<u8>> {
    let mut rt = Runtime::new(mission, GruWeights::embedded().unwrap(), options());
    let mut scratch = vec![0u8; MAX_FRAME];
    frames
        .iter()
        .map(|f| {
            let (_, input) = runtime::frame::decode_cobs::<VehicleInput>(f, &mut scratch).unwrap();
            cobs(&rt.step(&input))
        })
        .collect()
}

fn controller<'b>(
    mission: &'b Mission,
    link: &[LinkDoes<u8>],
    pin: &[PinDoes],
    buffers: &'b mut Buffers,
) -> Controller<'b, &'b Mission, Serial<u8>, Pin, Ticking, NoopDelay> {
    controller_of(options(), mission, link, pin, buffers)
}

fn controller_of<'b>(
    options: Options,
    mission: &'b Mission,
    link: &[LinkDoes<u8>],
    pin: &[PinDoes],
    buffers: &'b mut Buffers,
) -> Controller<'b, &'b Mission, Serial<u8>, Pin, Ticking, NoopDelay> {
    Controller::new(
        mission,
        GruWeights::embedded().unwrap(),
        options,
        SETTINGS,
        (
            Serial::new(link),
            Pin::new(pin),
            Ticking(Cell::new(0)),
            NoopDelay::new(),
        ),
        buffers,
    )
}

fn finish(c: Controller<'_, &Mission, Serial<u8>, Pin, Ticking, NoopDelay>) -> Counters {
    let counters = c.counters();
    let (mut link, mut pin, _, _) = c.release();
    link.done();
    pin.done();
    counters
}

#[test]
fn a_good_frame_is_answered_with_the_host_runtimes_bytes_and_the_line_low() {
    let (mission, frames) = airport();
    let answers = host_answers(&mission, &frames);
    let link = [
        LinkDoes::read_many(&frames[0]),
        LinkDoes::write_many(&answers[0]),
        LinkDoes::flush(),
        LinkDoes::read_many(&frames[1]),
        LinkDoes::write_many(&answers[1]),
        LinkDoes::flush(),
    ];
    let pin = [PinDoes::set(State::Low), PinDoes::set(State::Low)];
    let mut buffers = Buffers::new();
    let mut c = controller(&mission, &link, &pin, &mut buffers);
    for t in 0..2 {
        match c.step().unwrap() {
            Step::Decided { t: at, reason, .. } => {
                assert_eq!(at, t);
                assert_eq!(reason, DecisionReason::Policy);
            }
            other => panic!("step {t}: {other:?}"),
        }
    }
    let counters = finish(c);
    assert_eq!(
        (counters.decided, counters.missed, counters.bad_frames),
        (2, 0, 0)
    );
}

#[test]
fn a_silent_link_gets_the_safe_output_at_the_deadline_and_the_line_high() {
    let (mission, _) = airport();
    let rt = Runtime::new(&mission, GruWeights::embedded().unwrap(), options());
    let safe = cobs(&rt.missing(0));
    // The clock reads 0 at the start and 1,000 more at each poll: the fifth
    // empty poll reaches the 5,000-tick deadline.
    let mut link: Vec<LinkDoes<u8>> = (0..5)
        .map(|_| LinkDoes::read_error(nb::Error::WouldBlock))
        .collect();
    link.push(LinkDoes::write_many(&safe));
    link.push(LinkDoes::flush());
    let pin = [PinDoes::set(State::High)];
    let mut buffers = Buffers::new();
    let mut c = controller(&mission, &link, &pin, &mut buffers);
    assert_eq!(c.step().unwrap(), Step::Missed { t: 0 });
    let counters = finish(c);
    assert_eq!((counters.decided, counters.missed), (0, 1));
}

#[test]
fn damaged_and_oversized_frames_are_counted_and_skipped() {
    let (mission, frames) = airport();
    let answers = host_answers(&mission, &frames[..1]);
    let mut damaged = frames[0].clone();
    damaged[10] ^= 0x01;
    let oversized = vec![0x55u8; MAX_ENCODED + 10];
    let link = [
        LinkDoes::read_many(&damaged),
        LinkDoes::read_many(&oversized),
        LinkDoes::read(0),
        LinkDoes::read_many(&frames[0]),
        LinkDoes::write_many(&answers[0]),
        LinkDoes::flush(),
    ];
    let pin = [PinDoes::set(State::Low)];
    let mut buffers = Buffers::new();
    let mut c = controller(&mission, &link, &pin, &mut buffers);
    assert!(matches!(c.step().unwrap(), Step::Decided { t: 0, .. }));
    let counters = finish(c);
    assert_eq!((counters.decided, counters.bad_frames), (1, 2));
}

#[test]
fn a_link_error_stops_the_controller_with_a_fault() {
    let (mission, _) = airport();
    let link = [LinkDoes::read_error(nb::Error::Other(ErrorKind::Overrun))];
    let mut buffers = Buffers::new();
    let mut c = controller(&mission, &link, &[], &mut buffers);
    assert_eq!(c.step(), Err(Fault::Link(ErrorKind::Overrun)));
    finish(c);
}

#[test]
fn the_preamble_gives_the_vehicle_and_a_mission_that_decodes_then_frames_follow() {
    let scenario = resolve("airport").unwrap();
    let (agents, incidents) = scenario.default_team;
    let file = record(&scenario, agents, incidents, 5).unwrap().mission;
    let mut bytes = vec![0];
    bytes.extend(u32::try_from(file.len()).unwrap().to_le_bytes());
    bytes.extend(&file);
    let mut link = Serial::new(&[LinkDoes::read_many(&bytes), LinkDoes::read(0)]);
    let mut mission = Mission::EMPTY;
    let vehicle = receive_preamble(&mut link, &mut mission).unwrap();
    assert_eq!(vehicle, 0);
    let mut again = vec![0u8; file.len()];
    assert_eq!(mission.to_bytes(&mut again), Ok(file.len()));
    assert_eq!(again, file);
    // The preamble read nothing past the file: the next byte is the frames'.
    assert_eq!(embedded_hal_nb::serial::Read::read(&mut link), Ok(0));
    link.done();
    // The mission decoded in place answers as the host runtime does.
    let (expected, frames) = airport();
    let answers = host_answers(&expected, &frames[..1]);
    let link = [
        LinkDoes::read_many(&frames[0]),
        LinkDoes::write_many(&answers[0]),
        LinkDoes::flush(),
    ];
    let mut buffers = Buffers::new();
    let mut c = controller(&mission, &link, &[PinDoes::set(State::Low)], &mut buffers);
    assert!(matches!(c.step().unwrap(), Step::Decided { t: 0, .. }));
    finish(c);
}

#[test]
fn a_preamble_for_a_vehicle_out_of_range_too_long_or_damaged_is_refused() {
    let mut mission = Mission::EMPTY;
    let mut link = Serial::new(&[LinkDoes::read(8)]);
    assert_eq!(
        receive_preamble(&mut link, &mut mission),
        Err(PreambleError::Vehicle)
    );
    link.done();
    // One byte more than the longest file of the build's capacities.
    let too_long = u32::try_from(MAX_FILE_LEN + 1).unwrap().to_le_bytes();
    let mut link = Serial::new(&[LinkDoes::read(0), LinkDoes::read_many(too_long)]);
    assert_eq!(
        receive_preamble(&mut link, &mut mission),
        Err(PreambleError::TooLong)
    );
    link.done();
    let mut link = Serial::new(&[
        LinkDoes::read(0),
        LinkDoes::read_error(nb::Error::WouldBlock),
        LinkDoes::read_error(nb::Error::Other(ErrorKind::Noise)),
    ]);
    assert_eq!(
        receive_preamble(&mut link, &mut mission),
        Err(PreambleError::Link(ErrorKind::Noise))
    );
    link.done();
    // A damaged file is read to its end and refused as corrupt.
    let scenario = resolve("airport").unwrap();
    let (agents, incidents) = scenario.default_team;
    let mut file = record(&scenario, agents, incidents, 5).unwrap().mission;
    file[20] ^= 0x10;
    let mut bytes = vec![1];
    bytes.extend(u32::try_from(file.len()).unwrap().to_le_bytes());
    bytes.extend(&file);
    let mut link = Serial::new(&[LinkDoes::read_many(&bytes)]);
    assert_eq!(
        receive_preamble(&mut link, &mut mission),
        Err(PreambleError::Mission(MissionError::BadChecksum))
    );
    link.done();
    assert!(mission.site.nodes.is_empty());
}

#[test]
fn a_correction_is_decided_as_the_host_runtime_decides_the_corrected_input() {
    // Vehicle 1, whose input holds vehicle 0's decision of the step.
    let (mission, frames) = airport_vehicle(1);
    let options = Options::deployed(1);
    let weights = || GruWeights::embedded().unwrap();
    let mut scratch = vec![0u8; MAX_FRAME];
    let answer = |kind: FrameKind, seq: u32, output: &VehicleOutput| {
        let mut out = Vec::new();
        append_frame(kind, 1, seq, output, &mut out).unwrap();
        out
    };
    let correction_frame = |seq: u32, correction: &VehicleInput| {
        let mut out = Vec::new();
        append_frame(FrameKind::Correction, 1, seq, correction, &mut out).unwrap();
        out
    };
    let input = |f: &[u8], scratch: &mut [u8]| decode_cobs::<VehicleInput>(f, scratch).unwrap().1;
    let (first, next) = (
        input(&frames[0], &mut scratch),
        input(&frames[1], &mut scratch),
    );
    let mut host = Runtime::new(&mission, weights(), options);
    let before = host.step(&first);
    // Vehicle 0 takes what vehicle 1 chose first: it must choose again.
    let correction = |t: u16| {
        let mut corrected = first.clone();
        corrected.t = t;
        let mate = corrected.teammates.iter_mut().find(|m| m.vehicle == 0);
        mate.unwrap().decision = before.decision;
        corrected
    };
    let corrected = correction(first.t);
    // The host runtime that had the corrected input first, then step 1.
    let mut host = Runtime::new(&mission, weights(), options);
    let out = host.step(&corrected);
    assert_ne!((before.decision, before.next), (out.decision, out.next));
    let after = host.step(&next);
    let link = [
        LinkDoes::read_many(&frames[0]),
        LinkDoes::write_many(answer(FrameKind::Output, 0, &before)),
        LinkDoes::flush(),
        // A correction of another step is refused, and reading goes on.
        LinkDoes::read_many(correction_frame(1, &correction(first.t + 1))),
        LinkDoes::read_many(correction_frame(2, &correction(first.t))),
        LinkDoes::write_many(answer(FrameKind::CorrectedOutput, 2, &out)),
        LinkDoes::flush(),
        LinkDoes::read_many(&frames[1]),
        LinkDoes::write_many(answer(FrameKind::Output, 1, &after)),
        LinkDoes::flush(),
    ];
    let pin = [
        PinDoes::set(State::Low),
        PinDoes::set(State::Low),
        PinDoes::set(State::Low),
    ];
    let mut buffers = Buffers::new();
    let mut c = controller_of(options, &mission, &link, &pin, &mut buffers);
    assert!(matches!(c.step().unwrap(), Step::Decided { t: 0, .. }));
    assert!(matches!(c.step().unwrap(), Step::Corrected { t: 0, .. }));
    assert!(matches!(c.step().unwrap(), Step::Decided { t: 1, .. }));
    let counters = finish(c);
    assert_eq!(
        (counters.decided, counters.corrected, counters.bad_frames),
        (2, 1, 1)
    );
}
