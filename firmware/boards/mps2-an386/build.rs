//! For the target (`thumbv7em-none-eabihf`): puts this board's `memory.x`
//! where the linker finds it and links with cortex-m-rt's `link.x`. The host
//! build (a stub) needs neither.
fn main() {
    let out = std::path::PathBuf::from(std::env::var_os("OUT_DIR").unwrap_or_default());
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("none") {
        let _ = std::fs::copy("memory.x", out.join("memory.x"));
        println!("cargo:rustc-link-search={}", out.display());
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
        println!("cargo:rustc-link-arg-examples=-Tlink.x");
    }
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
}
