//! On-vehicle side of the EDEI system (emergency decision-making for emergent
//! incidents, after the P-MADDPG paper).
//!
//! This crate is `no_std` and allocates nothing: every collection has a fixed
//! capacity given by a documented constant in [`world`]. It is the one home of
//! the world types that a vehicle needs on board (nodes, the operation graph G,
//! the spread graph G', primary assignments, vehicle state) and of the
//! on-board computations of the paper:
//!
//! * [`spread`]: the spread probability g_ij = g_j(f_i(t)), the spread matrix
//!   G* and the superposed ignition probability P_j (Eq. Pj);
//! * [`features`]: the node vulnerability F_xi (Eq. 5-1);
//! * [`message`] and [`frame`]: what a vehicle receives and sends each step
//!   (Algorithm 1), in versioned, sequenced, CRC-protected frames;
//! * [`predictor`], [`belief`], [`candidates`] and [`actor`]: the int8 GRU,
//!   the team's belief about unseen incidents, the candidate rows and the
//!   int8 actor that scores them;
//! * [`decision`]: `Runtime::step`, the safe rule, the cost model and the
//!   step's budget in time; [`probe`]: where a step's time goes.
//!
//! The host simulator and the trainer use these same types and functions;
//! nothing here is copied elsewhere.
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// No panic on input: the runtime never unwraps, expects, indexes or panics
// (its tests may).
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::indexing_slicing,
        clippy::panic
    )
)]

pub mod activation;
pub mod actor;
pub mod belief;
pub mod candidates;
pub mod decision;
pub mod features;
pub mod float;
pub mod frame;
pub mod message;
pub mod mission;
pub mod predictor;
pub mod probe;
pub mod route;
pub mod spread;
pub mod weights;
pub mod world;

#[cfg(test)]
mod testing;

pub use world::{
    Action, ActionKind, AssetCategory, Assignment, AssignmentStatus, Cell, Node, NodeId, NodeState,
    OperationEdge, OperationGraph, Site, SpreadEdge, SpreadGraph, VehicleId, VehicleState,
    WorldError,
};
