//! Trains and exports the weights the on-vehicle runtime holds.
//!
//! * [`commands`]: the MADDPG / P-MADDPG subcommands (train, export, eval);
//! * [`dagger`]: warm starts fitted to a teacher in the actor's own states;
//! * [`imitate`]: the imitation weights shipped until trained ones exist;
//! * [`mlp`]: the small float network those fits use;
//! * [`predictor`]: training the GRU incident predictor with burn;
//! * [`seeds`]: the first seed of every kind of episode;
//! * [`marl`]: MADDPG and P-MADDPG training of the actor;
//! * [`tensors`]: vectors to burn tensors and back;
//! * [`team`]: the vehicles' runtimes with the actor replaced by a chooser;
//! * [`tflite`]: the TensorFlow Lite reader and writer the actor reaches the
//!   runtime by (the `tflite-mlp` crate).

pub mod commands;
pub mod dagger;
pub mod imitate;
pub mod marl;
pub mod mlp;
pub mod predictor;
pub mod seeds;
pub mod team;
pub mod tensors;
pub use tflite_mlp as tflite;

/// Writes `bytes` to `path` through a temporary file beside it, synced to
/// disk before a rename: a reader, or a run killed at any moment, never
/// sees half a file.
pub fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> Result<(), String> {
    use std::io::Write;
    let temp = path.with_extension("partial");
    std::fs::File::create(&temp)
        .and_then(|mut file| {
            file.write_all(bytes)?;
            file.sync_all()
        })
        .and_then(|()| std::fs::rename(&temp, path))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}
