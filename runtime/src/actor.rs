//! The actor: an int8 fully-connected ReLU network compiled from a TFLite
//! file by microflow, scoring every candidate row with shared weights in one
//! call (`[MAX_CANDIDATES, ACTOR_FEATURES]` in, `[MAX_CANDIDATES, 1]` out).
//!
//! The network is 16 -> 16 (ReLU) -> 16 (ReLU) -> 1. Its shapes are fixed by
//! the model file at compile time; a file of another shape does not compile.

use crate::candidates::{ACTOR_FEATURES, MAX_CANDIDATES};

mod network {
    #![allow(missing_docs, clippy::all)]
    include!(concat!(env!("OUT_DIR"), "/actor_model.rs"));
}

/// The model file, embedded so that a new model rebuilds the crate.
pub const ACTOR_MODEL: &[u8] = include_bytes!("../models/actor.tflite");

/// Where the compiled actor comes from: the description the trainer wrote
/// into the model file (`edei-actor kind=imitation|trained seed=... ...`).
pub const ACTOR_PROVENANCE: &str = env!("EDEI_ACTOR_PROVENANCE");

/// Hidden units of the actor's two hidden layers.
pub const ACTOR_HIDDEN: usize = 16;

/// Scores candidates with the compiled network.
#[derive(Clone, Copy, Debug, Default)]
pub struct Actor;

impl Actor {
    /// Multiply-adds per candidate row: 16 x 16 + 16 x 16 + 16.
    pub const MULTIPLY_ADDS: u32 =
        (ACTOR_FEATURES * ACTOR_HIDDEN + ACTOR_HIDDEN * ACTOR_HIDDEN + ACTOR_HIDDEN) as u32;

    /// The actor.
    pub const fn new() -> Self {
        Self
    }

    /// One score per candidate row (higher is better).
    pub fn scores(&self, rows: &[[f32; ACTOR_FEATURES]; MAX_CANDIDATES]) -> [f32; MAX_CANDIDATES] {
        let input = nalgebra::SMatrix::<f32, MAX_CANDIDATES, ACTOR_FEATURES>::from_fn(|i, j| {
            rows.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0)
        });
        let output = network::ActorNetwork::predict(input);
        core::array::from_fn(|i| output.get(i).copied().unwrap_or(f32::NEG_INFINITY))
    }
}
