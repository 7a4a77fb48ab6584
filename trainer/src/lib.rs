//! Trains and exports the weights the on-vehicle runtime holds.
//!
//! * [`commands`]: the MADDPG / P-MADDPG subcommands (train, export, eval);
//! * [`imitate`]: the imitation weights shipped until trained ones exist;
//! * [`mlp`]: the small float network those fits use;
//! * [`predictor`]: training the GRU incident predictor with burn;
//! * [`marl`]: MADDPG and P-MADDPG training of the actor;
//! * [`team`]: the vehicles' runtimes with the actor replaced by a chooser;
//! * [`tflite`]: the TensorFlow Lite writer the actor reaches the runtime by.

pub mod commands;
pub mod imitate;
pub mod marl;
pub mod mlp;
pub mod predictor;
pub mod team;
pub mod tflite;
