//! The files a training run writes beside its checkpoint: the float actor
//! (for evaluation and export), the curve as CSV and as SVG.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::train::{Algo, CurvePoint};
use crate::tflite::{Dense, QuantizedMlp};

/// Why a float actor file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum FloatActorError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file does not start with [`FloatActor::MAGIC`].
    #[error("{} is not a float actor file", path.display())]
    NotFloatActor {
        /// The file.
        path: PathBuf,
    },
    /// The body does not decode.
    #[error("{} is a damaged float actor file: {source}", path.display())]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Why.
        source: postcard::Error,
    },
    /// The layers' lengths do not match their sizes, or they do not chain.
    #[error("{} holds a misshapen network", path.display())]
    Misshapen {
        /// The file.
        path: PathBuf,
    },
}

/// The float actor and where it comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FloatActor {
    /// Algorithm.
    pub algo: Algo,
    /// Scenario it was trained on.
    pub scenario: String,
    /// Vehicles of the training team (the largest, for a run on several:
    /// `trainer train --all-teams`).
    pub agents: usize,
    /// Initial incidents of the training team (likewise).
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
    pub fn to_bytes(&self) -> Result<Vec<u8>, postcard::Error> {
        let mut out = Self::MAGIC.to_vec();
        out.extend(postcard::to_allocvec(self)?);
        Ok(out)
    }

    /// Reads a float actor file.
    pub fn load(path: &Path) -> Result<Self, FloatActorError> {
        let path_buf = || path.to_path_buf();
        let bytes = std::fs::read(path).map_err(|source| FloatActorError::Read {
            path: path_buf(),
            source,
        })?;
        let body = bytes
            .strip_prefix(Self::MAGIC)
            .ok_or_else(|| FloatActorError::NotFloatActor { path: path_buf() })?;
        let actor: Self =
            postcard::from_bytes(body).map_err(|source| FloatActorError::Damaged {
                path: path_buf(),
                source,
            })?;
        let dense = actor.dense();
        let shaped = dense
            .iter()
            .all(|l| l.weights.len() == l.inputs * l.outputs && l.bias.len() == l.outputs)
            && dense.windows(2).all(|w| w[0].outputs == w[1].inputs);
        if !shaped {
            return Err(FloatActorError::Misshapen { path: path_buf() });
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

/// Why the curve could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {}: {source}", path.display())]
pub struct PlotError {
    /// The SVG file.
    pub path: PathBuf,
    /// What the plotting library reported.
    pub source: plotters::drawing::DrawingAreaErrorKind<std::io::Error>,
}

/// The curve as an SVG: reward and rate_s per episode, and the critic loss.
pub fn curve_svg(curve: &[CurvePoint], title: &str, path: &Path) -> Result<(), PlotError> {
    draw_curve(curve, title, path).map_err(|source| PlotError {
        path: path.to_path_buf(),
        source,
    })
}

fn draw_curve(
    curve: &[CurvePoint],
    title: &str,
    path: &Path,
) -> Result<(), plotters::drawing::DrawingAreaErrorKind<std::io::Error>> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (900, 800)).into_drawing_area();
    root.fill(&WHITE)?;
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
            .build_cartesian_2d(0.0..max_x, lo..hi)?;
        chart.configure_mesh().x_desc("training episodes").draw()?;
        chart.draw_series(LineSeries::new(points, &BLUE))?;
    }
    root.present()
}
