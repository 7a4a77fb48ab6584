//! Incident spread: g_ij = g_j(f_i(t)), the spread matrix G* (Eq. matrix) and
//! the superposed probability P_j (Eq. Pj).
//!
//! The paper leaves g open. We take
//!
//! ```text
//! g_ij = 1 - exp(-beta * kappa_ij * phi_j * f_i(t) / tau)
//! ```
//!
//! for an edge i -> j of G' with coupling kappa_ij, where phi_j is the
//! flammability of j's asset category, tau the destruction threshold and beta
//! the site's spread rate. It is 0 when there is no incident at i, grows with
//! the severity, and stays below 1. Because every g_ij has this exponential
//! form, the superposition of Eq. Pj collapses to one exponential per node:
//!
//! ```text
//! P_j = 1 - prod_i (1 - g_ij) = 1 - exp(-sum_i beta * kappa_ij * phi_j * f_i / tau)
//! ```
//!
//! [`ignition_probabilities`] computes it that way (one `expf` per node, which
//! keeps the simulator fast); [`superpose`] is the literal product for any list
//! of g values, and a test checks that the two agree.
//!
//! All arithmetic is `f32` through `libm`, so the host and a Cortex-M target
//! compute the same bits.

use crate::float::{ceil_steps, float_step, max, step_checked};
use crate::world::{MAX_NODES, MAX_SPREAD_EDGES, Node, NodeId, NodeState, Site};

/// The incident model of a site (Sec. IV-B, Def. 4). All severities are in the
/// same unit as `tau`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IncidentParams {
    /// Severity f_i of a newly started incident.
    pub initial_severity: f32,
    /// Growth per step: f(t+1) = f(t) * (1 + growth) while nobody fights it.
    pub growth: f32,
    /// Destruction threshold tau: above it the node is scrapped.
    pub tau: f32,
    /// Spread rate beta of g_ij.
    pub spread_rate: f32,
    /// Severity one working vehicle removes per step (rescue).
    pub rescue_rate: f32,
    /// Critical value m: a rescued incident below it goes out.
    pub extinguish_below: f32,
}

impl IncidentParams {
    /// Checks that every parameter is finite and in its documented range.
    pub fn validate(&self) -> Result<(), &'static str> {
        let finite = [
            self.initial_severity,
            self.growth,
            self.tau,
            self.spread_rate,
            self.rescue_rate,
            self.extinguish_below,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite {
            return Err("every incident parameter must be a finite number");
        }
        if self.tau <= 0.0 {
            return Err("tau must be positive");
        }
        if !(self.initial_severity > 0.0 && self.initial_severity < self.tau) {
            return Err("initial_severity must lie in (0, tau)");
        }
        if self.growth < 0.0 || self.spread_rate < 0.0 || self.rescue_rate <= 0.0 {
            return Err("growth and spread_rate must be >= 0 and rescue_rate > 0");
        }
        if !(self.extinguish_below >= 0.0 && self.extinguish_below < self.initial_severity) {
            return Err("extinguish_below must lie in [0, initial_severity)");
        }
        Ok(())
    }

    /// g_ij for a source of severity `source_severity`, an edge of coupling
    /// `coupling` and a target of flammability `flammability`.
    pub fn spread_probability(
        &self,
        source_severity: f32,
        coupling: f32,
        flammability: f32,
    ) -> f32 {
        1.0 - libm::expf(-self.hazard(source_severity, coupling, flammability))
    }

    /// -ln(1 - g_ij): the additive hazard of one edge.
    #[inline]
    pub fn hazard(&self, source_severity: f32, coupling: f32, flammability: f32) -> f32 {
        if source_severity <= 0.0 {
            return 0.0;
        }
        self.spread_rate * coupling * flammability * (source_severity / self.tau)
    }

    /// Severity after one step of unchecked growth.
    pub fn grown(&self, severity: f32) -> f32 {
        severity * (1.0 + self.growth)
    }

    /// Steps until an unchecked incident of `severity` passes tau, rounded up
    /// (`u16::MAX` when it never does).
    pub fn steps_to_destruction(&self, severity: f32) -> u16 {
        self.steps_to_destruction_by(severity, self.log_growth())
    }

    /// ln(1 + growth): the log of one step's growth factor, for
    /// [`IncidentParams::steps_to_destruction_by`].
    pub fn log_growth(&self) -> f32 {
        libm::log1pf(self.growth)
    }

    /// [`IncidentParams::steps_to_destruction`] with its `log_growth`
    /// computed once for many severities (the same result, bit for bit).
    pub fn steps_to_destruction_by(&self, severity: f32, log_growth: f32) -> u16 {
        if severity > self.tau {
            return 0;
        }
        if severity <= 0.0 || self.growth <= 0.0 {
            return u16::MAX;
        }
        ceil_steps(libm::logf(self.tau / severity) / log_growth, 0)
    }

    /// Steps `vehicles` vehicles need to bring `severity` below m
    /// (t_n = CT_i / n, Sec. IV-C); `u16::MAX` for no vehicles.
    pub fn steps_to_extinguish(&self, severity: f32, vehicles: u16) -> u16 {
        if vehicles == 0 {
            return u16::MAX;
        }
        let rate = self.rescue_rate * f32::from(vehicles);
        ceil_steps(max(severity - self.extinguish_below, 0.0) / rate, 1)
    }
}

/// Steps that [`IncidentClock`] tabulates: the growth factor over fewer
/// steps of age, and the severities that last fewer steps than this.
pub const CLOCK_STEPS: usize = 32;

/// Ages of the growth table of [`IncidentClock::grown`]: a known incident
/// last seen this many steps ago or more has its growth computed
/// (`powf`, about 240 instructions on the Cortex-M4F). More than
/// [`CLOCK_STEPS`], for a known incident may go unseen for long.
pub const POWER_STEPS: usize = 128;

/// The timing of one incident model, tabulated once: the same numbers as
/// [`IncidentParams::steps_to_destruction`] and as `powf(1 + growth, age)`,
/// bit for bit, without a logarithm or a power per call where the tables
/// answer (about 30 steps ahead, what the belief's horizon looks at).
///
/// `steps_to_destruction` is ceil(logf(tau / f) / ln(1 + growth)): a
/// non-increasing step function of the severity f. The table holds, per
/// k in 1..=[`CLOCK_STEPS`], the largest severity that lasts at least k
/// steps, found by bisection over the bits of the positive floats (their
/// order is the integers' order). A bisection is only right if the
/// function is monotone, which holds for the exact logarithm but is not
/// promised for `logf` (below one unit in the last place from it): so each
/// step of the table is checked on every float within a window of units
/// around it, wide enough that outside it the rounding errors of `logf`,
/// the quotient and the division by ln(1 + growth) cannot carry the value
/// across the step (the window grows with ln(1 + growth); see
/// `window`). A table that fails a check, or a growth too fast for the
/// argument, is not used: every call then computes.
///
/// ```
/// use runtime::spread::{IncidentClock, IncidentParams};
///
/// let params = IncidentParams { initial_severity: 5.0, growth: 0.05, tau: 100.0,
///     spread_rate: 0.5, rescue_rate: 5.0, extinguish_below: 1.0 };
/// let clock = IncidentClock::new(params);
/// for f in [0.0, 1.0, 22.0, 60.0, 99.9, 100.0, 101.0] {
///     assert_eq!(clock.steps_to_destruction(f), params.steps_to_destruction(f));
///     assert_eq!(clock.steps_to_destruction_within(f, 30),
///                params.steps_to_destruction(f).min(30));
/// }
/// assert_eq!(clock.grown(10.0, 3), 10.0 * libm::powf(1.05, 3.0));
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct IncidentClock {
    params: IncidentParams,
    log_growth: f32,
    /// `powers[a]`: (1 + growth)^a by `libm::powf`.
    powers: [f32; POWER_STEPS],
    /// `lasting[k - 1]`: the largest severity that lasts at least k steps
    /// (non-increasing in k); used only when `tabulated`.
    lasting: [f32; CLOCK_STEPS],
    tabulated: bool,
}

/// [`IncidentClock::steps_to_destruction_within`] at one cap
/// ([`IncidentClock::within`]).
#[derive(Clone, Copy, Debug)]
pub struct Within<'a> {
    clock: &'a IncidentClock,
    cap: u16,
    /// The largest severity that lasts at least `cap` steps by the table
    /// (NaN when the table cannot say so).
    least: f32,
}

impl Within<'_> {
    /// `steps_to_destruction_within(severity, cap)`, the same number.
    #[inline(always)]
    pub fn steps(&self, severity: f32) -> u16 {
        if severity <= self.least {
            self.cap
        } else {
            self.clock.steps_to_destruction_within(severity, self.cap)
        }
    }
}

impl IncidentClock {
    /// The clock of `params`, made once with the mission, not in a step:
    /// about 32 x 110 logarithms for the shipped sites' growth, at most
    /// about 32 x 860 for the fastest growth it tabulates (the window
    /// widens with ln(1 + growth)), and [`POWER_STEPS`] powers.
    pub fn new(params: IncidentParams) -> Self {
        let base = 1.0 + params.growth;
        let mut clock = Self::untabulated(params);
        clock.tabulated = clock.tabulate();
        if clock.tabulated {
            clock.powers = core::array::from_fn(|a| libm::powf(base, a as f32));
        }
        clock
    }

    /// A clock of `params` without tables: every call computes (what a
    /// step that has no made clock at hand uses).
    pub fn untabulated(params: IncidentParams) -> Self {
        Self {
            params,
            log_growth: params.log_growth(),
            powers: [0.0; POWER_STEPS],
            lasting: [0.0; CLOCK_STEPS],
            tabulated: false,
        }
    }

    /// The incident model it was made for.
    pub fn params(&self) -> &IncidentParams {
        &self.params
    }

    /// ln(1 + growth), as [`IncidentParams::log_growth`] gives it.
    pub fn log_growth(&self) -> f32 {
        self.log_growth
    }

    /// `severity` grown unchecked for `age` steps: `severity * powf(1 +
    /// growth, age)`, the power from the table below [`POWER_STEPS`].
    #[inline]
    pub fn grown(&self, severity: f32, age: u16) -> f32 {
        let power = match self.powers.get(usize::from(age)) {
            Some(p) if self.tabulated => *p,
            _ => libm::powf(1.0 + self.params.growth, f32::from(age)),
        };
        severity * power
    }

    /// [`IncidentParams::steps_to_destruction`] of `severity`, from the
    /// table when it is below [`CLOCK_STEPS`].
    #[inline]
    pub fn steps_to_destruction(&self, severity: f32) -> u16 {
        self.steps_to_destruction_within(severity, u16::MAX)
    }

    /// `steps_to_destruction(severity).min(cap)`, from the table when
    /// either is below [`CLOCK_STEPS`] (`cap` at most [`CLOCK_STEPS`]: no
    /// logarithm at all).
    #[inline]
    pub fn steps_to_destruction_within(&self, severity: f32, cap: u16) -> u16 {
        let direct = || {
            self.params
                .steps_to_destruction_by(severity, self.log_growth)
                .min(cap)
        };
        // NaN: the table would say 0, the formula may not (growth <= 0).
        if !self.tabulated || severity.is_nan() {
            return direct();
        }
        let k = usize::from(cap).min(CLOCK_STEPS);
        let lasting = self.lasting.get(..k).unwrap_or(&[]);
        match lasting.last() {
            // It lasts at least k steps: the cap, or compute past the table.
            Some(last) if severity <= *last => {
                if usize::from(cap) <= CLOCK_STEPS {
                    cap
                } else {
                    direct()
                }
            }
            // The number of steps it lasts at least.
            _ => lasting.partition_point(|t| severity <= *t) as u16,
        }
    }

    /// [`IncidentClock::steps_to_destruction_within`] for many severities
    /// at one `cap`: the severities that last at least `cap` steps (most of
    /// those of a belief's unseen incidents) answered by one comparison.
    pub fn within(&self, cap: u16) -> Within<'_> {
        let k = usize::from(cap).min(CLOCK_STEPS);
        let least = match self.lasting.get(..k).and_then(<[f32]>::last) {
            Some(last) if self.tabulated && usize::from(cap) <= CLOCK_STEPS => *last,
            // No severity takes the shortcut (NaN compares false).
            _ => f32::NAN,
        };
        Within {
            clock: self,
            cap,
            least,
        }
    }

    /// Steps of severity `f` by the formula (out of line: the table is
    /// made once, and its many calls need not each hold the logarithm).
    #[inline(never)]
    fn steps(&self, f: f32) -> u16 {
        self.params.steps_to_destruction_by(f, self.log_growth)
    }

    /// Fills `lasting` by bisection and checks each step's window; false
    /// when the table cannot be trusted (then it is not used).
    fn tabulate(&mut self) -> bool {
        let tau = self.params.tau;
        if !(tau > 0.0 && tau.is_finite()) {
            return false;
        }
        let Some(window) = window(self.log_growth, self.params.growth) else {
            return false;
        };
        let top = tau.to_bits();
        let mut previous = top;
        for k in 1..=CLOCK_STEPS as u16 {
            // lasts(bits 1, the least positive float) >= k; lasts(tau) = 0.
            let lasts = |bits: u32| self.steps(f32::from_bits(bits)) >= k;
            if !lasts(1) {
                return false;
            }
            let (yes, no) = float_step(1, top, lasts);
            let stepped = step_checked((yes, no), window, (1, top), lasts);
            if yes > previous || !stepped {
                return false;
            }
            previous = yes;
            if let Some(slot) = self.lasting.get_mut(usize::from(k - 1)) {
                *slot = f32::from_bits(yes);
            }
        }
        true
    }
}

/// Units in the last place around a step of [`IncidentClock`]'s table to
/// check, or `None` for a growth too fast to tabulate.
///
/// y = logf(tau / f) / g (g = ln(1 + growth) as a float, y < 33 in the
/// table) is off the exact ln(tau / f) / g by less than 2^-24 / g (the
/// quotient's rounding) + 33 g 2^-23 / g (`logf`'s error, below one unit
/// in the last place) + 33 x 2^-24 (the division's rounding): under
/// 2^-24 (99 + 1 / g). A move of w units of f moves the exact value by
/// at least w 2^-24 / g. So past w = 2 (99 g + 1) units from a step
/// (where y is within its error of an integer) y is on its side of the
/// integer; the window is twice that, plus 16.
fn window(log_growth: f32, growth: f32) -> Option<u32> {
    if !(growth > 0.0 && log_growth > 0.0 && log_growth <= 1.0) {
        return None;
    }
    Some(16 + libm::ceilf(4.0 * (99.0 * log_growth + 1.0)) as u32)
}

/// Eq. Pj literally: P = 1 - prod (1 - g) over the given spread probabilities.
pub fn superpose(spread_probabilities: impl IntoIterator<Item = f32>) -> f32 {
    1.0 - spread_probabilities
        .into_iter()
        .fold(1.0f32, |keep, g| keep * (1.0 - g.clamp(0.0, 1.0)))
}

/// P_j for every node of `nodes` (a node view over `site`'s graphs): the
/// probability that a normal node gets an incident in the next step. Nodes
/// that are not normal get 0: they cannot start a new incident. Writes
/// `nodes.len()` entries of `out` (at most `out.len()`).
pub fn ignition_probabilities(
    site: &Site,
    nodes: &[Node],
    params: &IncidentParams,
    out: &mut [f32],
) {
    let mut hazard = [0.0f32; MAX_NODES];
    for (source, node) in nodes.iter().enumerate() {
        if node.state != NodeState::Incident {
            continue;
        }
        for (target, coupling) in site.spread.out_edges(NodeId(source as u16)) {
            let flammability = site.flammability(target);
            if let Some(h) = hazard.get_mut(target.index()) {
                *h += params.hazard(node.severity, coupling, flammability);
            }
        }
    }
    for ((p, h), node) in out.iter_mut().zip(hazard.iter()).zip(nodes.iter()) {
        *p = if node.state == NodeState::Normal && *h > 0.0 {
            1.0 - libm::expf(-*h)
        } else {
            0.0
        };
    }
}

/// The spread matrix G* (Eq. matrix): f_i on the diagonal and g_ij off it.
///
/// Only edges of G' can carry a non-zero g_ij, so the matrix is stored sparse:
/// the diagonal, and one g per edge of G' in the order of
/// [`crate::world::SpreadGraph::out_edges`].
#[derive(Clone, Debug)]
pub struct SpreadMatrix {
    diagonal: [f32; MAX_NODES],
    off_diagonal: [f32; MAX_SPREAD_EDGES],
    node_count: usize,
}

impl SpreadMatrix {
    /// G* of the node view `nodes` over `site`'s spread graph.
    pub fn new(site: &Site, nodes: &[Node], params: &IncidentParams) -> Self {
        let mut matrix = Self {
            diagonal: [0.0; MAX_NODES],
            off_diagonal: [0.0; MAX_SPREAD_EDGES],
            node_count: nodes.len().min(MAX_NODES),
        };
        let mut edge = 0usize;
        for (source, node) in nodes.iter().enumerate().take(MAX_NODES) {
            let f = if node.state == NodeState::Incident {
                node.severity
            } else {
                0.0
            };
            if let Some(d) = matrix.diagonal.get_mut(source) {
                *d = f;
            }
            for (target, coupling) in site.spread.out_edges(NodeId(source as u16)) {
                if let Some(g) = matrix.off_diagonal.get_mut(edge) {
                    *g = params.spread_probability(f, coupling, site.flammability(target));
                }
                edge += 1;
            }
        }
        matrix
    }

    /// Entry (i, j): f_i when i == j, g_ij otherwise (0 off G'). Out-of-range
    /// ids read as 0.
    pub fn get(&self, site: &Site, i: NodeId, j: NodeId) -> f32 {
        if i.index() >= self.node_count || j.index() >= self.node_count {
            return 0.0;
        }
        if i == j {
            return self.diagonal.get(i.index()).copied().unwrap_or(0.0);
        }
        let before: usize = (0..i.0)
            .map(|n| site.spread.out_edges(NodeId(n)).len())
            .sum();
        site.spread
            .out_edges(i)
            .position(|(target, _)| target == j)
            .and_then(|k| self.off_diagonal.get(before + k).copied())
            .unwrap_or(0.0)
    }

    /// Column j superposed by Eq. Pj: the probability that the incidents of
    /// the row nodes spread to j.
    pub fn superposed(&self, site: &Site, j: NodeId) -> f32 {
        superpose(
            site.node_ids()
                .filter(|i| *i != j)
                .map(|i| self.get(site, i, j)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{AssetCategory, Cell, SpreadEdge};

    #[test]
    fn paper_worked_example_of_eq_pj() {
        // Sec. IV-B: g13 = g23 = 0.7 gives P3 = 0.91; g14 = 0.8, g24 = 0.9 gives P4 = 0.98.
        assert!((superpose([0.7, 0.7]) - 0.91).abs() < 1e-6);
        assert!((superpose([0.8, 0.9]) - 0.98).abs() < 1e-6);
        assert_eq!(superpose([]), 0.0);
    }

    fn params() -> IncidentParams {
        IncidentParams {
            initial_severity: 1.0,
            growth: 0.05,
            tau: 100.0,
            spread_rate: 2.0,
            rescue_rate: 2.0,
            extinguish_below: 0.5,
        }
    }

    /// Nodes 0 and 1 burn and spread into 2 and 3, as in the paper's figure.
    fn four_node_site() -> (Site, [Node; 4]) {
        let mut nodes = [Node::default(); 4];
        for (i, n) in nodes.iter_mut().enumerate() {
            n.cell = Cell::new(i as u8, 0);
        }
        nodes[0].state = NodeState::Incident;
        nodes[0].severity = 60.0;
        nodes[1].state = NodeState::Incident;
        nodes[1].severity = 80.0;
        let e = |from, to, coupling| SpreadEdge {
            from: NodeId(from),
            to: NodeId(to),
            coupling,
        };
        let edges = [e(0, 2, 1.0), e(1, 2, 0.5), e(0, 3, 0.7), e(1, 3, 1.0)];
        let site = Site::new(
            4,
            1,
            &nodes,
            &[AssetCategory { flammability: 0.9 }],
            &[],
            &edges,
        )
        .unwrap();
        (site, nodes)
    }

    #[test]
    fn fast_superposition_equals_the_literal_product() {
        let (site, nodes) = four_node_site();
        let p = params();
        let matrix = SpreadMatrix::new(&site, &nodes, &p);
        let mut fast = [0.0f32; 4];
        ignition_probabilities(&site, &nodes, &p, &mut fast);
        for j in 2..4 {
            let literal = matrix.superposed(&site, NodeId(j));
            assert!(
                (fast[j as usize] - literal).abs() < 1e-6,
                "node {j}: {fast:?} vs {literal}"
            );
            assert!(literal > 0.0 && literal < 1.0);
        }
        // Burning nodes cannot newly ignite.
        assert_eq!(&fast[..2], &[0.0, 0.0]);
        assert_eq!(matrix.get(&site, NodeId(1), NodeId(1)), 80.0);
        assert_eq!(matrix.get(&site, NodeId(2), NodeId(0)), 0.0);
        assert!(
            (matrix.get(&site, NodeId(0), NodeId(3)) - p.spread_probability(60.0, 0.7, 0.9)).abs()
                < 1e-7
        );
        assert_eq!(matrix.get(&site, NodeId(9), NodeId(0)), 0.0);
    }

    /// The incident models of the shipped sites, and others of every pace.
    fn models() -> impl Iterator<Item = IncidentParams> {
        let sites = [(5.0, 0.008, 100.0), (10.0, 0.04, 100.0), (5.0, 0.18, 100.0)];
        let others = [
            (1.0, 0.0005, 10.0),
            (0.3, 0.3, 1.0),
            (50.0, 1.5, 400.0),
            (5.0, 2.0, 100.0),
        ];
        sites
            .into_iter()
            .chain(others)
            .map(|(initial_severity, growth, tau)| IncidentParams {
                initial_severity,
                growth,
                tau,
                ..params()
            })
    }

    /// A clock's answer against the formula's, capped and not.
    fn check(clock: &IncidentClock, f: f32) {
        let p = clock.params();
        let exact = p.steps_to_destruction(f);
        assert_eq!(clock.steps_to_destruction(f), exact, "{p:?} at {f:e}");
        for cap in [0, 1, 7, 29, 30, 31, 32, 33, 500] {
            let within = clock.steps_to_destruction_within(f, cap);
            assert_eq!(within, exact.min(cap), "{p:?} at {f:e}, cap {cap}");
            assert_eq!(
                clock.within(cap).steps(f),
                within,
                "{p:?} at {f:e}, cap {cap}"
            );
        }
    }

    #[test]
    fn the_clock_answers_as_the_formula_does() {
        let mut seed = 0x2545_f491u32;
        for p in models() {
            let clock = IncidentClock::new(p);
            // Tabulated where the argument holds (ln(1 + growth) <= 1).
            assert_eq!(clock.tabulated, p.log_growth() <= 1.0, "{p:?}");
            // Every float around each step of the table, far past its window.
            for last in clock.lasting.iter().filter(|_| clock.tabulated) {
                let bits = last.to_bits();
                for b in bits - 4096..=bits + 4096 {
                    check(&clock, f32::from_bits(b));
                }
            }
            for f in [
                f32::NAN,
                0.0,
                -0.0,
                -1.0,
                f32::INFINITY,
                f32::NEG_INFINITY,
                1e-40,
                p.tau,
            ] {
                check(&clock, f);
            }
            for _ in 0..20_000 {
                let r = crate::testing::xorshift(&mut seed);
                check(&clock, (r as f32 / u32::MAX as f32) * 2.0 * p.tau - 0.1);
            }
            // Both sides of the table's end.
            for age in 0..POWER_STEPS as u16 + 8 {
                let power = libm::powf(1.0 + p.growth, f32::from(age));
                assert_eq!(clock.grown(3.5, age), 3.5 * power);
            }
        }
        // No growth: nothing to tabulate, every call computes.
        let still = IncidentClock::new(IncidentParams {
            growth: 0.0,
            ..params()
        });
        assert!(!still.tabulated);
        check(&still, 5.0);
        check(&still, f32::NAN);
    }

    #[test]
    fn timings_follow_growth_and_rescue() {
        let p = params();
        // 1 * 1.05^n > 100 first at n = 95.
        assert_eq!(p.steps_to_destruction(1.0), 95);
        assert_eq!(p.steps_to_destruction(101.0), 0);
        // (40 - 0.5) / (2 * 2) = 9.875 -> 10 steps with two vehicles: CT / n.
        assert_eq!(p.steps_to_extinguish(40.0, 2), 10);
        assert_eq!(p.steps_to_extinguish(40.0, 1), 20);
        assert_eq!(p.steps_to_extinguish(40.0, 0), u16::MAX);
        assert!(p.validate().is_ok());
        assert!(IncidentParams { tau: f32::NAN, ..p }.validate().is_err());
    }
}
