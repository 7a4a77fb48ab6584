//! Compiles the actor network in `models/actor.tflite` into the crate.
//!
//! microflow's `#[microflow::model("...")]` reads the file relative to rustc's
//! working directory and does not ask cargo to rebuild when the file changes,
//! so this script writes the attribute with the file's absolute path (into
//! OUT_DIR, never into the source tree) and asks for a rebuild when the
//! model changes.

use std::path::PathBuf;
use std::{env, fs};

fn main() {
    let manifest =
        PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let model = manifest.join("models").join("actor.tflite");
    println!("cargo:rerun-if-changed={}", model.display());
    println!("cargo:rerun-if-changed=models/gru.bin");
    let bytes = fs::read(&model).unwrap_or_default();
    println!(
        "cargo:rustc-env=EDEI_ACTOR_PROVENANCE={}",
        provenance(&bytes)
    );
    let model = model.canonicalize().unwrap_or_else(|e| {
        panic!(
            "the actor model {} is missing ({e}); `trainer imitate` writes it",
            model.display()
        )
    });
    let path = model.to_str().expect("the model path is UTF-8");
    let source = format!(
        "/// The actor network compiled from `models/actor.tflite` by microflow.\n\
         #[microflow::model({path:?})]\n\
         pub struct ActorNetwork;\n"
    );
    let out =
        PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("actor_model.rs");
    fs::write(out, source).expect("OUT_DIR is writable");
}

/// The description string the trainer writes into the model
/// (`edei-actor kind=... seed=...`), or a note that there is none.
fn provenance(bytes: &[u8]) -> String {
    let marker = b"edei-actor";
    let Some(start) = bytes.windows(marker.len()).position(|w| w == marker) else {
        return "unknown (the model carries no edei-actor description)".to_string();
    };
    let end = bytes[start..]
        .iter()
        .position(|b| *b == 0)
        .map_or(bytes.len(), |n| start + n);
    String::from_utf8_lossy(&bytes[start..end]).replace(['\n', '\r'], " ")
}
