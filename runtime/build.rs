//! Compiles the actor networks in `models/actor.tflite` (P-MADDPG) and
//! `models/actor-maddpg.tflite` (MADDPG) into the crate.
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
    println!("cargo:rerun-if-changed=models/gru.bin");
    let mut source = String::new();
    for (file, network, variable) in [
        ("actor.tflite", "ActorNetwork", "EDEI_ACTOR_PROVENANCE"),
        (
            "actor-maddpg.tflite",
            "MaddpgNetwork",
            "EDEI_MADDPG_ACTOR_PROVENANCE",
        ),
    ] {
        let model = manifest.join("models").join(file);
        println!("cargo:rerun-if-changed={}", model.display());
        let bytes = fs::read(&model).unwrap_or_default();
        println!("cargo:rustc-env={variable}={}", provenance(&bytes));
        let model = model.canonicalize().unwrap_or_else(|e| {
            panic!(
                "the actor model {} is missing ({e}); `trainer imitate` or scripts/reproduce.sh writes it",
                model.display()
            )
        });
        let path = model.to_str().expect("the model path is UTF-8");
        source.push_str(&format!(
            "/// The actor network compiled from `models/{file}` by microflow.\n\
             #[microflow::model({path:?})]\n\
             pub struct {network};\n"
        ));
    }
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
