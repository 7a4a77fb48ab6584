//! Hardware in the loop: the simulator drives each vehicle's runtime in its
//! own process over iceoryx2 shared memory, in lockstep, with a deadline per
//! vehicle per step (see `docs/HIL.md`).
//!
//! * [`transport`]: the services of a run and their payloads;
//! * [`serial`]: the same frames over a byte stream (the serial bridge);
//! * [`host`]: the simulator's side, a [`crate::policy::Policy`];
//! * [`vehicle`]: a vehicle process (the firmware's controller on the link);
//! * [`HilError`]: what can go wrong, at either end.

mod error;
pub mod host;
pub mod serial;
pub mod transport;
pub mod vehicle;

pub use error::HilError;
pub use host::{HilPolicy, HilSettings, VehicleStats};
