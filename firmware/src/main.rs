//! The vehicle controller binary.
//!
//! * On a Cortex-M4F (`thumbv7em-none-eabihf`): the QEMU board of
//!   `src/qemu.rs`, with its link on semihosting files. `cargo run --release`
//!   runs it in QEMU through the runner in `.cargo/config.toml`.
//! * On a host: the same controller on standard input and output, so a
//!   vehicle can be a process (`firmware MISSION VEHICLE < frames`).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
mod qemu;

#[cfg(not(target_os = "none"))]
mod host;

#[cfg(not(target_os = "none"))]
fn main() -> std::process::ExitCode {
    host::main()
}
