//! Trains and exports the weights the on-vehicle runtime holds.
//!
//! * [`imitate`]: the imitation weights shipped until trained ones exist;
//! * [`mlp`]: the small float network those fits use;
//! * [`predictor`]: training the GRU incident predictor with burn;
//! * [`tflite`]: the TensorFlow Lite writer the actor reaches the runtime by.

pub mod imitate;
pub mod mlp;
pub mod predictor;
pub mod tflite;
