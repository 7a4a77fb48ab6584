//! The vehicle controller: the decision runtime behind embedded-hal 1.0
//! traits, one step per input frame, with a deadline.
//!
//! The board gives four things, each behind a trait, so the same
//! [`Controller`] runs on a Cortex-M4F, under QEMU and in host tests:
//!
//! * the serial link to the simulator or fleet manager: frames in and out,
//!   COBS-encoded, as `docs/PROTOCOL.md` writes them
//!   ([`embedded_hal_nb::serial::Read`] and [`embedded_hal_nb::serial::Write`]);
//! * a monotonic tick counter for the deadline and the cost of a decision
//!   ([`Clock`]);
//! * a delay between polls of an idle link ([`embedded_hal::delay::DelayNs`]);
//! * the status line, high while the vehicle is on a safe decision
//!   ([`embedded_hal::digital::OutputPin`]).
//!
//! One step ([`Controller::step`]): read bytes until a frame ends (0x00) or
//! the step's deadline passes. A good frame is decided by the runtime and
//! answered; a good correction of the last input (`docs/PROTOCOL.md`,
//! Corrections) is decided again and answered by a corrected output; a
//! damaged, repeated or foreign frame is counted and skipped, and reading
//! goes on. No good frame by the deadline gives the runtime's
//! safe output ([`runtime::decision::Runtime::missing`]: stop, no move). The
//! status line is set high whenever the answer is not the policy's own
//! (missing, stale or invalid input, over budget) and low otherwise.
//!
//! Nothing here allocates; the controller's buffers are fixed arrays.
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::indexing_slicing,
        clippy::panic
    )
)]

#[cfg(not(target_os = "none"))]
extern crate std;

use core::borrow::Borrow;

use embedded_hal::delay::DelayNs;
use embedded_hal::digital::OutputPin;
use embedded_hal_nb::serial;
use runtime::decision::{Budget, Cost, Options, Runtime};
use runtime::frame::{self, FrameError, FrameKind, Header, Receiver, encode_cobs_in_place};
use runtime::message::{
    DecisionReason, MAX_INPUT_LEN, MAX_OUTPUT_LEN, VehicleInput, VehicleOutput,
};
use runtime::mission::{MAX_FILE_LEN, Mission, MissionError, ReadError};
use runtime::probe::{PARTS, Part, Probe};
use runtime::weights::GruWeights;

/// A free-running tick counter (wrapping at `u32::MAX`): the deadline and the
/// cost of each decision are measured in its ticks.
pub trait Clock {
    /// Ticks now.
    fn now(&mut self) -> u32;
}

/// How a controller runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Settings {
    /// Ticks from the start of a step to its deadline.
    pub step_ticks: u32,
    /// Microseconds to wait between polls of an idle link.
    pub poll_us: u32,
}

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// A frame was decided and answered.
    Decided {
        /// The step the input was for.
        t: u16,
        /// Why the runtime took this decision.
        reason: DecisionReason,
        /// Ticks the decision took (from a checked input to the output).
        ticks: u32,
    },
    /// A correction of the last input was decided again and answered.
    Corrected {
        /// The step corrected.
        t: u16,
        /// Why the runtime took the corrected decision.
        reason: DecisionReason,
        /// Ticks the corrected decision took.
        ticks: u32,
    },
    /// No good frame by the deadline: the safe output was sent.
    Missed {
        /// The step the safe output is for.
        t: u16,
    },
}

/// Why a controller stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// The link reported an error (or, for a finite link, ended).
    Link(serial::ErrorKind),
    /// The status pin could not be driven.
    StatusPin,
    /// An output frame could not be encoded (cannot happen for outputs the
    /// runtime makes; reported rather than hidden).
    Encode(FrameError),
}

/// Counts over a controller's life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Steps decided from a good frame.
    pub decided: u32,
    /// Of those, decided by the policy (not a safe rule).
    pub by_policy: u32,
    /// Steps with no good frame by the deadline.
    pub missed: u32,
    /// Corrections decided and answered.
    pub corrected: u32,
    /// Frames that failed their checks (CRC, kind, vehicle, sequence,
    /// decoding) or overflowed the receive buffer, and corrections refused
    /// (not for the step answered last, or invalid where its input was
    /// valid).
    pub bad_frames: u32,
    /// Frames the sequence numbers say were lost on the link.
    pub lost_frames: u32,
}

/// A board's argument that could not be read ([`vehicle_id`], [`budget`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArgError {
    /// The vehicle id is not a number.
    VehicleNotANumber,
    /// The vehicle id is not one of a team's (0..`MAX_VEHICLES`).
    VehicleOutOfRange,
    /// The budget is not `budget=INSTRUCTIONS` or
    /// `budget=MICROSECONDS@INSTRUCTIONS_PER_MICROSECOND`.
    Budget,
}

impl ArgError {
    /// What went wrong, as one line (for a board without `format!`).
    pub const fn message(self) -> &'static str {
        match self {
            Self::VehicleNotANumber => "the vehicle id is not a number",
            Self::VehicleOutOfRange => "the vehicle id is out of range: a team has vehicles 0..7",
            Self::Budget => {
                "a budget is budget=INSTRUCTIONS or budget=MICROSECONDS@INSTRUCTIONS_PER_MICROSECOND"
            }
        }
    }
}

impl core::fmt::Display for ArgError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.message())
    }
}

impl core::error::Error for ArgError {}

/// A vehicle id from its text on a command line: a number below
/// [`runtime::world::MAX_VEHICLES`] (a team has at most that many; frames
/// of a larger id never come, and a controller for one would answer
/// nothing).
///
/// ```
/// assert_eq!(firmware::vehicle_id(b"3"), Ok(3));
/// assert!(firmware::vehicle_id(b"9").is_err());
/// assert!(firmware::vehicle_id(b"x").is_err());
/// ```
pub fn vehicle_id(text: &[u8]) -> Result<u8, ArgError> {
    let id = core::str::from_utf8(text)
        .ok()
        .and_then(|t| t.trim().parse::<u8>().ok())
        .ok_or(ArgError::VehicleNotANumber)?;
    if usize::from(id) < runtime::world::MAX_VEHICLES {
        Ok(id)
    } else {
        Err(ArgError::VehicleOutOfRange)
    }
}

/// A step budget from its text on a command line: `budget=US@IPUS`, a step
/// of `US` microseconds on a controller that runs `IPUS` instructions a
/// microsecond ([`Budget::from_micros`]), or `budget=N` instructions.
///
/// ```
/// use runtime::decision::Budget;
/// assert_eq!(firmware::budget(b"budget=4000@31"), Ok(Budget { instructions: 124_000 }));
/// assert_eq!(firmware::budget(b"budget=90000"), Ok(Budget { instructions: 90_000 }));
/// assert!(firmware::budget(b"budget=").is_err());
/// assert!(firmware::budget(b"budget=5@x").is_err());
/// assert!(firmware::budget(b"speed=5").is_err());
/// ```
pub fn budget(text: &[u8]) -> Result<Budget, ArgError> {
    const BAD: ArgError = ArgError::Budget;
    let text = core::str::from_utf8(text).map_err(|_| BAD)?;
    let value = text.strip_prefix("budget=").ok_or(BAD)?;
    let number = |t: &str| t.parse::<u32>().map_err(|_| BAD);
    match value.split_once('@') {
        Some((micros, rate)) => Ok(Budget::from_micros(number(micros)?, number(rate)?)),
        None => Ok(Budget {
            instructions: number(value)?,
        }),
    }
}

/// Why a boot preamble ([`receive_preamble`]) was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PreambleError {
    /// The link reported an error.
    Link(serial::ErrorKind),
    /// The vehicle id is not below [`runtime::world::MAX_VEHICLES`].
    Vehicle,
    /// The mission file is longer than the longest of this build's
    /// capacities ([`MAX_FILE_LEN`]; it is not read).
    TooLong,
    /// The mission file is not a mission this build can hold.
    Mission(MissionError),
}

impl core::fmt::Display for PreambleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Link(kind) => write!(f, "the link failed ({kind})"),
            Self::Vehicle => write!(
                f,
                "the vehicle id is not below {}",
                runtime::world::MAX_VEHICLES
            ),
            Self::TooLong => write!(
                f,
                "the mission file is longer than this build's longest ({MAX_FILE_LEN} bytes)"
            ),
            Self::Mission(e) => write!(f, "mission file: {e}"),
        }
    }
}

impl core::error::Error for PreambleError {}

/// Reads the boot preamble of a board that has no files, only its link:
/// the vehicle id (one byte), the mission file's length in bytes (a u32,
/// little endian), then the mission file itself (`docs/PROTOCOL.md`,
/// Mission file), decoded into `mission` as its bytes arrive
/// ([`Mission::decode_from`]: no buffer holds the file, and the whole file
/// is read even when it fails a check). Returns the vehicle id. It waits
/// for each byte (`nb::block!`); the frames follow on the same link.
///
/// ```
/// use embedded_hal_nb::serial::{ErrorType, Read};
/// use runtime::mission::Mission;
/// # #[derive(Debug)] struct End;
/// # impl embedded_hal_nb::serial::Error for End {
/// #     fn kind(&self) -> embedded_hal_nb::serial::ErrorKind { embedded_hal_nb::serial::ErrorKind::Other }
/// # }
/// struct Bytes<'a>(&'a [u8]);
/// # impl ErrorType for Bytes<'_> { type Error = End; }
/// impl Read<u8> for Bytes<'_> {
///     fn read(&mut self) -> nb::Result<u8, End> {
///         let (first, rest) = self.0.split_first().ok_or(nb::Error::Other(End))?;
///         self.0 = rest;
///         Ok(*first)
///     }
/// }
/// let file = include_bytes!("../../runtime/fuzz/seeds/mission_decode/airport.bin");
/// let mut preamble = vec![2];
/// preamble.extend((file.len() as u32).to_le_bytes());
/// preamble.extend(file);
/// let mut mission = Mission::EMPTY;
/// let vehicle = firmware::receive_preamble(&mut Bytes(&preamble), &mut mission).unwrap();
/// assert_eq!(vehicle, 2);
/// assert_eq!(mission.site.nodes.len(), 31);
/// ```
pub fn receive_preamble<L: serial::Read<u8>>(
    link: &mut L,
    mission: &mut Mission,
) -> Result<u8, PreambleError> {
    let mut next =
        || nb::block!(link.read()).map_err(|e| PreambleError::Link(serial::Error::kind(&e)));
    let vehicle = next()?;
    if usize::from(vehicle) >= runtime::world::MAX_VEHICLES {
        return Err(PreambleError::Vehicle);
    }
    let mut length = [0u8; 4];
    for byte in &mut length {
        *byte = next()?;
    }
    let length = usize::try_from(u32::from_le_bytes(length)).map_err(|_| PreambleError::TooLong)?;
    if length > MAX_FILE_LEN {
        return Err(PreambleError::TooLong);
    }
    mission.decode_from(length, next).map_err(|e| match e {
        ReadError::Source(e) => e,
        ReadError::Mission(e) => PreambleError::Mission(e),
    })?;
    Ok(vehicle)
}

/// Bytes of a controller's received-frame buffer: the COBS encoding of
/// the longest input frame of this build's capacities
/// ([`runtime::message::MAX_INPUT_LEN`]), decoded where it lies
/// ([`runtime::frame::unstuff_in_place`]). A longer frame cannot hold an
/// input this build can take: it overflows the buffer and is counted as a
/// bad frame, as it would fail to decode.
pub const RECEIVED_BYTES: usize = frame::encoded_len(MAX_INPUT_LEN);
/// Bytes of the buffer a controller encodes its output frame in: the raw
/// frame and its COBS encoding over it
/// ([`runtime::frame::encode_cobs_in_place`]), for the longest output.
pub const OUTPUT_BYTES: usize = frame::in_place_len(MAX_OUTPUT_LEN);

/// The frame buffers of a controller, kept apart from it so that a board
/// can place them in static memory with a constant initializer: the
/// received frame and the output frame, each as long as its longest frame.
pub struct Buffers {
    received: [u8; RECEIVED_BYTES],
    output: [u8; OUTPUT_BYTES],
}

impl Buffers {
    /// Zeroed buffers.
    pub const fn new() -> Self {
        Self {
            received: [0; RECEIVED_BYTES],
            output: [0; OUTPUT_BYTES],
        }
    }
}

impl Default for Buffers {
    fn default() -> Self {
        Self::new()
    }
}

/// The runtime on a board: link `L`, status pin `P`, clock `C`, delay `D`,
/// frame buffers borrowed for `'b`.
pub struct Controller<'b, M: Borrow<Mission>, L, P, C, D> {
    runtime: Runtime<M>,
    inbox: Receiver,
    corrections: Receiver,
    /// The step whose decided output is the frame in the output buffer
    /// (its encoded length), which a correction of that step keeps the
    /// changes of.
    answered: Option<(u16, usize)>,
    link: L,
    status: P,
    clock: C,
    delay: D,
    settings: Settings,
    buffers: &'b mut Buffers,
    length: usize,
    overflowed: bool,
    counters: Counters,
    part_ticks: [u64; PARTS],
    last_parts: [u32; PARTS],
}

/// A probe over the controller's clock: each part's ticks in one step.
struct PartClock<'a, C> {
    clock: &'a mut C,
    last: u32,
    ticks: [u32; PARTS],
}

impl<C: Clock> Probe for PartClock<'_, C> {
    fn done(&mut self, part: Part) {
        let now = self.clock.now();
        if let Some(ticks) = self.ticks.get_mut(part as usize) {
            *ticks = ticks.saturating_add(now.wrapping_sub(self.last));
        }
        self.last = now;
    }
}

impl<'b, M, L, P, C, D> Controller<'b, M, L, P, C, D>
where
    M: Borrow<Mission>,
    L: serial::Read<u8> + serial::Write<u8>,
    P: OutputPin,
    C: Clock,
    D: DelayNs,
{
    /// A controller for the vehicle of `options` holding `mission`.
    // Out of line (with `Runtime::new`): inlined into a board's boot, its
    // parts were built on the boot's stack beside the whole controller
    // (3.8 KB more at boot under QEMU).
    #[inline(never)]
    pub fn new(
        mission: M,
        weights: GruWeights,
        options: Options,
        settings: Settings,
        board: (L, P, C, D),
        buffers: &'b mut Buffers,
    ) -> Self {
        let (link, status, clock, delay) = board;
        Self {
            runtime: Runtime::new(mission, weights, options),
            inbox: Receiver::new(FrameKind::Input, options.vehicle),
            corrections: Receiver::new(FrameKind::Correction, options.vehicle),
            answered: None,
            link,
            status,
            clock,
            delay,
            settings,
            buffers,
            length: 0,
            overflowed: false,
            counters: Counters::default(),
            part_ticks: [0; PARTS],
            last_parts: [0; PARTS],
        }
    }

    /// The counts so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Clock ticks spent in each part of the decisions so far, summed over
    /// them, indexed by [`Part`] (`part as usize`). A decision that took the
    /// safe rule counts the parts it ran. The marks cost a clock read each.
    pub fn part_ticks(&self) -> [u64; PARTS] {
        self.part_ticks
    }

    /// Clock ticks of each part of the last decision.
    pub fn last_part_ticks(&self) -> [u32; PARTS] {
        self.last_parts
    }

    /// The runtime's cost estimate of the last decision.
    pub fn last_cost(&self) -> Cost {
        self.runtime.last_cost()
    }

    /// The board parts back (to check mocks, or to reuse the link).
    pub fn release(self) -> (L, P, C, D) {
        (self.link, self.status, self.clock, self.delay)
    }

    /// One step: wait for a frame until the deadline, decide, answer.
    pub fn step(&mut self) -> Result<Step, Fault> {
        let start = self.clock.now();
        // The one place of this step's input: the frame is decoded into it.
        let mut input = VehicleInput::empty();
        loop {
            match self.link.read() {
                Ok(0) => match self.take_frame(&mut input) {
                    Some(FrameKind::Correction) => {
                        if let Some(step) = self.correct(&input)? {
                            return Ok(step);
                        }
                    }
                    Some(_) => return self.decide(&input),
                    None => {}
                },
                Ok(byte) => self.push(byte),
                Err(nb::Error::WouldBlock) => {
                    if self.clock.now().wrapping_sub(start) >= self.settings.step_ticks {
                        return self.miss();
                    }
                    self.delay.delay_us(self.settings.poll_us);
                }
                Err(nb::Error::Other(e)) => {
                    return Err(Fault::Link(serial::Error::kind(&e)));
                }
            }
        }
    }

    fn push(&mut self, byte: u8) {
        match self.buffers.received.get_mut(self.length) {
            Some(slot) => {
                *slot = byte;
                self.length += 1;
            }
            None => self.overflowed = true,
        }
    }

    /// Decodes the frame in the receive buffer, an input or a correction,
    /// into `into`; its kind if it passed every check (if not, `into`
    /// must not be used).
    ///
    /// In place (`Receiver::receive_cobs_into`): the raw frame over its
    /// encoding, so no second frame buffer; and the input into `into`, for
    /// a decoded input returned by value was built on the stack and moved
    /// twice on its way here, three copies of 5 KB under the whole step.
    /// The kind read from the encoding (`frame::encoded_kind`) only routes
    /// the frame to its receiver, which checks everything.
    fn take_frame(&mut self, into: &mut VehicleInput) -> Option<FrameKind> {
        let length = core::mem::take(&mut self.length);
        if core::mem::take(&mut self.overflowed) {
            self.counters.bad_frames += 1;
            return None;
        }
        let encoded = self
            .buffers
            .received
            .get_mut(..length)
            .filter(|e| !e.is_empty())?;
        let kind = frame::encoded_kind(encoded);
        let receiver = match kind {
            Some(FrameKind::Correction) => &mut self.corrections,
            _ => &mut self.inbox,
        };
        let taken = receiver
            .receive_cobs_into(encoded, into)
            .map(|lost| (lost, kind));
        match taken {
            Ok((lost, kind)) => {
                self.counters.lost_frames = self.counters.lost_frames.saturating_add(lost);
                kind
            }
            Err(_) => {
                self.counters.bad_frames += 1;
                None
            }
        }
    }

    fn decide(&mut self, input: &VehicleInput) -> Result<Step, Fault> {
        let before = self.clock.now();
        let mut probe = PartClock {
            clock: &mut self.clock,
            last: before,
            ticks: [0; PARTS],
        };
        // The step merges its changes straight into the output it is
        // sent from (`step_into`): held once on this stack.
        let mut output = VehicleOutput::none(input.t);
        self.runtime.step_into(input, &mut probe, &mut output);
        let parts = probe.ticks;
        let ticks = self.account(parts, before);
        self.counters.decided += 1;
        if by_policy(&output) {
            self.counters.by_policy += 1;
        }
        self.answer(&output, FrameKind::Output, u32::from(output.t))?;
        Ok(Step::Decided {
            t: input.t,
            reason: output.reason,
            ticks,
        })
    }

    /// Decides the last input again as `input` corrects it, and answers
    /// by a corrected output carrying the correction's sequence number
    /// and the changes of the step's output as sent; `None` (a refused
    /// correction, counted as a bad frame) when it is not for the last
    /// step answered, or is invalid where that step's input was not.
    // Out of line: its output is not on the decisions' stack.
    #[inline(never)]
    fn correct(&mut self, input: &VehicleInput) -> Result<Option<Step>, Fault> {
        let Some((_, n)) = self.answered.filter(|(t, _)| *t == input.t) else {
            self.counters.bad_frames += 1;
            return Ok(None);
        };
        // The output as sent, decoded where it lies (the frame is gone).
        self.answered = None;
        let sent = self
            .buffers
            .output
            .get_mut(..n)
            .and_then(|frame| frame::unstuff_in_place(frame).ok())
            .and_then(|raw| frame::decode::<VehicleOutput>(raw).ok());
        let Some((_, mut output)) = sent else {
            self.counters.bad_frames += 1;
            return Ok(None);
        };
        let before = self.clock.now();
        let mut probe = PartClock {
            clock: &mut self.clock,
            last: before,
            ticks: [0; PARTS],
        };
        let corrected = self.runtime.correct_into(input, &mut probe, &mut output);
        let parts = probe.ticks;
        if corrected.is_err() {
            self.counters.bad_frames += 1;
            return Ok(None);
        }
        let ticks = self.account(parts, before);
        self.counters.corrected += 1;
        let seq = self.corrections.last_seq().unwrap_or(0);
        self.answer(&output, FrameKind::CorrectedOutput, seq)?;
        Ok(Some(Step::Corrected {
            t: input.t,
            reason: output.reason,
            ticks,
        }))
    }

    /// Answers with a decided `output`: the status line raised unless it
    /// is the policy's own, the output sent as a `kind` frame numbered
    /// `seq`, and kept (in the output buffer) for a correction of its step.
    fn answer(&mut self, output: &VehicleOutput, kind: FrameKind, seq: u32) -> Result<(), Fault> {
        self.set_status(!by_policy(output))?;
        let sent = self.send(output, kind, seq)?;
        self.answered = Some((output.t, sent));
        Ok(())
    }

    /// Keeps a decision's ticks per part; the ticks since `before`.
    fn account(&mut self, parts: [u32; PARTS], before: u32) -> u32 {
        self.last_parts = parts;
        for (total, ticks) in self.part_ticks.iter_mut().zip(parts) {
            *total = total.saturating_add(u64::from(ticks));
        }
        self.clock.now().wrapping_sub(before)
    }

    fn miss(&mut self) -> Result<Step, Fault> {
        let t = self.runtime.last_step().map_or(0, |t| t.saturating_add(1));
        self.counters.missed += 1;
        self.set_status(true)?;
        let output = self.runtime.missing(t);
        self.answered = None;
        self.send(&output, FrameKind::Output, u32::from(t))?;
        Ok(Step::Missed { t })
    }

    fn set_status(&mut self, raised: bool) -> Result<(), Fault> {
        let result = if raised {
            self.status.set_high()
        } else {
            self.status.set_low()
        };
        result.map_err(|_| Fault::StatusPin)
    }

    /// Sends `output` as a `kind` frame numbered `seq`; the frame's
    /// encoded length (it stays in the output buffer).
    fn send(&mut self, output: &VehicleOutput, kind: FrameKind, seq: u32) -> Result<usize, Fault> {
        let header = Header {
            kind,
            vehicle: self.runtime.options().vehicle,
            seq,
        };
        let sent = &mut self.buffers.output;
        let n = encode_cobs_in_place(header, output, sent).map_err(Fault::Encode)?;
        for byte in sent.iter().take(n) {
            nb::block!(self.link.write(*byte)).map_err(|e| Fault::Link(serial::Error::kind(&e)))?;
        }
        nb::block!(self.link.flush()).map_err(|e| Fault::Link(serial::Error::kind(&e)))?;
        Ok(n)
    }
}

/// Whether an output is the policy's own (not a safe rule's).
fn by_policy(output: &VehicleOutput) -> bool {
    matches!(
        output.reason,
        DecisionReason::Policy | DecisionReason::Delivering
    )
}

/// Board parts for a controller that runs as a host process (the
/// firmware's host build, a hardware-in-the-loop vehicle).
#[cfg(not(target_os = "none"))]
pub mod host {
    /// Microseconds since it was made, as the controller's clock.
    pub struct Micros(std::time::Instant);

    impl Micros {
        /// A clock starting at 0 now.
        pub fn new() -> Self {
            Self(std::time::Instant::now())
        }
    }

    impl Default for Micros {
        fn default() -> Self {
            Self::new()
        }
    }

    impl crate::Clock for Micros {
        fn now(&mut self) -> u32 {
            self.0.elapsed().as_micros() as u32
        }
    }

    /// The status line of a process: there is none to drive.
    pub struct NoStatusLine;

    impl embedded_hal::digital::ErrorType for NoStatusLine {
        type Error = core::convert::Infallible;
    }

    impl embedded_hal::digital::OutputPin for NoStatusLine {
        fn set_low(&mut self) -> Result<(), Self::Error> {
            Ok(())
        }
        fn set_high(&mut self) -> Result<(), Self::Error> {
            Ok(())
        }
    }
}
