//! The vehicle controller on QEMU's mps2-an386 board (Cortex-M4F,
//! `thumbv7em-none-eabihf`): the firmware's `Controller` with its link on
//! semihosting files or UART0 (`src/board.rs`, built for the target only).
//!
//! `cargo run --release -p firmware-mps2-an386 --target
//! thumbv7em-none-eabihf` builds it and runs it in QEMU through this
//! folder's `run` script. Built for a host, the binary is a stub that says
//! so (the host process is the `firmware` crate's own binary).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
mod board;

#[cfg(not(target_os = "none"))]
fn main() -> std::process::ExitCode {
    eprintln!(
        "firmware-mps2-an386 is a bare-metal board: build it with --target thumbv7em-none-eabihf"
    );
    std::process::ExitCode::from(2)
}
