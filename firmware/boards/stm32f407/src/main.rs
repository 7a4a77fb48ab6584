//! The vehicle controller on an STM32F407 (Cortex-M4F at 168 MHz,
//! `thumbv7em-none-eabihf`): the firmware's `Controller` with its link on
//! USART2, through stm32f4xx-hal (`src/board.rs`, built for the target
//! only).
//!
//! `cargo build --release -p firmware-stm32f407 --target
//! thumbv7em-none-eabihf` builds the ELF; flash it with the probe of your
//! board (this folder's README). Built for a host, the binary is a stub
//! that says so.
#![cfg_attr(target_os = "none", no_std, no_main)]
#![forbid(unsafe_code)]
#![cfg_attr(
    target_os = "none",
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::indexing_slicing,
        clippy::panic
    )
)]

#[cfg(target_os = "none")]
mod board;

#[cfg(not(target_os = "none"))]
fn main() -> std::process::ExitCode {
    eprintln!(
        "firmware-stm32f407 is a bare-metal board: build it with --target thumbv7em-none-eabihf"
    );
    std::process::ExitCode::from(2)
}
