//! The board: USART2 (PA2 transmit, PA3 receive, 921,600 baud, 8N1) as the
//! link, the DWT cycle counter (168 MHz) as the clock and the delay, and
//! PD14 (the red LED of the STM32F4DISCOVERY) as the status line.
//!
//! At boot it reads the preamble over USART2
//! ([`firmware::receive_preamble`]: the vehicle id, the mission file's
//! length, the mission file). A preamble that fails, or a mission that does
//! not decode, raises the status line, and the board waits for the next
//! one. Then it runs the same decision loop as under QEMU, one step per
//! input frame with a 100 ms deadline, until it is reset. A panic resets
//! the board.

use cortex_m::peripheral::{DWT, SCB};
use cortex_m_rt::entry;
use embedded_hal::delay::DelayNs;
use embedded_hal::digital::OutputPin;
use embedded_hal_nb::serial;
use firmware::{Buffers, Clock, Controller, Settings, receive_preamble};
use runtime::decision::Options;
use runtime::mission::Mission;
use runtime::weights::GruWeights;
use static_cell::ConstStaticCell;
use stm32f4xx_hal::dwt::DwtExt;
use stm32f4xx_hal::pac;
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::rcc::Config;

/// The external crystal of the STM32F4DISCOVERY (and of the Nucleo boards'
/// ST-LINK clock), and the core clock made from it.
const HSE_MHZ: u32 = 8;
const SYSCLK_MHZ: u32 = 168;
/// The step deadline: 100 ms of core cycles.
const STEP_TICKS: u32 = SYSCLK_MHZ * 100_000;
/// The link's rate (USART2 runs from the 42 MHz APB1 clock: 1.3% off).
const BAUD: u32 = 921_600;

/// The mission, decoded in place at boot.
static MISSION: ConstStaticCell<Mission> = ConstStaticCell::new(Mission::EMPTY);
/// The controller's frame buffers.
static BUFFERS: ConstStaticCell<Buffers> = ConstStaticCell::new(Buffers::new());

/// The DWT cycle counter: 32 bits at the core clock, wrapping every 25.6 s.
struct Cycles;

impl Clock for Cycles {
    fn now(&mut self) -> u32 {
        DWT::cycle_count()
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    SCB::sys_reset()
}

#[entry]
fn main() -> ! {
    let (Some(dp), Some(cp)) = (pac::Peripherals::take(), cortex_m::Peripherals::take()) else {
        SCB::sys_reset()
    };
    let mut rcc = dp
        .RCC
        .freeze(Config::hse(HSE_MHZ.MHz()).sysclk(SYSCLK_MHZ.MHz()));
    // Enables the cycle counter.
    let dwt = cp.DWT.constrain(cp.DCB, &rcc.clocks);
    let gpioa = dp.GPIOA.split(&mut rcc);
    let gpiod = dp.GPIOD.split(&mut rcc);
    let mut status = gpiod.pd14.into_push_pull_output();
    let Ok(mut link) = dp
        .USART2
        .serial((gpioa.pa2, gpioa.pa3), BAUD.bps(), &mut rcc)
    else {
        SCB::sys_reset()
    };

    let mission = MISSION.take();
    let vehicle = boot(&mut link, &mut status, mission);
    run(mission, vehicle, (link, status, Cycles, dwt.delay()))
}

/// Reads boot preambles until one holds a mission this build can take; the
/// vehicle's id. A function of its own, so that what loading the mission
/// holds on the stack (an edge list while a graph is built) is free again
/// when the steps run.
#[inline(never)]
fn boot<L: serial::Read<u8>, P: OutputPin>(
    link: &mut L,
    status: &mut P,
    mission: &mut Mission,
) -> u8 {
    loop {
        match receive_preamble(link, mission) {
            Ok(vehicle) => {
                let _ = status.set_low();
                return vehicle;
            }
            Err(_) => {
                let _ = status.set_high();
            }
        }
    }
}

/// The decision loop over the mission [`boot`] loaded, until reset.
#[inline(never)]
fn run<L, P, D>(mission: &'static Mission, vehicle: u8, board: (L, P, Cycles, D)) -> !
where
    L: serial::Read<u8> + serial::Write<u8>,
    P: OutputPin,
    D: DelayNs,
{
    let Ok(weights) = GruWeights::embedded() else {
        SCB::sys_reset()
    };
    let settings = Settings {
        step_ticks: STEP_TICKS,
        poll_us: 10,
    };
    let options = Options::deployed(vehicle);
    let buffers = BUFFERS.take();
    let mut controller = Controller::new(mission, weights, options, settings, board, buffers);
    loop {
        // A link error (overrun, noise, framing) loses bytes of a frame,
        // which then fails its checks and is counted: the loop goes on.
        let _ = controller.step();
    }
}
