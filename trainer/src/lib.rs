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

/// A file that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct WriteError {
    /// The file.
    pub path: std::path::PathBuf,
    /// Why.
    pub source: std::io::Error,
}

/// Writes `bytes` to `path` through a temporary file beside it, synced to
/// disk before a rename: a reader, or a run killed at any moment, never
/// sees half a file.
pub fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> Result<(), WriteError> {
    use std::io::Write;
    let temp = path.with_extension("partial");
    std::fs::File::create(&temp)
        .and_then(|mut file| {
            file.write_all(bytes)?;
            file.sync_all()
        })
        .and_then(|()| std::fs::rename(&temp, path))
        .map_err(|source| WriteError {
            path: path.to_path_buf(),
            source,
        })
}

/// An error of the simulator (`sim-host`) as it came, whatever its type
/// (a message or an error value): its text is the simulator's.
#[derive(Debug)]
pub struct SimulatorError(Box<dyn std::error::Error + Send + Sync>);

impl SimulatorError {
    /// Wraps what a `sim_host` function returned as its error.
    pub fn new(error: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        Self(error.into())
    }
}

impl std::fmt::Display for SimulatorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for SimulatorError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

/// A name (of an algorithm, a teacher) that is none of the known ones.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown {kind} `{name}` ({})", known.join(", "))]
pub struct UnknownName {
    /// What was named (`algorithm`, `teacher`).
    pub kind: &'static str,
    /// The name given.
    pub name: String,
    /// The names known.
    pub known: Vec<&'static str>,
}
