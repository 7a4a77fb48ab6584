//! MADDPG and P-MADDPG for the runtime's candidate actions.
//!
//! * [`rollout`]: episodes driven by the actor through the runtime's own
//!   step preparation, recorded as transitions;
//! * [`replay`]: the replay buffer;
//! * [`learner`]: the actor, the centralised critic, their targets and the
//!   updates, in burn;
//! * [`train`]: the loop, checkpoints and curves;
//! * [`files`]: the float actor file, warm starts and curve plots;
//! * [`policy`]: a trained actor as a simulator policy, float or int8.

pub mod files;
pub mod learner;
pub mod policy;
pub mod replay;
pub mod rollout;
pub mod train;
