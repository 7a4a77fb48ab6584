//! The team's belief about incidents it has not seen, and the chance that a
//! node burns within a horizon: the analytic prediction behind pre-emptive
//! action (guard a node before the incident reaches it, or find an incident
//! where it is likely to burn unseen).
//!
//! The belief is made from the team's view and the rules of the site, known
//! in advance (the [`crate::mission::Mission`] carries them): per node the
//! probability that an incident burns there unseen, and that incident's
//! expected severity.
//!
//! * At the start every node where an initial incident may be drawn holds
//!   min(1, K / (number of such nodes)).
//! * Each step an unseen normal node catches fire from the incidents the
//!   team knows (at their severity grown since they were last seen) and from
//!   the unseen ones (weighted by their probability), by the spread hazard
//!   of Eq. Pj; an unseen incident grows, and past tau it has destroyed its
//!   node and spreads no more.
//! * A node seen this step is known: it holds 0.
//!
//! [`Belief::risk`] turns it into the chance that each normal node burns
//! within a horizon: burning unseen already, or catching fire from the
//! known and the unseen incidents while they burn (a known incident until
//! its rescuers put it out or it destroys its node).
//!
//! The same code serves the host planner (`assignment-guard`, with the
//! team's exact record of what it saw) and the vehicle runtime (with what
//! the vehicle and its teammates' positions let it know), so both mean the
//! same by risk.
//!
//! Cost per step: one pass over the edges of G' and one over the nodes; a
//! gap of several steps is caught up for at most [`MAX_CATCH_UP`] steps.
//!
//! ```
//! use runtime::belief::{Belief, Prior, View};
//! use runtime::message::NodeSet;
//! use runtime::spread::IncidentParams;
//! use runtime::world::{AssetCategory, Cell, Node, NodeId, Site, SpreadEdge};
//!
//! // Two nodes, an incident may start at node 0 and spread to node 1.
//! let nodes = [Node { cell: Cell::new(0, 0), ..Node::default() },
//!              Node { cell: Cell::new(1, 0), ..Node::default() }];
//! let spread = [SpreadEdge { from: NodeId(0), to: NodeId(1), coupling: 1.0 }];
//! let category = [AssetCategory { flammability: 1.0 }];
//! let site = Site::new(2, 1, &nodes, &category, &[], &spread).unwrap();
//! let incident = IncidentParams { initial_severity: 5.0, growth: 0.05, tau: 100.0,
//!     spread_rate: 0.5, rescue_rate: 5.0, extinguish_below: 1.0 };
//! let mut sites = NodeSet::default();
//! sites.insert(NodeId(0));
//! let prior = Prior { sites: &sites, count: 1 };
//! let never = [u16::MAX; 2];
//! let view = View { site: &site, incident: &incident, nodes: &nodes, seen_at: &never, t: 0 };
//! let mut belief = Belief::new();
//! belief.update(&view, prior);
//! assert_eq!(belief.hidden(0), 1.0); // the only place it can be
//! let mut risk = [0.0; 2];
//! belief.risk(&view, 30, |_| 0, &mut risk);
//! assert!(risk[1] > 0.0 && risk[1] < 1.0); // it may reach node 1 in 30 steps
//! ```

#[cfg(not(target_arch = "x86_64"))]
use crate::float::exp_of_nonpositive;
#[cfg(target_arch = "x86_64")]
use crate::float::exp_of_nonpositive4;
use crate::float::min;
use crate::message::NodeSet;
use crate::spread::{IncidentClock, IncidentParams};
use crate::world::{MAX_NODES, Node, NodeId, NodeState, Site};

/// Steps ahead a risk looks by default: about the time a vehicle needs to
/// cross a site and be of use there.
pub const HORIZON: u16 = 30;
/// Most steps of unseen growth caught up at once after a gap in the inputs
/// (so a step's cost stays bounded); a longer gap advances the belief by
/// this many steps.
pub const MAX_CATCH_UP: u16 = 8;

/// Where the episode's initial incidents may be, known in advance.
#[derive(Clone, Copy, Debug)]
pub struct Prior<'a> {
    /// The nodes an initial incident may be drawn at.
    pub sites: &'a NodeSet,
    /// How many initial incidents are drawn (K).
    pub count: u16,
}

/// What the team knows at one step.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// The site and its spread graph G'.
    pub site: &'a Site,
    /// The incident model.
    pub incident: &'a IncidentParams,
    /// The team's view of every node (state, severity and assets as last
    /// seen).
    pub nodes: &'a [Node],
    /// Per node, the last step the team saw it (`u16::MAX`: never).
    pub seen_at: &'a [u16],
    /// The step.
    pub t: u16,
}

impl View<'_> {
    /// The severity of known incident `i` now: its last seen severity grown
    /// (unfought) for the steps since it was seen (`clock`, the incident
    /// model's), or `None` when that passes tau (it has probably destroyed
    /// the node by now).
    pub fn estimated_severity(&self, i: NodeId, clock: &IncidentClock) -> Option<f32> {
        let seen = self.seen_at.get(i.index()).copied()?.min(self.t);
        let age = self.t - seen;
        let seen_severity = self.nodes.get(i.index())?.severity;
        // Seen this step (the common case): no growth to add (x^0 is
        // exactly 1, so the result is the same).
        let severity = if age == 0 {
            seen_severity
        } else {
            clock.grown(seen_severity, age)
        };
        (severity <= self.incident.tau).then_some(severity)
    }

    /// Adds `weight` times the spread hazard -ln(1 - g_ij) of a source at
    /// `from` with `severity` to each of its G' out-neighbours j, each
    /// neighbour's flammability from `flammability` (a table made once for
    /// many sources, [`Belief::exposure`]).
    #[inline(always)]
    fn add_hazard(
        &self,
        from: NodeId,
        severity: f32,
        weight: f32,
        hazard: &mut [f32],
        flammability: impl Fn(NodeId) -> f32,
    ) {
        self.each_hazard(from, severity, flammability, |to, h| {
            if let Some(slot) = hazard.get_mut(to) {
                *slot += weight * h;
            }
        });
    }

    /// [`View::add_hazard`] into two arrays at once, each with its own
    /// weight (the same hazard of each edge, computed once).
    #[inline(always)]
    fn add_hazard_twice(
        &self,
        from: NodeId,
        severity: f32,
        weights: (f32, f32),
        hazards: (&mut [f32], &mut [f32]),
        flammability: impl Fn(NodeId) -> f32,
    ) {
        self.each_hazard(from, severity, flammability, |to, h| {
            if let (Some(a), Some(b)) = (hazards.0.get_mut(to), hazards.1.get_mut(to)) {
                *a += weights.0 * h;
                *b += weights.1 * h;
            }
        });
    }

    /// `add(to, h)` for each spread edge out of `from`, h its hazard at
    /// `severity` (unweighted).
    #[inline(always)]
    fn each_hazard(
        &self,
        from: NodeId,
        severity: f32,
        flammability: impl Fn(NodeId) -> f32,
        mut add: impl FnMut(usize, f32),
    ) {
        for (to, coupling) in self.site.spread.out_edges(from) {
            add(
                to.index(),
                self.incident.hazard(severity, coupling, flammability(to)),
            );
        }
    }

    fn known_incidents(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.state == NodeState::Incident)
            .map(|(i, _)| NodeId(i as u16))
    }
}

/// The belief of one episode about unseen incidents.
#[derive(Clone, Debug)]
pub struct Belief {
    /// Where the unseen incidents may burn.
    unseen: Unseen,
    /// The step it was brought to last.
    t: Option<u16>,
    /// The incident model's timing tables (made again when a view brings
    /// another model).
    clock: Option<IncidentClock>,
    /// The next step's spread hazard from the unseen incidents, per node,
    /// made by [`Belief::risk_and_carry`] in its pass over their edges:
    /// it reads the state the next update's spread reads.
    carried: [f32; MAX_NODES],
    /// The step and the number of nodes `carried` was made for, until the
    /// next update takes it.
    carried_for: Option<(u16, usize)>,
    /// The known incidents of the view the belief was last brought to
    /// (its step `t`), found once for the spread and the runtime's risk.
    known: NodeSet,
    /// On x86-64, the flammability table of that view's site, made once a
    /// step for the spread and the runtime's risk (the target makes it in
    /// each, on the stack: its RAM is counted).
    #[cfg(target_arch = "x86_64")]
    flammability: Flammability,
}

impl Default for Belief {
    fn default() -> Self {
        Self::new()
    }
}

impl Belief {
    /// A belief before the first step. Its first step makes the incident
    /// model's [`IncidentClock`]; [`Belief::for_incident`] makes it ahead.
    pub const fn new() -> Self {
        Self {
            unseen: Unseen {
                hidden: [0.0; MAX_NODES],
                severity: [0.0; MAX_NODES],
            },
            t: None,
            clock: None,
            carried: [0.0; MAX_NODES],
            carried_for: None,
            known: NodeSet([0; crate::message::WIRE_NODES / 32]),
            #[cfg(target_arch = "x86_64")]
            flammability: Flammability([0.0; MAX_NODES]),
        }
    }

    /// A belief before the first step, its timing tables made for
    /// `incident` (so that no step makes them: a vehicle's belief).
    pub fn for_incident(incident: &IncidentParams) -> Self {
        Self {
            clock: Some(IncidentClock::new(*incident)),
            ..Self::new()
        }
    }

    /// The incident model's timing tables, once made (by
    /// [`Belief::for_incident`] or the first update).
    pub fn clock(&self) -> Option<&IncidentClock> {
        self.clock.as_ref()
    }

    /// Probability that node `i` burns unseen (0 out of range).
    pub fn hidden(&self, i: usize) -> f32 {
        self.unseen.hidden(i)
    }

    /// Expected severity of node `i`'s unseen incident.
    pub fn hidden_severity(&self, i: usize) -> f32 {
        self.unseen.severity(i)
    }

    /// Brings the belief to the view's step: starts it at the first step
    /// (or at a step earlier than the last one: a new episode), adds the
    /// unseen growth and spread of the steps since the last call (at most
    /// [`MAX_CATCH_UP`]), and clears the nodes seen this step.
    pub fn update(&mut self, view: &View<'_>, prior: Prior<'_>) {
        if self.clock.as_ref().map(IncidentClock::params) != Some(view.incident) {
            self.clock = Some(IncidentClock::new(*view.incident));
            self.carried_for = None;
        }
        if self.t == Some(view.t) {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        {
            self.flammability = Flammability::of(view.site);
        }
        self.known = NodeSet::default();
        for source in view.known_incidents() {
            self.known.insert(source);
        }
        match self.t {
            Some(t) if t < view.t => self.catch_up(view, (view.t - t).min(MAX_CATCH_UP)),
            _ => self.start(view, prior),
        }
        self.carried_for = None;
        let n = view.nodes.len().min(MAX_NODES);
        for (h, seen) in self.unseen.hidden.iter_mut().zip(view.seen_at).take(n) {
            if *seen == view.t {
                *h = 0.0;
            }
        }
        self.t = Some(view.t);
    }

    fn start(&mut self, view: &View<'_>, prior: Prior<'_>) {
        self.unseen.hidden = [0.0; MAX_NODES];
        self.unseen.severity = [view.incident.initial_severity; MAX_NODES];
        let sites = prior.sites.len();
        if sites > 0 {
            let p = min(f32::from(prior.count) / sites as f32, 1.0);
            for (i, h) in self.unseen.hidden.iter_mut().enumerate() {
                if prior.sites.contains(NodeId(i as u16)) {
                    *h = p;
                }
            }
        }
    }

    /// `steps` steps of unseen growth and spread ([`Unseen::spread`]) to
    /// the view's step, each with the view's known incidents.
    ///
    /// The first step's hazard of the unseen incidents is what
    /// [`Belief::risk_and_carry`] kept when it was made from this very
    /// state (the step before, the same nodes), else computed. The known
    /// incidents' severities are the view's, the same for every step: on a
    /// step caught up after a gap they are found once (each a power of the
    /// growth past [`crate::spread::POWER_STEPS`] steps unseen: a call of
    /// `powf`), the same numbers; a single step finds them as it adds their
    /// hazard (a table there cost the worst case 6,600 instructions on the
    /// Cortex-M4 and saved nothing).
    fn catch_up(&mut self, view: &View<'_>, steps: u16) {
        let n = view.nodes.len().min(MAX_NODES);
        let mut carried = self.carried_for.take() == self.t.map(|t| (t, n));
        #[cfg(target_arch = "x86_64")]
        let flammability = &self.flammability;
        #[cfg(not(target_arch = "x86_64"))]
        let flammability = &Flammability::of(view.site);
        let (unseen, hazard, known) = (&mut self.unseen, &mut self.carried, &self.known);
        with_clock(&self.clock, view.incident, |clock| {
            let estimated = |source| view.estimated_severity(source, clock);
            if steps == 1 {
                let sources = (known.iter(), estimated);
                unseen.spread(view, flammability, (hazard, carried), sources);
                return;
            }
            let severities = KnownSeverities::of(known.iter().map(estimated));
            for _ in 0..steps {
                let sources = (known.iter(), severities.or(estimated));
                unseen.spread(view, flammability, (hazard, carried), sources);
                carried = false;
            }
        });
    }

    /// Per node of the view, the chance that it burns within `horizon`
    /// steps: it burns unseen already (found on arrival), or it catches
    /// fire from the spread of the known incidents (each for the steps it
    /// is expected to burn: until `rescuers(node)` vehicles put it out, or
    /// it destroys its node; at most `horizon`) and of the unseen ones
    /// (weighted by their probability). 0 on nodes that are not normal.
    /// Writes `view.nodes.len()` entries of `out` (at most `out.len()`;
    /// an `out` with room for [`MAX_NODES`] holds the sums on the way, and
    /// its entries past the view's are left 0 or the hazard reaching them).
    pub fn risk(
        &self,
        view: &View<'_>,
        horizon: u16,
        rescuers: impl Fn(NodeId) -> u16,
        out: &mut [f32],
    ) {
        let risk = Risk {
            view,
            horizon,
            rescuers,
        };
        risk.write(&self.unseen, &self.clock, out, None, None, None);
    }

    /// [`Belief::risk`], keeping in the same pass over the unseen
    /// incidents' edges their hazard for the next update's spread, which
    /// reads the state this reads (the same numbers as that spread would
    /// compute, the pass it saves): for a caller that brings the belief to
    /// each step and asks its risk once a step, as a vehicle's runtime
    /// does. `view` is the view of the step the belief was brought to.
    pub fn risk_and_carry(
        &mut self,
        view: &View<'_>,
        horizon: u16,
        rescuers: impl Fn(NodeId) -> u16,
        out: &mut [f32],
    ) {
        self.carried = [0.0f32; MAX_NODES];
        let risk = Risk {
            view,
            horizon,
            rescuers,
        };
        // The incidents found at the update (and on x86-64 its
        // flammability table), when this is its view's step.
        let known = (self.t == Some(view.t)).then_some(&self.known);
        #[cfg(target_arch = "x86_64")]
        let flammability = known.map(|_| &self.flammability);
        #[cfg(not(target_arch = "x86_64"))]
        let flammability = None;
        risk.write(
            &self.unseen,
            &self.clock,
            out,
            Some(&mut self.carried),
            known,
            flammability,
        );
        let n = view.nodes.len().min(MAX_NODES);
        self.carried_for = self.t.filter(|t| *t == view.t).map(|t| (t, n));
    }
}

/// What the team believes of the incidents it has not seen, per node.
#[derive(Clone, Debug)]
struct Unseen {
    /// Probability that the node burns unseen.
    hidden: [f32; MAX_NODES],
    /// Expected severity of that unseen incident.
    severity: [f32; MAX_NODES],
}

impl Unseen {
    /// Probability that node `i` burns unseen (0 out of range).
    fn hidden(&self, i: usize) -> f32 {
        self.hidden.get(i).copied().unwrap_or(0.0)
    }

    /// Expected severity of node `i`'s unseen incident.
    fn severity(&self, i: usize) -> f32 {
        self.severity.get(i).copied().unwrap_or(0.0)
    }

    /// One step of unseen growth and spread: the hazard sums the unseen
    /// incidents' first (kept in `hazard` already when `carried`), then the
    /// known ones' (`sources`, their severities from `severity_of`, asked
    /// once for each in order), the same numbers in the same order; then
    /// each node's step ([`Unseen::spread_at`]).
    fn spread(
        &mut self,
        view: &View<'_>,
        flammability: &Flammability,
        (hazard, carried): (&mut [f32; MAX_NODES], bool),
        (sources, severity_of): (
            impl Iterator<Item = NodeId>,
            impl FnMut(NodeId) -> Option<f32>,
        ),
    ) {
        if !carried {
            *hazard = [0.0f32; MAX_NODES];
            self.add(view, flammability, |_| 1.0, hazard);
        }
        add_known(view, severity_of, flammability, |_, _| 1.0, hazard, sources);
        // Each node's step, its exponential as `each_exposed` gives it.
        let (n, params) = (view.nodes.len().min(MAX_NODES), view.incident);
        each_exposed(view, hazard, n, |i, normal, x, exp| {
            self.spread_at(i, normal, *x, params, || exp.get());
        });
    }

    /// One step of node `i`'s unseen incident (`normal`: a normal node)
    /// under the spread hazard `x`, exp(-x) from `exp` (asked only where
    /// there is hazard): off a normal node it is gone; it grows, and past
    /// tau it has destroyed the node; a new one is caught with chance
    /// (1 - h)(1 - exp(-x)), its severity the initial one.
    #[inline(always)]
    fn spread_at(
        &mut self,
        i: usize,
        normal: bool,
        x: f32,
        params: &IncidentParams,
        exp: impl FnOnce() -> f32,
    ) {
        let (Some(h), Some(s)) = (self.hidden.get_mut(i), self.severity.get_mut(i)) else {
            return;
        };
        if !normal {
            *h = 0.0;
            return;
        }
        let f0 = params.initial_severity;
        *s = params.grown(*s);
        if *s > params.tau {
            *h = 0.0;
            *s = f0;
        }
        // No hazard: nothing is caught (1 - exp(-0) is exactly 0).
        if x == 0.0 {
            return;
        }
        let caught = (1.0 - *h) * (1.0 - exp());
        if caught > 0.0 {
            let total = *h + caught;
            *s = (*h * *s + caught * f0) / total;
            *h = min(total, 1.0);
        }
    }

    /// The risk of node `i` (`normal`: a normal node) of exposure `x`: 0
    /// off a normal node, h where there is no hazard (exactly), else
    /// h + (1 - h)(1 - exp(-x)), with exp(-x) from `exp` (asked only then).
    #[inline(always)]
    fn risk(&self, i: usize, normal: bool, x: f32, exp: impl FnOnce() -> f32) -> f32 {
        if !normal {
            return 0.0;
        }
        let h = self.hidden(i);
        if x == 0.0 {
            h
        } else {
            h + (1.0 - h) * (1.0 - exp())
        }
    }

    /// Adds the spread hazard of each unseen incident (weighted by its
    /// probability times `unseen(severity)`) into `hazard`.
    fn add(
        &self,
        view: &View<'_>,
        flammability: &Flammability,
        unseen: impl Fn(f32) -> f32,
        hazard: &mut [f32; MAX_NODES],
    ) {
        for i in 0..view.nodes.len().min(MAX_NODES) {
            let h = self.hidden(i);
            if h > 0.0 {
                let severity = self.severity(i);
                let weight = h * unseen(severity);
                view.add_hazard(NodeId(i as u16), severity, weight, hazard, |to| {
                    flammability.at(to)
                });
            }
        }
    }

    /// [`Unseen::add`] into `hazards.0`, and each unseen incident's hazard
    /// weighted by its probability alone (the spread's weight) into
    /// `hazards.1`.
    fn add_twice(
        &self,
        view: &View<'_>,
        flammability: &Flammability,
        unseen: impl Fn(f32) -> f32,
        hazards: (&mut [f32; MAX_NODES], &mut [f32; MAX_NODES]),
    ) {
        for i in 0..view.nodes.len().min(MAX_NODES) {
            let h = self.hidden(i);
            if h > 0.0 {
                let severity = self.severity(i);
                let weights = (h * unseen(severity), h * 1.0);
                view.add_hazard_twice(
                    NodeId(i as u16),
                    severity,
                    weights,
                    (&mut *hazards.0, &mut *hazards.1),
                    |to| flammability.at(to),
                );
            }
        }
    }
}

/// One call's question of [`Belief::risk`]: the view, the horizon and the
/// rescuers of each known incident.
struct Risk<'v, 'a, R> {
    view: &'v View<'a>,
    horizon: u16,
    rescuers: R,
}

impl<R: Fn(NodeId) -> u16> Risk<'_, '_, R> {
    /// Writes the risks into `out`, and the unseen incidents' spread
    /// hazard into `carry` when there is one (zero at the call); the known
    /// incidents are `known` when given (the view's, found already), else
    /// found in the view, and the flammability table `flammability` when
    /// given (the view's site's), else made.
    ///
    /// The exposures are summed in `out` itself when it has room for
    /// every node (as the runtime's has), so that the deepest frame of a
    /// step holds no array of its own for them.
    fn write(
        &self,
        state: &Unseen,
        clock: &Option<IncidentClock>,
        out: &mut [f32],
        carry: Option<&mut [f32; MAX_NODES]>,
        known_incidents: Option<&NodeSet>,
        flammability: Option<&Flammability>,
    ) {
        let given = (known_incidents, flammability);
        match out.first_chunk_mut::<MAX_NODES>() {
            Some(all) => self.write_all(state, clock, all, carry, given),
            None => self.write_some(state, clock, out, carry, given),
        }
    }

    /// [`Risk::write`] into a shorter `out`, through an array of its own.
    #[inline(never)]
    fn write_some(
        &self,
        state: &Unseen,
        clock: &Option<IncidentClock>,
        out: &mut [f32],
        carry: Option<&mut [f32; MAX_NODES]>,
        given: (Option<&NodeSet>, Option<&Flammability>),
    ) {
        let mut all = [0.0f32; MAX_NODES];
        self.write_all(state, clock, &mut all, carry, given);
        for (r, risk) in out.iter_mut().zip(all).take(self.view.nodes.len()) {
            *r = risk;
        }
    }

    /// [`Risk::write`] into room for every node: the exposures summed
    /// there, then each turned into its node's risk in place.
    fn write_all(
        &self,
        state: &Unseen,
        clock: &Option<IncidentClock>,
        out: &mut [f32; MAX_NODES],
        carry: Option<&mut [f32; MAX_NODES]>,
        (known_incidents, flammability): (Option<&NodeSet>, Option<&Flammability>),
    ) {
        let view = self.view;
        let params = view.incident;
        *out = [0.0f32; MAX_NODES];
        let exposure = out;
        with_clock(clock, params, |clock| {
            let within = clock.within(self.horizon);
            let lasts = |severity: f32| within.steps(severity);
            let known = |source: NodeId, severity: f32| {
                let burns = params
                    .steps_to_extinguish(severity, (self.rescuers)(source))
                    .min(lasts(severity));
                f32::from(burns)
            };
            let unseen = |severity: f32| f32::from(lasts(severity));
            let severity = |source| view.estimated_severity(source, clock);
            let made;
            let flammability = match flammability {
                Some(table) => table,
                None => {
                    made = Flammability::of(view.site);
                    &made
                }
            };
            match known_incidents {
                Some(set) => add_known(view, severity, flammability, known, exposure, set.iter()),
                None => add_known(
                    view,
                    severity,
                    flammability,
                    known,
                    exposure,
                    view.known_incidents(),
                ),
            }
            match carry {
                Some(carried) => {
                    state.add_twice(view, flammability, unseen, (&mut *exposure, carried));
                }
                None => state.add(view, flammability, unseen, exposure),
            }
        });
        let n = view.nodes.len().min(MAX_NODES);
        // Each exposure turned into its node's risk in place.
        each_exposed(view, exposure, n, |i, normal, r, exp| {
            *r = state.risk(i, normal, *r, || exp.get());
        });
    }
}

/// exp(-x) of a node's exposure x, as [`each_exposed`] gives it: made
/// already on x86-64 (four nodes at a time, [`exp_of_nonpositive4`]: the
/// bits of [`exp_of_nonpositive`](crate::float::exp_of_nonpositive)); on
/// the Cortex-M4 made when asked, so only where there is hazard. Its
/// field is exp(-x) on x86-64, x on the target.
#[derive(Clone, Copy)]
struct NegExp(f32);

impl NegExp {
    /// exp(-x).
    #[inline(always)]
    fn get(self) -> f32 {
        #[cfg(target_arch = "x86_64")]
        return self.0;
        #[cfg(not(target_arch = "x86_64"))]
        return exp_of_nonpositive(-self.0);
    }
}

/// `f(i, normal, x, exp)` for each of the first `n` nodes of `view` (at
/// most [`MAX_NODES`]), in order: `normal` when node `i` is a normal node,
/// its exposure `x = &mut exposures[i]`, and `exp`, exp(-x) ([`NegExp`]).
#[inline(always)]
fn each_exposed(
    view: &View<'_>,
    exposures: &mut [f32; MAX_NODES],
    n: usize,
    mut f: impl FnMut(usize, bool, &mut f32, NegExp),
) {
    let n = n.min(MAX_NODES);
    #[cfg(target_arch = "x86_64")]
    {
        let normal = |i: usize| {
            view.nodes
                .get(i)
                .is_some_and(|node| node.state == NodeState::Normal)
        };
        let (fours, _) = exposures.as_chunks_mut::<4>();
        for (c, four) in fours.iter_mut().enumerate().take(n.div_ceil(4)) {
            let exps = exp_of_nonpositive4(four.map(|x| -x));
            for (k, (x, e)) in four.iter_mut().zip(exps).enumerate() {
                let i = 4 * c + k;
                if i < n {
                    f(i, normal(i), x, NegExp(e));
                }
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (i, (x, node)) in exposures.iter_mut().zip(view.nodes).enumerate().take(n) {
        let e = NegExp(*x);
        f(i, node.state == NodeState::Normal, x, e);
    }
}

/// `f` of the incident model's clock: `clock` (a belief's own), or
/// (before the first update, or for another model) one without tables,
/// which computes every call.
fn with_clock<R>(
    clock: &Option<IncidentClock>,
    incident: &IncidentParams,
    f: impl FnOnce(&IncidentClock) -> R,
) -> R {
    match clock {
        Some(clock) if clock.params() == incident => f(clock),
        _ => f(&IncidentClock::untabulated(*incident)),
    }
}

/// Adds the spread hazard of each known incident of `sources` (the view's
/// incidents in increasing id order; at its estimated severity, from
/// `severity_of`, called once for each in order, weighted by
/// `known(node, severity)`) into `hazard`.
fn add_known(
    view: &View<'_>,
    mut severity_of: impl FnMut(NodeId) -> Option<f32>,
    flammability: &Flammability,
    known: impl Fn(NodeId, f32) -> f32,
    hazard: &mut [f32; MAX_NODES],
    sources: impl Iterator<Item = NodeId>,
) {
    for source in sources {
        if let Some(severity) = severity_of(source) {
            let weight = known(source, severity);
            view.add_hazard(source, severity, weight, hazard, |to| flammability.at(to));
        }
    }
}

/// Entries of [`KnownSeverities`]: a step caught up with more known
/// incidents finds the severities of the rest each time (the stack of the
/// storage deployment has room for this many, `docs/FIRMWARE.md`).
const KNOWN_SEVERITIES: usize = 128;

/// The severities now ([`View::estimated_severity`]) of the first
/// [`KNOWN_SEVERITIES`] known incidents, in the order of their set, found
/// once for the steps an update catches up (each a power of the growth
/// past [`crate::spread::POWER_STEPS`] steps unseen: a call of `powf`).
/// NaN where there is none (past tau: a severity that is some is never
/// NaN).
struct KnownSeverities(heapless::Vec<f32, KNOWN_SEVERITIES>);

impl KnownSeverities {
    /// The severities of the first of `severities`, in order.
    fn of(severities: impl Iterator<Item = Option<f32>>) -> Self {
        let mut kept = heapless::Vec::new();
        for severity in severities {
            if kept.push(severity.unwrap_or(f32::NAN)).is_err() {
                break;
            }
        }
        Self(kept)
    }

    /// The severity of each source of the set it was made of, asked in
    /// order: the one kept, past them `estimated`'s.
    fn or(&self, estimated: impl Fn(NodeId) -> Option<f32>) -> impl FnMut(NodeId) -> Option<f32> {
        let mut kept = self.0.iter();
        move |source| match kept.next() {
            Some(s) => (!s.is_nan()).then_some(*s),
            None => estimated(source),
        }
    }
}

/// Each node's flammability, made once for many sources (not once per
/// edge into the node).
#[derive(Clone, Debug)]
struct Flammability([f32; MAX_NODES]);

impl Flammability {
    fn of(site: &Site) -> Self {
        let mut flammability = [0.0f32; MAX_NODES];
        for (f, node) in flammability.iter_mut().zip(site.nodes.iter()) {
            *f = site
                .categories
                .get(usize::from(node.category))
                .map_or(0.0, |c| c.flammability);
        }
        Self(flammability)
    }

    /// The flammability of node `to` (0 out of range).
    #[inline(always)]
    fn at(&self, to: NodeId) -> f32 {
        self.0.get(to.index()).copied().unwrap_or(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{AssetCategory, Cell, SpreadEdge};

    fn line() -> (Site, IncidentParams) {
        let nodes: [Node; 3] = core::array::from_fn(|i| Node {
            cell: Cell::new(i as u8, 0),
            assets: 10,
            ..Node::default()
        });
        let spread = [
            SpreadEdge {
                from: NodeId(0),
                to: NodeId(1),
                coupling: 1.0,
            },
            SpreadEdge {
                from: NodeId(1),
                to: NodeId(2),
                coupling: 1.0,
            },
        ];
        let category = [AssetCategory { flammability: 1.0 }];
        let site = Site::new(3, 1, &nodes, &category, &[], &spread).unwrap();
        let incident = IncidentParams {
            initial_severity: 5.0,
            growth: 0.05,
            tau: 100.0,
            spread_rate: 0.5,
            rescue_rate: 5.0,
            extinguish_below: 1.0,
        };
        (site, incident)
    }

    /// The view of `nodes` of `site` at step `t`.
    fn at<'a>(
        (site, incident): &'a (Site, IncidentParams),
        nodes: &'a [Node],
        seen_at: &'a [u16],
        t: u16,
    ) -> View<'a> {
        View {
            site,
            incident,
            nodes,
            seen_at,
            t,
        }
    }

    /// Initial incidents may start only at node 0.
    fn first_node() -> NodeSet {
        let mut sites = NodeSet::default();
        sites.insert(NodeId(0));
        sites
    }

    #[test]
    fn an_unseen_incident_spreads_and_a_seen_node_is_cleared() {
        let world = line();
        let sites = first_node();
        let prior = Prior {
            sites: &sites,
            count: 1,
        };
        let nodes = world.0.nodes.clone();
        let mut seen = [u16::MAX; 3];
        let mut belief = Belief::new();
        for t in 0..10 {
            let view = at(&world, &nodes, &seen, t);
            belief.update(&view, prior);
        }
        assert_eq!(belief.hidden(0), 1.0);
        assert!(belief.hidden(1) > 0.0, "spread from the unseen incident");
        assert!(
            belief.hidden(2) < belief.hidden(1),
            "farther is less likely"
        );
        assert!(belief.hidden_severity(0) > world.1.initial_severity);
        seen[0] = 10;
        let view = at(&world, &nodes, &seen, 10);
        belief.update(&view, prior);
        assert_eq!(belief.hidden(0), 0.0, "seen: known to be normal");
        let mut risk = [0.0; 3];
        belief.risk(&view, HORIZON, |_| 0, &mut risk);
        assert!(risk.iter().all(|r| (0.0..=1.0).contains(r)));
        assert!(risk[1] >= belief.hidden(1) && risk[1] > 0.0);
    }

    #[test]
    fn rescuers_shorten_the_threat_of_a_known_incident() {
        let world = line();
        let mut nodes = world.0.nodes.clone();
        nodes[0].state = NodeState::Incident;
        nodes[0].severity = 20.0;
        let seen = [5u16; 3];
        let view = at(&world, &nodes, &seen, 5);
        let sites = NodeSet::default();
        let mut belief = Belief::new();
        belief.update(
            &view,
            Prior {
                sites: &sites,
                count: 0,
            },
        );
        let risk = |rescuers: u16| {
            let mut out = [0.0; 3];
            belief.risk(&view, HORIZON, |_| rescuers, &mut out);
            out
        };
        let (alone, fought) = (risk(0), risk(2));
        assert_eq!(alone[0], 0.0, "a burning node has no risk to take");
        assert!(alone[1] > fought[1] && fought[1] > 0.0);
        assert_eq!(alone[2], 0.0, "two edges away within one step of spread");
    }

    #[test]
    fn a_long_gap_is_caught_up_for_a_bounded_number_of_steps() {
        let world = line();
        let sites = first_node();
        let prior = Prior {
            sites: &sites,
            count: 1,
        };
        let nodes = world.0.nodes.clone();
        let seen = [u16::MAX; 3];
        let view = |t: u16| at(&world, &nodes, &seen, t);
        let (mut gap, mut capped) = (Belief::new(), Belief::new());
        gap.update(&view(0), prior);
        gap.update(&view(u16::MAX - 1), prior);
        capped.update(&view(0), prior);
        capped.update(&view(MAX_CATCH_UP), prior);
        assert_eq!(gap.hidden(1), capped.hidden(1));
    }

    /// A gap caught up with the known incidents' severities found once
    /// (more of them than [`KNOWN_SEVERITIES`], many unseen for longer
    /// than the power table, some past tau by now) goes through the same
    /// states, bit for bit, as the same steps caught up one at a time,
    /// each finding them.
    #[test]
    fn a_gap_caught_up_at_once_is_the_steps_one_at_a_time() {
        const N: usize = 200;
        let nodes: [Node; N] = core::array::from_fn(|i| Node {
            cell: Cell::new((i % 16) as u8, (i / 16) as u8),
            assets: 10,
            ..Node::default()
        });
        let edges: heapless::Vec<SpreadEdge, { 2 * N }> = (0..N as u16)
            .flat_map(|i| {
                [(i + 1) % N as u16, (i + 17) % N as u16].map(move |j| SpreadEdge {
                    from: NodeId(i),
                    to: NodeId(j),
                    coupling: 0.2 + 0.1 * f32::from(i % 5),
                })
            })
            .collect();
        let category = [AssetCategory { flammability: 0.8 }];
        let site = Site::new(16, 13, &nodes, &category, &[], &edges).unwrap();
        // The line's incident model, growing slower (so that some incidents
        // unseen for long are still below tau).
        let incident = IncidentParams {
            growth: 0.01,
            ..line().1
        };
        let world = (site, incident);
        let t = 400;
        // Every third node normal; the rest incidents seen 0 to 390 steps
        // ago, at severities from 1 to 80.
        let mut seen = [u16::MAX; N];
        let mut view_nodes = nodes;
        for (i, (node, seen)) in view_nodes.iter_mut().zip(seen.iter_mut()).enumerate() {
            if i % 3 != 0 {
                node.state = NodeState::Incident;
                node.severity = 1.0 + (i * 37 % 80) as f32;
                *seen = t - (i * 13 % 391) as u16;
            }
        }
        let sites = NodeSet::default();
        let prior = Prior {
            sites: &sites,
            count: 0,
        };
        let start = at(&world, &nodes, &[u16::MAX; N], t - 6);
        let view = at(&world, &view_nodes, &seen, t);
        let mut at_once = Belief::new();
        at_once.update(&start, prior);
        // Unseen incidents to spread: some hidden chance on normal nodes.
        for (i, h) in at_once.unseen.hidden.iter_mut().enumerate().take(N) {
            *h = if i % 3 == 0 { 0.25 } else { 0.0 };
        }
        let mut one_at_a_time = at_once.clone();
        let known = || {
            let mut set = NodeSet::default();
            view.known_incidents().for_each(|i| set.insert(i));
            set
        };
        assert!(view.known_incidents().count() > KNOWN_SEVERITIES);
        let clock = IncidentClock::new(incident);
        let stale = |i: &NodeId| t - seen[i.index()] >= crate::spread::POWER_STEPS as u16;
        let alive = |i: &NodeId| view.estimated_severity(*i, &clock).is_some();
        let count = |f: &dyn Fn(&NodeId) -> bool| view.known_incidents().filter(f).count();
        let (stale_alive, gone) = (count(&|i| stale(i) && alive(i)), count(&|i| !alive(i)));
        assert!(stale_alive > 5 && gone > 10, "{stale_alive} {gone}");
        (at_once.known, one_at_a_time.known) = (known(), known());
        at_once.catch_up(&view, 6);
        for _ in 0..6 {
            one_at_a_time.catch_up(&view, 1);
        }
        let bits = |b: &Belief| {
            let u = &b.unseen;
            (u.hidden.map(f32::to_bits), u.severity.map(f32::to_bits))
        };
        assert_eq!(bits(&at_once), bits(&one_at_a_time));
        assert!(
            at_once.unseen.hidden.iter().any(|h| *h > 0.25),
            "nothing spread"
        );
    }

    /// A belief that keeps the unseen incidents' hazard from its risk
    /// ([`Belief::risk_and_carry`]) goes through the same states and gives
    /// the same risks, bit for bit, as one that computes it in each spread:
    /// 12 nodes on a ring with chords, incidents seen and unseen coming and
    /// going, a gap of three steps and steps without a risk.
    #[test]
    fn the_carried_hazard_is_the_hazard_the_spread_computes() {
        let nodes: [Node; 12] = core::array::from_fn(|i| Node {
            cell: Cell::new(i as u8, 0),
            category: (i % 2) as u8,
            assets: 10,
            ..Node::default()
        });
        let edges: heapless::Vec<SpreadEdge, 48> = (0..12u16)
            .flat_map(|i| {
                [(i + 1) % 12, (i + 5) % 12].map(move |j| SpreadEdge {
                    from: NodeId(i),
                    to: NodeId(j),
                    coupling: 0.3 + 0.05 * f32::from(i % 7),
                })
            })
            .collect();
        let category = [
            AssetCategory { flammability: 1.0 },
            AssetCategory { flammability: 0.6 },
        ];
        let site = Site::new(12, 1, &nodes, &category, &[], &edges).unwrap();
        let world = (site, line().1);
        let mut sites = NodeSet::default();
        for i in [0, 3, 7] {
            sites.insert(NodeId(i));
        }
        let prior = Prior {
            sites: &sites,
            count: 2,
        };
        let (mut carrying, mut computing) = (Belief::new(), Belief::new());
        let mut view_nodes = nodes;
        let mut seen = [u16::MAX; 12];
        let mut carried_steps = 0;
        for t in (0..60u16).filter(|t| !(20..23).contains(t)) {
            for (i, node) in view_nodes.iter_mut().enumerate() {
                if (usize::from(t) + i) % 5 == 0 {
                    seen[i] = t;
                    node.state = if (usize::from(t) * 7 + i) % 9 == 0 {
                        NodeState::Incident
                    } else {
                        NodeState::Normal
                    };
                    node.severity = if node.state == NodeState::Incident {
                        3.0 + f32::from(t)
                    } else {
                        0.0
                    };
                }
            }
            let view = at(&world, &view_nodes, &seen, t);
            carried_steps += usize::from(carrying.carried_for.is_some());
            carrying.update(&view, prior);
            computing.update(&view, prior);
            for i in 0..12 {
                assert_eq!(
                    carrying.hidden(i).to_bits(),
                    computing.hidden(i).to_bits(),
                    "t {t} node {i}"
                );
                assert_eq!(
                    carrying.hidden_severity(i).to_bits(),
                    computing.hidden_severity(i).to_bits(),
                    "t {t} node {i}"
                );
            }
            if t % 11 != 4 {
                let (mut a, mut b) = ([0.0f32; 12], [0.0f32; 12]);
                carrying.risk_and_carry(&view, HORIZON, |_| 1, &mut a);
                computing.risk(&view, HORIZON, |_| 1, &mut b);
                assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "t {t}");
            }
        }
        assert!(
            carried_steps > 40,
            "only {carried_steps} steps carried the hazard"
        );
        assert!((0..12).any(|i| carrying.hidden(i) > 0.0 && carrying.hidden(i) < 1.0));
    }
}
