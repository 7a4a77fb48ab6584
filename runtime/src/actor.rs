//! The actor: an int8 fully-connected ReLU network read from a TFLite file
//! at compile time, scoring every candidate row with shared weights; a
//! decision scores the candidates that exist, so its cost follows their
//! number.
//!
//! The network is 16 -> 16 (ReLU) -> 16 (ReLU) -> 1. Its shapes are fixed by
//! the model file at compile time; a file of another shape does not compile.
//! Two trained actors are compiled in (a few hundred bytes of weights each):
//! the P-MADDPG actor (`models/actor.tflite`, the deployed one) and the
//! MADDPG actor (`models/actor-maddpg.tflite`), chosen by [`ActorModel`].
//!
//! Two engines compute the same scores, bit for bit:
//!
//! * **microflow** ([`Actor::reference_scores`]), the chosen package, which
//!   compiles the file into Rust; it is the reference the kernel is tested
//!   against (`tests/actor_kernel.rs`, on every recorded decision and on
//!   random rows). Its fully-connected operator walks each input row with
//!   nalgebra's matrix iterator, which on the Cortex-M4F costs about 17
//!   instructions per multiply-add (about 15,000 per candidate row).
//! * **the kernel** ([`Actor::scores`], what a decision uses): the same
//!   arithmetic (int8 inputs and weights, i32 accumulation, microflow's
//!   constants and its f32 requantization with `roundf`, the same order of
//!   f32 operations) over plain arrays `[outputs][inputs]`, with the
//!   constants made by the build script from the same file.
//!
//! Each row's score depends on that row alone (the quantization is per
//! tensor and fixed in the file), so it does not depend on the other
//! candidates.

use crate::candidates::{ACTOR_FEATURES, MAX_CANDIDATES};
use runtime_dsp::{pack_i8_pairs, round_clamped};

mod network {
    #![allow(missing_docs, clippy::all)]
    include!(concat!(env!("OUT_DIR"), "/actor_model.rs"));
}

mod kernel {
    #![allow(clippy::all)]
    use super::{Layer, Network};
    include!(concat!(env!("OUT_DIR"), "/actor_kernel.rs"));
}

/// One int8 fully-connected layer with `2 PAIRS` inputs and `OUT` outputs,
/// and microflow's precomputed constants: output j is
/// `roundf(offset[j] + scale * (sum_k w[j][k] x[k] - correction[j]))`,
/// saturated to int8, then ReLU (at the zero point) if `relu`.
///
/// The weights and inputs are int8 values widened to i16 and packed in
/// pairs ([`runtime_dsp::pack_i8_pairs`]), so that the sum takes one `SMLAD`
/// (two multiply-adds) per pair on the Cortex-M4. The sum is exact in i32
/// (at most 2 PAIRS x 127 x 128 in magnitude), so its order does not
/// matter: the same outputs as microflow's (`tests/tests/actor_kernel.rs`).
pub struct Layer<const PAIRS: usize, const OUT: usize> {
    /// Weights `[outputs][input pairs]` (zero point 0).
    pub pairs: [[u32; PAIRS]; OUT],
    /// Per output: the output zero point plus the bias at output scale.
    pub offset: [f32; OUT],
    /// Input scale times weight scale over output scale.
    pub scale: f32,
    /// Per output: the input zero point times the sum of its weights.
    pub correction: [i32; OUT],
    /// Output zero point.
    pub zero_point: i8,
    /// Fused ReLU.
    pub relu: bool,
}

impl<const PAIRS: usize, const OUT: usize> Layer<PAIRS, OUT> {
    /// The layer's int8 outputs for the packed inputs `x`. A ReLU at the
    /// zero point -128 (every ReLU layer of the shipped actors) is the
    /// saturation itself: no output is below -128.
    fn apply(&self, x: &[u32; PAIRS]) -> [i8; OUT] {
        if self.relu && self.zero_point > i8::MIN {
            self.apply_as::<true>(x)
        } else {
            self.apply_as::<false>(x)
        }
    }

    /// [`Layer::apply`] with the ReLU known when compiled (`RELU`: a ReLU
    /// that clamps anything, at a zero point above -128), so that no
    /// output tests it: four outputs a pass over the inputs, so that each
    /// input word is read once for the four (two a pass took 2,000 more
    /// instructions a storage decision). Each sum
    /// starts at minus its correction: the sums wrap in i32 as `SMLAD`
    /// does, and wrapping addition is exact in any order, so this is the
    /// sum minus the correction, bit for bit.
    fn apply_as<const RELU: bool>(&self, x: &[u32; PAIRS]) -> [i8; OUT] {
        let mut out = [0i8; OUT];
        let mut rows = self.pairs.chunks_exact(4);
        let mut j = 0;
        for four in &mut rows {
            if let [w0, w1, w2, w3] = four {
                let start = [
                    self.start(j),
                    self.start(j + 1),
                    self.start(j + 2),
                    self.start(j + 3),
                ];
                let acc = runtime_dsp::dot_pairs4([w0, w1, w2, w3], x, start);
                // The four roundings at once on x86-64; on the Cortex-M4
                // one by one (the four values' array took more registers
                // than it has: 1,800 instructions more a storage decision).
                #[cfg(target_arch = "x86_64")]
                self.finish4::<RELU>(j, acc, &mut out);
                #[cfg(not(target_arch = "x86_64"))]
                for (i, a) in acc.into_iter().enumerate() {
                    self.finish::<RELU>(j + i, a, &mut out);
                }
            }
            j += 4;
        }
        for w in rows.remainder() {
            let acc = runtime_dsp::dot_pairs(w, x, self.start(j));
            self.finish::<RELU>(j, acc, &mut out);
            j += 1;
        }
        out
    }

    /// Where output `j`'s sum starts: minus its correction.
    #[inline(always)]
    fn start(&self, j: usize) -> i32 {
        self.correction.get(j).map_or(0, |c| c.wrapping_neg())
    }

    /// Output `j` from its corrected sum: requantized, saturated, and ReLU
    /// (at the zero point) if `RELU`, in one clamp: the zero point lies in
    /// int8, so clamping at it is saturating and then taking the maximum
    /// with it.
    #[inline(always)]
    fn finish<const RELU: bool>(&self, j: usize, acc: i32, out: &mut [i8; OUT]) {
        let (Some(offset), Some(y)) = (self.offset.get(j), out.get_mut(j)) else {
            return;
        };
        *y = round_clamped(*offset + self.scale * acc as f32, self.low::<RELU>());
    }

    /// [`Layer::finish`] of outputs `j` to `j + 3` from their sums `acc`,
    /// the four roundings at once ([`runtime_dsp::round_clamped4`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn finish4<const RELU: bool>(&self, j: usize, acc: [i32; 4], out: &mut [i8; OUT]) {
        let (Some(offsets), Some(ys)) = (
            self.offset.get(j..).and_then(<[f32]>::first_chunk::<4>),
            out.get_mut(j..).and_then(<[i8]>::first_chunk_mut::<4>),
        ) else {
            return;
        };
        let mut v = [0.0f32; 4];
        for ((v, offset), acc) in v.iter_mut().zip(offsets).zip(acc) {
            *v = *offset + self.scale * acc as f32;
        }
        *ys = runtime_dsp::round_clamped4(v, [self.low::<RELU>(); 4]);
    }

    /// Where an output is clamped below: the zero point with a ReLU that
    /// clamps (`RELU`), else the end of int8.
    #[inline(always)]
    fn low<const RELU: bool>(&self) -> i32 {
        if RELU {
            i32::from(self.zero_point)
        } else {
            i32::from(i8::MIN)
        }
    }
}

/// `libm::roundf(v) as i8`, exactly, without the call
/// ([`runtime_dsp::round_clamped`] at -128, as the rows are quantized):
/// about 25 instructions less per rounding on the Cortex-M4F, 49
/// roundings per candidate row. The tests' form.
#[cfg(test)]
fn round_to_i8(v: f32) -> i8 {
    round_clamped(v, i32::from(i8::MIN))
}

/// The int8 parameters of one actor file.
pub struct Network {
    /// Input scale.
    pub input_scale: f32,
    /// Input zero point.
    pub input_zero_point: i8,
    /// Output scale.
    pub output_scale: f32,
    /// Output zero point.
    pub output_zero_point: i8,
    /// The first hidden layer.
    pub first: Layer<{ ACTOR_FEATURES.div_ceil(2) }, ACTOR_HIDDEN>,
    /// The second hidden layer.
    pub second: Layer<{ ACTOR_HIDDEN.div_ceil(2) }, ACTOR_HIDDEN>,
    /// The output layer (no activation).
    pub output: Layer<{ ACTOR_HIDDEN.div_ceil(2) }, 1>,
}

impl Network {
    /// The score of one candidate row: quantize the row as microflow does
    /// (`roundf(x / scale + zero point)`, saturated), the three layers, and
    /// the output dequantized (`scale * (q - zero point)`).
    pub fn score(&self, row: &[f32; ACTOR_FEATURES]) -> f32 {
        self.score_quantized(&self.quantize(row))
    }

    /// A candidate row quantized as the network reads it (microflow's
    /// `roundf(x / scale + zero point)`, saturated): 16 bytes where the
    /// row takes 64, for a caller that keeps rows to score later.
    pub fn quantize(&self, row: &[f32; ACTOR_FEATURES]) -> [i8; ACTOR_FEATURES] {
        let zero = f32::from(self.input_zero_point);
        let mut x = [0i8; ACTOR_FEATURES];
        // Four features at a time on x86-64, one by one on the Cortex-M4
        // (as `Layer::apply_as`).
        #[cfg(target_arch = "x86_64")]
        {
            let (fours, _) = row.as_chunks::<4>();
            let (quantized, _) = x.as_chunks_mut::<4>();
            const _: () = assert!(ACTOR_FEATURES.is_multiple_of(4));
            for (q, v) in quantized.iter_mut().zip(fours) {
                let scaled = v.map(|v| v / self.input_scale + zero);
                *q = runtime_dsp::round_clamped4(scaled, [i32::from(i8::MIN); 4]);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        for (q, v) in x.iter_mut().zip(row) {
            *q = round_clamped(*v / self.input_scale + zero, i32::from(i8::MIN));
        }
        x
    }

    /// The score of a row quantized by [`Network::quantize`]:
    /// `score(row)` is `score_quantized(&quantize(row))`.
    pub fn score_quantized(&self, x: &[i8; ACTOR_FEATURES]) -> f32 {
        let first = self.first.apply(&pack_i8_pairs(x));
        let second = self.second.apply(&pack_i8_pairs(&first));
        let [q] = self.output.apply(&pack_i8_pairs(&second));
        self.output_scale * (f32::from(q) - f32::from(self.output_zero_point))
    }
}

/// The model file, embedded so that a new model rebuilds the crate.
pub const ACTOR_MODEL: &[u8] = include_bytes!("../models/actor.tflite");

/// The MADDPG actor's model file.
pub const MADDPG_ACTOR_MODEL: &[u8] = include_bytes!("../models/actor-maddpg.tflite");

/// Where the compiled actor comes from: the description the trainer wrote
/// into the model file (`edei-actor kind=imitation|trained seed=... ...`).
pub const ACTOR_PROVENANCE: &str = env!("EDEI_ACTOR_PROVENANCE");

/// Where the compiled MADDPG actor comes from.
pub const MADDPG_ACTOR_PROVENANCE: &str = env!("EDEI_MADDPG_ACTOR_PROVENANCE");

/// Which compiled actor scores the candidates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ActorModel {
    /// The P-MADDPG actor (`models/actor.tflite`), trained with the
    /// predictor's features: the deployed one.
    #[default]
    PMaddpg,
    /// The MADDPG actor (`models/actor-maddpg.tflite`), trained without them.
    Maddpg,
}

impl ActorModel {
    /// The provenance of the model file.
    pub const fn provenance(self) -> &'static str {
        match self {
            Self::PMaddpg => ACTOR_PROVENANCE,
            Self::Maddpg => MADDPG_ACTOR_PROVENANCE,
        }
    }
}

/// Candidate rows the model scores per call (the batch of every actor
/// model file, microflow's input shape): one, so that n candidates cost n
/// rows, not [`MAX_CANDIDATES`].
pub const ACTOR_ROWS: usize = 1;

/// Hidden units of the actor's two hidden layers.
pub const ACTOR_HIDDEN: usize = 16;

/// The actor's layer widths, input to output (ReLU after the hidden ones):
/// the shape every trained or fitted actor file must have.
pub const ACTOR_SIZES: [usize; 4] = [ACTOR_FEATURES, ACTOR_HIDDEN, ACTOR_HIDDEN, 1];

/// Scores candidates with one of the compiled networks.
#[derive(Clone, Copy, Debug, Default)]
pub struct Actor {
    model: ActorModel,
}

impl Actor {
    /// Multiply-adds per candidate row: 16 x 16 + 16 x 16 + 16.
    pub const MULTIPLY_ADDS: u32 =
        (ACTOR_FEATURES * ACTOR_HIDDEN + ACTOR_HIDDEN * ACTOR_HIDDEN + ACTOR_HIDDEN) as u32;

    /// The actor with the given compiled model.
    pub const fn new(model: ActorModel) -> Self {
        Self { model }
    }

    /// The compiled model it uses.
    pub const fn model(&self) -> ActorModel {
        self.model
    }

    /// The int8 parameters of its model.
    pub const fn network(&self) -> &'static Network {
        match self.model {
            ActorModel::PMaddpg => &kernel::PMADDPG,
            ActorModel::Maddpg => &kernel::MADDPG,
        }
    }

    /// One score per candidate row (higher is better), in the order of
    /// `rows`, by the runtime's kernel; the slots past the rows given (at
    /// most [`MAX_CANDIDATES`]) are negative infinity.
    pub fn scores(&self, rows: &[[f32; ACTOR_FEATURES]]) -> [f32; MAX_CANDIDATES] {
        let mut out = [f32::NEG_INFINITY; MAX_CANDIDATES];
        let network = self.network();
        for (score, row) in out.iter_mut().zip(rows) {
            *score = network.score(row);
        }
        out
    }

    /// The same scores by microflow's compiled network (the reference the
    /// kernel is tested against; about four times its cost on the target).
    pub fn reference_scores(&self, rows: &[[f32; ACTOR_FEATURES]]) -> [f32; MAX_CANDIDATES] {
        let mut out = [f32::NEG_INFINITY; MAX_CANDIDATES];
        let rows = rows.get(..MAX_CANDIDATES).unwrap_or(rows);
        for (scores, chunk) in out.chunks_mut(ACTOR_ROWS).zip(rows.chunks(ACTOR_ROWS)) {
            let input = nalgebra::SMatrix::<f32, ACTOR_ROWS, ACTOR_FEATURES>::from_fn(|i, j| {
                chunk.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0)
            });
            let output = match self.model {
                ActorModel::PMaddpg => network::ActorNetwork::predict(input),
                ActorModel::Maddpg => network::MaddpgNetwork::predict(input),
            };
            for (score, value) in scores.iter_mut().zip(output.iter()).take(chunk.len()) {
                *score = *value;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::{Layer, round_to_i8};

    /// A layer's outputs are output j's formula as written, for every
    /// zero point and either activation: `roundf(offset + scale * (sum -
    /// correction))` saturated, then the maximum with the zero point if
    /// ReLU (the shipped actors' ReLU layers all have zero point -128).
    #[test]
    fn layers_compute_the_formula_for_every_zero_point() {
        let mut next = crate::testing::xorshift_from(0x1234_5678);
        let mut byte = || next() as u8 as i8;
        for zero_point in [i8::MIN, -100, -1, 0, 37, i8::MAX] {
            for relu in [false, true] {
                let mut layer = Layer::<3, 5> {
                    pairs: [[0; 3]; 5],
                    offset: [0.0; 5],
                    scale: 0.03,
                    correction: [0; 5],
                    zero_point,
                    relu,
                };
                for _ in 0..200 {
                    let weights: [[i8; 6]; 5] =
                        core::array::from_fn(|_| core::array::from_fn(|_| byte()));
                    let x: [i8; 6] = core::array::from_fn(|_| byte());
                    for (j, w) in weights.iter().enumerate() {
                        layer.pairs[j] = runtime_dsp::pack_i8_pairs(w);
                        layer.offset[j] = f32::from(byte()) / 2.0;
                        layer.correction[j] = i32::from(byte()) * 50;
                    }
                    let got = layer.apply(&runtime_dsp::pack_i8_pairs(&x));
                    for (j, (w, got)) in weights.iter().zip(got).enumerate() {
                        let sum: i32 = w
                            .iter()
                            .zip(&x)
                            .map(|(w, x)| i32::from(*w) * i32::from(*x))
                            .sum();
                        let v = layer.offset[j] + layer.scale * (sum - layer.correction[j]) as f32;
                        let q = round_to_i8(v);
                        let want = if relu { q.max(zero_point) } else { q };
                        assert_eq!(
                            got, want,
                            "zero point {zero_point}, relu {relu}, output {j}"
                        );
                    }
                }
            }
        }
    }

    /// The same as `libm::roundf(v) as i8` on every 97th f32 bit pattern
    /// (every sign, exponent and NaN class), on every value near the ties
    /// of [-130, 130], and on the special values.
    #[test]
    fn round_to_i8_is_roundf_as_i8() {
        let same = |v: f32| {
            assert_eq!(
                round_to_i8(v),
                libm::roundf(v) as i8,
                "{v:?} ({:#x})",
                v.to_bits()
            )
        };
        for bits in (0..=u32::MAX).step_by(97) {
            same(f32::from_bits(bits));
        }
        for k in -260..=260 {
            let tie = k as f32 / 2.0;
            let mut below = tie;
            let mut above = tie;
            for _ in 0..64 {
                same(below);
                same(above);
                below = f32::from_bits(below.to_bits().wrapping_sub(1));
                above = f32::from_bits(above.to_bits().wrapping_add(1));
            }
        }
        for v in [
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MAX,
            f32::MIN,
            0.49999997,
            -0.49999997,
        ] {
            same(v);
        }
    }
}
