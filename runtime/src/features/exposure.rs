//! F_xi kept from step to step, for the GRU's int8 input.
//!
//! The GRU reads a node's F_xi as an int8 level,
//! Q(v) = quantize(min(1, ln(1 + 1000 v / (scale tau)) / 8)) of its
//! vulnerability v = w_i sum_j f_j / d_ij ([`super::node_features`]).
//! Computed as written, v costs |nodes| x |V^f| multiply-adds a step,
//! although a step changes only a few sources: the f32 sum in its fixed
//! order cannot be updated, as rounding depends on the order.
//!
//! [`Exposures`] gives the same levels, bit for bit, from two things kept
//! instead:
//!
//! 1. **An exact integer sum per node** of every source's severity times
//!    the reciprocal of its distance, both in fixed point (rounded down),
//!    updated by the sources that changed: a source's change adds its
//!    difference times the reciprocal to every node, and integers add in
//!    any order. So the f32 sum the formula computes is known to lie in an
//!    interval around it (the error bound is in `Bounds`).
//! 2. **The vulnerabilities where Q steps up** ([`XiLevels`]): found by
//!    bisection and checked, as [`crate::spread::IncidentClock`]'s table
//!    is, so that Q(v) is the number of steps at or below v for every v.
//!
//! When both ends of a node's interval have the same level, that is its
//! level. When they do not (rare: the interval is about 10^-5 of v wide),
//! the node's F_xi is computed as written. A view that the fixed point
//! cannot hold (a severity of 2^e or more, e from tau) is computed as
//! written for every node, and the sums are rebuilt at the next step that
//! can hold it.

use super::{
    FEATURES, assets_feature, category_feature, exposure_over, incident_feature, nonzero_scale,
    xi_feature,
};
use heapless::Vec;
use runtime_dsp::{Change, Gathering, Reciprocals, gather_pairs, high_product};

use crate::float::{float_step, power_of_two, step_checked};
use crate::message::NodeSet;
use crate::predictor::quantize_by;
use crate::world::{Cell, MAX_CATEGORIES, MAX_NODES, Node, NodeId, NodeState, Site};

// The sums stay below 2^32 for at most 256 sources (see `term`).
const _: () = assert!(MAX_NODES <= 256);

/// Levels of the GRU's int8 input above 0.
const LEVELS: usize = 127;

/// Buckets of [`XiLevels`]' index: eight per octave of v from the first
/// step, enough for the 16.5 octaves from x = e^(4 / 127) - 1 (the
/// lowest first step) to x = e^8 - 1 (the last).
const BUCKETS: usize = 144;

/// Bits below a bucket's: the floats' exponent and three bits of their
/// fraction name it.
const BUCKET_SHIFT: u32 = 20;

/// Most steps of [`XiLevels`] in one bucket (and in the last bucket and
/// past it), which its tabulation checks on x86-64: a bucket spans at most a ratio
/// of 9/8 of v (ln 0.118), and consecutive steps are more than
/// e^(8 / 127) apart (ln 0.063), since x_k = e^(8 (k - 1/2) / 127) - 1
/// grows faster than e^(8 k / 127). So a level is counted on from its
/// bucket's start by two comparisons, without a loop.
const BUCKET_STEPS: usize = 2;

/// Bits of the fixed-point reciprocals: entry d of [`FIXED_RECIPROCAL`]'s
/// table is 1 / d in units of 2^-27 (at most 2^27).
const RECIPROCAL_BITS: i32 = 27;

/// Bits of a source's fixed-point severity F (severities below 2^e in
/// units of 2^(e - 29): below 2^29, so that F and R multiply as `i32`s
/// and a term is below 2^24, see [`term`]).
const SEVERITY_BITS: i32 = 29;

/// Changes of sources that [`Exposures::changed`] keeps between two
/// [`Exposures::rows`], each a pass over the nodes when the rows are
/// made; one more, and the sums are built again instead (none of the
/// passes made): so that a step's cost stays within about 8 passes and a
/// build of the sums when every source changes.
const MAX_PASSES: usize = 8;

/// Entries of [`FIXED_RECIPROCAL`]: a power of two above the largest sum
/// of four byte differences (`USAD8` of two words, at most 1,020, which
/// the compiler knows), so that a distance of packed cells indexes it with
/// no mask or check.
const FIXED_RECIPROCALS: usize = runtime_dsp::RECIPROCALS;

/// [`RECIPROCAL`] in units of 2^-27, rounded down, and on past the
/// distances of a grid: 2^27 / d in `f32`, truncated, which is 1 / d in
/// `f32` times 2^27 (a product by a power of two, exact; a test checks
/// every entry). Entry 0 is 0, as a node's own incident does not expose
/// it. Made by the compiler.
static FIXED_RECIPROCAL: Reciprocals<{ RECIPROCAL_BITS as u32 }> = Reciprocals::new();

/// The bits of +infinity: every non-negative float is at or below them,
/// in the integers' order.
const INFINITY_BITS: u32 = 0x7f80_0000;

/// Q(v), the GRU's level of a vulnerability, as the feature rows compute
/// it: the F_xi feature of `v`, rounded to the GRU's int8.
#[inline]
fn level_of(v: f32, scale: f32, tau: f32, inverse_scale: f32) -> i8 {
    quantize_by(xi_feature(v, scale, tau), inverse_scale)
}

/// The GRU's int8 level of a vulnerability, from a table of the
/// vulnerabilities where it steps up.
///
/// Q(v) (the GRU's level of a vulnerability, see [`Exposures`]) is a
/// non-decreasing step function of v >= 0 for the exact logarithm;
/// `log1pf` is within one unit in the last place of it, which does not
/// promise that. So, as for
/// [`crate::spread::IncidentClock`]: per level k, the least v with
/// Q(v) >= k is found by bisection over the bits of the non-negative
/// floats (their order is the integers'), and Q is checked on every float
/// within a window of units on both sides of it. Outside the window the
/// rounding errors cannot carry Q across the step (`window`), so Q(v) is
/// the number of steps at or below v, for every v. A table that fails a
/// check is not used ([`XiLevels::tabulated`]).
///
/// ```
/// use runtime::features::XiLevels;
///
/// let levels = XiLevels::new(100.0, 50.0, 127.0);
/// assert!(levels.tabulated());
/// for v in [0.0, 1e-4, 0.2, 3.0, 1e3, 1e9, f32::INFINITY] {
///     assert_eq!(levels.level(v), levels.computed(v));
/// }
/// ```
#[derive(Clone, Debug)]
pub struct XiLevels {
    /// tau, the nonzero assets' scale and the GRU's inverse input scale,
    /// as bits: what the table was made for.
    key: [u32; 3],
    /// Per level k (from 1), the least vulnerability of level k or more;
    /// NaN past the last level (and [`BUCKET_STEPS`] more), so that no v
    /// is at or above them.
    steps: [f32; LEVELS + BUCKET_STEPS],
    /// Levels in `steps`: Q(+infinity).
    count: u8,
    /// The bucket of the first step (v's bits shifted by `BUCKET_SHIFT`).
    base: u32,
    /// Per bucket, the steps below its first float: where a search of v
    /// in it starts.
    start: [u8; BUCKETS],
    tabulated: bool,
}

impl XiLevels {
    /// The table of Q for an incident model's `tau`, the predictor's
    /// `assets_scale` and its `inverse_scale`
    /// ([`crate::predictor::Predictor::inverse_input_scale`]).
    ///
    /// Cost: made once, not in a step; at most about 127 x (32 + 300)
    /// evaluations of Q.
    pub fn new(tau: f32, assets_scale: f32, inverse_scale: f32) -> Self {
        let scale = nonzero_scale(assets_scale);
        let mut levels = Self {
            key: [tau.to_bits(), scale.to_bits(), inverse_scale.to_bits()],
            steps: [f32::NAN; LEVELS + BUCKET_STEPS],
            count: 0,
            base: 0,
            start: [0; BUCKETS],
            tabulated: false,
        };
        levels.tabulated = levels.tabulate();
        levels
    }

    /// Whether the table holds Q (else [`XiLevels::level`] computes).
    pub fn tabulated(&self) -> bool {
        self.tabulated
    }

    /// Whether the table was made for these parameters.
    fn serves(&self, tau: f32, scale: f32, inverse_scale: f32) -> bool {
        self.tabulated && self.key == [tau.to_bits(), scale.to_bits(), inverse_scale.to_bits()]
    }

    /// Q(v) as the feature rows compute it.
    pub fn computed(&self, v: f32) -> i8 {
        let [tau, scale, inverse] = self.key.map(f32::from_bits);
        level_of(v, scale, tau, inverse)
    }

    /// Q(v): from the table when it is tabulated and `v` is a number.
    pub fn level(&self, v: f32) -> i8 {
        if !self.tabulated || v.is_nan() {
            return self.computed(v);
        }
        self.index(v) as i8
    }

    /// The number of steps at or below `v` (not NaN): counted on from the
    /// start of its bucket, which holds at most [`BUCKET_STEPS`] of them
    /// (no step of a later bucket is at or below v). On x86-64 by two
    /// comparisons, not a loop: the loop's exit, mispredicted on most
    /// nodes of a step, took 8% of a host's decision. On the Cortex-M4,
    /// with no such penalty, the loop takes fewer instructions.
    #[inline]
    fn index(&self, v: f32) -> usize {
        // A negative v (its bits negative as an i32) starts at bucket 0.
        let bucket = ((v.to_bits() as i32 >> BUCKET_SHIFT) - self.base as i32).max(0) as usize;
        let from = self
            .start
            .get(bucket)
            .or(self.start.last())
            .map_or(0, |s| usize::from(*s));
        // The NaNs past the steps count none.
        #[cfg(target_arch = "x86_64")]
        {
            let at_or_below = |k: usize| usize::from(self.steps.get(k).is_some_and(|s| *s <= v));
            const _: () = assert!(BUCKET_STEPS == 2);
            from + at_or_below(from) + at_or_below(from + 1)
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let rest = self.steps.get(from..).unwrap_or(&[]);
            from + rest.iter().take_while(|s| **s <= v).count()
        }
    }

    /// The level of every v in `low..=high`, if it is one (from the table:
    /// the caller has checked that it serves).
    #[inline]
    fn level_within(&self, low: f32, high: f32) -> Option<i8> {
        let k = self.index(low);
        match self.steps.get(k) {
            Some(next) if *next <= high => None,
            _ => Some(k as i8),
        }
    }

    /// Fills `steps` by bisection and checks each step's window; false
    /// when the table cannot be trusted.
    fn tabulate(&mut self) -> bool {
        let [tau, scale, inverse] = self.key.map(f32::from_bits);
        if !(tau.is_normal() && tau > 0.0 && inverse.is_finite() && inverse > 0.0) {
            return false;
        }
        let q = |bits: u32| self.computed(f32::from_bits(bits));
        let top = q(INFINITY_BITS);
        if q(0) != 0 || !(1..=LEVELS as i8).contains(&top) {
            return false;
        }
        let c = scale * tau;
        let mut previous = 0u32;
        let mut steps = [f32::NAN; LEVELS + BUCKET_STEPS];
        for (k, slot) in (1..=top).zip(steps.iter_mut()) {
            // q(0) < k <= q(+infinity).
            let below_k = |bits: u32| q(bits) < k;
            let (below, at) = float_step(0, INFINITY_BITS, below_k);
            let Some(window) = window(k, 1000.0 * f32::from_bits(at) / c) else {
                return false;
            };
            let stepped = step_checked((below, at), window, (0, INFINITY_BITS), below_k);
            if at < previous || !stepped {
                return false;
            }
            previous = at;
            *slot = f32::from_bits(at);
        }
        self.steps = steps;
        self.count = top as u8;
        self.base = steps[0].to_bits() >> BUCKET_SHIFT;
        for (b, start) in self.start.iter_mut().enumerate() {
            let first = f32::from_bits((self.base + b as u32) << BUCKET_SHIFT);
            *start = steps
                .get(..top as usize)
                .unwrap_or(&[])
                .partition_point(|s| *s < first) as u8;
        }
        // Each bucket's steps, and those of the last and past it, at most
        // what x86-64's count reads (the target's loop reads any number).
        let ends = self.start.iter().skip(1).copied().chain([top as u8]);
        let mut spans = self.start.iter().zip(ends);
        !cfg!(target_arch = "x86_64")
            || spans.all(|(from, to)| usize::from(to.saturating_sub(*from)) <= BUCKET_STEPS)
    }
}

/// Units in the last place around level `k`'s step (where
/// x = 1000 v / (scale tau) is `x`) to check, or `None` when the argument
/// does not hold there.
///
/// The step is where y = ln(1 + x) / 8 x inverse_scale crosses k - 1/2.
/// The computed y is off by less than 5 units of 2^-24 relative (x's two
/// roundings, `log1pf`'s unit in the last place, the product's rounding;
/// the division by 8 is exact), and the rounding of y + 1/2 moves the
/// crossing by less than k 2^-24: below 8 (y + 1) 2^-24 in all, near the
/// step. A move of n units of v moves v by at least n 2^-24 v, and y by at
/// least y x / ((1 + x) ln(1 + x)) of that, relatively. So past
/// n = 8 (y + 1) / y x (1 + x) ln(1 + x) / x units from the step, y is on
/// its side; the window is twice that, plus 16.
fn window(k: i8, x: f32) -> Option<u32> {
    let y = f32::from(k) - 0.5;
    let ratio = if x < 1e-3 {
        1.0 + x
    } else {
        (1.0 + x) * libm::log1pf(x) / x
    };
    let units = 8.0 * (y + 1.0) / y * ratio;
    if !(units.is_finite() && units > 0.0 && units < 2048.0) {
        return None;
    }
    Some(16 + 2 * libm::ceilf(units) as u32)
}

/// Asset counts whose w_i level [`AssetLevels`] holds.
const ASSET_LEVELS: usize = 256;

/// w_i's int8 level, as the rows quantize it, for every asset count below
/// [`ASSET_LEVELS`]: the same expression, evaluated once for the
/// predictor's scales instead of at every node of every step (a division
/// and two roundings).
#[derive(Clone, Debug)]
struct AssetLevels {
    /// The nonzero assets' scale and the GRU's inverse input scale, as
    /// bits: what the levels were made for.
    key: [u32; 2],
    level: [i8; ASSET_LEVELS],
}

impl AssetLevels {
    fn new(scale: f32, inverse_scale: f32) -> Self {
        Self {
            key: [scale.to_bits(), inverse_scale.to_bits()],
            level: core::array::from_fn(|a| Self::computed(a as u32, scale, inverse_scale)),
        }
    }

    /// w_i's level as the rows compute it.
    #[inline(always)]
    fn computed(assets: u32, scale: f32, inverse_scale: f32) -> i8 {
        quantize_by(assets_feature(assets, scale), inverse_scale)
    }

    /// Whether the levels were made for these scales.
    fn serves(&self, scale: f32, inverse_scale: f32) -> bool {
        self.key == [scale.to_bits(), inverse_scale.to_bits()]
    }
}

/// F_xi of every node kept from step to step: the GRU's int8 input rows,
/// bit for bit those of [`super::node_features_with`] quantized, for a
/// fraction of the cost.
///
/// The GRU reads F_xi as an int8 level Q(v) of the vulnerability
/// v = w_i sum_j f_j / d_ij. The exposures keep, per node, an exact
/// integer sum of the sources' severities over their distances in fixed
/// point, which the view's changes update ([`Exposures::changed`]); the f32
/// sum the formula computes lies in a stated interval around it, and
/// [`XiLevels`] says where Q steps up. A node whose interval holds no step
/// has its level from the table; one whose interval holds a step (rare)
/// is computed as written, and so is every node when the table or the
/// fixed point cannot serve.
///
/// ```
/// use runtime::features::{Exposures, node_features};
/// use runtime::world::{Cell, Node, NodeState, Site};
///
/// let mut nodes = [Node::default(); 3];
/// for (i, node) in nodes.iter_mut().enumerate() {
///     node.cell = Cell::new(2 * i as u8, 0);
///     node.assets = 40;
/// }
/// nodes[1].state = NodeState::Incident;
/// nodes[1].severity = 12.0;
/// let site = Site::EMPTY;
/// let (tau, scale, inverse) = (100.0, 50.0, 127.0);
/// let mut exposures = Exposures::new(tau, scale, inverse);
/// let mut rows = [[0i8; 4]; 3];
/// exposures.rows(&site, &nodes, tau, scale, inverse, |i, row| rows[i] = row);
///
/// let mut want = [[0.0f32; 4]; 3];
/// node_features(&site, &nodes, tau, scale, &mut want);
/// let quantized = |x: f32| (x * inverse + 0.5) as i8;
/// assert_eq!(rows[0], want[0].map(quantized));
/// assert_eq!(exposures.computed_last_step(), 0);
/// ```
#[derive(Clone, Debug)]
pub struct Exposures {
    levels: XiLevels,
    assets: AssetLevels,
    /// Per node, sum_j T(F_j, R(d_ij)) over the view's sources, exact
    /// (wrapping adds of exact differences; the sum is in range, see
    /// [`term`]). In units of 2^(e - 24) of severity per cell. While the
    /// sums are not valid and a step computes F_xi as written, its list of
    /// sources ([`listed_exposure`]).
    sums: [u32; MAX_NODES],
    /// The changes of sources since the last rows, not yet in the sums:
    /// (node, old F, new F). Empty while the sums are not valid.
    pending: Vec<(u16, u32, u32), MAX_PASSES>,
    /// Whether `sums` hold the view's sources (else they are rebuilt at
    /// the next [`Exposures::rows`]).
    valid: bool,
    /// e: a source's severity must be below 2^e (4 tau or more).
    exponent: i32,
    /// Nodes whose F_xi the last step computed as written.
    computed: u16,
}

impl Exposures {
    /// Exposures for an incident model's `tau` and the predictor's
    /// `assets_scale` and `inverse_scale`.
    pub fn new(tau: f32, assets_scale: f32, inverse_scale: f32) -> Self {
        // tau < 2^(t + 1) for its exponent t; so 4 tau < 2^(t + 3).
        let t = ((tau.to_bits() >> 23) & 0xff) as i32 - 127;
        let mut levels = XiLevels::new(tau, assets_scale, inverse_scale);
        let exponent = t + 3;
        if !(-20..=60).contains(&exponent) {
            levels.tabulated = false;
        }
        Self {
            levels,
            assets: AssetLevels::new(nonzero_scale(assets_scale), inverse_scale),
            sums: [0; MAX_NODES],
            pending: Vec::new(),
            valid: false,
            exponent,
            computed: 0,
        }
    }

    /// Nodes of the last step whose F_xi was computed as written, not
    /// known from its interval (every node when the table or the fixed
    /// point could not serve).
    pub fn computed_last_step(&self) -> u16 {
        self.computed
    }

    /// Node `j` of the view `nodes` was `before` (its state and severity)
    /// and is now as `nodes` holds it: its change is added to every sum
    /// when the next rows are made (past 8 changes, the sums
    /// are built again then).
    ///
    /// The sums follow the view through these calls: the view given to
    /// [`Exposures::rows`] must be the last one, changed since only as
    /// told here (else call [`Exposures::forget`]).
    pub fn changed(&mut self, nodes: &[Node], j: usize, before: (NodeState, f32)) {
        let Some(node) = nodes.get(j) else {
            return;
        };
        if !self.valid {
            return;
        }
        match (self.fixed(before), self.fixed((node.state, node.severity))) {
            (Some(old), Some(new)) if old != new => {
                if self.pending.push((j as u16, old, new)).is_err() {
                    self.forget();
                }
            }
            (Some(old), Some(new)) if old == new => {}
            _ => self.forget(),
        }
    }

    /// Forgets the sums: the next [`Exposures::rows`] builds them again
    /// from its view.
    pub fn forget(&mut self) {
        self.valid = false;
        self.pending.clear();
    }

    /// Adds the changes kept since the last rows to the sums, in one pass
    /// over the nodes.
    fn apply_pending(&mut self, nodes: &[Node]) {
        let Self { pending, sums, .. } = self;
        let mut changes: Vec<Change, MAX_PASSES> = Vec::new();
        for &(j, old, new) in pending.iter() {
            if let Some(source) = nodes.get(usize::from(j)) {
                let cell = u32::from(source.cell.packed());
                let _ = changes.push(Change { cell, old, new });
            }
        }
        change(sums, nodes, &changes);
        pending.clear();
    }

    /// F of a node in `state` with `severity`: its severity in units of
    /// 2^(e - 29), rounded down, when on incident (else 0); `None` when
    /// the fixed point cannot hold it (NaN, negative, 2^e or more).
    #[inline]
    fn fixed(&self, (state, severity): (NodeState, f32)) -> Option<u32> {
        if state != NodeState::Incident {
            return Some(0);
        }
        let fits = severity >= 0.0 && severity < power_of_two(self.exponent);
        fits.then(|| self.fitting(severity))
    }

    /// F of a `severity` that fits (non-negative, below 2^e): below 2^29;
    /// the conversion rounds down.
    #[inline(always)]
    fn fitting(&self, severity: f32) -> u32 {
        (severity * power_of_two(SEVERITY_BITS - self.exponent)) as u32
    }

    /// The GRU's int8 input row of every node of `nodes` (a view over
    /// `site`), handed to `put` with its index in node order: the rows of
    /// [`super::node_features_with`], each value quantized by
    /// `inverse_scale` as [`crate::predictor::Predictor::quantize`] does.
    ///
    /// Cost: one pass over the nodes for the sources, one per node for its
    /// interval and level, |V^f| per node computed as written (none,
    /// mostly), and |V^f| passes when the sums are built again.
    pub fn rows(
        &mut self,
        site: &Site,
        nodes: &[Node],
        tau: f32,
        assets_scale: f32,
        inverse_scale: f32,
        mut put: impl FnMut(usize, [i8; FEATURES]),
    ) {
        let nodes = nodes.get(..MAX_NODES).unwrap_or(nodes);
        let scale = nonzero_scale(assets_scale);
        let quantize = |x: f32| quantize_by(x, inverse_scale);
        let mut fits = self.levels.serves(tau, scale, inverse_scale);
        let (mut sources, mut total) = (0usize, 0.0f32);
        for node in nodes.iter().filter(|n| n.state == NodeState::Incident) {
            sources += 1;
            total += node.severity;
            fits &= self.fixed((node.state, node.severity)).is_some();
        }
        // Without sums, their room lists the sources for the exact sums.
        // Changes are kept only while the sums are valid (`forget` drops
        // them), so a build has none to pass.
        let listed = match (fits, self.valid) {
            (false, _) => self.list(nodes),
            (true, false) => {
                self.build(nodes);
                0
            }
            (true, true) => {
                self.apply_pending(nodes);
                0
            }
        };
        let bounds = Bounds::new(sources, total, self.exponent);
        let mut phis = [0i8; MAX_CATEGORIES];
        for (c, phi) in phis.iter_mut().enumerate() {
            *phi = quantize(category_feature(site, c as u8));
        }
        let outside = quantize(category_feature(site, u8::MAX));
        let asset_levels = match self.assets.serves(scale, inverse_scale) {
            true => &self.assets.level[..],
            false => &[],
        };
        let mut computed = 0u16;
        for ((i, node), sum) in nodes.iter().enumerate().zip(self.sums.iter()) {
            let f_f = match node.state {
                NodeState::Normal => 0,
                _ => quantize(incident_feature(node, tau)),
            };
            let phi = phis
                .get(usize::from(node.category))
                .copied()
                .unwrap_or(outside);
            let w = match asset_levels.get(node.assets as usize) {
                Some(w) => *w,
                None => AssetLevels::computed(node.assets, scale, inverse_scale),
            };
            let assets = node.assets as f32;
            let (low, high) = bounds.of(*sum);
            let known = match fits {
                true => self.levels.level_within(assets * low, assets * high),
                false => None,
            };
            let xi = known.unwrap_or_else(|| {
                computed += 1;
                let v = match (node.assets, fits) {
                    (0, _) => 0.0,
                    (_, true) => assets * exposure_in(nodes, node.cell),
                    (_, false) => {
                        let list = self.sums.get(..listed).unwrap_or(&[]);
                        assets * listed_exposure(list, nodes, node.cell)
                    }
                };
                level_of(v, scale, tau, inverse_scale)
            });
            put(i, [f_f, phi, w, xi]);
        }
        self.computed = computed;
    }

    /// Lists the sources of `nodes` in the room of the sums (which it
    /// leaves not valid), in id order: cell (packed) in the low half of
    /// each word, node id in the high; the number listed.
    fn list(&mut self, nodes: &[Node]) -> usize {
        self.forget();
        let sources = nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.state == NodeState::Incident);
        let mut listed = 0;
        for (slot, (j, node)) in self.sums.iter_mut().zip(sources) {
            *slot = u32::from(node.cell.packed()) | (j as u32) << 16;
            listed += 1;
        }
        listed
    }

    /// Builds the sums from the sources of `nodes` (each fits), a
    /// [`BLOCK`] of sources at a time listed on the stack from their set.
    ///
    /// A node that is not a source sums the sources a block at a time
    /// ([`add_block`]). Two sources take each other's terms from one
    /// distance and one reciprocal ([`add_across`], [`add_within`]): half
    /// the distances and reciprocals of every node summing every source,
    /// for a view where every node burns. Integers add in any order, so
    /// the sums are the same.
    fn build(&mut self, nodes: &[Node]) {
        self.sums = [0; MAX_NODES];
        let (mut sources, mut count) = (NodeSet::default(), 0);
        for (i, node) in nodes.iter().enumerate() {
            if self.is_source(node) {
                sources.insert(NodeId(i as u16));
                count += 1;
            }
        }
        // Where every node is a source, no node sums by blocks.
        let others = count < nodes.len();
        // Two blocks at a time against each block after them, so that a
        // block is listed again about half as often.
        let (mut a0, mut a1, mut b) = (Block::new(), Block::new(), Block::new());
        let mut next_a = 0;
        loop {
            next_a = self.list_block(nodes, &sources, next_a, &mut a0);
            if a0.len == 0 {
                break;
            }
            next_a = self.list_block(nodes, &sources, next_a, &mut a1);
            if others {
                add_block(&mut self.sums, nodes, a0.sources(), &sources);
                add_block(&mut self.sums, nodes, a1.sources(), &sources);
            }
            add_within(&mut a0);
            add_within(&mut a1);
            add_across(&mut a0, &mut a1);
            let mut next_b = next_a;
            loop {
                next_b = self.list_block(nodes, &sources, next_b, &mut b);
                if b.len == 0 {
                    break;
                }
                add_across(&mut a0, &mut b);
                add_across(&mut a1, &mut b);
                b.flush(&mut self.sums);
            }
            a0.flush(&mut self.sums);
            a1.flush(&mut self.sums);
        }
        self.valid = true;
    }

    /// F of `node` when it is a source the sums hold (F above 0).
    #[cfg(test)]
    fn source(&self, node: &Node) -> Option<u32> {
        self.fixed((node.state, node.severity)).filter(|f| *f > 0)
    }

    /// Whether `node` is a source the sums hold (on incident, F above 0),
    /// when every incident fits (as [`Exposures::build`] is called): F is
    /// the severity times 2^(29 - e) rounded down, a product by a power of
    /// two, so it is 1 or more exactly when the severity is 2^(e - 29) or
    /// more (a normal float: e is at least -20).
    #[inline(always)]
    fn is_source(&self, node: &Node) -> bool {
        node.state == NodeState::Incident
            && node.severity >= power_of_two(self.exponent - SEVERITY_BITS)
    }

    /// Lists in `block` the next sources of `nodes` in their set `sources`
    /// (each a source whose F fits and is above 0, as [`Exposures::build`]
    /// found) from node `from` on, at most [`BLOCK`] (none at the end);
    /// the node after the last listed.
    fn list_block(
        &self,
        nodes: &[Node],
        sources: &NodeSet,
        from: usize,
        block: &mut Block,
    ) -> usize {
        let mut len = 0;
        let mut w = from / 32;
        let mut bits = sources
            .0
            .get(w)
            .map_or(0, |word| word & (!0u32 << (from % 32)));
        let next = loop {
            while bits != 0 {
                let i = w * 32 + bits.trailing_zeros() as usize;
                let (Some(source), Some(id)) = (block.source.get_mut(len), block.id.get_mut(len))
                else {
                    block.len = len;
                    return i;
                };
                bits &= bits - 1;
                if let Some(node) = nodes.get(i) {
                    *source = Source {
                        cell: u32::from(node.cell.packed()),
                        weight: self.fitting(node.severity),
                        gathered: 0,
                    };
                    *id = i as u16;
                    len += 1;
                }
            }
            w += 1;
            match sources.0.get(w) {
                Some(word) => bits = *word,
                None => break w * 32,
            }
        };
        block.len = len;
        next
    }
}

/// A source of [`Exposures::build`]: its cell (packed), F and the terms it
/// gathered from other sources, side by side so that one pointer reads and
/// writes them.
type Source = Gathering;

/// Its cell (packed) and F.
#[inline(always)]
fn entry(source: &Source) -> (u32, u32) {
    (source.cell, source.weight)
}

/// Sources of [`Exposures::build`], a block at a time, with their node
/// ids (on the stack: 14 bytes a source).
struct Block {
    source: [Source; BLOCK],
    id: [u16; BLOCK],
    len: usize,
}

impl Block {
    fn new() -> Self {
        Self {
            source: [Source::default(); BLOCK],
            id: [0; BLOCK],
            len: 0,
        }
    }

    fn sources(&self) -> &[Source] {
        self.source.get(..self.len).unwrap_or(&[])
    }

    fn sources_mut(&mut self) -> &mut [Source] {
        self.source.get_mut(..self.len).unwrap_or(&mut [])
    }

    /// Adds the gathered terms to the sources' sums.
    fn flush(&self, sums: &mut [u32; MAX_NODES]) {
        for (id, source) in self.id.iter().zip(self.sources()) {
            if let Some(sum) = sums.get_mut(usize::from(*id)) {
                *sum = sum.wrapping_add(source.gathered);
            }
        }
    }
}

/// R(d) in units of 2^-27: [`FIXED_RECIPROCAL`] at `d` (0 past it).
#[inline(always)]
fn reciprocal(d: u32) -> u32 {
    FIXED_RECIPROCAL
        .table()
        .get(d as usize & (FIXED_RECIPROCALS - 1))
        .copied()
        .unwrap_or(0)
}

/// Each of two sources' terms of the other (cells packed, F): one
/// distance (a `USAD8`) and one reciprocal for both.
#[inline(always)]
fn pair_terms((cell_x, f_x): (u32, u32), (cell_y, f_y): (u32, u32)) -> (u32, u32) {
    let r = reciprocal(runtime_dsp::sad_u8x4(cell_x, cell_y));
    (term(f_y, r), term(f_x, r))
}

/// Every source of `a` gathers the terms of every source of `b`, and
/// each of `b` those of `a`: four of `a` a pass over `b` where the host
/// has the registers for them, two on the Cortex-M4
/// ([`runtime_dsp::gather_quads`], [`runtime_dsp::gather_pairs`]).
#[inline(never)]
fn add_across(a: &mut Block, b: &mut Block) {
    let ys = b.sources_mut();
    let (quads, rest) = a.sources_mut().as_chunks_mut::<4>();
    for quad in quads {
        FIXED_RECIPROCAL.gather_quads(quad, ys);
    }
    let (pairs, last) = rest.as_chunks_mut::<2>();
    for pair in pairs {
        gather_pairs(pair, ys, FIXED_RECIPROCAL.table());
    }
    if let [x] = last {
        x.gathered = x.gathered.wrapping_add(gather(entry(x), ys));
    }
}

/// Every source of `a` gathers the terms of the others, four a pass
/// against the sources after them ([`runtime_dsp::Reciprocals::gather_quads`]),
/// then two (a last odd one has gathered them all from the sources
/// before it). A source's own term is 0 (R(0) is 0), so it adds none.
#[inline(never)]
fn add_within(a: &mut Block) {
    let mut rest = a.sources_mut();
    while rest.len() >= 4 {
        let Some((quad, ys)) = core::mem::take(&mut rest).split_first_chunk_mut::<4>() else {
            break;
        };
        if let ([low, high], _) = quad.as_chunks_mut::<2>() {
            add_pair(low);
            add_pair(high);
            gather_pairs(low, high, FIXED_RECIPROCAL.table());
        }
        FIXED_RECIPROCAL.gather_quads(quad, ys);
        rest = ys;
    }
    while let Some((pair, ys)) = rest.split_first_chunk_mut::<2>() {
        add_pair(pair);
        gather_pairs(pair, ys, FIXED_RECIPROCAL.table());
        rest = ys;
    }
}

/// Each of two sources gathers the other's term.
#[inline(always)]
fn add_pair([x0, x1]: &mut [Source; 2]) {
    let (to0, to1) = pair_terms(entry(x0), entry(x1));
    x0.gathered = x0.gathered.wrapping_add(to0);
    x1.gathered = x1.gathered.wrapping_add(to1);
}

/// The terms `x` gathers from the sources `ys`; each of `ys` gathers
/// its term of `x`.
#[inline(always)]
fn gather(x: (u32, u32), ys: &mut [Source]) -> u32 {
    let mut gathered = 0u32;
    for y in ys.iter_mut() {
        let (to_x, to_y) = pair_terms(x, entry(y));
        gathered = gathered.wrapping_add(to_x);
        y.gathered = y.gathered.wrapping_add(to_y);
    }
    gathered
}

/// The bits a term drops: T(F, R) = F R / 2^32, rounded down.
const TERM_SHIFT: i32 = 32;

/// T(F, R): a source's term in a sum, F R in units of 2^32 (rounded down):
/// the high word of a signed product of two non-negative `i32`s, which the
/// Cortex-M4 adds to a sum in one `SMMLA`.
///
/// The sums stay below 2^32 whatever the cells: F < 2^29 and R <= 2^27,
/// so a term is below 2^24, and 256 of them below 2^32.
#[inline(always)]
fn term(f: u32, r: u32) -> u32 {
    const _: () = assert!(TERM_SHIFT == 32);
    high_product(f, r)
}

/// Sources [`Exposures::build`] lists at a time (14 bytes each on the
/// stack: cell, F and gathered terms, and the node's id).
const BLOCK: usize = 32;

/// Adds a block of sources (cell packed, F) to every node's sum, four
/// sources at a time (each an `LDRD`, a `USAD8`, the reciprocal's load and
/// an `SMMLA` on the Cortex-M4), but the nodes `skip` lists: the sources,
/// whose sums are made by pairs.
#[inline(never)]
fn add_block(sums: &mut [u32; MAX_NODES], nodes: &[Node], block: &[Source], skip: &NodeSet) {
    let add = |here: u32, acc: u32, s: &Source| {
        acc.wrapping_add(term(
            s.weight,
            reciprocal(runtime_dsp::sad_u8x4(here, s.cell)),
        ))
    };
    let fours = block.chunks_exact(4);
    let rest = fours.remainder();
    for (i, (sum, node)) in sums.iter_mut().zip(nodes).enumerate() {
        if skip.contains(NodeId(i as u16)) {
            continue;
        }
        let here = u32::from(node.cell.packed());
        let mut acc = *sum;
        for four in fours.clone() {
            if let [a, b, c, d] = four {
                acc = add(here, add(here, add(here, add(here, acc, a), b), c), d);
            }
        }
        *sum = rest.iter().fold(acc, |acc, s| add(here, acc, s));
    }
}

/// Changes each source of `changes` (its cell packed, its old F, its new
/// F) in every node's sum, at the node's distance from it: one pass over
/// the nodes for all of them (the sums and the cells read once).
#[cfg(not(target_arch = "x86_64"))]
#[inline(never)]
fn change(sums: &mut [u32; MAX_NODES], nodes: &[Node], changes: &[Change]) {
    for (sum, node) in sums.iter_mut().zip(nodes) {
        *sum = FIXED_RECIPROCAL.changed(*sum, u32::from(node.cell.packed()), changes);
    }
}

/// [`change`] on x86-64: the nodes' cells put side by side first, for
/// [`Reciprocals::change`] (eight sums at a time with AVX2).
#[cfg(target_arch = "x86_64")]
#[inline(never)]
fn change(sums: &mut [u32; MAX_NODES], nodes: &[Node], changes: &[Change]) {
    let mut cells = [0u32; MAX_NODES];
    for (cell, node) in cells.iter_mut().zip(nodes) {
        *cell = u32::from(node.cell.packed());
    }
    let n = nodes.len().min(MAX_NODES);
    let (sums, cells) = (
        sums.get_mut(..n).unwrap_or(&mut []),
        cells.get(..n).unwrap_or(&[]),
    );
    FIXED_RECIPROCAL.change(sums, cells, changes);
}

/// The exposure sum_j f_j / d(cell, j) of a cell over the view's sources,
/// as [`super::Sources::exposure`] computes it, bit for bit.
fn exposure_in(nodes: &[Node], cell: Cell) -> f32 {
    let sources = nodes.iter().filter(|n| n.state == NodeState::Incident);
    exposure_over(sources.map(|n| (n.cell.packed(), n.severity)), cell)
}

/// [`exposure_in`] over a list of the sources made by [`Exposures::list`]:
/// the same sum, bit for bit, in |V^f| steps instead of |nodes|.
fn listed_exposure(list: &[u32], nodes: &[Node], cell: Cell) -> f32 {
    let severity = |word: u32| nodes.get((word >> 16) as usize).map_or(0.0, |n| n.severity);
    exposure_over(list.iter().map(|w| (*w as u16, severity(*w))), cell)
}

/// Where the f32 exposure of a node lies, given its exact fixed-point sum.
///
/// With n sources, S = sum_j fl(f_j r_j) summed in four partial sums of
/// at most m = ceil(n / 4) terms, then pairwise: every term passes at most
/// h = m + 1 roundings, so |S - sum_j fl(f_j r_j)| <= gamma_h sum_j
/// fl(f_j r_j) (gamma_h = h u / (1 - h u), u = 2^-24; all terms >= 0), and
/// each fl(f r) is within u of f r (or 2^-150, below the normal range).
/// The fixed point rounds f down to units of 2^(e - 29), r down to units
/// of 2^-27 and each term down to units of 2^(e - 24), so sum_j f_j r_j
/// lies in [P, P + A] with P the sum read in severity and
/// A = 2^-27 sum_j f_j + n 2^(e - 29) + n 2^(e - 24).
///
/// The interval is [P (1 - delta) - 2^-100, (P + A) (1 + delta) + 2^-100]
/// with delta = (h + 8) 2^-21: eight times gamma_h and every rounding of
/// reading P and of this arithmetic (a few units of 2^-24), and A widened
/// by (n + 8) 2^-22 for the f32 sum of the severities.
struct Bounds {
    /// 2^(e - 24): a unit of the sums, in severity.
    unit: f32,
    down: f32,
    up: f32,
    /// A, widened.
    slack: f32,
}

/// Room for what the bounds neglect below the normal range.
const TINY: f32 = power_of_two(-100);

impl Bounds {
    fn new(sources: usize, total: f32, exponent: i32) -> Self {
        let n = sources as f32;
        let h = libm::ceilf(n / 4.0) + 1.0;
        let delta = (h + 8.0) * power_of_two(-21);
        let unit = power_of_two(exponent - SEVERITY_BITS - RECIPROCAL_BITS + TERM_SHIFT);
        let slack = (total * power_of_two(-RECIPROCAL_BITS)
            + n * power_of_two(exponent - SEVERITY_BITS)
            + n * unit)
            * (1.0 + (n + 8.0) * power_of_two(-22));
        Self {
            unit,
            down: 1.0 - delta,
            up: 1.0 + delta,
            slack,
        }
    }

    /// The interval of a node's f32 exposure whose sum is `sum`.
    #[inline(always)]
    fn of(&self, sum: u32) -> (f32, f32) {
        // Within 2^-24 of the sum, relatively (the conversion rounds).
        let p = sum as f32 * self.unit;
        (p * self.down - TINY, (p + self.slack) * self.up + TINY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::RECIPROCAL;
    use crate::features::node_features_with;

    /// Q on every float within `around` units of each step, and on special
    /// and random values: the table's answer is the formula's.
    fn check_levels(levels: &XiLevels, around: u32) {
        assert!(levels.tabulated());
        let check = |v: f32| assert_eq!(levels.level(v), levels.computed(v), "at {v:e}");
        for step in &levels.steps[..usize::from(levels.count)] {
            let bits = step.to_bits();
            for b in bits.saturating_sub(around)..=bits.saturating_add(around).min(INFINITY_BITS) {
                check(f32::from_bits(b));
            }
        }
        for v in [0.0, -0.0, f32::MIN_POSITIVE, 1e-45, f32::MAX, f32::INFINITY] {
            check(v);
        }
        let mut next = crate::testing::xorshift_from(0x9e37_79b9);
        for _ in 0..20_000 {
            check(f32::from_bits(next() % INFINITY_BITS));
        }
    }

    #[test]
    fn the_levels_are_the_formulas() {
        for (tau, scale, inverse) in [
            (100.0, 50.0, 127.0),
            (60.0, 120.0, 127.0),
            (100.0, 0.0, 63.5),
            (3.0, 1.0, 126.3),
            (1000.0, 800.0, 12.0),
        ] {
            check_levels(&XiLevels::new(tau, scale, inverse), 2048);
        }
    }

    /// An inverse scale above the levels' (steps closer than e^(8 / 127)
    /// apart) may put more steps in a bucket than x86-64's count reads:
    /// there such a table is not used; the levels are the formula's
    /// either way.
    #[test]
    fn levels_of_a_finer_inverse_scale_are_the_formulas() {
        let mut next = crate::testing::xorshift_from(0x1234_5678);
        for inverse in [128.0, 200.0, 400.0, 1000.0] {
            let levels = XiLevels::new(100.0, 50.0, inverse);
            for _ in 0..5_000 {
                let v = f32::from_bits(next() % INFINITY_BITS);
                assert_eq!(levels.level(v), levels.computed(v), "at {v:e}");
            }
        }
    }

    #[test]
    fn levels_that_cannot_be_tabulated_are_computed() {
        for (tau, inverse) in [(0.0, 127.0), (f32::NAN, 127.0), (100.0, 0.0), (100.0, -3.0)] {
            let levels = XiLevels::new(tau, 50.0, inverse);
            assert!(!levels.tabulated());
            for v in [0.0, 0.5, 1e3, f32::INFINITY] {
                assert_eq!(levels.level(v), levels.computed(v));
            }
        }
    }

    /// The sums built by pairs of sources equal each node's sum of every
    /// source's term, for numbers of sources on both sides of the blocks'
    /// edges, with nodes that are not sources among them.
    #[test]
    fn built_sums_are_every_nodes_sum_of_every_sources_term() {
        let mut next = crate::testing::xorshift_from(0x9e37_79b9_u32);
        let (tau, scale, inverse) = (100.0, 50.0, 127.0);
        for sources in [0, 1, 2, 31, 32, 33, 63, 64, 65, 96, 97, 129, 200, 255, 256] {
            let mut exposures = Exposures::new(tau, scale, inverse);
            let mut nodes = [Node::default(); MAX_NODES];
            for (i, node) in nodes.iter_mut().enumerate() {
                node.cell = Cell::new(next() as u8, next() as u8);
                node.assets = 40;
                if i < sources {
                    node.state = NodeState::Incident;
                    node.severity = (next() % 1000) as f32 / 1000.0 * tau * 1.3;
                }
            }
            // The sources spread among the others.
            for i in (1..MAX_NODES).rev() {
                nodes.swap(i, next() as usize % (i + 1));
            }
            exposures.build(&nodes);
            for (i, node) in nodes.iter().enumerate() {
                let want = nodes.iter().fold(0u32, |sum, source| {
                    let f = exposures.source(source).unwrap_or(0);
                    let d = runtime_dsp::sad_u8x2(node.cell.packed(), source.cell.packed());
                    sum.wrapping_add(term(f, reciprocal(d)))
                });
                assert_eq!(exposures.sums[i], want, "{sources} sources, node {i}");
            }
        }
    }

    /// A pseudo-random view step after step: sources appear, grow, go out
    /// and are scrapped; assets change; now and then a severity the fixed
    /// point cannot hold. Every row equals the one computed as written.
    #[test]
    fn rows_are_the_rows_computed_as_written() {
        let mut next = crate::testing::xorshift_from(0x2545_f491_u32);
        let site = Site::EMPTY;
        let (tau, scale, inverse) = (100.0, 50.0, 127.0);
        let mut exposures = Exposures::new(tau, scale, inverse);
        let mut nodes = [Node::default(); MAX_NODES];
        for (i, node) in nodes.iter_mut().enumerate() {
            node.cell = Cell::new((i % 16 * 13) as u8, (i / 16 * 17) as u8);
            node.assets = next() % 4 * 40;
        }
        let (mut computed, mut total) = (0u32, 0u32);
        for step in 0..300 {
            // Now and then more changes than the passes allowed.
            let changes = if step % 37 == 36 { 100 } else { 1 + next() % 8 };
            for _ in 0..changes {
                let j = next() as usize % MAX_NODES;
                let node = &mut nodes[j];
                let before = (node.state, node.severity);
                let r = next();
                (node.state, node.severity) = match r % 5 {
                    0 => (NodeState::Normal, 0.0),
                    1 => (NodeState::Scrapped, tau),
                    _ => (NodeState::Incident, (r >> 16) as f32 / 65536.0 * tau * 1.3),
                };
                if r.is_multiple_of(7) {
                    node.assets = r >> 20;
                }
                exposures.changed(&nodes, j, before);
            }
            // One step in 50, a severity out of the fixed point's range.
            let out_of_range = step % 50 == 49;
            let kept = nodes[7];
            if out_of_range {
                // Past the fixed point; at f32::MAX, products overflow.
                let severity = if step % 100 == 49 { 1e6 } else { f32::MAX };
                (nodes[7].state, nodes[7].severity) = (NodeState::Incident, severity);
                exposures.changed(&nodes, 7, (kept.state, kept.severity));
            }
            let mut want = [[0i8; FEATURES]; MAX_NODES];
            node_features_with(&site, &nodes, tau, scale, |i, row| {
                want[i] = row.map(|x| quantize_by(x, inverse))
            });
            let mut got = [[0i8; FEATURES]; MAX_NODES];
            exposures.rows(&site, &nodes, tau, scale, inverse, |i, row| got[i] = row);
            assert_eq!(got, want, "step {step}");
            if out_of_range {
                let before = (nodes[7].state, nodes[7].severity);
                nodes[7] = kept;
                exposures.changed(&nodes, 7, before);
            }
            computed += u32::from(exposures.computed_last_step());
            total += MAX_NODES as u32;
        }
        // The interval decides almost every node (the steps with a
        // severity out of range compute all of theirs).
        assert!(computed * 10 < total, "{computed} of {total} computed");
    }

    /// Views whose vulnerability lands within a few units of a step of Q:
    /// one node, one source whose severity runs over the floats around
    /// where the node's level steps up, and two more sources at other
    /// distances. Every row equals the one computed as written, and some
    /// are decided by their intervals, some computed.
    #[test]
    fn rows_at_the_steps_are_the_rows_computed_as_written() {
        let site = Site::EMPTY;
        let (tau, scale, inverse) = (100.0, 50.0, 127.0);
        let levels = XiLevels::new(tau, scale, inverse);
        let mut exposures = Exposures::new(tau, scale, inverse);
        let mut nodes = [Node::default(); 4];
        for (node, (x, y)) in nodes.iter_mut().zip([(0, 0), (3, 0), (0, 7), (40, 50)]) {
            node.cell = Cell::new(x, y);
            node.state = NodeState::Incident;
            node.severity = 2.5;
        }
        nodes[0].state = NodeState::Normal;
        let (mut decided, mut computed) = (0, 0);
        for k in (0..usize::from(levels.count)).step_by(3) {
            let assets = 1 + 40 * k as u32;
            nodes[0].assets = assets;
            // w (f / 3 + 2.5 / 7 + 2.5 / 90) = the step, for f.
            let f = (levels.steps[k] / assets as f32 - 2.5 / 7.0 - 2.5 / 90.0) * 3.0;
            if !(0.0..4.0 * tau).contains(&f) {
                continue;
            }
            for b in f.to_bits().saturating_sub(40)..=f.to_bits() + 40 {
                let before = (nodes[1].state, nodes[1].severity);
                nodes[1].severity = f32::from_bits(b);
                exposures.changed(&nodes, 1, before);
                let mut want = [[0i8; FEATURES]; 4];
                node_features_with(&site, &nodes, tau, scale, |i, row| {
                    want[i] = row.map(|x| quantize_by(x, inverse))
                });
                let mut got = [[0i8; FEATURES]; 4];
                exposures.rows(&site, &nodes, tau, scale, inverse, |i, row| got[i] = row);
                assert_eq!(
                    got,
                    want,
                    "level {}, severity {:e}",
                    k + 1,
                    nodes[1].severity
                );
                computed += exposures.computed_last_step();
                decided += 4 - exposures.computed_last_step();
            }
        }
        assert!(
            computed > 0 && decided > 0,
            "{decided} decided, {computed} computed"
        );
    }

    /// Severities the fixed point cannot hold, whose exposure overflows:
    /// the rows are still those computed as written (a node without assets
    /// has no vulnerability, not infinity times zero).
    #[test]
    fn overflowing_sources_give_the_rows_computed_as_written() {
        let site = Site::EMPTY;
        let (tau, scale, inverse) = (100.0, 50.0, 127.0);
        let mut exposures = Exposures::new(tau, scale, inverse);
        let mut nodes = [Node::default(); 4];
        for (node, (x, y)) in nodes.iter_mut().zip([(0, 0), (1, 0), (0, 1), (5, 5)]) {
            node.cell = Cell::new(x, y);
            node.state = NodeState::Incident;
            node.severity = f32::MAX;
        }
        nodes[0] = Node::default();
        nodes[3].assets = 30;
        for severity in [f32::MAX, 1e30, 12.0] {
            nodes[1].severity = severity;
            let mut want = [[0i8; FEATURES]; 4];
            node_features_with(&site, &nodes, tau, scale, |i, row| {
                want[i] = row.map(|x| quantize_by(x, inverse))
            });
            let mut got = [[0i8; FEATURES]; 4];
            exposures.forget();
            exposures.rows(&site, &nodes, tau, scale, inverse, |i, row| got[i] = row);
            assert_eq!(got, want, "severity {severity:e}");
            assert_eq!(exposures.computed_last_step(), 4);
        }
    }

    /// The sums cannot wrap whatever the cells: 255 sources of the largest
    /// severity the fixed point holds, all on one cell next to a node (a
    /// view a site would refuse), give the rows computed as written.
    #[test]
    fn sources_sharing_a_cell_give_the_rows_computed_as_written() {
        let site = Site::EMPTY;
        // An assets' scale that puts node 0's level mid-range.
        let (tau, scale, inverse) = (100.0, 1e5, 127.0);
        let mut exposures = Exposures::new(tau, scale, inverse);
        let mut nodes = [Node::default(); MAX_NODES];
        let largest = f32::from_bits(power_of_two(exposures.exponent).to_bits() - 1);
        for node in nodes.iter_mut().skip(1) {
            node.cell = Cell::new(1, 0);
            node.state = NodeState::Incident;
            node.severity = largest;
        }
        nodes[0].assets = 1;
        let mut want = [[0i8; FEATURES]; MAX_NODES];
        node_features_with(&site, &nodes, tau, scale, |i, row| {
            want[i] = row.map(|x| quantize_by(x, inverse))
        });
        let mut got = [[0i8; FEATURES]; MAX_NODES];
        exposures.rows(&site, &nodes, tau, scale, inverse, |i, row| got[i] = row);
        assert_eq!(got[0], want[0], "the node next to the sources");
        assert_eq!(got, want);
        assert!((20..100).contains(&got[0][3]), "level {}", got[0][3]);
        assert!(exposures.valid, "the sums hold the view");
    }

    /// The build's test of a source is the fixed point's, F above 0, for
    /// every severity that fits: around the least one that makes an F of 1
    /// and across the range, for taus of several exponents.
    #[test]
    fn a_source_of_the_build_is_one_whose_fixed_severity_is_above_zero() {
        for tau in [1e-5f32, 0.3, 100.0, 5e4, 1e17] {
            let exposures = Exposures::new(tau, 50.0, 127.0);
            let least = power_of_two(exposures.exponent - SEVERITY_BITS);
            let top = power_of_two(exposures.exponent);
            let around = |k: i32| {
                [
                    f32::from_bits((least.to_bits() as i32 + k) as u32),
                    least * (1.0 + k as f32 / 64.0).max(0.0),
                    top * (k + 40) as f32 / 81.0,
                ]
            };
            let special = [0.0f32, -0.0, f32::MIN_POSITIVE, 1e-45, least, top];
            for severity in (-40..40).flat_map(around).chain(special) {
                for state in [NodeState::Incident, NodeState::Normal, NodeState::Scrapped] {
                    let node = Node {
                        state,
                        severity,
                        ..Node::default()
                    };
                    if exposures.fixed((state, severity)).is_some() {
                        assert_eq!(
                            exposures.is_source(&node),
                            exposures.source(&node).is_some(),
                            "tau {tau}, severity {severity:e}, {state:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fixed_reciprocals_round_down() {
        for (d, fixed) in FIXED_RECIPROCAL.table().iter().enumerate().skip(1) {
            let reciprocal = RECIPROCAL.get(d).copied().unwrap_or(1.0 / d as f32);
            let r = f64::from(reciprocal) * f64::from(1u32 << RECIPROCAL_BITS);
            assert_eq!(f64::from(*fixed), r.floor(), "d = {d}");
        }
        assert_eq!(FIXED_RECIPROCAL.table()[0], 0);
    }
}
