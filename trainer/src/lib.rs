//! Trains and exports the weights the on-vehicle runtime holds.
//!
//! * [`imitate`]: the imitation weights shipped until trained ones exist;
//! * [`mlp`]: the small float network those fits use;
//! * [`tflite`]: the TensorFlow Lite writer the actor reaches the runtime by.

pub mod imitate;
pub mod mlp;
pub mod tflite;
