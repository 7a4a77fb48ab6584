//! The board under QEMU (`-machine mps2-an386 -cpu cortex-m4`): the link is
//! a pair of host files over semihosting, the clock is SysTick, the status
//! line is LED 0 of the FPGA I/O block.
//!
//! Command line (semihosting arguments, after the program name):
//! `MISSION_FILE INPUT_FRAMES OUTPUT_FRAMES VEHICLE_ID`. At the end of the
//! input it prints the counts, the ticks per decision and the stack's
//! high-water mark, and exits with success; any fault exits with failure.
//! With `uart` as INPUT_FRAMES the frames go over UART0 instead (QEMU's
//! `-serial`), for a live peer such as `sim-host hil --serial`; it then runs
//! until QEMU is stopped. With `uart` as MISSION_FILE too, the vehicle id
//! and the mission come first over UART0, in the boot preamble of a board
//! without files (`firmware::receive_preamble`; `sim-host hil --serial
//! --preamble` sends it), and VEHICLE_ID is not read (give `-`).

use core::sync::atomic::{AtomicBool, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{ExceptionFrame, entry, exception};
use cortex_m_semihosting::{debug, hprintln, nr, syscall};
use embedded_hal_nb::serial;
use firmware::{Buffers, Clock, Controller, Settings, Step};
use runtime::decision::{Cost, Options};
use runtime::message::DecisionReason;
use runtime::mission::{Mission, ReadError};
use runtime::probe::{PARTS, Part};
use runtime::weights::GruWeights;

/// SysTick ticks per microsecond: QEMU clocks the mps2 SysTick at 25 MHz.
const TICKS_PER_US: u32 = 25;
/// The step deadline: 100 ms.
const STEP_TICKS: u32 = 100_000 * TICKS_PER_US;
/// Semihosting file chunk.
const CHUNK: usize = 128;

fn fail(message: &str) -> ! {
    hprintln!("firmware: {}", message);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}

#[exception]
unsafe fn HardFault(frame: &ExceptionFrame) -> ! {
    hprintln!("firmware: hard fault at pc {:#010x}", frame.pc());
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("firmware: panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}

/// A host file opened over semihosting.
struct HostFile(usize);

impl HostFile {
    fn open(name: &[u8], mode: usize) -> Option<Self> {
        let mut path = [0u8; 128];
        let head = path.get_mut(..name.len())?;
        head.copy_from_slice(name);
        // SAFETY: SYS_OPEN reads a NUL-terminated path of the given length.
        let fd = unsafe { syscall!(OPEN, path.as_ptr(), mode, name.len()) } as isize;
        (fd >= 0).then_some(Self(fd as usize))
    }

    /// Reads up to `buf.len()` bytes; returns how many were read.
    fn read(&self, buf: &mut [u8]) -> usize {
        // SAFETY: SYS_READ writes at most `buf.len()` bytes into `buf`.
        let left = unsafe { syscall!(READ, self.0, buf.as_mut_ptr(), buf.len()) };
        buf.len().saturating_sub(left)
    }

    /// The file's length in bytes (0 if the host cannot tell).
    fn length(&self) -> usize {
        // SAFETY: SYS_FLEN takes the handle and returns the length or -1.
        let length = unsafe { syscall!(FLEN, self.0) } as isize;
        usize::try_from(length).unwrap_or(0)
    }

    fn write(&self, buf: &[u8]) -> bool {
        // SAFETY: SYS_WRITE reads `buf.len()` bytes from `buf`.
        unsafe { syscall!(WRITE, self.0, buf.as_ptr(), buf.len()) == 0 }
    }
}

/// Why the semihosting link stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LinkError {
    /// The input file has ended.
    Closed,
    /// The output file could not be written.
    Write,
}

impl serial::Error for LinkError {
    fn kind(&self) -> serial::ErrorKind {
        serial::ErrorKind::Other
    }
}

/// A host file's bytes one at a time, read a chunk at a call.
struct FileReader {
    file: HostFile,
    chunk: [u8; CHUNK],
    at: usize,
    filled: usize,
    closed: bool,
}

impl FileReader {
    fn new(file: HostFile) -> Self {
        Self {
            file,
            chunk: [0; CHUNK],
            at: 0,
            filled: 0,
            closed: false,
        }
    }

    /// The next byte; `None` once the file has ended.
    fn next(&mut self) -> Option<u8> {
        if self.at == self.filled {
            if self.closed {
                return None;
            }
            self.filled = self.file.read(&mut self.chunk);
            self.at = 0;
            if self.filled == 0 {
                self.closed = true;
                return None;
            }
        }
        let byte = self.chunk.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        Some(byte)
    }
}

/// Input frames from one host file, output frames to another.
struct FileLink {
    input: FileReader,
    output: HostFile,
    written: [u8; CHUNK],
    pending: usize,
}

impl serial::ErrorType for FileLink {
    type Error = LinkError;
}

impl serial::Read<u8> for FileLink {
    fn read(&mut self) -> nb::Result<u8, LinkError> {
        self.input.next().ok_or(nb::Error::Other(LinkError::Closed))
    }
}

impl serial::Write<u8> for FileLink {
    fn write(&mut self, word: u8) -> nb::Result<(), LinkError> {
        if self.pending == CHUNK {
            serial::Write::flush(self)?;
        }
        if let Some(slot) = self.written.get_mut(self.pending) {
            *slot = word;
            self.pending += 1;
        }
        Ok(())
    }

    fn flush(&mut self) -> nb::Result<(), LinkError> {
        let chunk = self.written.get(..self.pending).unwrap_or(&[]);
        if !self.output.write(chunk) {
            return Err(nb::Error::Other(LinkError::Write));
        }
        self.pending = 0;
        Ok(())
    }
}

/// UART0 of the mps2 (CMSDK APB UART at `0x4000_4000`), polled.
struct Uart0;

impl Uart0 {
    const BASE: usize = 0x4000_4000;
    const DATA: *mut u32 = Self::BASE as *mut u32;
    const STATE: *mut u32 = (Self::BASE + 0x04) as *mut u32;
    const CTRL: *mut u32 = (Self::BASE + 0x08) as *mut u32;
    const BAUDDIV: *mut u32 = (Self::BASE + 0x10) as *mut u32;

    /// Enables transmit and receive.
    fn new() -> Self {
        // SAFETY: plain read-write registers of the UART.
        unsafe {
            core::ptr::write_volatile(Self::BAUDDIV, 16);
            core::ptr::write_volatile(Self::CTRL, 0b11);
        }
        Self
    }

    fn state() -> u32 {
        // SAFETY: as above.
        unsafe { core::ptr::read_volatile(Self::STATE) }
    }
}

/// The frame link: host files over semihosting (replay), or UART0 (a live
/// peer, such as `sim-host hil --serial`).
// One link per controller, in static memory: no point boxing the larger one.
#[allow(clippy::large_enum_variant)]
enum Link {
    Files(FileLink),
    Uart(Uart0),
}

impl serial::ErrorType for Link {
    type Error = LinkError;
}

impl serial::Read<u8> for Link {
    fn read(&mut self) -> nb::Result<u8, LinkError> {
        match self {
            Link::Files(files) => serial::Read::read(files),
            Link::Uart(_) => {
                if Uart0::state() & 0b10 == 0 {
                    return Err(nb::Error::WouldBlock);
                }
                // SAFETY: reading DATA takes the received byte.
                Ok(unsafe { core::ptr::read_volatile(Uart0::DATA) } as u8)
            }
        }
    }
}

impl serial::Write<u8> for Link {
    fn write(&mut self, word: u8) -> nb::Result<(), LinkError> {
        match self {
            Link::Files(files) => serial::Write::write(files, word),
            Link::Uart(_) => {
                if Uart0::state() & 0b01 != 0 {
                    return Err(nb::Error::WouldBlock);
                }
                // SAFETY: writing DATA sends the byte.
                unsafe { core::ptr::write_volatile(Uart0::DATA, u32::from(word)) };
                Ok(())
            }
        }
    }

    fn flush(&mut self) -> nb::Result<(), LinkError> {
        match self {
            Link::Files(files) => serial::Write::flush(files),
            Link::Uart(_) => Ok(()),
        }
    }
}

/// SysTick as a 32-bit tick counter (25 MHz; the 24-bit hardware counter's
/// wraps are counted, so it must be read at least every 0.67 s).
struct SysTickClock {
    last: u32,
    high: u32,
}

impl SysTickClock {
    const fn new() -> Self {
        Self { last: 0, high: 0 }
    }
}

impl Clock for SysTickClock {
    fn now(&mut self) -> u32 {
        let elapsed = 0x00FF_FFFF - cortex_m::peripheral::SYST::get_current();
        if elapsed < self.last {
            self.high = self.high.wrapping_add(1 << 24);
        }
        self.last = elapsed;
        self.high.wrapping_add(elapsed)
    }
}

/// Busy-waits on SysTick.
struct SpinDelay(SysTickClock);

impl embedded_hal::delay::DelayNs for SpinDelay {
    fn delay_ns(&mut self, ns: u32) {
        let ticks = (ns / 1000).saturating_mul(TICKS_PER_US).max(1);
        let start = self.0.now();
        while self.0.now().wrapping_sub(start) < ticks {}
    }
}

/// LED 0 of the mps2 FPGA I/O block (`0x4002_8000`).
struct Led0;

impl embedded_hal::digital::ErrorType for Led0 {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::OutputPin for Led0 {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        // SAFETY: the FPGAIO LED register is a plain read-write register.
        unsafe { core::ptr::write_volatile(0x4002_8000 as *mut u32, 0) };
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        // SAFETY: as above.
        unsafe { core::ptr::write_volatile(0x4002_8000 as *mut u32, 1) };
        Ok(())
    }
}

/// The words of the semihosting command line.
fn command_line(buf: &mut [u8; 256]) -> usize {
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE writes at most `buf.len()` bytes and the length back into `block`.
    let status =
        unsafe { cortex_m_semihosting::syscall1(nr::GET_CMDLINE, block.as_mut_ptr() as usize) };
    if status != 0 {
        return 0;
    }
    // SAFETY: the host wrote the length into the block.
    unsafe { core::ptr::read_volatile(&block[1]) }.min(buf.len())
}

/// Bytes of stack used so far: the painted words the stack has overwritten.
fn stack_high_water() -> usize {
    unsafe extern "C" {
        static _stack_start: u32;
        static _stack_end: u32;
    }
    let (low, high) = (&raw const _stack_end, &raw const _stack_start);
    let mut p = low;
    // SAFETY: every word between the two linker symbols is RAM of the stack.
    while p < high && unsafe { p.read_volatile() } == cortex_m_rt::STACK_PAINT_VALUE {
        p = unsafe { p.add(1) };
    }
    high as usize - p as usize
}

/// Paints the free stack below the current frame again, so that
/// [`stack_high_water`] afterwards measures what the steps use, apart from
/// the boot.
#[inline(never)]
fn repaint_free_stack() {
    unsafe extern "C" {
        static _stack_end: u32;
    }
    let low = &raw const _stack_end as *mut u32;
    let top = (cortex_m::register::msp::read() as usize).saturating_sub(256) as *mut u32;
    let mut p = low;
    while p < top {
        // SAFETY: words below the live frames (with a 256-byte margin) are unused stack.
        unsafe {
            p.write_volatile(cortex_m_rt::STACK_PAINT_VALUE);
            p = p.add(1);
        }
    }
}

/// The board as the controller sees it.
type Board =
    Controller<'static, &'static Mission, &'static mut Link, Led0, SysTickClock, SpinDelay>;

/// The mission, decoded in place at boot.
static mut MISSION: Mission = Mission::EMPTY;
/// Whether to print every decision's parts (`samples` on the command line):
/// the data the cost model is calibrated on.
static SAMPLES: AtomicBool = AtomicBool::new(false);
/// The controller's frame buffers.
static mut BUFFERS: Buffers = Buffers::new();
/// The link, opened at boot (the boot preamble comes over it) and lent to
/// the controller: in place, not returned from boot through main's frame.
static mut LINK: Option<Link> = None;

/// The command line's words.
struct Arguments<'a> {
    mission: &'a [u8],
    input: &'a [u8],
    output: &'a [u8],
    vehicle: &'a [u8],
    options: Options,
}

const USAGE: &str = "usage: MISSION_FILE INPUT_FRAMES OUTPUT_FRAMES VEHICLE_ID [budget=N|budget=US@IPUS] [samples] (semihosting arguments; uart as MISSION_FILE takes the boot preamble over UART0)";

impl<'a> Arguments<'a> {
    /// The words of `line` (the program's name first); the options' vehicle
    /// is set once the vehicle is known.
    fn parse(line: &'a [u8]) -> Self {
        let mut words = line.split(|b| *b == b' ').filter(|w| !w.is_empty());
        let _program = words.next();
        let (Some(mission), Some(input), Some(output), Some(vehicle)) =
            (words.next(), words.next(), words.next(), words.next())
        else {
            fail(USAGE)
        };
        let mut options = Options::deployed(0);
        for word in words {
            if word == b"samples" {
                SAMPLES.store(true, Ordering::Relaxed);
            } else {
                options.budget = firmware::budget(word).unwrap_or_else(|e| fail(e.message()));
            }
        }
        Self {
            mission,
            input,
            output,
            vehicle,
            options,
        }
    }

    /// Whether the vehicle id and the mission come in the boot preamble.
    fn preamble(&self) -> bool {
        self.mission == b"uart"
    }
}

/// The link the command line names: UART0, or the input and output files.
fn open_link(args: &Arguments<'_>) -> Link {
    if args.input == b"uart" {
        return Link::Uart(Uart0::new());
    }
    if args.preamble() {
        fail("a mission over uart needs uart as INPUT_FRAMES too")
    }
    let (Some(input), Some(output)) = (
        HostFile::open(args.input, nr::open::R_BINARY),
        HostFile::open(args.output, nr::open::W_TRUNC_BINARY),
    ) else {
        fail("cannot open the frame files")
    };
    Link::Files(FileLink {
        input: FileReader::new(input),
        output,
        written: [0; CHUNK],
        pending: 0,
    })
}

/// Loads the mission into `mission` as its bytes arrive
/// ([`Mission::decode_from`]: no buffer holds the file) and returns the
/// vehicle id: from the boot preamble on `link`, or from the command line
/// and the mission file. Stops the firmware with a failure if either is bad.
fn load_mission(args: &Arguments<'_>, link: &mut Link, mission: &mut Mission) -> u8 {
    if args.preamble() {
        return firmware::receive_preamble(link, mission).unwrap_or_else(|e| {
            hprintln!("firmware: boot preamble: {}", e);
            fail("bad boot preamble")
        });
    }
    let vehicle = firmware::vehicle_id(args.vehicle).unwrap_or_else(|e| fail(e.message()));
    let Some(file) = HostFile::open(args.mission, nr::open::R_BINARY) else {
        fail("cannot open the mission file")
    };
    let length = file.length();
    let mut reader = FileReader::new(file);
    if let Err(e) = mission.decode_from(length, || reader.next().ok_or(FileEnded)) {
        match e {
            ReadError::Mission(e) => hprintln!("firmware: mission file: {}", e),
            ReadError::Source(FileEnded) => hprintln!("firmware: the mission file ended early"),
        }
        fail("bad mission file")
    }
    vehicle
}

/// A host file that ended before its length.
struct FileEnded;

/// Starts SysTick, free running from the core clock.
fn start_clock() {
    let Some(mut core) = cortex_m::Peripherals::take() else {
        fail("peripherals taken twice")
    };
    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(0x00FF_FFFF);
    core.SYST.clear_current();
    core.SYST.enable_counter();
}

/// Reads the command line and the mission: the link and the options (with
/// the vehicle's id). A function of its own, before the controller is made
/// ([`make_controller`]), so that what loading the mission holds on the
/// stack (an edge list while a graph is built) is free again after.
#[inline(never)]
fn boot() -> (&'static mut Link, Options) {
    start_clock();
    let mut line = [0u8; 256];
    let n = command_line(&mut line);
    let mut args = Arguments::parse(line.get(..n).unwrap_or(&[]));
    let slot = &raw mut LINK;
    // SAFETY: `boot` runs once; nothing else refers to LINK.
    let link = unsafe { (*slot).insert(open_link(&args)) };
    let slot = &raw mut MISSION;
    // SAFETY: `boot` runs once, before anything else refers to MISSION.
    let mission: &'static mut Mission = unsafe { &mut *slot };
    args.options.vehicle = load_mission(&args, link, mission);
    (link, args.options)
}

/// The controller over the mission [`boot`] loaded, built in the caller's
/// place (a function of its own, so that its temporaries do not stay on
/// the stack while the steps run).
#[inline(never)]
fn make_controller(link: &'static mut Link, options: Options) -> Board {
    let slot = &raw const MISSION;
    // SAFETY: from here on MISSION is only read.
    let mission: &'static Mission = unsafe { &*slot };
    let weights = GruWeights::embedded().unwrap_or_else(|_| fail("bad embedded predictor weights"));
    let settings = Settings {
        step_ticks: STEP_TICKS,
        poll_us: 10,
    };
    let buffers = &raw mut BUFFERS;
    // SAFETY: this runs once; nothing else refers to BUFFERS.
    let buffers = unsafe { &mut *buffers };
    Controller::new(
        mission,
        weights,
        options,
        settings,
        (
            link,
            Led0,
            SysTickClock::new(),
            SpinDelay(SysTickClock::new()),
        ),
        buffers,
    )
}

/// The cost model against the measured decisions: how many took more
/// instructions than it bounds them by, and per part the largest measured
/// instructions per operation (in sixteenths) and instructions.
struct CostCheck {
    per_million: u32,
    decisions: u32,
    over: u32,
    worst_ratio_per_mille: u64,
    per_op: [u64; PARTS],
    most: [u64; PARTS],
}

impl CostCheck {
    fn new(per_million: u32) -> Self {
        Self {
            per_million: per_million.max(1),
            decisions: 0,
            over: 0,
            worst_ratio_per_mille: 0,
            per_op: [0; PARTS],
            most: [0; PARTS],
        }
    }

    fn instructions(&self, ticks: u32) -> u64 {
        u64::from(ticks) * 1_000_000 / u64::from(self.per_million)
    }

    fn add(&mut self, ticks: u32, reason: DecisionReason, cost: &Cost, parts: &[u32; PARTS]) {
        let bound = u64::from(match reason {
            DecisionReason::OverBudget => cost.safe_instructions(),
            _ => cost.instructions(),
        });
        let measured = self.instructions(ticks);
        self.decisions += 1;
        if measured > bound {
            self.over += 1;
        }
        self.worst_ratio_per_mille = self
            .worst_ratio_per_mille
            .max(measured * 1000 / bound.max(1));
        for (i, part) in Part::ALL.iter().enumerate() {
            let spent = self.instructions(parts[i]);
            let ops = u64::from(cost.part(*part));
            if ops > 0 {
                self.per_op[i] = self.per_op[i].max((spent * 16).div_ceil(ops));
            }
            self.most[i] = self.most[i].max(spent);
            if SAMPLES.load(Ordering::Relaxed) {
                hprintln!("cost-sample {} {} {}", part.name(), ops, spent);
            }
        }
    }

    fn print(&self) {
        hprintln!(
            "cost-model decisions {} over {} worst-per-mille {}",
            self.decisions,
            self.over,
            self.worst_ratio_per_mille
        );
        for (i, part) in Part::ALL.iter().enumerate() {
            hprintln!(
                "cost-part {} sixteenths-per-op {} most {}",
                part.name(),
                self.per_op[i],
                self.most[i]
            );
        }
    }
}

#[entry]
fn main() -> ! {
    let (link, options) = boot();
    // In main's frame, which lasts as long as the firmware runs: built there
    // by `make_controller` itself. Written into a static it was built on the
    // boot's stack first and copied (12 KB more stack at boot).
    let mut controller = make_controller(link, options);
    let controller = &mut controller;
    // Calibration: `delay(n)` runs 2 (n + 1) instructions (`subs`, `bne`).
    let mut clock = SysTickClock::new();
    let before = clock.now();
    cortex_m::asm::delay(499_999);
    let per_million = clock.now().wrapping_sub(before);
    let boot_stack = stack_high_water();
    repaint_free_stack();
    let (mut count, mut total, mut least, mut most) = (0u32, 0u64, u32::MAX, 0u32);
    let mut model = CostCheck::new(per_million);
    loop {
        match controller.step() {
            Ok(Step::Decided { ticks, reason, .. }) => {
                count += 1;
                total += u64::from(ticks);
                least = least.min(ticks);
                most = most.max(ticks);
                model.add(
                    ticks,
                    reason,
                    &controller.last_cost(),
                    &controller.last_part_ticks(),
                );
            }
            Ok(Step::Corrected { .. } | Step::Missed { .. }) => {}
            Err(_) => break,
        }
    }
    let c = controller.counters();
    hprintln!(
        "decided {} policy {} missed {} bad-frames {} lost-frames {}",
        c.decided,
        c.by_policy,
        c.missed,
        c.bad_frames,
        c.lost_frames
    );
    if count > 0 {
        hprintln!(
            "ticks-per-decision min {} mean {} max {}",
            least,
            total / u64::from(count),
            most
        );
    }
    if count > 0 {
        let parts = controller.part_ticks();
        for (part, total) in Part::ALL.iter().zip(parts) {
            hprintln!(
                "ticks-per-part {} {}",
                part.name(),
                total / u64::from(count)
            );
        }
    }
    model.print();
    hprintln!("ticks-per-million-instructions {}", per_million);
    hprintln!(
        "stack-high-water boot {} steps {}",
        boot_stack,
        stack_high_water()
    );
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        cortex_m::asm::bkpt();
    }
}
