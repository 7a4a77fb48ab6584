//! Sets `cfg(dsp)` on targets with the Armv7E-M DSP extension (the
//! Cortex-M4 and M7, `thumbv7em-*`), where the functions are single
//! instructions, and `cfg(fpu)` on those of them with the floating-point
//! unit (`thumbv7em-none-eabihf`); elsewhere they are the portable twins.
fn main() {
    println!("cargo::rustc-check-cfg=cfg(dsp)");
    println!("cargo::rustc-check-cfg=cfg(fpu)");
    println!("cargo::rerun-if-env-changed=TARGET");
    let target = std::env::var("TARGET").unwrap_or_default();
    if target.starts_with("thumbv7em-") {
        println!("cargo::rustc-cfg=dsp");
        // The hard-float targets have the single-precision FPU (FPv4-SP
        // on the Cortex-M4F).
        if target.ends_with("eabihf") {
            println!("cargo::rustc-cfg=fpu");
        }
    }
}
