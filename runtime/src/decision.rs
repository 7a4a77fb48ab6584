//! The fixed-step decision loop: `Runtime::step(&input) -> output`.
//!
//! One step (see `docs/RUNTIME.md` for the cost model):
//!
//! 1. check the input (fresh step, ids in range, position on G, finite
//!    values); merge perception and the shared V^f into the view;
//! 2. features (F_f, f_c, w_i, F_xi) per node, the GRU, T_{t+1};
//! 3. routes from the vehicle (Dijkstra over G);
//! 4. candidates and their features; the actor scores them; the best valid
//!    one is the decision, and the first hop of its route the next move.
//!
//! A stale or invalid input, or a step whose cost would exceed the budget,
//! gets the safe decision instead: the greedy rule (keep a valid current
//! decision, else the nearest open assignment or known incident no teammate
//! holds), and the output says why.

use core::borrow::Borrow;

use heapless::Vec;

use crate::actor::{Actor, ActorModel, Network};
use crate::belief::{Belief, HORIZON, Prior, View};
use crate::candidates::{ACTOR_FEATURES, Candidate, Context, MAX_CANDIDATES, TeamDecisions};
use crate::features::Exposures;
use crate::message::{
    DecisionReason, MAX_CHANGES, MAX_INCIDENTS, MAX_PERCEIVED, NodeReport, NodeSet, VehicleInput,
    VehicleOutput,
};
use crate::mission::Mission;
use crate::predictor::Predictor;
use crate::probe::{PARTS, Part, Probe};
use crate::route::Routes;
use crate::spread::IncidentClock;
use crate::spread::ignition_probabilities;
use crate::weights::{GRU_GATES, GRU_HIDDEN, GRU_INPUTS, GruWeights};
use crate::world::{
    Action, MAX_ASSIGNMENTS, MAX_NODES, MAX_OPERATION_EDGES, MAX_SPREAD_EDGES, MAX_VEHICLES, Node,
    NodeId, NodeState,
};

/// The sizes a step's cost depends on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sizes {
    /// Nodes of the site.
    pub nodes: usize,
    /// Nodes the view holds on incident (after the merge).
    pub incidents: usize,
    /// Lanes of G.
    pub edges: usize,
    /// Edges of G'.
    pub spread_edges: usize,
    /// Candidates scored (at most [`MAX_CANDIDATES`]).
    pub candidates: usize,
    /// Node reports of the input (perceived and shared).
    pub reports: usize,
    /// Primary assignments of the mission.
    pub assignments: usize,
}

impl Sizes {
    /// Every size at the runtime's capacity.
    pub const fn capacity() -> Self {
        Self {
            nodes: MAX_NODES,
            incidents: MAX_NODES,
            edges: MAX_OPERATION_EDGES,
            spread_edges: MAX_SPREAD_EDGES,
            candidates: MAX_CANDIDATES,
            reports: MAX_PERCEIVED + MAX_INCIDENTS,
            assignments: MAX_ASSIGNMENTS,
        }
    }
}

/// Instructions on the target (Cortex-M4F, `thumbv7em-none-eabihf`, release)
/// per abstract operation of each part, in sixteenths, indexed by
/// [`Part`]: calibrated under QEMU `-icount` on every decision of every
/// vehicle of a recorded episode of each site and on the worst case at 224
/// nodes (the least per-operation and per-node terms that bound every
/// sample, plus 20%), so that [`Cost::instructions`] bounds each decision
/// (`tests/tests/firmware_qemu.rs` checks it on other episodes;
/// `calibrate_the_cost_model` there makes the figures, `docs/RUNTIME.md`
/// gives them).
pub const SIXTEENTHS_PER_OP: [u32; PARTS] = [1701, 70, 64, 156, 2, 742, 50, 1605];

/// Instructions on the target per node of the site of each part besides
/// its operations, in sixteenths, indexed by [`Part`] (calibrated with
/// [`SIXTEENTHS_PER_OP`]).
pub const SIXTEENTHS_PER_NODE: [u32; PARTS] = [706, 3855, 2856, 3168, 41398, 3718, 66, 173];

/// Abstract operations of one step by part (indexed by [`Part`]; see the
/// cost model), and what they cost on the target: a part takes at most
/// `SIXTEENTHS_PER_OP x ops + SIXTEENTHS_PER_NODE x nodes` sixteenths of
/// an instruction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Cost {
    /// Operations per part.
    pub ops: [u32; PARTS],
    /// Nodes of the site.
    pub nodes: u32,
}

impl Cost {
    /// The operations of `part`.
    pub fn part(&self, part: Part) -> u32 {
        self.ops.get(part as usize).copied().unwrap_or(0)
    }

    /// The instructions `part` takes on the target at most, by the
    /// calibration.
    pub fn part_instructions(&self, part: Part) -> u32 {
        let i = part as usize;
        let per_op = SIXTEENTHS_PER_OP.get(i).copied().unwrap_or(0);
        let per_node = SIXTEENTHS_PER_NODE.get(i).copied().unwrap_or(0);
        let sixteenths = u64::from(self.part(part)) * u64::from(per_op)
            + u64::from(self.nodes) * u64::from(per_node);
        u32::try_from(sixteenths.div_ceil(16)).unwrap_or(u32::MAX)
    }

    /// The instructions the step takes on the target at most: the sum over
    /// the parts of a step decided by the policy.
    pub fn instructions(&self) -> u32 {
        Part::ALL
            .iter()
            .filter(|p| **p != Part::Safe)
            .fold(0u32, |a, p| a.saturating_add(self.part_instructions(*p)))
    }

    /// The instructions of a step that takes the safe rule after the merge
    /// (over budget): the merge and the safe rule.
    pub fn safe_instructions(&self) -> u32 {
        self.part_instructions(Part::Merge)
            .saturating_add(self.part_instructions(Part::Safe))
    }

    /// The operations of a step of the given sizes.
    pub fn of(sizes: Sizes) -> Self {
        let gru = GRU_GATES * (GRU_INPUTS + GRU_HIDDEN) + GRU_HIDDEN;
        let Sizes {
            nodes: n,
            incidents,
            edges,
            spread_edges,
            candidates,
            reports,
            assignments,
        } = sizes;
        let mut ops = [0usize; PARTS];
        let mut set = |part: Part, value: usize| {
            if let Some(slot) = ops.get_mut(part as usize) {
                *slot = value;
            }
        };
        set(Part::Merge, reports);
        set(Part::Features, n * incidents);
        set(Part::Predictor, n * gru);
        set(Part::Routes, 2 * edges);
        set(Part::Belief, 4 * spread_edges);
        set(
            Part::Candidates,
            assignments + candidates * (MAX_CANDIDATES + ACTOR_FEATURES),
        );
        set(Part::Actor, candidates * Actor::MULTIPLY_ADDS as usize);
        // The greedy rule searches routes and scans the assignments.
        set(Part::Safe, 2 * edges + assignments);
        Self {
            ops: ops.map(|v| u32::try_from(v).unwrap_or(u32::MAX)),
            nodes: u32::try_from(n).unwrap_or(u32::MAX),
        }
    }

    /// The cost at full capacity: every node on incident, the most lanes,
    /// reports, assignments and candidates. The default budget, so no input
    /// can exceed it.
    pub fn worst_case() -> Self {
        Self::of(Sizes::capacity())
    }
}

/// A step's budget: the instructions it may take on the target before the
/// safe rule is used instead of the policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    /// Instructions.
    pub instructions: u32,
}

impl Budget {
    /// The budget of a step of `micros` microseconds on a controller that
    /// runs `instructions_per_micro` instructions a microsecond (its clock
    /// in MHz times its instructions per cycle: about 0.8 on a Cortex-M4F
    /// running from flash, so 168 MHz gives about 134; QEMU's `-icount
    /// shift=5` runs 31.25). Saturates.
    pub const fn from_micros(micros: u32, instructions_per_micro: u32) -> Self {
        Self {
            instructions: micros.saturating_mul(instructions_per_micro),
        }
    }

    /// The budget that no input at the runtime's capacity exceeds.
    pub fn worst_case() -> Self {
        Self {
            instructions: Cost::worst_case().instructions(),
        }
    }
}

/// Where a vehicle's prediction comes from: the rungs of the ablation
/// ladder, from none to the full-information reference.
///
/// Every rung but [`Prediction::Off`] keeps the team's belief about unseen
/// incidents ([`crate::belief`]: candidate feature 15 and the belief's guard
/// candidates); the rungs differ in the probability of an incident at t+1
/// per node (candidate features 8 and 9, and T_{t+1}: the nodes above the
/// predictor's threshold).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Prediction {
    /// No prediction: the prediction features are zero and no guard is
    /// offered (MADDPG). The GRU still runs, for the predicted set on the
    /// link.
    Off,
    /// The belief only: the probabilities at t+1 are zero, T_{t+1} empty.
    Belief,
    /// The probabilities at t+1 by Eq. Pj over the vehicle's view.
    Analytic,
    /// The probabilities at t+1 from the GRU (P-MADDPG; deployed).
    #[default]
    Gru,
    /// The probabilities at t+1 the caller gives before each step with
    /// [`Runtime::give_prediction`]: a host-side reference, such as the
    /// simulator's true P_j (full information, never a vehicle's view).
    Given,
}

impl Prediction {
    /// Whether the actor sees prediction features and guard candidates.
    pub const fn is_on(self) -> bool {
        !matches!(self, Self::Off)
    }
}

/// Options of a runtime.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Options {
    /// The vehicle this runtime drives.
    pub vehicle: u8,
    /// Where the prediction features come from ([`Prediction::Gru`] for
    /// P-MADDPG, [`Prediction::Off`] for MADDPG).
    pub prediction: Prediction,
    /// What a step may cost before the safe rule is used.
    pub budget: Budget,
    /// Which compiled actor scores the candidates.
    pub actor: ActorModel,
}

impl Options {
    /// The deployed configuration of vehicle `vehicle`: with prediction, the
    /// P-MADDPG actor, and the worst-case budget (so no input exceeds it).
    pub fn deployed(vehicle: u8) -> Self {
        Self {
            vehicle,
            prediction: Prediction::Gru,
            budget: Budget::worst_case(),
            actor: ActorModel::PMaddpg,
        }
    }
}

/// A step prepared up to the actor.
pub struct Prepared {
    /// The candidates, nearest first, with their feature rows.
    pub candidates: Vec<Candidate, MAX_CANDIDATES>,
    /// Routes from the vehicle.
    pub routes: Routes,
    /// T_{t+1}.
    pub predicted: NodeSet,
    /// V^f changes this vehicle saw.
    pub changes: Vec<NodeReport, MAX_CHANGES>,
}

/// Why a correction ([`Runtime::correct_into`]) was refused; the output
/// is left as it was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CorrectionError {
    /// The correction is not for the step of the last input (`last`, if
    /// there was one): only the last step can be decided again.
    NotTheLastStep {
        /// The step of the last input.
        last: Option<u16>,
    },
    /// The corrected input is invalid where the step's was valid (a
    /// decision naming a node outside the site, say): the step's first
    /// part, done already, did not find it so.
    InvalidInput,
}

impl core::fmt::Display for CorrectionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotTheLastStep { last: Some(t) } => {
                write!(f, "a correction is for the last step only (step {t})")
            }
            Self::NotTheLastStep { last: None } => f.write_str("a correction before any step"),
            Self::InvalidInput => {
                f.write_str("the corrected input is invalid where the step's was not")
            }
        }
    }
}

impl core::error::Error for CorrectionError {}

/// Where a step is prepared: each part in its own place, so that a step
/// can merge its changes straight into its output ([`Runtime::step_into`]).
struct Place<'a> {
    candidates: Rows<'a>,
    /// Where to copy the step's routes (the runtime keeps its own).
    routes: Option<&'a mut Routes>,
    predicted: &'a mut NodeSet,
    changes: &'a mut Vec<NodeReport, MAX_CHANGES>,
}

/// Where a step's candidates go.
enum Rows<'a> {
    /// Whole, for a trainer's preparation ([`Runtime::prepare`]).
    Whole(&'a mut Vec<Candidate, MAX_CANDIDATES>),
    /// Each action with its row quantized as the actor reads it, for the
    /// step's own decision: 20 bytes a candidate where a whole one takes
    /// 72 (832 bytes of the step's stack at 16 candidates).
    Quantized(
        &'a mut Vec<(Action, [i8; ACTOR_FEATURES]), MAX_CANDIDATES>,
        &'static Network,
    ),
}

impl Rows<'_> {
    fn clear(&mut self) {
        match self {
            Self::Whole(list) => list.clear(),
            Self::Quantized(list, _) => list.clear(),
        }
    }

    /// This step's candidates from `context`, in their order.
    fn fill(&mut self, context: &Context<'_>) {
        match self {
            Self::Whole(list) => context.candidates_into(list),
            Self::Quantized(list, network) => {
                list.clear();
                context.each_candidate(&mut |action, _, features| {
                    let _ = list.push((action, network.quantize(features)));
                });
            }
        }
    }
}

impl Prepared {
    /// A preparation with nothing in it: a place to prepare a step into.
    pub fn empty() -> Self {
        Self {
            candidates: Vec::new(),
            routes: Routes::none(),
            predicted: NodeSet::default(),
            changes: Vec::new(),
        }
    }

    /// Its parts, as the place to prepare a step into.
    fn place(&mut self) -> Place<'_> {
        Place {
            candidates: Rows::Whole(&mut self.candidates),
            routes: Some(&mut self.routes),
            predicted: &mut self.predicted,
            changes: &mut self.changes,
        }
    }
}

/// A vehicle's decision runtime: the mission, the predictor, the actor, and
/// the view of the site the vehicle has built. `M` is how the mission is
/// held: `&'static Mission` on a controller, a shared pointer on a host.
///
/// # Example: one step, from a mission file and an input frame
///
/// ```
/// use runtime::decision::{Options, Runtime};
/// use runtime::frame::{self, FrameKind, Header, MAX_ENCODED, MAX_FRAME, Receiver};
/// use runtime::message::{AssignmentSet, Position, VehicleInput};
/// use runtime::mission::Mission;
/// use runtime::weights::GruWeights;
///
/// // The mission file a vehicle holds (here: the airport) and the weights.
/// let mission = Mission::from_bytes(include_bytes!("../fuzz/seeds/mission_decode/airport.bin"))?;
/// let weights = GruWeights::embedded()?;
/// let mut runtime = Runtime::new(&mission, weights, Options::deployed(0));
///
/// // The host sends step 0's input to vehicle 0 as a COBS frame ...
/// let start = mission.site.node_ids().next().unwrap();
/// let input = VehicleInput {
///     t: 0,
///     position: Position { at: start, heading: None, travelled: 0, load: 0, work_done: 0, current: None },
///     perceived: Default::default(),
///     incidents: Default::default(),
///     teammates: Default::default(),
///     finished: AssignmentSet::default(),
/// };
/// let (mut scratch, mut wire) = ([0u8; MAX_FRAME], [0u8; MAX_ENCODED]);
/// let header = Header { kind: FrameKind::Input, vehicle: 0, seq: 0 };
/// let n = frame::encode_cobs(header, &input, &mut scratch, &mut wire)?;
///
/// // ... the vehicle checks and decodes it, and decides.
/// let mut receiver = Receiver::new(FrameKind::Input, 0);
/// let (received, lost) = receiver.receive_cobs::<VehicleInput>(&wire[..n], &mut scratch)?;
/// assert_eq!((&received, lost), (&input, 0));
/// let output = runtime.step(&received);
/// assert_eq!(output.t, 0);
/// assert!(output.decision.is_some(), "an open assignment to serve");
/// # Ok::<(), Box<dyn core::error::Error>>(())
/// ```
#[derive(Clone)]
pub struct Runtime<M: Borrow<Mission>> {
    mission: M,
    options: Options,
    predictor: Predictor,
    actor: Actor,
    view: [Node; MAX_NODES],
    last_t: Option<u16>,
    /// Per node, the last step the team is known to have seen it.
    seen_at: [u16; MAX_NODES],
    belief: Belief,
    /// F_xi of every node, kept from step to step for the GRU's rows.
    exposures: Exposures,
    /// Routes from the vehicle, kept from step to step: searched again
    /// only when their source changes ([`Routes::follow`]).
    routes: Routes,
    last_cost: Cost,
    /// The step of the last input and how its first part ended (a safe
    /// rule's reason, or ready for the policy), for a correction of it
    /// ([`Runtime::correct_into`]).
    outcome: Option<(u16, Result<(), DecisionReason>)>,
}

impl<M: Borrow<Mission>> Runtime<M> {
    /// A runtime for one vehicle of `mission` with the given predictor
    /// weights and the compiled-in actor.
    // Out of line, so that its value is built in the caller's place, not
    // beside it (see `firmware::Controller::new`).
    #[inline(never)]
    pub fn new(mission: M, weights: GruWeights, options: Options) -> Self {
        let mut view = [Node::default(); MAX_NODES];
        for (slot, node) in view.iter_mut().zip(mission.borrow().site.nodes.iter()) {
            *slot = *node;
        }
        let belief = Belief::for_incident(&mission.borrow().incident);
        let predictor = Predictor::new(weights);
        let exposures = Exposures::new(
            mission.borrow().incident.tau,
            predictor.weights().assets_scale,
            predictor.inverse_input_scale(),
        );
        Self {
            mission,
            options,
            predictor,
            actor: Actor::new(options.actor),
            view,
            last_t: None,
            seen_at: [u16::MAX; MAX_NODES],
            belief,
            exposures,
            routes: Routes::none(),
            last_cost: Cost::default(),
            outcome: None,
        }
    }

    /// The timing tables of the mission's incident model (the belief's).
    fn clock(&self) -> Option<&IncidentClock> {
        let incident = &self.mission().incident;
        self.belief
            .clock()
            .filter(|clock| clock.params() == incident)
    }

    /// The options in force.
    pub fn options(&self) -> Options {
        self.options
    }

    /// The predictor (weights and hidden state).
    pub fn predictor(&self) -> &Predictor {
        &self.predictor
    }

    /// The predicted probability of an incident at t+1 per node, from the
    /// last step.
    pub fn predicted(&self) -> &[f32] {
        let predicted = self.predictor.probabilities();
        predicted.get(..self.node_count()).unwrap_or(&[])
    }

    /// The vehicle's view of every node: what it perceived and was told,
    /// as of the last step.
    pub fn view(&self) -> &[Node] {
        self.view.get(..self.node_count()).unwrap_or(&[])
    }

    /// The mission this runtime serves.
    pub fn mission(&self) -> &Mission {
        self.mission.borrow()
    }

    fn node_count(&self) -> usize {
        self.mission().site.node_count()
    }

    /// One decision.
    pub fn step(&mut self, input: &VehicleInput) -> VehicleOutput {
        self.step_probed(input, &mut ())
    }

    /// [`Runtime::step`], marking the end of each part on `probe`.
    pub fn step_probed(&mut self, input: &VehicleInput, probe: &mut impl Probe) -> VehicleOutput {
        let mut output = VehicleOutput::none(input.t);
        self.step_into(input, probe, &mut output);
        output
    }

    /// [`Runtime::step_probed`] into `output` (every field rewritten): the
    /// step merges the changes it reports straight into the output, so a
    /// controller that keeps its output in one place holds them once (1 KB
    /// of the step's stack).
    pub fn step_into(
        &mut self,
        input: &VehicleInput,
        probe: &mut impl Probe,
        output: &mut VehicleOutput,
    ) {
        // The step's preparation (0.7 KB: the candidates as the actor
        // reads them) where it lies, not returned and moved; the routes
        // are the runtime's own.
        let network = self.actor.network();
        let mut candidates = Vec::new();
        let mut predicted = NodeSet::default();
        let place = Place {
            candidates: Rows::Quantized(&mut candidates, network),
            routes: None,
            predicted: &mut predicted,
            changes: &mut output.changes,
        };
        let outcome = self.prepare_into(input, probe, place);
        self.finish_into(input, outcome, &candidates, predicted, probe, output);
    }

    /// Decides step `input.t` again with its teammates' decisions changed
    /// (a correction of the last step's input, `docs/PROTOCOL.md`): what
    /// [`Runtime::step_into`] would have answered had the input held these
    /// decisions first. The step's first part (checks, view,
    /// prediction, routes, the belief brought to the step) reads no
    /// teammate's decision and stands; the rest (the belief's risk, the
    /// candidates, the actor, or the safe rule) is done again, into
    /// `output`, whose changes are the step's and are kept. Every field of
    /// `input` but the teammates' decisions must be the last step's.
    ///
    /// ```
    /// use runtime::decision::{Options, Runtime};
    /// use runtime::message::{AssignmentSet, Position, TeammateReport, VehicleInput, VehicleOutput};
    /// use runtime::mission::Mission;
    /// use runtime::weights::GruWeights;
    ///
    /// let mission = Mission::from_bytes(include_bytes!("../fuzz/seeds/mission_decode/airport.bin"))?;
    /// let at = mission.site.node_ids().next().unwrap();
    /// let new = || Runtime::new(&mission, GruWeights::embedded().unwrap(), Options::deployed(1));
    /// // Vehicle 1's input, vehicle 0's decision guessed: none.
    /// let mate = TeammateReport { vehicle: 0, at, decision: None, predicted: Default::default() };
    /// let guessed = VehicleInput {
    ///     t: 0,
    ///     position: Position { at, heading: None, travelled: 0, load: 0, work_done: 0, current: None },
    ///     perceived: Default::default(),
    ///     incidents: Default::default(),
    ///     teammates: [mate].into_iter().collect(),
    ///     finished: AssignmentSet::default(),
    /// };
    /// let mut runtime = new();
    /// let mut output = VehicleOutput::none(0);
    /// runtime.step_into(&guessed, &mut (), &mut output);
    /// // Vehicle 0 did decide: it took what vehicle 1 chose.
    /// let taken = output.decision;
    /// let mut input = guessed.clone();
    /// input.teammates[0].decision = taken;
    /// runtime.correct_into(&input, &mut (), &mut output)?;
    /// assert_eq!(output, new().step(&input));
    /// assert_ne!(output.decision, taken);
    /// # Ok::<(), Box<dyn core::error::Error>>(())
    /// ```
    pub fn correct_into(
        &mut self,
        input: &VehicleInput,
        probe: &mut impl Probe,
        output: &mut VehicleOutput,
    ) -> Result<(), CorrectionError> {
        let outcome = match self.outcome {
            Some((t, outcome)) if t == input.t => outcome,
            last => {
                return Err(CorrectionError::NotTheLastStep {
                    last: last.map(|(t, _)| t),
                });
            }
        };
        let checked = !matches!(
            outcome,
            Err(DecisionReason::StaleInput | DecisionReason::InvalidInput)
        );
        if checked && !self.is_valid(input) {
            return Err(CorrectionError::InvalidInput);
        }
        let network = self.actor.network();
        let mut candidates = Vec::new();
        let outcome = outcome.map(|()| {
            let mut rows = Rows::Quantized(&mut candidates, network);
            self.choose(input, probe, &mut rows, output.predicted);
        });
        let predicted = output.predicted;
        self.finish_into(input, outcome, &candidates, predicted, probe, output);
        Ok(())
    }

    /// The end of a step: the actor's choice among `candidates`, or the
    /// safe rule for `outcome`'s reason, written into `output` (its changes
    /// kept).
    // The parts a correction runs again are inlined into both callers:
    // shared out of line, a step's stack took 364 bytes more on the
    // Cortex-M4 (the storage deployment's RAM is counted to 48 KiB).
    #[inline(always)]
    fn finish_into(
        &mut self,
        input: &VehicleInput,
        outcome: Result<(), DecisionReason>,
        candidates: &[(Action, [i8; ACTOR_FEATURES])],
        predicted: NodeSet,
        probe: &mut impl Probe,
        output: &mut VehicleOutput,
    ) {
        if let Err(reason) = outcome {
            self.safe_into(input, reason, output);
            probe.done(Part::Safe);
            return;
        }
        let network = self.actor.network();
        let decision = candidates
            .iter()
            .map(|(action, row)| (network.score_quantized(row), *action))
            .fold(None::<(f32, Action)>, |best, (s, action)| match best {
                Some((b, _)) if b >= s => best,
                _ => Some((s, action)),
            })
            .map(|(_, a)| a);
        output.t = input.t;
        output.decision = decision;
        output.next = decision.and_then(|a| next_move(&self.routes, input, a.target));
        output.reason = DecisionReason::Policy;
        output.predicted = predicted;
        probe.done(Part::Actor);
    }

    /// The safe output of step `t` when no valid input arrived by its
    /// deadline: stop where you are, with no decision and no move, and keep
    /// broadcasting the last predicted set. The runtime's state is left as
    /// it was, so the next valid input is decided as usual.
    pub fn missing(&self, t: u16) -> VehicleOutput {
        VehicleOutput {
            predicted: self.predicted_set(),
            ..VehicleOutput::none(t)
        }
    }

    /// The cost model's estimate of the last step that passed the input's
    /// checks (zero before the first).
    pub fn last_cost(&self) -> Cost {
        self.last_cost
    }

    /// The last step decided from a valid input, if any.
    pub fn last_step(&self) -> Option<u16> {
        self.last_t
    }

    /// Everything of a step up to the actor: checks, view, prediction,
    /// routes and candidates; or the safe output when the policy cannot be
    /// used. A trainer calls it to see exactly the candidates the actor will.
    // Without a heap both outcomes are returned by value.
    #[allow(clippy::result_large_err)]
    pub fn prepare(&mut self, input: &VehicleInput) -> Result<Prepared, VehicleOutput> {
        self.prepare_probed(input, &mut ())
    }

    /// [`Runtime::prepare`], marking the end of each part on `probe`.
    #[allow(clippy::result_large_err)]
    pub fn prepare_probed(
        &mut self,
        input: &VehicleInput,
        probe: &mut impl Probe,
    ) -> Result<Prepared, VehicleOutput> {
        let mut prepared = Prepared::empty();
        match self.prepare_into(input, probe, prepared.place()) {
            Ok(()) => Ok(prepared),
            Err(reason) => {
                let mut output = VehicleOutput {
                    changes: prepared.changes.clone(),
                    ..VehicleOutput::none(input.t)
                };
                self.safe_into(input, reason, &mut output);
                Err(output)
            }
        }
    }

    /// [`Runtime::prepare_probed`], writing the preparation into `prepared`
    /// (its lists cleared first; when it succeeds every part holds this
    /// step's); why the policy cannot be used, if it cannot (the safe
    /// rule's reason, for [`Runtime::safe_into`]).
    fn prepare_into(
        &mut self,
        input: &VehicleInput,
        probe: &mut impl Probe,
        mut prepared: Place<'_>,
    ) -> Result<(), DecisionReason> {
        prepared.candidates.clear();
        let outcome = self.observe(input, probe, &mut prepared);
        self.outcome = Some((input.t, outcome));
        outcome?;
        self.choose(input, probe, &mut prepared.candidates, *prepared.predicted);
        Ok(())
    }

    /// The first part of a step, which reads no teammate's decision of
    /// it: checks, view, prediction, routes, and the belief brought to
    /// the step ([`Runtime::observe_team`]).
    #[inline(always)]
    fn observe(
        &mut self,
        input: &VehicleInput,
        probe: &mut impl Probe,
        prepared: &mut Place<'_>,
    ) -> Result<(), DecisionReason> {
        prepared.changes.clear();
        let stale = self.last_t.is_some_and(|last| input.t <= last);
        if stale {
            return Err(DecisionReason::StaleInput);
        }
        if !self.is_valid(input) {
            return Err(DecisionReason::InvalidInput);
        }
        self.last_t = Some(input.t);
        self.merge(input, prepared.changes);
        let n = self.node_count();
        let known_incidents = self
            .view
            .iter()
            .take(n)
            .filter(|node| node.state == NodeState::Incident)
            .count();
        let cost = Cost::of(Sizes {
            nodes: n,
            incidents: known_incidents,
            edges: self.mission().site.operation.edge_count(),
            spread_edges: self.mission().site.spread.edge_count(),
            candidates: MAX_CANDIDATES,
            reports: input.perceived.len() + input.incidents.len(),
            assignments: self.mission().assignments.len(),
        });
        self.last_cost = cost;
        probe.done(Part::Merge);
        if cost.instructions() > self.options.budget.instructions {
            return Err(DecisionReason::OverBudget);
        }

        // Prediction (every step, so each node's hidden state follows it).
        // The GRU's input rows are kept as the int8 it reads (1 KB, where
        // the f32 rows took 4 KB of the step's stack), in a block of their
        // own: the stack they take is the belief's afterwards.
        let assets_scale = self.predictor.weights().assets_scale;
        {
            let mut rows = [[0i8; GRU_INPUTS]; MAX_NODES];
            let view = self.view.get(..n).unwrap_or(&[]);
            let mission = self.mission.borrow();
            self.exposures.rows(
                &mission.site,
                view,
                mission.incident.tau,
                assets_scale,
                self.predictor.inverse_input_scale(),
                |i, row| {
                    if let Some(slot) = rows.get_mut(i) {
                        *slot = row;
                    }
                },
            );
            probe.done(Part::Features);
            self.predict(rows.get(..n).unwrap_or(&[]));
        }
        let predicted = self.predicted_set();
        *prepared.predicted = predicted;
        probe.done(Part::Predictor);
        if input.position.load > 0 {
            return Err(DecisionReason::Delivering);
        }

        let p = &input.position;
        self.routes
            .follow(&self.mission.borrow().site, p.at, p.heading, p.travelled);
        if let Some(routes) = prepared.routes.as_deref_mut() {
            routes.clone_from(&self.routes);
        }
        probe.done(Part::Routes);
        if self.options.prediction.is_on() {
            self.observe_team(input);
        }
        Ok(())
    }

    /// The rest of a step, from the teammates' decisions: the belief's
    /// risk, then the candidates into `rows`.
    #[inline(always)]
    fn choose(
        &mut self,
        input: &VehicleInput,
        probe: &mut impl Probe,
        rows: &mut Rows<'_>,
        predicted: NodeSet,
    ) {
        let n = self.node_count();
        let assets_scale = self.predictor.weights().assets_scale;
        let team = teammates(input, self.options.vehicle);
        let mut risk = [0.0f32; MAX_NODES];
        if self.options.prediction.is_on() {
            self.risk(input, &team, &mut risk);
        }
        probe.done(Part::Belief);
        let predicted_set = input
            .teammates
            .iter()
            .fold(predicted, |acc, m| acc.union(&m.predicted));
        let context = Context {
            mission: self.mission(),
            view: self.view.get(..n).unwrap_or(&[]),
            finished: &input.finished,
            t: input.t,
            routes: &self.routes,
            predicted: self.predictor.probabilities().get(..n).unwrap_or(&[]),
            predicted_set: &predicted_set,
            risk: risk.get(..n).unwrap_or(&[]),
            vehicle: self.options.vehicle,
            teammates: &team,
            current: input.position.current,
            use_prediction: self.options.prediction.is_on(),
            assets_scale,
            clock: self.clock(),
        };
        rows.fill(&context);
        probe.done(Part::Candidates);
    }

    /// This step's probability of an incident at t+1 per node, from the
    /// source of [`Options::prediction`]; `rows` are the nodes' GRU inputs,
    /// quantized ([`Predictor::quantize`]).
    /// The analytic P_j costs a pass over G' and the nodes, within the
    /// GRU's share of the cost model.
    fn predict(&mut self, rows: &[[i8; GRU_INPUTS]]) {
        let n = rows.len();
        match self.options.prediction {
            Prediction::Off | Prediction::Gru => self.predictor.step_in_place(rows),
            Prediction::Belief => self.predictor.probabilities_mut().fill(0.0),
            Prediction::Analytic => {
                let mission = self.mission.borrow();
                ignition_probabilities(
                    &mission.site,
                    self.view.get(..n).unwrap_or(&[]),
                    &mission.incident,
                    self.predictor
                        .probabilities_mut()
                        .get_mut(..n)
                        .unwrap_or(&mut []),
                );
            }
            Prediction::Given => {}
        }
    }

    /// Gives the probabilities of an incident at t+1 (one per node, in
    /// node order; missing ones are 0, values are clamped to [0, 1] and
    /// NaN is 0) that the next step uses under [`Prediction::Given`].
    /// Under the other sources the next step overwrites them.
    pub fn give_prediction(&mut self, p: &[f32]) {
        let n = self.node_count();
        for (i, slot) in self.predictor.probabilities_mut().iter_mut().enumerate() {
            let value = p.get(i).copied().filter(|_| i < n).unwrap_or(0.0);
            *slot = if value.is_nan() {
                0.0
            } else {
                value.clamp(0.0, 1.0)
            };
        }
    }

    /// Brings the belief about unseen incidents to this step. What the
    /// team saw: this vehicle's perception, the nodes within the perception
    /// radius of each teammate's position, and the shared V^f at the steps
    /// its reports were seen.
    fn observe_team(&mut self, input: &VehicleInput) {
        let t = input.t;
        let mission = self.mission.borrow();
        let site = &mission.site;
        for report in &input.incidents {
            if let Some(seen) = self.seen_at.get_mut(report.node.index()) {
                let at = report.seen_at.min(t);
                *seen = if *seen == u16::MAX {
                    at
                } else {
                    (*seen).max(at)
                };
            }
        }
        for report in &input.perceived {
            if let Some(seen) = self.seen_at.get_mut(report.node.index()) {
                *seen = t;
            }
        }
        // The distances as the words `USAD8` gives (at most 510), not cut
        // to u16: one instruction less a node and teammate.
        let radius = u32::from(mission.perception_radius);
        for mate in &input.teammates {
            let Some(here) = site.node(mate.at).map(|node| u32::from(node.cell.packed())) else {
                continue;
            };
            for (node, seen) in site.nodes.iter().zip(self.seen_at.iter_mut()) {
                if runtime_dsp::sad_u8x4(here, u32::from(node.cell.packed())) <= radius {
                    *seen = t;
                }
            }
        }
        let view = belief_view(mission, &self.view, &self.seen_at, t);
        let prior = Prior {
            sites: &mission.incident_sites,
            count: mission.initial_incidents,
        };
        self.belief.update(&view, prior);
    }

    /// Each node's chance to burn within [`HORIZON`] steps (fewer near the
    /// end) into `risk`, from the belief of this step
    /// ([`Runtime::observe_team`]) and the rescuers the decisions send.
    fn risk(&mut self, input: &VehicleInput, team: &TeamDecisions, risk: &mut [f32]) {
        let t = input.t;
        let mission = self.mission.borrow();
        let view = belief_view(mission, &self.view, &self.seen_at, t);
        let current = input.position.current;
        let rescuers = |node: NodeId| {
            let rescue = Some(Action {
                target: node,
                kind: crate::world::ActionKind::Rescue,
            });
            team.iter()
                .chain(core::iter::once(&current))
                .filter(|a| **a == rescue)
                .count() as u16
        };
        let horizon = HORIZON.min(mission.steps.saturating_sub(t));
        self.belief.risk_and_carry(&view, horizon, rescuers, risk);
    }

    /// Normal nodes whose predicted probability is above the threshold.
    fn predicted_set(&self) -> NodeSet {
        let threshold = self.predictor.weights().threshold;
        let mut set = NodeSet::default();
        for (i, (p, node)) in self
            .predictor
            .probabilities()
            .iter()
            .zip(self.view.iter())
            .take(self.node_count())
            .enumerate()
        {
            if *p > threshold && node.state == NodeState::Normal {
                set.insert(NodeId(i as u16));
            }
        }
        set
    }

    /// Checks ids, position and numbers against the mission.
    fn is_valid(&self, input: &VehicleInput) -> bool {
        let n = self.node_count();
        let site = &self.mission().site;
        let id_ok = |id: NodeId| id.index() < n;
        let action_ok = |a: &Option<Action>| a.is_none_or(|a| id_ok(a.target));
        let report_ok =
            |r: &NodeReport| id_ok(r.node) && r.severity.is_finite() && r.severity >= 0.0;
        let p = &input.position;
        let on_graph = id_ok(p.at)
            && match p.heading {
                None => p.travelled == 0,
                Some(h) => site
                    .operation
                    .lane_length(p.at, h)
                    .is_some_and(|len| p.travelled < len),
            };
        on_graph
            && action_ok(&p.current)
            && input.perceived.iter().all(report_ok)
            && input.incidents.iter().all(report_ok)
            && input.teammates.iter().all(|m| {
                usize::from(m.vehicle) < MAX_VEHICLES && id_ok(m.at) && action_ok(&m.decision)
            })
    }

    /// Merges the shared V^f and the vehicle's perception into its view;
    /// returns the V^f changes this vehicle saw. The shared set is complete
    /// (it holds every node the team knows to be on incident or scrapped), so
    /// a node the view had on incident that is no longer listed is normal
    /// again.
    fn merge(&mut self, input: &VehicleInput, changes: &mut Vec<NodeReport, MAX_CHANGES>) {
        let mut listed = NodeSet::default();
        for report in &input.incidents {
            listed.insert(report.node);
            self.write(report);
        }
        let n = self.node_count();
        for i in 0..n {
            let Some(node) = self.view.get_mut(i) else {
                break;
            };
            if node.state == NodeState::Incident && !listed.contains(NodeId(i as u16)) {
                let before = (node.state, node.severity);
                node.state = NodeState::Normal;
                node.severity = 0.0;
                let view = self.view.get(..n).unwrap_or(&[]);
                self.exposures.changed(view, i, before);
            }
        }
        for report in &input.perceived {
            if let Some(node) = self.view.get(report.node.index()) {
                let is_incident = report.state != NodeState::Normal;
                if node.state != report.state && (is_incident || node.state == NodeState::Incident)
                {
                    let _ = changes.push(*report);
                }
            }
            self.write(report);
        }
    }

    /// Writes a report into the view, and tells the exposures.
    fn write(&mut self, report: &NodeReport) {
        let i = report.node.index();
        if let Some(node) = self.view.get_mut(i) {
            let before = (node.state, node.severity);
            node.state = report.state;
            node.severity = report.severity;
            node.assets = report.assets;
            let view = self.view.get(..self.node_count()).unwrap_or(&[]);
            self.exposures.changed(view, i, before);
        }
    }

    /// The greedy rule, used whenever the policy cannot be: keep the current
    /// decision while it is valid, else take the nearest open assignment or
    /// known incident that no teammate holds. With an unusable position the
    /// vehicle stops (no decision). Writes every field of `output` but its
    /// changes; the runtime's routes are the rule's room (overwritten), and
    /// it keeps no candidate but the first it can take.
    fn safe_into(
        &mut self,
        input: &VehicleInput,
        reason: DecisionReason,
        output: &mut VehicleOutput,
    ) {
        output.t = input.t;
        output.decision = None;
        output.next = None;
        output.reason = reason;
        output.predicted = self.predicted_set();
        let p = &input.position;
        let usable = p.at.index() < self.node_count()
            && p.heading
                .is_none_or(|h| self.mission().site.operation.lane_length(p.at, h).is_some());
        if !usable {
            return;
        }
        self.routes
            .follow(&self.mission.borrow().site, p.at, p.heading, p.travelled);
        let routes = &self.routes;
        let team = if reason == DecisionReason::InvalidInput {
            [None; MAX_VEHICLES]
        } else {
            teammates(input, self.options.vehicle)
        };
        let n = self.node_count();
        let context = Context {
            mission: self.mission(),
            view: self.view.get(..n).unwrap_or(&[]),
            finished: &input.finished,
            t: input.t,
            routes,
            predicted: &[],
            predicted_set: &NodeSet::default(),
            risk: &[],
            vehicle: self.options.vehicle,
            teammates: &team,
            current: p.current,
            use_prediction: false,
            assets_scale: 1.0,
            clock: self.clock(),
        };
        let keep = p.current.filter(|a| p.load > 0 || context.is_valid(a));
        let decision = keep.or_else(|| {
            let mut first = None;
            context.each_candidate(&mut |action, _, _| {
                if first.is_none() && action.kind != crate::world::ActionKind::Salvage {
                    first = Some(action);
                }
            });
            first
        });
        output.decision = decision;
        output.next = decision.and_then(|a| next_move(routes, input, a.target));
    }
}

/// What the belief sees of step `t`: the mission's site and incident
/// model, the vehicle's view of its nodes and the step each was last seen
/// (both cut to the site's nodes).
fn belief_view<'a>(
    mission: &'a Mission,
    nodes: &'a [Node],
    seen_at: &'a [u16],
    t: u16,
) -> View<'a> {
    let n = mission.site.node_count();
    View {
        site: &mission.site,
        incident: &mission.incident,
        nodes: nodes.get(..n).unwrap_or(&[]),
        seen_at: seen_at.get(..n).unwrap_or(&[]),
        t,
    }
}

fn teammates(input: &VehicleInput, own: u8) -> TeamDecisions {
    let mut team = [None; MAX_VEHICLES];
    for mate in input.teammates.iter().filter(|m| m.vehicle != own) {
        if let Some(slot) = team.get_mut(usize::from(mate.vehicle)) {
            *slot = mate.decision;
        }
    }
    team
}

/// The next node to drive to: the lane's end when on a lane, else the first
/// hop of the route (none when already there).
fn next_move(routes: &Routes, input: &VehicleInput, target: NodeId) -> Option<NodeId> {
    match input.position.heading {
        Some(h) => Some(h),
        None => routes.first_hop(target),
    }
}
