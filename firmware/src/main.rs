//! The controller as a host process: frames on standard input and output,
//! so that a vehicle can be a process (`firmware MISSION VEHICLE < frames`).
//!
//! The bare-metal builds are the boards, each a crate of its own under
//! `firmware/boards/` (`firmware-mps2-an386`: QEMU; `firmware-stm32f407`);
//! for such a target only the library builds (`cargo build -p firmware
//! --lib --target thumbv7em-none-eabihf`).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
compile_error!(
    "the firmware crate's binary is the host process: for a board, build its crate (firmware/boards/<board>), or the library alone (--lib)"
);

#[cfg(not(target_os = "none"))]
mod host;

#[cfg(not(target_os = "none"))]
fn main() -> std::process::ExitCode {
    host::main()
}
