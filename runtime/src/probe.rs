//! Where a step's time goes: the runtime marks the end of each part of a
//! step on a [`Probe`], and a board's probe reads its clock there.
//!
//! The unit probe `()` does nothing and costs nothing (the runtime is
//! generic over the probe, so the calls vanish); [`Runtime::step`] uses it.
//! A controller that times its steps passes a probe over its clock to
//! [`Runtime::step_probed`], which decides exactly as `step` does.
//!
//! ```
//! use runtime::probe::{PARTS, Part, Probe};
//!
//! /// Counts the parts of the steps it sees.
//! struct Count([u32; PARTS]);
//!
//! impl Probe for Count {
//!     fn done(&mut self, part: Part) {
//!         self.0[part as usize] += 1;
//!     }
//! }
//!
//! let mut count = Count([0; PARTS]);
//! count.done(Part::Actor);
//! assert_eq!(count.0[Part::Actor as usize], 1);
//! assert_eq!(Part::ALL[Part::Actor as usize], Part::Actor);
//! ```
//!
//! [`Runtime::step`]: crate::decision::Runtime::step
//! [`Runtime::step_probed`]: crate::decision::Runtime::step_probed

/// The parts of a step, in the order a step runs them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// The input's checks and the merge of perception and V^f into the view.
    Merge,
    /// The GRU's input rows (F_f, f_c, w, F_xi) per node.
    Features,
    /// The probabilities at t+1 (the GRU, or another source) and T_{t+1}.
    Predictor,
    /// The route search from the vehicle.
    Routes,
    /// The belief about unseen incidents and each node's risk.
    Belief,
    /// The candidates and their feature rows.
    Candidates,
    /// The actor's scores and the choice.
    Actor,
    /// The safe rule, when a step takes it (from where the step stopped).
    Safe,
}

/// Number of [`Part`]s.
pub const PARTS: usize = 8;

impl Part {
    /// Every part, in step order (`Part::ALL[p as usize] == p`).
    pub const ALL: [Part; PARTS] = [
        Part::Merge,
        Part::Features,
        Part::Predictor,
        Part::Routes,
        Part::Belief,
        Part::Candidates,
        Part::Actor,
        Part::Safe,
    ];

    /// The part's name in reports.
    pub const fn name(self) -> &'static str {
        match self {
            Part::Merge => "merge",
            Part::Features => "features",
            Part::Predictor => "predictor",
            Part::Routes => "routes",
            Part::Belief => "belief",
            Part::Candidates => "candidates",
            Part::Actor => "actor",
            Part::Safe => "safe",
        }
    }
}

/// Told the end of each part of a step. A step that takes the safe rule
/// marks the parts it ran, then [`Part::Safe`].
pub trait Probe {
    /// `part` has just ended (it began where the previous mark was, or at
    /// the start of the step).
    fn done(&mut self, part: Part);
}

/// No probe.
impl Probe for () {
    #[inline(always)]
    fn done(&mut self, _: Part) {}
}
