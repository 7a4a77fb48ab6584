//! The files a training run writes beside its checkpoint: the float actor
//! (for evaluation and export), the curve as CSV and as SVG.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::train::{Algo, CurvePoint};
use crate::tflite::{Dense, QuantizedMlp};

/// The float actor and where it comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FloatActor {
    /// Algorithm.
    pub algo: Algo,
    /// Scenario it was trained on.
    pub scenario: String,
    /// Vehicles of the training team.
    pub agents: usize,
    /// Initial incidents of the training episodes.
    pub incidents: usize,
    /// Seed of the run.
    pub seed: u64,
    /// Training episodes.
    pub episodes: u64,
    /// Wall seconds of training.
    pub wall_seconds: u64,
    /// The round whose actor this is (the best validated one).
    pub round: u64,
    /// The layers.
    pub layers: Vec<Dense>,
}

impl FloatActor {
    /// File magic of a float actor.
    pub const MAGIC: &'static [u8; 4] = b"EDFA";

    /// The layers.
    pub fn dense(&self) -> Vec<Dense> {
        self.layers.clone()
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let mut out = Self::MAGIC.to_vec();
        out.extend(postcard::to_allocvec(self).map_err(|e| e.to_string())?);
        Ok(out)
    }

    /// Reads a float actor file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let bytes =
            std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let body = bytes
            .strip_prefix(Self::MAGIC)
            .ok_or_else(|| format!("{} is not a float actor file", path.display()))?;
        let actor: Self = postcard::from_bytes(body)
            .map_err(|e| format!("{} is a damaged float actor file: {e}", path.display()))?;
        let dense = actor.dense();
        let shaped = dense
            .iter()
            .all(|l| l.weights.len() == l.inputs * l.outputs && l.bias.len() == l.outputs)
            && dense.windows(2).all(|w| w[0].outputs == w[1].inputs);
        if !shaped {
            return Err(format!("{} holds a misshapen network", path.display()));
        }
        Ok(actor)
    }
}

/// A quantized network back to float (int8 values times their scales), to
/// warm-start training from a shipped model file.
pub fn dequantize(model: &QuantizedMlp) -> Vec<Dense> {
    let mut scale_in = model.input_scale;
    let count = model.layers.len();
    model
        .layers
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let bias_scale = scale_in * l.weight_scale;
            scale_in = l.output_scale;
            Dense {
                inputs: l.inputs,
                outputs: l.outputs,
                weights: l
                    .weights
                    .iter()
                    .map(|w| f32::from(*w) * l.weight_scale)
                    .collect(),
                bias: l.bias.iter().map(|b| *b as f32 * bias_scale).collect(),
                relu: i + 1 < count,
            }
        })
        .collect()
}

/// The curve as an SVG: reward and rate_s per episode, and the critic loss.
pub fn curve_svg(curve: &[CurvePoint], title: &str, path: &Path) -> Result<(), String> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (900, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((4, 1));
    type Series = (&'static str, fn(&CurvePoint) -> f64);
    let series: [Series; 4] = [
        ("training episode reward", |p| p.reward),
        ("validation reward (greedy)", |p| p.validation_reward),
        ("training rate_s", |p| p.rate_s),
        ("critic TD loss", |p| f64::from(p.critic_loss)),
    ];
    let max_x = curve.last().map_or(1, |p| p.episodes.max(1)) as f64;
    for (i, (panel, (name, get))) in panels.iter().zip(series).enumerate() {
        let points: Vec<(f64, f64)> = curve
            .iter()
            .map(|p| (p.episodes as f64, get(p)))
            .filter(|(_, y)| y.is_finite())
            .collect();
        let lo = points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let hi = points.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (0.0, 1.0)
        };
        let caption = if i == 0 {
            format!("{title}: {name}")
        } else {
            name.to_string()
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(24)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..max_x, lo..hi)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("training episodes")
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(points, &BLUE))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}
