//! Host simulator of the EDEI problem of the P-MADDPG paper: the site and its
//! spreading incidents, the paper's three scenarios as data, baseline
//! policies, the paper's metrics, and rendering.
//!
//! The world types and on-board computations come from the `runtime` crate;
//! this crate adds what only the host needs: dynamics, scenario files,
//! shortest paths, policies and reports.

pub mod builtin;
pub mod calibrate;
pub mod draws;
pub mod episode;
#[cfg(feature = "hil")]
pub mod hil;
pub mod link;
pub mod metrics;
pub mod observation;
pub mod paper;
pub mod paths;
pub mod policy;
pub mod prediction;
pub mod record;
pub mod render;
pub mod report;
pub mod run;
pub mod scenario;

pub use episode::{Episode, Event, EventKind};
pub use observation::Observation;
pub use scenario::Scenario;
