//! The GRU incident predictor (Sec. V-B): per node, the four features go
//! through a GRU cell whose weights are shared by all nodes, and a 1 x H
//! head maps the node's hidden state to the probability of an incident at
//! t+1. Nodes above the threshold form T_{t+1}.
//!
//! Gate equations (reset r, update z, new n; the order of the weight rows):
//!
//! ```text
//! r  = sigmoid(W_r x + b_ir + U_r h + b_hr)
//! z  = sigmoid(W_z x + b_iz + U_z h + b_hz)
//! n  = tanh(W_n x + b_in + r * (U_n h + b_hn))
//! h' = (1 - z) * n + z * h
//! p  = sigmoid(c . h' + b_c)
//! ```
//!
//! Integer kernels: int8 inputs (scale `input`), int8 weights (per-tensor
//! scales), int8 hidden state (scale 1/127), i32 accumulation; the gate
//! non-linearities read tables of sigmoid and tanh over [-8, 8] in 1,024
//! cells (made at build time with `libm`), at the argument's cell. Everything is `f32`
//! and integer arithmetic in a fixed order, so host and target agree bit for
//! bit. [`FloatGru`] is the f32 reference of the same network.

use crate::features::FEATURES;
use crate::weights::{GRU_GATES, GRU_HIDDEN, GRU_INPUTS, GruQuantization, GruWeights, Provenance};
use crate::world::MAX_NODES;

/// Scale of the int8 hidden state: h = h_q / 127.
pub const HIDDEN_SCALE: f32 = 1.0 / 127.0;
#[cfg(test)]
use crate::activation::cells;
pub use crate::activation::sigmoid;
use crate::activation::{LUT_CELLS, LUT_CELLS_PER_UNIT, LUT_HALF_RANGE, tanh};

/// A function tabulated on [-8, 8] in 1,024 cells of 1/64, each holding
/// the function at its middle; read at the cell of the argument, clamped
/// outside (error at most max|f'| / 128).
#[derive(Clone, Debug, PartialEq)]
struct Table {
    cells: [f32; LUT_CELLS],
}

/// The sigmoid's table, made at build time from
/// [`crate::activation::sigmoid`] (a test checks every cell against it):
/// in flash, where a table made at boot took RAM.
static SIGMOID_TABLE: Table = Table {
    cells: include!(concat!(env!("OUT_DIR"), "/sigmoid_cells.rs")),
};
/// The table of tanh, likewise.
static TANH_TABLE: Table = Table {
    cells: include!(concat!(env!("OUT_DIR"), "/tanh_cells.rs")),
};

/// The index of a table's last cell.
const LAST_CELL: i32 = LUT_CELLS as i32 - 1;

impl Table {
    /// The value at `x`: its cell's (NaN and points below -8 read the
    /// first cell, points from 8 on the last). The tests' form of
    /// [`Table::eval_scaled`].
    #[inline]
    #[cfg(test)]
    fn eval(&self, x: f32) -> f32 {
        self.eval_scaled(x * LUT_CELLS_PER_UNIT)
    }

    /// [`Table::eval`] of `x` given as 64 x: the kernel's form, whose
    /// products of scales carry the 64 (a power of two, so 64 x is the
    /// float the unscaled arithmetic gives, times 64 exactly).
    ///
    /// The position (x + 8) x 64 is 64 x + 512: the same float, as scaling
    /// by a power of two is exact and commutes with rounding, and one add.
    /// Its cell is the saturating conversion to i32 (NaN to 0) clamped to
    /// the table, one `USAT`: about 7 instructions a read, where
    /// interpolating between the points of a table of 257 took 17 (with
    /// an error of 4e-4 for the sigmoid and 5e-4 for tanh, against 2.0e-3
    /// and 7.8e-3 here; scored on 100 episodes of each site, the
    /// predictor's AUC moved by at most 0.002, its precision and recall by
    /// at most 0.006).
    #[inline]
    fn eval_scaled(&self, scaled: f32) -> f32 {
        let pos = scaled + LUT_HALF_RANGE * LUT_CELLS_PER_UNIT;
        let i = (pos as i32).clamp(0, LAST_CELL) as usize;
        self.cells.get(i).copied().unwrap_or(0.0)
    }

    /// [`Table::eval_scaled`] of four values.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn eval_scaled4(&self, scaled: [f32; 4]) -> [f32; 4] {
        let pos = scaled.map(|s| s + LUT_HALF_RANGE * LUT_CELLS_PER_UNIT);
        runtime_dsp::cells4(pos, LAST_CELL as u16)
            .map(|i| self.cells.get(i as usize).copied().unwrap_or(0.0))
    }

    /// [`Table::eval`] the plain way: the position clamped to the table,
    /// NaN to its lower end, then its floor. The tests' reference.
    #[cfg(test)]
    fn eval_clamped(&self, x: f32) -> f32 {
        let pos = ((x + LUT_HALF_RANGE) * LUT_CELLS_PER_UNIT).clamp(0.0, LAST_CELL as f32);
        let pos = if pos.is_nan() { 0.0 } else { pos };
        self.cells
            .get(libm::floorf(pos) as usize)
            .copied()
            .unwrap_or(0.0)
    }
}

/// Rounds x / scale to the nearest int8 in [-127, 127] (halves away from
/// zero); NaN gives 0.
fn quantize(x: f32, scale: f32) -> i8 {
    quantize_by(x, 1.0 / scale)
}

/// Rounds x * inverse_scale to the nearest int8 in [-127, 127] (halves away
/// from zero); NaN gives 0 ([`runtime_dsp::round_to_i8`] of the product).
/// The kernel's form: a multiply, no division (the tests check it against
/// the float clamp's saturating conversion).
#[inline]
pub(crate) fn quantize_by(x: f32, inverse_scale: f32) -> i8 {
    runtime_dsp::round_to_i8(x * inverse_scale)
}

/// [`Predictor`]'s mark of a node that is not at a fixed point.
const UNFIXED: [i8; GRU_INPUTS] = [i8::MIN; GRU_INPUTS];

/// Entries of the predictor's cache of node updates (a power of two): 64
/// on the target, whose RAM is counted (1 KB), 1,024 on x86-64 (16 KB),
/// which keeps more of an episode's updates (storage, vehicle 0: the
/// predictor's part 5.8 -> 5.4 us a decision).
#[cfg(not(target_arch = "x86_64"))]
const CACHE_ENTRIES: usize = 64;
/// Entries of the predictor's cache of node updates (x86-64's size).
#[cfg(target_arch = "x86_64")]
const CACHE_ENTRIES: usize = 1024;

/// One node update: its quantized input and hidden state (the key, as
/// bytes), and what they gave.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cached {
    key: u64,
    next: [i8; GRU_HIDDEN],
    /// The probability of `next` (on x86-64 a step makes the
    /// probabilities after its updates, four nodes at a time, so the
    /// cache keeps the states alone).
    #[cfg(not(target_arch = "x86_64"))]
    p: f32,
}

/// The cache key of a quantized input and hidden state: their 8 bytes.
fn cache_key(xq: &[i8; GRU_INPUTS], h: &[i8; GRU_HIDDEN]) -> u64 {
    let mut bytes = [0u8; 8];
    for (b, v) in bytes.iter_mut().zip(xq.iter().chain(h.iter())) {
        *b = v.to_le_bytes()[0];
    }
    u64::from_le_bytes(bytes)
}

/// The cache slot of a key (Fibonacci hashing: its top bits).
fn cache_slot(key: u64) -> usize {
    (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - CACHE_ENTRIES.trailing_zeros())) as usize
}

/// The predictor: weights, one hidden state per node, and the gate tables.
///
/// A node's update is a function of its quantized input and hidden state
/// alone, so a node whose last update left its hidden state unchanged (a
/// fixed point) and whose quantized input is the same again gets the same
/// result: the predictor keeps each node's last quantized input and
/// probability and skips such nodes. The outputs are those of computing
/// every node (the skip is exact); a step where every node changes costs
/// what it did without the skip.
///
/// For the same reason an update is a function of the 8 bytes of input
/// and hidden state alone, which many nodes share (nodes far from every
/// incident, with the same category and assets): a direct-mapped cache of
/// 64 updates (`CACHE_ENTRIES`; 1,024 on x86-64), keyed by those bytes,
/// answers a node whose pair it holds without the GRU. Its entries start
/// as the update of all zeros, computed, so every entry is a true update
/// and a hit gives what computing would; a miss costs the lookup more.
#[derive(Clone, Debug)]
pub struct Predictor {
    weights: GruWeights,
    kernel: Kernel,
    hidden: [[i8; GRU_HIDDEN]; MAX_NODES],
    /// Per node, the quantized input of its last update if that update
    /// left the hidden state as it was (a fixed point), else [`UNFIXED`]
    /// (an input of -128 first, which quantizing never gives: a node
    /// given one is never skipped).
    last_input: [[i8; GRU_INPUTS]; MAX_NODES],
    /// Per node, the probability of its last update.
    last_p: [f32; MAX_NODES],
    cache: [Cached; CACHE_ENTRIES],
}

impl Predictor {
    /// A predictor with zero hidden state.
    pub fn new(weights: GruWeights) -> Self {
        let kernel = Kernel::of(&weights);
        let zeros = ([0; GRU_INPUTS], [0; GRU_HIDDEN]);
        let zero_update = kernel.cached(cache_key(&zeros.0, &zeros.1), &zeros.0, &zeros.1);
        Self {
            kernel,
            weights,
            hidden: [[0; GRU_HIDDEN]; MAX_NODES],
            last_input: [UNFIXED; MAX_NODES],
            last_p: [0.0; MAX_NODES],
            cache: [zero_update; CACHE_ENTRIES],
        }
    }

    /// The weights in use.
    pub fn weights(&self) -> &GruWeights {
        &self.weights
    }

    /// Forgets every node's hidden state (a new episode).
    pub fn reset(&mut self) {
        self.hidden = [[0; GRU_HIDDEN]; MAX_NODES];
        self.last_input = [UNFIXED; MAX_NODES];
    }

    /// The int8 hidden state of node `i` (zeros out of range).
    pub fn hidden(&self, i: usize) -> [i8; GRU_HIDDEN] {
        self.hidden.get(i).copied().unwrap_or([0; GRU_HIDDEN])
    }

    /// One step for every node: reads the feature rows, updates the hidden
    /// states, writes each node's probability to `out` (as many as all three
    /// of `features`, `out` and [`MAX_NODES`] hold).
    ///
    /// Cost per node: 3H(4 + H) + H multiply-adds and 3H + 1 table reads;
    /// a node at a fixed point with the same quantized input as at its last
    /// update costs a comparison.
    pub fn step(&mut self, features: &[[f32; FEATURES]], out: &mut [f32]) {
        let mut rows = [[0i8; GRU_INPUTS]; MAX_NODES];
        for (row, x) in rows.iter_mut().zip(features) {
            *row = self.quantize(x);
        }
        let n = features.len().min(MAX_NODES);
        self.step_quantized(rows.get(..n).unwrap_or(&[]), out);
    }

    /// What the GRU's input is multiplied by before it is rounded to int8
    /// (the reciprocal of its quantization scale).
    pub fn inverse_input_scale(&self) -> f32 {
        self.kernel.inverse_input_scale
    }

    /// A feature row as the GRU's int8 input (what [`Predictor::step`]
    /// does to each row first).
    #[inline]
    pub fn quantize(&self, x: &[f32; FEATURES]) -> [i8; GRU_INPUTS] {
        let inverse_scale = self.kernel.inverse_input_scale;
        x.map(|v| quantize_by(v, inverse_scale))
    }

    /// [`Predictor::step`] on rows already quantized by
    /// [`Predictor::quantize`]: the same outputs and states, for a caller
    /// that keeps its rows as int8 (a quarter of the memory of the f32
    /// rows; the runtime's step does).
    pub fn step_quantized(&mut self, rows: &[[i8; GRU_INPUTS]], out: &mut [f32]) {
        self.step_in_place(rows);
        let n = rows.len().min(MAX_NODES);
        for (slot, p) in out.iter_mut().zip(self.last_p.iter().take(n)) {
            *slot = *p;
        }
    }

    /// [`Predictor::step_quantized`] keeping the probabilities in the
    /// predictor only ([`Predictor::probabilities`]): the runtime reads
    /// them there, so they are not held twice.
    pub(crate) fn step_in_place(&mut self, rows: &[[i8; GRU_INPUTS]]) {
        let memo = self.last_input.iter_mut().zip(self.last_p.iter_mut());
        for ((xq, h), (last_input, _last_p)) in rows.iter().zip(self.hidden.iter_mut()).zip(memo) {
            let xq = *xq;
            if xq == *last_input && xq[0] != i8::MIN {
                continue;
            }
            let key = cache_key(&xq, h);
            let slot = cache_slot(key);
            let update = match self.cache.get(slot) {
                Some(hit) if hit.key == key => *hit,
                _ => {
                    let update = self.kernel.cached(key, &xq, h);
                    if let Some(entry) = self.cache.get_mut(slot) {
                        *entry = update;
                    }
                    update
                }
            };
            *last_input = if update.next == *h { xq } else { UNFIXED };
            *h = update.next;
            #[cfg(not(target_arch = "x86_64"))]
            {
                *_last_p = update.p;
            }
        }
        #[cfg(target_arch = "x86_64")]
        self.probabilities_after(rows.len());
    }

    /// The probability of each of the first `n` nodes from its state, four
    /// nodes at a time (x86-64's step, after its updates).
    ///
    /// A node's probability is a function of its next hidden state alone
    /// (the head), so the step's updates need not wait for it: each
    /// update's chain of dependent operations ends at the state, where the
    /// next node's can start, and the heads are made here, side by side. A
    /// node skipped at its fixed point gets the probability it had (its
    /// state is the one that gave it).
    #[cfg(target_arch = "x86_64")]
    fn probabilities_after(&mut self, n: usize) {
        let n = n.min(MAX_NODES);
        let states = self.hidden.get(..n).unwrap_or(&[]);
        let probabilities = self.last_p.get_mut(..n).unwrap_or(&mut []);
        let (state_fours, state_rest) = states.as_chunks::<4>();
        let (p_fours, p_rest) = probabilities.as_chunks_mut::<4>();
        for (states, p) in state_fours.iter().zip(p_fours) {
            *p = self.kernel.probabilities4(states, &SIGMOID_TABLE);
        }
        for (state, p) in state_rest.iter().zip(p_rest) {
            *p = self.kernel.probability(state, &SIGMOID_TABLE);
        }
    }

    /// The probability of every node from its last update (0 for a node
    /// never updated), as [`Predictor::step_quantized`] gave them.
    pub(crate) fn probabilities(&self) -> &[f32; MAX_NODES] {
        &self.last_p
    }

    /// The probabilities as storage for predictions from elsewhere (the
    /// runtime's other sources of [`crate::decision::Prediction`]): every
    /// node is marked as not at a fixed point, so that a later update
    /// computes and does not reuse what is written here.
    pub(crate) fn probabilities_mut(&mut self) -> &mut [f32; MAX_NODES] {
        self.last_input = [UNFIXED; MAX_NODES];
        &mut self.last_p
    }
}

/// One hidden unit's weights, widened to i16 and packed in pairs
/// ([`pack4`], what the Cortex-M4's dual multiply-add takes), gates in
/// the order reset, update, new: the 18 words a unit's update reads, side
/// by side, so that they load a few at a time (`LDRD`, `LDM`).
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
struct Unit {
    input: [[u32; 2]; 3],
    recurrent: [[u32; 2]; 3],
    input_bias: [i32; 3],
    recurrent_bias: [i32; 3],
}

/// One gate group (reset, update or new) of the weights, packed as
/// [`Unit`]s are: the layout of the tests' reference update, and of the
/// side-by-side update on x86-64 (a gate's rows of the four units in
/// turn, as [`runtime_dsp::dot_pairs_lanes`] takes them).
#[cfg(any(test, target_arch = "x86_64"))]
#[derive(Clone, Debug, PartialEq)]
struct Group {
    input: [[u32; 2]; GRU_HIDDEN],
    recurrent: [[u32; 2]; GRU_HIDDEN],
    input_bias: [i32; GRU_HIDDEN],
    recurrent_bias: [i32; GRU_HIDDEN],
}

/// The three gate groups of `w`, rows as the weight file holds them.
#[cfg(any(test, target_arch = "x86_64"))]
fn groups_of(w: &GruWeights) -> [Group; 3] {
    let group = |g: usize| {
        let rows: [PackedRow; GRU_HIDDEN] =
            core::array::from_fn(|j| packed_row(w, g * GRU_HIDDEN + j));
        Group {
            input: rows.map(|r| r.input),
            recurrent: rows.map(|r| r.recurrent),
            input_bias: rows.map(|r| r.input_bias),
            recurrent_bias: rows.map(|r| r.recurrent_bias),
        }
    };
    [group(0), group(1), group(2)]
}

/// One row of the weights (gate g of unit j is row `g * GRU_HIDDEN + j`)
/// packed for the kernel: the input and recurrent weights ([`pack4`]) and
/// the two biases.
#[derive(Clone, Copy)]
struct PackedRow {
    input: [u32; 2],
    recurrent: [u32; 2],
    input_bias: i32,
    recurrent_bias: i32,
}

/// Row `row` of `w` packed (zeros for a row the file does not hold).
fn packed_row(w: &GruWeights, row: usize) -> PackedRow {
    PackedRow {
        input: w.input_weights.get(row).map_or([0; 2], pack4),
        recurrent: w.recurrent_weights.get(row).map_or([0; 2], pack4),
        input_bias: w.input_bias.get(row).copied().unwrap_or(0),
        recurrent_bias: w.recurrent_bias.get(row).copied().unwrap_or(0),
    }
}

/// `f` of each lane of `a` and `b`: one step of
/// [`Kernel::next_state`] for the four units.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn lanes(
    a: [f32; GRU_HIDDEN],
    b: [f32; GRU_HIDDEN],
    f: impl Fn(f32, f32) -> f32,
) -> [f32; GRU_HIDDEN] {
    let mut out = a;
    for (o, b) in out.iter_mut().zip(b) {
        *o = f(*o, b);
    }
    out
}

/// Four int8 values widened to i16 and packed in two pairs
/// ([`runtime_dsp::pack_i8_pairs`]).
#[inline(always)]
fn pack4(v: &[i8; 4]) -> [u32; 2] {
    runtime_dsp::pack_i8_pairs(v)
}

/// The weights laid out for the kernel, with the products of scales.
///
/// The kernel computes each gate's argument times 64 (the cells per unit
/// of the tables, [`Table::eval_scaled`]) from the products times 64: a
/// power of two, so every product and sum is the one of the unscaled
/// arithmetic times 64 exactly, and the table reads the same cell (the
/// tests check the update against the unscaled gate-group form).
#[derive(Clone, Debug, PartialEq)]
struct Kernel {
    units: [Unit; GRU_HIDDEN],
    /// The same weights by gate group, for the side-by-side update.
    #[cfg(target_arch = "x86_64")]
    groups: [Group; 3],
    head: [i32; GRU_HIDDEN],
    /// The head's weights packed in pairs, for four states at once.
    #[cfg(target_arch = "x86_64")]
    head_pairs: [u32; 2],
    head_bias: i32,
    inverse_input_scale: f32,
    /// The input's scale times the input weights', times 64.
    scaled_input_product: f32,
    /// The hidden state's scale times the recurrent weights', times 64.
    scaled_recurrent_product: f32,
    /// The hidden state's scale times the head's, times 64.
    scaled_head_product: f32,
}

impl Kernel {
    /// One node's update: the next hidden state and the probability
    /// ([`Kernel::update_by_units`] on the target; on x86-64 the same
    /// results, the state side by side, [`Kernel::next_state`], then its
    /// head).
    // On x86-64 only the tests call it (the step takes the state alone).
    #[cfg_attr(all(target_arch = "x86_64", not(test)), allow(dead_code))]
    #[inline(always)]
    fn update(
        &self,
        xq: &[i8; GRU_INPUTS],
        h: &[i8; GRU_HIDDEN],
        sigmoid: &Table,
        tanh: &Table,
    ) -> ([i8; GRU_HIDDEN], f32) {
        #[cfg(target_arch = "x86_64")]
        let update = {
            let next = self.next_state(xq, h, sigmoid, tanh);
            (next, self.probability(&next, sigmoid))
        };
        #[cfg(not(target_arch = "x86_64"))]
        let update = self.update_by_units(xq, h, sigmoid, tanh);
        update
    }

    /// The cache's entry for the update of `xq` and `h` (whose key is
    /// `key`): the next state, with its probability on the target (on
    /// x86-64 the step makes the probabilities after its updates,
    /// [`Predictor::probabilities_after`]).
    #[inline(always)]
    fn cached(&self, key: u64, xq: &[i8; GRU_INPUTS], h: &[i8; GRU_HIDDEN]) -> Cached {
        #[cfg(target_arch = "x86_64")]
        let entry = Cached {
            key,
            next: self.next_state(xq, h, &SIGMOID_TABLE, &TANH_TABLE),
        };
        #[cfg(not(target_arch = "x86_64"))]
        let entry = {
            let (next, p) = self.update(xq, h, &SIGMOID_TABLE, &TANH_TABLE);
            Cached { key, next, p }
        };
        entry
    }

    /// One node's update, unit by unit.
    ///
    /// Unit by unit, the four written out: each unit's six dot products,
    /// its gates and its next state, with no arrays of pre-activations
    /// between them (the same operations on the same values, in the same
    /// order for each unit, as the gate-group form the tests keep as its
    /// reference).
    // On x86-64 only the tests call it (the side-by-side form decides).
    #[cfg_attr(target_arch = "x86_64", allow(dead_code))]
    fn update_by_units(
        &self,
        xq: &[i8; GRU_INPUTS],
        h: &[i8; GRU_HIDDEN],
        sigmoid: &Table,
        tanh: &Table,
    ) -> ([i8; GRU_HIDDEN], f32) {
        let xq = pack4(xq);
        let hq = pack4(h);
        let [u0, u1, u2, u3] = &self.units;
        let [h0, h1, h2, h3] = *h;
        let next = [
            self.unit(u0, &xq, &hq, h0, sigmoid, tanh),
            self.unit(u1, &xq, &hq, h1, sigmoid, tanh),
            self.unit(u2, &xq, &hq, h2, sigmoid, tanh),
            self.unit(u3, &xq, &hq, h3, sigmoid, tanh),
        ];
        (next, self.probability(&next, sigmoid))
    }

    /// [`Kernel::update`]'s next state on x86-64: the four units side by
    /// side, each step of the update for the four at once (arrays of four,
    /// which the compiler turns into SSE instructions, and the tables'
    /// cells by [`runtime_dsp::cells4`]), where the target's form takes one
    /// unit at a time. The same operations on the same values for each
    /// unit, so the same results, bit for bit (the tests check both forms
    /// against the gate-group one).
    #[cfg(target_arch = "x86_64")]
    fn next_state(
        &self,
        xq: &[i8; GRU_INPUTS],
        h: &[i8; GRU_HIDDEN],
        sigmoid: &Table,
        tanh: &Table,
    ) -> [i8; GRU_HIDDEN] {
        let xq = pack4(xq);
        let hq = pack4(h);
        // A gate group's input and recurrent parts of each unit, scaled.
        let parts = |group: &Group| {
            let input = runtime_dsp::dot_pairs_lanes(&group.input, &xq, group.input_bias);
            let recurrent =
                runtime_dsp::dot_pairs_lanes(&group.recurrent, &hq, group.recurrent_bias);
            (
                input.map(|i| i as f32 * self.scaled_input_product),
                recurrent.map(|r| r as f32 * self.scaled_recurrent_product),
            )
        };
        let [reset, update, new] = &self.groups;
        let (r_input, r_recurrent) = parts(reset);
        let r = sigmoid.eval_scaled4(lanes(r_input, r_recurrent, |i, c| i + c));
        let (z_input, z_recurrent) = parts(update);
        let z = sigmoid.eval_scaled4(lanes(z_input, z_recurrent, |i, c| i + c));
        let (n_input, n_recurrent) = parts(new);
        let n = tanh.eval_scaled4(lanes(
            n_input,
            lanes(r, n_recurrent, |r, c| r * c),
            |i, rc| i + rc,
        ));
        let old = h.map(|h| f32::from(h) * HIDDEN_SCALE);
        // (1 - z) n + z old, times 127, as the unit form's `quantize_by`.
        let kept = lanes(z, old, |z, old| z * old);
        let mixed = lanes(lanes(z, n, |z, n| (1.0 - z) * n), kept, |a, b| a + b);
        runtime_dsp::round_to_i8x4(mixed.map(|x| x * 127.0))
    }

    /// [`Kernel::probability`] of four next states: the head's four sums
    /// by [`runtime_dsp::dot_pairs_lanes`] (each state a row, the head the
    /// vector: the same products and sums), the table read at the four.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn probabilities4(&self, next: &[[i8; GRU_HIDDEN]; 4], sigmoid: &Table) -> [f32; 4] {
        let rows = [
            pack4(&next[0]),
            pack4(&next[1]),
            pack4(&next[2]),
            pack4(&next[3]),
        ];
        let sums = runtime_dsp::dot_pairs_lanes(&rows, &self.head_pairs, [self.head_bias; 4]);
        sigmoid.eval_scaled4(sums.map(|s| s as f32 * self.scaled_head_product))
    }

    /// One unit's next state, from the packed input `xq` and hidden state
    /// `hq` and the unit's own old state `old`.
    #[cfg_attr(target_arch = "x86_64", allow(dead_code))]
    #[inline(always)]
    fn unit(
        &self,
        unit: &Unit,
        xq: &[u32; 2],
        hq: &[u32; 2],
        old: i8,
        sigmoid: &Table,
        tanh: &Table,
    ) -> i8 {
        let Unit {
            input: [wr, wz, wn],
            recurrent: [ur, uz, un],
            input_bias: [br, bz, bn],
            recurrent_bias: [cr, cz, cn],
        } = unit;
        // A gate's input and recurrent parts, scaled.
        let parts = |w: &[u32; 2], b: i32, u: &[u32; 2], c: i32| {
            (
                runtime_dsp::dot_pairs(w, xq, b) as f32 * self.scaled_input_product,
                runtime_dsp::dot_pairs(u, hq, c) as f32 * self.scaled_recurrent_product,
            )
        };
        let (r_input, r_recurrent) = parts(wr, *br, ur, *cr);
        let r = sigmoid.eval_scaled(r_input + r_recurrent);
        let (z_input, z_recurrent) = parts(wz, *bz, uz, *cz);
        let z = sigmoid.eval_scaled(z_input + z_recurrent);
        let (n_input, n_recurrent) = parts(wn, *bn, un, *cn);
        let n = tanh.eval_scaled(n_input + r * n_recurrent);
        quantize_by((1.0 - z) * n + z * (f32::from(old) * HIDDEN_SCALE), 127.0)
    }

    /// The head: the probability of a node whose next hidden state is
    /// `next`.
    #[inline(always)]
    fn probability(&self, next: &[i8; GRU_HIDDEN], sigmoid: &Table) -> f32 {
        sigmoid.eval_scaled(self.head_sum(next) as f32 * self.scaled_head_product)
    }

    /// The head's sum over the hidden state `next`, with its bias.
    #[inline(always)]
    fn head_sum(&self, next: &[i8; GRU_HIDDEN]) -> i32 {
        let acc: i32 = self
            .head
            .iter()
            .zip(next.iter())
            .map(|(a, b)| a * i32::from(*b))
            .sum();
        acc + self.head_bias
    }

    /// The update as it was first written, gate group by gate group: the
    /// tests' reference for [`Kernel::update`].
    #[cfg(test)]
    fn update_by_groups(
        &self,
        groups: &[Group; 3],
        xq: &[i8; GRU_INPUTS],
        h: &[i8; GRU_HIDDEN],
        sigmoid: &Table,
        tanh: &Table,
    ) -> ([i8; GRU_HIDDEN], f32) {
        let xq = pack4(xq);
        let hq = pack4(h);
        // The products of scales as written (dividing by 64 is exact).
        let unscaled = |product: f32| product / LUT_CELLS_PER_UNIT;
        let input_product = unscaled(self.scaled_input_product);
        let recurrent_product = unscaled(self.scaled_recurrent_product);
        // Pre-activations of the three gate groups: (input part, recurrent part).
        let pre = |group: &Group| -> [(f32, f32); GRU_HIDDEN] {
            let mut out = [(0.0f32, 0.0f32); GRU_HIDDEN];
            for ((o, (wx, bx)), (uh, bh)) in out
                .iter_mut()
                .zip(group.input.iter().zip(group.input_bias.iter()))
                .zip(group.recurrent.iter().zip(group.recurrent_bias.iter()))
            {
                *o = (
                    runtime_dsp::dot_pairs(wx, &xq, *bx) as f32 * input_product,
                    runtime_dsp::dot_pairs(uh, &hq, *bh) as f32 * recurrent_product,
                );
            }
            out
        };
        let [reset, update, new] = groups;
        let (r, z, n) = (pre(reset), pre(update), pre(new));
        let mut next = [0i8; GRU_HIDDEN];
        for ((slot, old), ((r, z), n)) in next
            .iter_mut()
            .zip(h.iter())
            .zip(r.iter().zip(z.iter()).zip(n.iter()))
        {
            let r = sigmoid.eval(r.0 + r.1);
            let z = sigmoid.eval(z.0 + z.1);
            let n = tanh.eval(n.0 + r * n.1);
            *slot = quantize_by((1.0 - z) * n + z * (f32::from(*old) * HIDDEN_SCALE), 127.0);
        }
        let p = sigmoid.eval(self.head_sum(&next) as f32 * unscaled(self.scaled_head_product));
        (next, p)
    }

    fn of(w: &GruWeights) -> Self {
        let q = w.quantization;
        // Weight row `g * GRU_HIDDEN + j` is gate g of unit j.
        let unit = |j: usize| {
            let rows: [PackedRow; 3] = core::array::from_fn(|g| packed_row(w, g * GRU_HIDDEN + j));
            Unit {
                input: rows.map(|r| r.input),
                recurrent: rows.map(|r| r.recurrent),
                input_bias: rows.map(|r| r.input_bias),
                recurrent_bias: rows.map(|r| r.recurrent_bias),
            }
        };
        Self {
            units: core::array::from_fn(unit),
            #[cfg(target_arch = "x86_64")]
            groups: groups_of(w),
            head: w.head.map(i32::from),
            #[cfg(target_arch = "x86_64")]
            head_pairs: pack4(&w.head),
            head_bias: w.head_bias,
            inverse_input_scale: 1.0 / q.input,
            scaled_input_product: q.input * q.input_weights * LUT_CELLS_PER_UNIT,
            scaled_recurrent_product: HIDDEN_SCALE * q.recurrent_weights * LUT_CELLS_PER_UNIT,
            scaled_head_product: HIDDEN_SCALE * q.head * LUT_CELLS_PER_UNIT,
        }
    }
}

/// The same network in f32: the reference the int8 kernels are checked
/// against, and what a trainer fits before quantizing.
#[derive(Clone, Debug, PartialEq)]
pub struct FloatGru {
    /// W, rows reset, update, new.
    pub input_weights: [[f32; GRU_INPUTS]; GRU_GATES],
    /// U.
    pub recurrent_weights: [[f32; GRU_HIDDEN]; GRU_GATES],
    /// b_i.
    pub input_bias: [f32; GRU_GATES],
    /// b_h.
    pub recurrent_bias: [f32; GRU_GATES],
    /// The head c.
    pub head: [f32; GRU_HIDDEN],
    /// The head bias b_c.
    pub head_bias: f32,
}

impl FloatGru {
    /// One step of one node: updates `h`, returns the probability.
    pub fn step(&self, x: &[f32; GRU_INPUTS], h: &mut [f32; GRU_HIDDEN]) -> f32 {
        let dot =
            |row: &[f32], v: &[f32]| row.iter().zip(v.iter()).map(|(a, b)| a * b).sum::<f32>();
        let pre = |g: usize| {
            let wx = self.input_weights.get(g).map_or(0.0, |row| dot(row, x));
            let uh = self.recurrent_weights.get(g).map_or(0.0, |row| dot(row, h));
            (
                wx + self.input_bias.get(g).copied().unwrap_or(0.0),
                uh + self.recurrent_bias.get(g).copied().unwrap_or(0.0),
            )
        };
        let mut next = [0.0f32; GRU_HIDDEN];
        for (j, slot) in next.iter_mut().enumerate() {
            let (xr, hr) = pre(j);
            let (xz, hz) = pre(GRU_HIDDEN + j);
            let (xn, hn) = pre(2 * GRU_HIDDEN + j);
            let r = sigmoid(xr + hr);
            let z = sigmoid(xz + hz);
            let n = tanh(xn + r * hn);
            *slot = (1.0 - z) * n + z * h.get(j).copied().unwrap_or(0.0);
        }
        *h = next;
        sigmoid(dot(&self.head, &next) + self.head_bias)
    }

    /// Quantizes to int8 with per-tensor scales (largest magnitude maps to
    /// 127); inputs are taken to lie in [-1, 1] (scale 1/127).
    pub fn quantize(
        &self,
        provenance: Provenance,
        threshold: f32,
        assets_scale: f32,
    ) -> GruWeights {
        let scale_of = |values: &mut dyn Iterator<Item = f32>| {
            let max = values.fold(0.0f32, |m, v| m.max(v.abs()));
            if max > 0.0 { max / 127.0 } else { 1.0 }
        };
        let input = 1.0 / 127.0;
        let sw = scale_of(&mut self.input_weights.iter().flatten().copied());
        let su = scale_of(&mut self.recurrent_weights.iter().flatten().copied());
        let sc = scale_of(&mut self.head.iter().copied());
        let bias = |b: f32, scale: f32| libm::roundf(b / scale) as i32;
        GruWeights {
            provenance,
            quantization: GruQuantization {
                input,
                input_weights: sw,
                recurrent_weights: su,
                head: sc,
            },
            threshold,
            assets_scale,
            input_weights: self.input_weights.map(|row| row.map(|v| quantize(v, sw))),
            recurrent_weights: self
                .recurrent_weights
                .map(|row| row.map(|v| quantize(v, su))),
            input_bias: self.input_bias.map(|b| bias(b, input * sw)),
            recurrent_bias: self.recurrent_bias.map(|b| bias(b, HIDDEN_SCALE * su)),
            head: self.head.map(|v| quantize(v, sc)),
            head_bias: bias(self.head_bias, HIDDEN_SCALE * sc),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::weights::WeightKind;

    fn float_model(seed: u32) -> FloatGru {
        // A small deterministic generator: weights in [-1.5, 1.5].
        let mut draw =
            crate::testing::xorshift_from(seed.wrapping_mul(2_654_435_761).wrapping_add(1));
        let mut next = move || (draw() % 3001) as f32 / 1000.0 - 1.5;
        FloatGru {
            input_weights: core::array::from_fn(|_| core::array::from_fn(|_| next())),
            recurrent_weights: core::array::from_fn(|_| core::array::from_fn(|_| next())),
            input_bias: core::array::from_fn(|_| next() * 0.5),
            recurrent_bias: core::array::from_fn(|_| next() * 0.5),
            head: core::array::from_fn(|_| next() * 2.0),
            head_bias: next(),
        }
    }

    fn provenance() -> Provenance {
        Provenance {
            kind: WeightKind::Untrained,
            seed: 0,
            episodes: 0,
            wall_seconds: 0,
            commit: heapless::String::new(),
            note: heapless::String::new(),
        }
    }

    #[test]
    fn the_tables_made_at_build_time_hold_the_functions_cells() {
        for (table, f) in [
            (&SIGMOID_TABLE, sigmoid as fn(f32) -> f32),
            (&TANH_TABLE, tanh),
        ] {
            let want = cells(f);
            for (i, (got, want)) in table.cells.iter().zip(want).enumerate() {
                assert_eq!(got.to_bits(), want.to_bits(), "cell {i}");
            }
        }
    }

    #[test]
    fn tables_match_libm() {
        let (s, t) = (&SIGMOID_TABLE, &TANH_TABLE);
        let mut worst = (0.0f32, 0.0f32);
        for i in -1000..=1000 {
            let x = i as f32 / 100.0;
            worst.0 = worst.0.max((s.eval(x) - sigmoid(x)).abs());
            worst.1 = worst.1.max((t.eval(x) - tanh(x)).abs());
        }
        // Half a cell times max|f'| (1/4 and 1), plus the clamp beyond +-8.
        assert!(worst.0 < 2e-3, "sigmoid table error {}", worst.0);
        assert!(worst.1 < 7.9e-3, "tanh table error {}", worst.1);
        assert_eq!(s.eval(f32::NAN), s.eval(-8.0));
    }

    /// Probe values: a sweep of f32 bit patterns (both signs, every
    /// exponent), every point of the gates' range at 1/4096, and the
    /// special values.
    fn probes() -> impl Iterator<Item = f32> {
        let patterns = (0..=u32::MAX).step_by(65_537).map(f32::from_bits);
        let range = (-40_000..=40_000).map(|i| i as f32 / 4096.0);
        let special = [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            -8.0,
            8.0,
            8.0625,
            -8.0625,
            7.984_375,
            -7.984_375,
            1.0 / 64.0,
            -1.0 / 64.0,
        ];
        patterns.chain(range).chain(special)
    }

    #[test]
    fn table_reads_equal_the_clamped_reads_bit_for_bit() {
        for table in [&SIGMOID_TABLE, &TANH_TABLE] {
            for x in probes() {
                let (fast, plain) = (table.eval(x), table.eval_clamped(x));
                assert_eq!(fast.to_bits(), plain.to_bits(), "at {x:e}");
            }
        }
    }

    #[test]
    fn quantizing_equals_the_saturating_conversion() {
        for x in probes() {
            for inverse in [127.0, 1.0, 3.5, 1e-30, 1e30] {
                let y = (x * inverse).clamp(-127.0, 127.0);
                let saturating = (if y >= 0.0 { y + 0.5 } else { y - 0.5 }) as i8;
                assert_eq!(quantize_by(x, inverse), saturating, "at {x:e}");
            }
        }
    }

    /// The int8 predictor follows the f32 reference over 50 steps of varied
    /// inputs within 0.03 in probability (int8 weights and hidden state,
    /// table gates).
    #[test]
    fn int8_kernels_follow_the_f32_reference() {
        for seed in 1..6 {
            let float = float_model(seed);
            let mut predictor = Predictor::new(float.quantize(provenance(), 0.5, 100.0));
            let mut h = [0.0f32; GRU_HIDDEN];
            let mut worst = 0.0f32;
            for t in 0..50 {
                let x = [
                    (t % 7) as f32 / 7.0,
                    0.8,
                    ((t * 3) % 5) as f32 / 5.0,
                    libm::sinf(t as f32 * 0.3).abs(),
                ];
                let reference = float.step(&x, &mut h);
                let mut p = [0.0f32; 1];
                predictor.step(&[x], &mut p);
                worst = worst.max((p[0] - reference).abs());
                assert!((0.0..=1.0).contains(&p[0]));
            }
            assert!(worst < 0.03, "seed {seed}: worst probability error {worst}");
        }
    }

    #[test]
    fn nodes_keep_separate_hidden_states() {
        let mut predictor = Predictor::new(float_model(9).quantize(provenance(), 0.5, 100.0));
        let rows = [[1.0, 0.8, 1.0, 1.0], [0.0, 0.8, 1.0, 0.0]];
        let mut p = [0.0f32; 2];
        predictor.step(&rows, &mut p);
        predictor.step(&rows, &mut p);
        assert_ne!(predictor.hidden(0), predictor.hidden(1));
        predictor.reset();
        assert_eq!(predictor.hidden(0), [0; GRU_HIDDEN]);
    }

    /// Skipping the nodes at a fixed point with an unchanged input gives
    /// exactly the outputs of updating every node: 16 nodes over 120 steps
    /// of inputs that stay put for a while, then move.
    #[test]
    fn skipping_fixed_points_is_exact() {
        for seed in 1..6 {
            let mut predictor =
                Predictor::new(float_model(seed).quantize(provenance(), 0.5, 100.0));
            let kernel = predictor.kernel.clone();
            let (sigmoid, tanh) = (&SIGMOID_TABLE, &TANH_TABLE);
            let mut hidden = [[0i8; GRU_HIDDEN]; 16];
            let mut skipped = 0;
            for t in 0..120u32 {
                let rows: [[f32; FEATURES]; 16] = core::array::from_fn(|i| {
                    let phase = (t / (10 + i as u32)) as f32;
                    [0.0, 0.8, (i % 4) as f32 / 4.0, (phase * 0.13) % 1.0]
                });
                let fixed_before = predictor
                    .last_input
                    .iter()
                    .take(16)
                    .filter(|x| **x != UNFIXED)
                    .count();
                let mut p = [0.0f32; 16];
                predictor.step(&rows, &mut p);
                for (i, (row, h)) in rows.iter().zip(hidden.iter_mut()).enumerate() {
                    let xq = row.map(|v| quantize_by(v, kernel.inverse_input_scale));
                    let (next, reference) = kernel.update(&xq, h, sigmoid, tanh);
                    *h = next;
                    assert_eq!(
                        p[i].to_bits(),
                        reference.to_bits(),
                        "seed {seed} t {t} node {i}"
                    );
                    assert_eq!(predictor.hidden(i), next, "seed {seed} t {t} node {i}");
                }
                skipped += fixed_before;
            }
            assert!(
                skipped > 100,
                "seed {seed}: only {skipped} node-steps at a fixed point"
            );
        }
    }

    /// A step of any number of nodes (four at a time and the rest on
    /// x86-64) gives each node the kernel's state and probability, bit for
    /// bit, over steps where the states change.
    #[test]
    fn steps_of_any_count_are_the_kernels_updates() {
        for n in 1..=9usize {
            let mut predictor =
                Predictor::new(float_model(n as u32).quantize(provenance(), 0.5, 100.0));
            let kernel = predictor.kernel.clone();
            let mut hidden = [[0i8; GRU_HIDDEN]; 9];
            for t in 0..12u32 {
                let rows: [[f32; FEATURES]; 9] = core::array::from_fn(|i| {
                    [
                        (i % 2) as f32,
                        0.5,
                        (i % 4) as f32 / 4.0,
                        ((t * 7 + i as u32) % 11) as f32 / 11.0,
                    ]
                });
                let mut p = [0.0f32; 9];
                predictor.step(&rows[..n], &mut p[..n]);
                for (i, (row, h)) in rows.iter().zip(hidden.iter_mut()).take(n).enumerate() {
                    let xq = row.map(|v| quantize_by(v, kernel.inverse_input_scale));
                    let (next, reference) = kernel.update(&xq, h, &SIGMOID_TABLE, &TANH_TABLE);
                    *h = next;
                    assert_eq!(
                        p[i].to_bits(),
                        reference.to_bits(),
                        "{n} nodes, t {t}, node {i}"
                    );
                    assert_eq!(predictor.hidden(i), next, "{n} nodes, t {t}, node {i}");
                }
            }
        }
    }

    /// Four states' probabilities at once are each state's head, bit for
    /// bit (the extremes of int8 included).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn four_probabilities_are_each_states_head() {
        let mut next = crate::testing::xorshift_from(0x0bad_5eed_u32);
        for seed in 0..6 {
            let kernel =
                Predictor::new(float_model(seed).quantize(provenance(), 0.5, 100.0)).kernel;
            for k in 0..5_000u32 {
                let states: [[i8; GRU_HIDDEN]; 4] = core::array::from_fn(|_| {
                    let r = next();
                    core::array::from_fn(|i| match k % 3 {
                        0 => [i8::MIN, i8::MAX, 0, -127][(r >> (2 * i) & 3) as usize],
                        _ => (r >> (8 * i)) as u8 as i8,
                    })
                });
                let four = kernel.probabilities4(&states, &SIGMOID_TABLE);
                for (state, p) in states.iter().zip(four) {
                    let one = kernel.probability(state, &SIGMOID_TABLE);
                    assert_eq!(p.to_bits(), one.to_bits(), "seed {seed}: {state:?}");
                }
            }
        }
    }

    /// The update unit by unit is the update gate group by gate group,
    /// bit for bit, on random inputs and hidden states (the extremes
    /// included) of several networks.
    #[test]
    fn the_update_in_either_form_is_the_update_by_groups() {
        let mut next = crate::testing::xorshift_from(0x1234_5678_u32);
        for seed in 0..6 {
            let weights = float_model(seed).quantize(provenance(), 0.5, 100.0);
            let groups = groups_of(&weights);
            let kernel = Predictor::new(weights).kernel;
            let (sigmoid, tanh) = (&SIGMOID_TABLE, &TANH_TABLE);
            for k in 0..20_000u32 {
                let bytes = |r: u32| {
                    core::array::from_fn(|i| match k % 5 {
                        0 => [i8::MIN, i8::MAX, 0, -127][(r >> (2 * i) & 3) as usize],
                        _ => (r >> (8 * i)) as u8 as i8,
                    })
                };
                let xq: [i8; GRU_INPUTS] = bytes(next());
                let h: [i8; GRU_HIDDEN] = bytes(next());
                let (a, p) = kernel.update(&xq, &h, sigmoid, tanh);
                let (b, q) = kernel.update_by_groups(&groups, &xq, &h, sigmoid, tanh);
                let (c, r) = kernel.update_by_units(&xq, &h, sigmoid, tanh);
                assert_eq!(
                    (a, p.to_bits()),
                    (b, q.to_bits()),
                    "seed {seed}: {xq:?} {h:?}"
                );
                assert_eq!((c, r.to_bits()), (b, q.to_bits()), "by units, seed {seed}");
            }
        }
    }

    /// The cache of updates answers exactly what the kernel computes, for
    /// pairs that repeat across nodes and for pairs that share a slot: 224
    /// nodes, half of them on a few repeated rows, half on varied ones.
    #[test]
    fn cached_updates_are_exact() {
        let mut predictor = Predictor::new(float_model(4).quantize(provenance(), 0.5, 100.0));
        let kernel = predictor.kernel.clone();
        let (sigmoid, tanh) = (&SIGMOID_TABLE, &TANH_TABLE);
        let mut hidden = [[0i8; GRU_HIDDEN]; MAX_NODES];
        let mut state = 0x9E37_79B9_u32;
        for t in 0..40 {
            let rows: [[f32; FEATURES]; MAX_NODES] = core::array::from_fn(|i| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let r = (state >> 8) as f32 / (1 << 24) as f32;
                if i % 2 == 0 {
                    [0.0, 0.8, (i % 3) as f32 / 3.0, (t % 4) as f32 / 8.0]
                } else {
                    [r, 0.5, 1.0 - r, r * r]
                }
            });
            let mut p = [0.0f32; MAX_NODES];
            predictor.step(&rows, &mut p);
            for (i, (row, h)) in rows.iter().zip(hidden.iter_mut()).enumerate() {
                let xq = row.map(|v| quantize_by(v, kernel.inverse_input_scale));
                let (next, reference) = kernel.update(&xq, h, sigmoid, tanh);
                *h = next;
                assert_eq!(p[i].to_bits(), reference.to_bits(), "t {t} node {i}");
                assert_eq!(predictor.hidden(i), next, "t {t} node {i}");
            }
        }
    }
}
