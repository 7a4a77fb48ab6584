//! The predictor's weight file: a versioned postcard record with a header
//! (format version, feature-schema hash, quantization parameters,
//! provenance) followed by a CRC-32.
//!
//! ```text
//! bytes 0 .. n      postcard encoding of `GruFile`
//! bytes n .. n + 4  CRC-32/AUTOSAR of bytes 0 .. n, little endian
//! ```
//!
//! [`GruWeights::from_bytes`] checks, in this order: length, CRC, decoding,
//! magic, format version, feature schema, shape, and the range of every
//! parameter; each failure is a [`WeightError`].

use heapless::{String, Vec};
use serde::{Deserialize, Serialize};

use crate::features::FEATURE_SCHEMA_HASH;

/// Inputs per node of the GRU: (F_f, f_c, w_i, F_xi).
pub const GRU_INPUTS: usize = 4;
/// Hidden units per node.
pub const GRU_HIDDEN: usize = 4;
/// Rows of the gate matrices: reset, update and new gates, in that order.
pub const GRU_GATES: usize = 3 * GRU_HIDDEN;

/// "EDGW" (EDEI GRU weights), little endian.
pub const GRU_MAGIC: u32 = u32::from_le_bytes(*b"EDGW");
/// Version of the GRU weight file format.
pub const GRU_FORMAT_VERSION: u16 = 1;

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);

/// The default predictor weights embedded in the runtime
/// (`models/gru.bin`); their header says how they were made.
pub const DEFAULT_GRU: &[u8] = include_bytes!("../models/gru.bin");

/// How a set of weights came to be. Anything but `Trained` must never be
/// presented as trained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WeightKind {
    /// Not fitted to anything (for tests).
    Untrained,
    /// Fitted to a hand-made rule (the analytic P_j, a baseline policy),
    /// not trained by reinforcement learning.
    Imitation,
    /// Trained (predictor on rollouts; actor by MADDPG / P-MADDPG).
    Trained,
}

/// Where a set of weights comes from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance {
    /// How they were made.
    pub kind: WeightKind,
    /// Seed of the run that made them.
    pub seed: u64,
    /// Episodes of experience used.
    pub episodes: u32,
    /// Wall time of the run, in seconds.
    pub wall_seconds: u32,
    /// Source revision of the code that made them.
    pub commit: String<40>,
    /// Free text: the command, the scenario.
    pub note: String<96>,
}

/// Quantization of the GRU: every real value is `scale * integer`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GruQuantization {
    /// Scale of the int8 inputs (features).
    pub input: f32,
    /// Scale of the int8 input weights W.
    pub input_weights: f32,
    /// Scale of the int8 recurrent weights U.
    pub recurrent_weights: f32,
    /// Scale of the int8 head weights.
    pub head: f32,
}

/// The serialized record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct GruFile {
    magic: u32,
    format: u16,
    schema: u32,
    inputs: u8,
    hidden: u8,
    provenance: Provenance,
    quantization: GruQuantization,
    threshold: f32,
    assets_scale: f32,
    input_weights: Vec<i8, { GRU_GATES * GRU_INPUTS }>,
    recurrent_weights: Vec<i8, { GRU_GATES * GRU_HIDDEN }>,
    input_bias: Vec<i32, GRU_GATES>,
    recurrent_bias: Vec<i32, GRU_GATES>,
    head: Vec<i8, GRU_HIDDEN>,
    head_bias: i32,
}

/// Why a weight file was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightError {
    /// Too short to hold a record and its CRC.
    Truncated,
    /// The CRC does not match: the file is corrupt.
    BadChecksum,
    /// The record does not decode.
    Malformed,
    /// Not a GRU weight file.
    BadMagic,
    /// A format version this runtime does not read.
    UnsupportedFormat {
        /// The version in the file.
        found: u16,
    },
    /// Made for other features than this runtime computes.
    SchemaMismatch {
        /// The schema hash this runtime has.
        expected: u32,
        /// The schema hash in the file.
        found: u32,
    },
    /// Another network shape (inputs, hidden units or array lengths).
    ShapeMismatch,
    /// A scale, threshold or normalization that is not a positive finite
    /// number (threshold: in (0, 1)).
    BadParameter,
    /// The output buffer is too small.
    BufferTooSmall,
}

impl core::fmt::Display for WeightError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::Truncated => write!(f, "weight file truncated"),
            Self::BadChecksum => write!(f, "weight file corrupt (CRC mismatch)"),
            Self::Malformed => write!(f, "weight file does not decode"),
            Self::BadMagic => write!(f, "not a GRU weight file"),
            Self::UnsupportedFormat { found } => {
                write!(
                    f,
                    "weight file format {found}, this runtime reads {GRU_FORMAT_VERSION}"
                )
            }
            Self::SchemaMismatch { expected, found } => write!(
                f,
                "weights made for feature schema {found:#010x}, this runtime computes {expected:#010x}"
            ),
            Self::ShapeMismatch => write!(f, "weights of another network shape"),
            Self::BadParameter => write!(f, "a scale, threshold or normalization is out of range"),
            Self::BufferTooSmall => write!(f, "buffer too small for the weight file"),
        }
    }
}

impl core::error::Error for WeightError {}

/// Validated GRU weights, ready for the predictor.
#[derive(Clone, Debug, PartialEq)]
pub struct GruWeights {
    /// Where they come from.
    pub provenance: Provenance,
    /// Quantization scales.
    pub quantization: GruQuantization,
    /// Nodes whose predicted probability is above this form T_{t+1}.
    pub threshold: f32,
    /// Assets that map to feature value 1 (w_i / assets_scale).
    pub assets_scale: f32,
    /// W: `[gate row][input]`, rows reset, update, new.
    pub input_weights: [[i8; GRU_INPUTS]; GRU_GATES],
    /// U: `[gate row][hidden]`.
    pub recurrent_weights: [[i8; GRU_HIDDEN]; GRU_GATES],
    /// b_i at scale input * input_weights.
    pub input_bias: [i32; GRU_GATES],
    /// b_h at scale (1/127) * recurrent_weights.
    pub recurrent_bias: [i32; GRU_GATES],
    /// The 1 x H head.
    pub head: [i8; GRU_HIDDEN],
    /// Head bias at scale (1/127) * head.
    pub head_bias: i32,
}

fn positive(x: f32) -> bool {
    x.is_finite() && x > 0.0
}

impl GruWeights {
    /// The embedded default weights ([`DEFAULT_GRU`]).
    pub fn embedded() -> Result<Self, WeightError> {
        Self::from_bytes(DEFAULT_GRU)
    }

    /// Reads and checks a weight file.
    ///
    /// ```
    /// use runtime::weights::{DEFAULT_GRU, GruWeights, WeightError};
    /// let weights = GruWeights::from_bytes(DEFAULT_GRU)?;
    /// assert!(weights.threshold > 0.0 && weights.threshold < 1.0);
    /// // A file changed in transit fails its CRC.
    /// let mut bad = DEFAULT_GRU.to_vec();
    /// bad[20] ^= 1;
    /// assert!(matches!(GruWeights::from_bytes(&bad), Err(WeightError::BadChecksum)));
    /// # Ok::<(), WeightError>(())
    /// ```
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, WeightError> {
        let split = bytes.len().checked_sub(4).ok_or(WeightError::Truncated)?;
        let (body, crc) = bytes.split_at(split);
        if body.is_empty() {
            return Err(WeightError::Truncated);
        }
        let carried = u32::from_le_bytes(crc.try_into().map_err(|_| WeightError::Truncated)?);
        if CRC.checksum(body) != carried {
            return Err(WeightError::BadChecksum);
        }
        let (file, rest) =
            postcard::take_from_bytes::<GruFile>(body).map_err(|_| WeightError::Malformed)?;
        if !rest.is_empty() {
            return Err(WeightError::Malformed);
        }
        if file.magic != GRU_MAGIC {
            return Err(WeightError::BadMagic);
        }
        if file.format != GRU_FORMAT_VERSION {
            return Err(WeightError::UnsupportedFormat { found: file.format });
        }
        if file.schema != FEATURE_SCHEMA_HASH {
            return Err(WeightError::SchemaMismatch {
                expected: FEATURE_SCHEMA_HASH,
                found: file.schema,
            });
        }
        if usize::from(file.inputs) != GRU_INPUTS || usize::from(file.hidden) != GRU_HIDDEN {
            return Err(WeightError::ShapeMismatch);
        }
        let q = file.quantization;
        let scales_ok = [
            q.input,
            q.input_weights,
            q.recurrent_weights,
            q.head,
            file.assets_scale,
        ]
        .into_iter()
        .all(positive);
        if !(scales_ok && file.threshold > 0.0 && file.threshold < 1.0) {
            return Err(WeightError::BadParameter);
        }
        Ok(Self {
            provenance: file.provenance,
            quantization: q,
            threshold: file.threshold,
            assets_scale: file.assets_scale,
            input_weights: rows(&file.input_weights)?,
            recurrent_weights: rows(&file.recurrent_weights)?,
            input_bias: file
                .input_bias
                .as_slice()
                .try_into()
                .map_err(|_| WeightError::ShapeMismatch)?,
            recurrent_bias: file
                .recurrent_bias
                .as_slice()
                .try_into()
                .map_err(|_| WeightError::ShapeMismatch)?,
            head: file
                .head
                .as_slice()
                .try_into()
                .map_err(|_| WeightError::ShapeMismatch)?,
            head_bias: file.head_bias,
        })
    }

    /// Writes the weight file into `out`; returns its length.
    pub fn to_bytes(&self, out: &mut [u8]) -> Result<usize, WeightError> {
        let file = GruFile {
            magic: GRU_MAGIC,
            format: GRU_FORMAT_VERSION,
            schema: FEATURE_SCHEMA_HASH,
            inputs: GRU_INPUTS as u8,
            hidden: GRU_HIDDEN as u8,
            provenance: self.provenance.clone(),
            quantization: self.quantization,
            threshold: self.threshold,
            assets_scale: self.assets_scale,
            input_weights: flatten(&self.input_weights)?,
            recurrent_weights: flatten(&self.recurrent_weights)?,
            input_bias: Vec::from_slice(&self.input_bias)
                .map_err(|_| WeightError::ShapeMismatch)?,
            recurrent_bias: Vec::from_slice(&self.recurrent_bias)
                .map_err(|_| WeightError::ShapeMismatch)?,
            head: Vec::from_slice(&self.head).map_err(|_| WeightError::ShapeMismatch)?,
            head_bias: self.head_bias,
        };
        let n = postcard::to_slice(&file, out)
            .map_err(|_| WeightError::BufferTooSmall)?
            .len();
        let crc = CRC.checksum(out.get(..n).ok_or(WeightError::BufferTooSmall)?);
        out.get_mut(n..n + 4)
            .ok_or(WeightError::BufferTooSmall)?
            .copy_from_slice(&crc.to_le_bytes());
        Ok(n + 4)
    }
}

fn flatten<const W: usize, const N: usize>(
    m: &[[i8; W]; GRU_GATES],
) -> Result<Vec<i8, N>, WeightError> {
    let mut out = Vec::new();
    for x in m.iter().flatten() {
        out.push(*x).map_err(|_| WeightError::ShapeMismatch)?;
    }
    Ok(out)
}

fn rows<const W: usize>(flat: &[i8]) -> Result<[[i8; W]; GRU_GATES], WeightError> {
    if flat.len() != W * GRU_GATES {
        return Err(WeightError::ShapeMismatch);
    }
    let mut out = [[0i8; W]; GRU_GATES];
    for (row, chunk) in out.iter_mut().zip(flat.chunks_exact(W)) {
        row.copy_from_slice(chunk);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predictor::FloatGru;

    fn weights() -> GruWeights {
        let float = FloatGru {
            input_weights: [[0.5, -0.25, 1.0, 0.75]; GRU_GATES],
            recurrent_weights: [[0.1, 0.2, -0.3, 0.4]; GRU_GATES],
            input_bias: [0.1; GRU_GATES],
            recurrent_bias: [-0.1; GRU_GATES],
            head: [1.0, -1.0, 0.5, 2.0],
            head_bias: -0.5,
        };
        let provenance = Provenance {
            kind: WeightKind::Imitation,
            seed: 7,
            episodes: 12,
            wall_seconds: 3,
            commit: String::try_from("abc123").unwrap(),
            note: String::try_from("test").unwrap(),
        };
        float.quantize(provenance, 0.4, 200.0)
    }

    fn file() -> ([u8; 512], usize) {
        let mut buf = [0u8; 512];
        let n = weights().to_bytes(&mut buf).unwrap();
        (buf, n)
    }

    #[test]
    fn a_weight_file_round_trips() {
        let (buf, n) = file();
        assert_eq!(GruWeights::from_bytes(&buf[..n]).unwrap(), weights());
    }

    #[test]
    fn corrupt_and_mismatched_files_are_refused() {
        let (buf, n) = file();
        for cut in 0..n {
            assert!(
                GruWeights::from_bytes(&buf[..cut]).is_err(),
                "cut at {cut} accepted"
            );
        }
        for i in 0..n {
            let mut bad = buf;
            bad[i] ^= 0x04;
            assert_eq!(
                GruWeights::from_bytes(&bad[..n]).unwrap_err(),
                WeightError::BadChecksum,
                "flip at {i}"
            );
        }
        // A well-formed file for another schema, format or shape.
        let reseal = |mut body: [u8; 512], len: usize| {
            let crc = CRC.checksum(&body[..len - 4]);
            body[len - 4..len].copy_from_slice(&crc.to_le_bytes());
            body
        };
        let mut other = buf;
        let encoded: GruFile = postcard::from_bytes(&buf[..n - 4]).unwrap();
        for (edit, expected) in [
            (
                GruFile {
                    schema: 1,
                    ..encoded.clone()
                },
                WeightError::SchemaMismatch {
                    expected: FEATURE_SCHEMA_HASH,
                    found: 1,
                },
            ),
            (
                GruFile {
                    format: 9,
                    ..encoded.clone()
                },
                WeightError::UnsupportedFormat { found: 9 },
            ),
            (
                GruFile {
                    magic: 5,
                    ..encoded.clone()
                },
                WeightError::BadMagic,
            ),
            (
                GruFile {
                    hidden: 3,
                    ..encoded.clone()
                },
                WeightError::ShapeMismatch,
            ),
            (
                GruFile {
                    threshold: 1.5,
                    ..encoded.clone()
                },
                WeightError::BadParameter,
            ),
            (
                GruFile {
                    assets_scale: f32::NAN,
                    ..encoded.clone()
                },
                WeightError::BadParameter,
            ),
        ] {
            let len = postcard::to_slice(&edit, &mut other).unwrap().len() + 4;
            let sealed = reseal(other, len);
            assert_eq!(
                GruWeights::from_bytes(&sealed[..len]).unwrap_err(),
                expected
            );
        }
    }
}
