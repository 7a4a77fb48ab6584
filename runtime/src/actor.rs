//! The actor: an int8 fully-connected ReLU network compiled from a TFLite
//! file by microflow, scoring every candidate row with shared weights in one
//! call (`[MAX_CANDIDATES, ACTOR_FEATURES]` in, `[MAX_CANDIDATES, 1]` out).
//!
//! The network is 16 -> 16 (ReLU) -> 16 (ReLU) -> 1. Its shapes are fixed by
//! the model file at compile time; a file of another shape does not compile.
//! Two trained actors are compiled in (a few hundred bytes of weights each):
//! the P-MADDPG actor (`models/actor.tflite`, the deployed one) and the
//! MADDPG actor (`models/actor-maddpg.tflite`), chosen by [`ActorModel`].

use crate::candidates::{ACTOR_FEATURES, MAX_CANDIDATES};

mod network {
    #![allow(missing_docs, clippy::all)]
    include!(concat!(env!("OUT_DIR"), "/actor_model.rs"));
}

/// The model file, embedded so that a new model rebuilds the crate.
pub const ACTOR_MODEL: &[u8] = include_bytes!("../models/actor.tflite");

/// The MADDPG actor's model file.
pub const MADDPG_ACTOR_MODEL: &[u8] = include_bytes!("../models/actor-maddpg.tflite");

/// Where the compiled actor comes from: the description the trainer wrote
/// into the model file (`edei-actor kind=imitation|trained seed=... ...`).
pub const ACTOR_PROVENANCE: &str = env!("EDEI_ACTOR_PROVENANCE");

/// Where the compiled MADDPG actor comes from.
pub const MADDPG_ACTOR_PROVENANCE: &str = env!("EDEI_MADDPG_ACTOR_PROVENANCE");

/// Which compiled actor scores the candidates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ActorModel {
    /// The P-MADDPG actor (`models/actor.tflite`), trained with the
    /// predictor's features: the deployed one.
    #[default]
    PMaddpg,
    /// The MADDPG actor (`models/actor-maddpg.tflite`), trained without them.
    Maddpg,
}

impl ActorModel {
    /// The provenance of the model file.
    pub const fn provenance(self) -> &'static str {
        match self {
            Self::PMaddpg => ACTOR_PROVENANCE,
            Self::Maddpg => MADDPG_ACTOR_PROVENANCE,
        }
    }
}

/// Hidden units of the actor's two hidden layers.
pub const ACTOR_HIDDEN: usize = 16;

/// The actor's layer widths, input to output (ReLU after the hidden ones):
/// the shape every trained or fitted actor file must have.
pub const ACTOR_SIZES: [usize; 4] = [ACTOR_FEATURES, ACTOR_HIDDEN, ACTOR_HIDDEN, 1];

/// Scores candidates with one of the compiled networks.
#[derive(Clone, Copy, Debug, Default)]
pub struct Actor {
    model: ActorModel,
}

impl Actor {
    /// Multiply-adds per candidate row: 16 x 16 + 16 x 16 + 16.
    pub const MULTIPLY_ADDS: u32 =
        (ACTOR_FEATURES * ACTOR_HIDDEN + ACTOR_HIDDEN * ACTOR_HIDDEN + ACTOR_HIDDEN) as u32;

    /// The actor with the given compiled model.
    pub const fn new(model: ActorModel) -> Self {
        Self { model }
    }

    /// The compiled model it uses.
    pub const fn model(&self) -> ActorModel {
        self.model
    }

    /// One score per candidate row (higher is better).
    pub fn scores(&self, rows: &[[f32; ACTOR_FEATURES]; MAX_CANDIDATES]) -> [f32; MAX_CANDIDATES] {
        let input = nalgebra::SMatrix::<f32, MAX_CANDIDATES, ACTOR_FEATURES>::from_fn(|i, j| {
            rows.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0)
        });
        let output = match self.model {
            ActorModel::PMaddpg => network::ActorNetwork::predict(input),
            ActorModel::Maddpg => network::MaddpgNetwork::predict(input),
        };
        core::array::from_fn(|i| output.get(i).copied().unwrap_or(f32::NEG_INFINITY))
    }
}
