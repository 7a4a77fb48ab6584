//! A TensorFlow Lite writer for int8 fully-connected ReLU networks, shaped
//! for what `microflow` 0.1.3 reads (it is how the actor reaches the
//! runtime):
//!
//! * one subgraph; input tensor 0 of shape `[batch, features]`, int8;
//! * per layer a FULLY_CONNECTED operator with inputs (activation, weights,
//!   bias): int8 weights `[out, in]` with one per-tensor scale and zero point
//!   0, int32 bias with scale `s_in * s_w` and zero point 0, int8 output with
//!   its own scale and zero point; fused activation RELU or NONE;
//! * buffer 0 empty (activations point at it), one buffer per weight or
//!   bias tensor, little endian;
//! * the operator code carries both `deprecated_builtin_code` (which
//!   microflow reads) and `builtin_code`; no QUANTIZE or DEQUANTIZE
//!   operators (microflow has none): the model's input and output are int8.

#[allow(
    unused_imports,
    dead_code,
    clippy::all,
    clippy::pedantic,
    deprecated,
    non_camel_case_types,
    mismatched_lifetime_syntaxes,
    unsafe_op_in_unsafe_fn
)]
mod schema_generated;

use flatbuffers::{FlatBufferBuilder, WIPOffset};
use schema_generated::tflite as tfl;

/// One quantized dense layer: y = act(W x + b).
#[derive(Clone, Debug, PartialEq)]
pub struct QuantizedDense {
    /// Inputs.
    pub inputs: usize,
    /// Outputs.
    pub outputs: usize,
    /// int8 weights, row-major `[outputs][inputs]`.
    pub weights: Vec<i8>,
    /// Per-tensor weight scale (zero point 0).
    pub weight_scale: f32,
    /// int32 bias at scale `input scale * weight_scale`.
    pub bias: Vec<i32>,
    /// Output scale.
    pub output_scale: f32,
    /// Output zero point.
    pub output_zero_point: i8,
    /// Fused ReLU.
    pub relu: bool,
}

/// A quantized MLP on a `[batch, features]` int8 input.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantizedMlp {
    /// Rows scored per call.
    pub batch: usize,
    /// Input scale.
    pub input_scale: f32,
    /// Input zero point.
    pub input_zero_point: i8,
    /// The layers, in order.
    pub layers: Vec<QuantizedDense>,
}

/// A float dense layer, weights row-major `[outputs][inputs]`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Dense {
    /// Inputs.
    pub inputs: usize,
    /// Outputs.
    pub outputs: usize,
    /// Weights.
    pub weights: Vec<f32>,
    /// Bias.
    pub bias: Vec<f32>,
    /// ReLU after the layer.
    pub relu: bool,
}

impl Dense {
    /// y = act(W x + b).
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        (0..self.outputs)
            .map(|o| {
                let row = &self.weights[o * self.inputs..(o + 1) * self.inputs];
                let acc = self.bias[o] + row.iter().zip(x).map(|(w, v)| w * v).sum::<f32>();
                if self.relu { acc.max(0.0) } else { acc }
            })
            .collect()
    }
}

/// A float MLP's output for one row.
pub fn forward(layers: &[Dense], x: &[f32]) -> Vec<f32> {
    layers.iter().fold(x.to_vec(), |h, l| l.forward(&h))
}

/// Widening of a calibrated activation range: microflow saturates
/// silently, so a small margin over the calibration range is kept; a wider
/// one costs resolution (25% lost about 0.3% of decisions against the float
/// actor, 5% does not).
const HEADROOM: f32 = 1.05;

/// Asymmetric int8 parameters covering [lo, hi] widened by [`HEADROOM`] (the
/// range always includes 0).
fn activation_params(lo: f32, hi: f32) -> (f32, i8) {
    let (lo, hi) = (lo.min(0.0) * HEADROOM, hi.max(0.0) * HEADROOM);
    let scale = ((hi - lo) / 255.0).max(1e-8);
    let zero_point = (-128.0 - lo / scale).round().clamp(-128.0, 127.0) as i8;
    (scale, zero_point)
}

/// Cross-layer equalization (Nagel et al., "Data-Free Quantization through
/// Weight Equalization and Bias Correction", 2019): hidden unit j of a ReLU
/// layer may be scaled by 1/s_j if the next layer's input j is scaled by
/// s_j, without changing the function. Choosing s_j so that the unit's
/// outgoing and incoming weight ranges match lets per-tensor int8 weights
/// (all microflow has) resolve every unit.
pub fn equalize(layers: &[Dense]) -> Vec<Dense> {
    let mut out = layers.to_vec();
    for _ in 0..4 {
        for l in 0..out.len().saturating_sub(1) {
            if !out[l].relu {
                continue;
            }
            let (head, tail) = out.split_at_mut(l + 1);
            let (a, b) = (&mut head[l], &mut tail[0]);
            for j in 0..a.outputs {
                let r1 = (0..a.inputs)
                    .map(|i| a.weights[j * a.inputs + i].abs())
                    .fold(0.0f32, f32::max);
                let r2 = (0..b.outputs)
                    .map(|k| b.weights[k * b.inputs + j].abs())
                    .fold(0.0f32, f32::max);
                if r1 <= 1e-12 || r2 <= 1e-12 {
                    continue;
                }
                let s = (r1 / r2).sqrt();
                for i in 0..a.inputs {
                    a.weights[j * a.inputs + i] /= s;
                }
                a.bias[j] /= s;
                for k in 0..b.outputs {
                    b.weights[k * b.inputs + j] *= s;
                }
            }
        }
    }
    out
}

/// Post-training quantization: per-tensor symmetric int8 weights, int32
/// biases, activation ranges calibrated on `calibration` rows.
pub fn quantize(layers: &[Dense], calibration: &[Vec<f32>], batch: usize) -> QuantizedMlp {
    quantize_with_output(layers, calibration, batch, None)
}

/// [`quantize`] with the output layer's range set by the caller: a scorer
/// whose argmax is all that counts needs resolution among the best scores
/// only (lower scores may saturate).
pub fn quantize_with_output(
    layers: &[Dense],
    calibration: &[Vec<f32>],
    batch: usize,
    output_range: Option<(f32, f32)>,
) -> QuantizedMlp {
    let mut ranges = vec![(0f32, 0f32); layers.len() + 1];
    // Mean input of every layer, for the bias correction.
    let mut means: Vec<Vec<f64>> = layers.iter().map(|l| vec![0.0; l.inputs]).collect();
    let mut widen = |i: usize, xs: &[f32]| {
        for &x in xs {
            ranges[i].0 = ranges[i].0.min(x);
            ranges[i].1 = ranges[i].1.max(x);
        }
    };
    for x in calibration {
        widen(0, x);
        let mut h = x.clone();
        for (i, l) in layers.iter().enumerate() {
            for (m, v) in means[i].iter_mut().zip(&h) {
                *m += f64::from(*v);
            }
            h = l.forward(&h);
            widen(i + 1, &h);
        }
    }
    let count = calibration.len().max(1) as f64;
    means
        .iter_mut()
        .for_each(|m| m.iter_mut().for_each(|v| *v /= count));
    if let (Some(range), Some(last)) = (output_range, ranges.last_mut()) {
        *last = range;
    }
    let (input_scale, input_zero_point) = activation_params(ranges[0].0, ranges[0].1);
    let mut scale_in = input_scale;
    let mut out = Vec::new();
    for (i, l) in layers.iter().enumerate() {
        let max = l
            .weights
            .iter()
            .fold(0f32, |a, &v| a.max(v.abs()))
            .max(1e-8);
        let weight_scale = max / 127.0;
        let bias_scale = scale_in * weight_scale;
        let (output_scale, output_zero_point) = activation_params(ranges[i + 1].0, ranges[i + 1].1);
        let weights: Vec<i8> = l
            .weights
            .iter()
            .map(|&v| (v / weight_scale).round().clamp(-127.0, 127.0) as i8)
            .collect();
        // Bias correction (Nagel et al. 2019): remove the mean output shift
        // the weights' rounding causes, E[(W_q - W) x] over the calibration.
        let bias: Vec<i32> = (0..l.outputs)
            .map(|o| {
                let shift: f64 = (0..l.inputs)
                    .map(|j| {
                        let k = o * l.inputs + j;
                        f64::from(f32::from(weights[k]) * weight_scale - l.weights[k]) * means[i][j]
                    })
                    .sum();
                ((f64::from(l.bias[o]) - shift) / f64::from(bias_scale)).round() as i32
            })
            .collect();
        out.push(QuantizedDense {
            inputs: l.inputs,
            outputs: l.outputs,
            weights,
            weight_scale,
            bias,
            output_scale,
            output_zero_point,
            relu: l.relu,
        });
        scale_in = output_scale;
    }
    QuantizedMlp {
        batch,
        input_scale,
        input_zero_point,
        layers: out,
    }
}

fn quantization<'a>(
    fbb: &mut FlatBufferBuilder<'a>,
    scale: f32,
    zero_point: i64,
) -> WIPOffset<tfl::QuantizationParameters<'a>> {
    let scale = fbb.create_vector(&[scale]);
    let zero_point = fbb.create_vector(&[zero_point]);
    tfl::QuantizationParameters::create(
        fbb,
        &tfl::QuantizationParametersArgs {
            scale: Some(scale),
            zero_point: Some(zero_point),
            quantized_dimension: 0,
            ..Default::default()
        },
    )
}

fn tensor<'a>(
    fbb: &mut FlatBufferBuilder<'a>,
    name: &str,
    shape: &[i32],
    type_: tfl::TensorType,
    buffer: u32,
    quant: (f32, i64),
) -> WIPOffset<tfl::Tensor<'a>> {
    let shape = fbb.create_vector(shape);
    let name = fbb.create_string(name);
    let q = quantization(fbb, quant.0, quant.1);
    tfl::Tensor::create(
        fbb,
        &tfl::TensorArgs {
            shape: Some(shape),
            type_,
            buffer,
            name: Some(name),
            quantization: Some(q),
            ..Default::default()
        },
    )
}

/// Why a model could not be written: its layers do not chain or do not
/// hold the values their sizes say.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum ShapeError {
    /// The model has no layer.
    #[error("cannot write the model: no layers")]
    NoLayers,
    /// A layer's outputs are not the next layer's inputs.
    #[error("cannot write the model: layer {layer} gives {outputs} outputs, layer {next} takes {inputs}", next = layer + 1)]
    Chain {
        /// The earlier layer.
        layer: usize,
        /// Its outputs.
        outputs: usize,
        /// The next layer's inputs.
        inputs: usize,
    },
    /// A layer's weights or bias have another length than its sizes give.
    #[error(
        "cannot write the model: layer {layer}: {part} of the wrong length ({actual} values, {expected} expected)"
    )]
    Length {
        /// The layer.
        layer: usize,
        /// `weights` or `bias`.
        part: &'static str,
        /// The length its sizes give.
        expected: usize,
        /// The length it has.
        actual: usize,
    },
}

/// Why bytes could not be read as a model [`write()`] makes.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum ReadError {
    /// The flatbuffers verifier refused the bytes.
    #[error("not a TFLite file: {0}")]
    NotTflite(#[from] flatbuffers::InvalidFlatbuffer),
    /// A TFLite file, but not of the kind this writer makes; says what is
    /// missing or other.
    #[error("not a model this writer makes: {0}")]
    Unsupported(&'static str),
}

/// Checks that the layers chain and hold the values their sizes say.
fn check_shapes(model: &QuantizedMlp) -> Result<(), ShapeError> {
    if model.layers.is_empty() {
        return Err(ShapeError::NoLayers);
    }
    for (layer, (a, b)) in model.layers.iter().zip(&model.layers[1..]).enumerate() {
        if a.outputs != b.inputs {
            return Err(ShapeError::Chain {
                layer,
                outputs: a.outputs,
                inputs: b.inputs,
            });
        }
    }
    for (layer, l) in model.layers.iter().enumerate() {
        for (part, expected, actual) in [
            ("weights", l.inputs * l.outputs, l.weights.len()),
            ("bias", l.outputs, l.bias.len()),
        ] {
            if actual != expected {
                return Err(ShapeError::Length {
                    layer,
                    part,
                    expected,
                    actual,
                });
            }
        }
    }
    Ok(())
}

/// Buffer 0 (empty: the activations point at it), then each layer's
/// weights and bias, little endian.
fn buffers<'a>(
    fbb: &mut FlatBufferBuilder<'a>,
    model: &QuantizedMlp,
) -> Vec<WIPOffset<tfl::Buffer<'a>>> {
    let mut buffers = vec![tfl::Buffer::create(fbb, &tfl::BufferArgs { data: None })];
    for l in &model.layers {
        let bytes: Vec<u8> = l.weights.iter().map(|&v| v as u8).collect();
        let data = fbb.create_vector(&bytes);
        buffers.push(tfl::Buffer::create(
            fbb,
            &tfl::BufferArgs { data: Some(data) },
        ));
        let bytes: Vec<u8> = l.bias.iter().flat_map(|v| v.to_le_bytes()).collect();
        let data = fbb.create_vector(&bytes);
        buffers.push(tfl::Buffer::create(
            fbb,
            &tfl::BufferArgs { data: Some(data) },
        ));
    }
    buffers
}

/// The tensors and operators of a model's subgraph, and the index of the
/// output tensor.
struct Graph<'a> {
    tensors: Vec<WIPOffset<tfl::Tensor<'a>>>,
    operators: Vec<WIPOffset<tfl::Operator<'a>>>,
    output: i32,
}

/// Layer `i`'s three tensors (weights, bias, output) added to `tensors`,
/// and their indices; `scale_in` is the scale of the layer's input.
fn push_layer_tensors<'a>(
    fbb: &mut FlatBufferBuilder<'a>,
    tensors: &mut Vec<WIPOffset<tfl::Tensor<'a>>>,
    (i, l): (usize, &QuantizedDense),
    batch: i32,
    scale_in: f32,
) -> [i32; 3] {
    let first = tensors.len() as i32;
    let buffer = 1 + 2 * i as u32;
    tensors.push(tensor(
        fbb,
        &format!("fc{i}/weights"),
        &[l.outputs as i32, l.inputs as i32],
        tfl::TensorType::INT8,
        buffer,
        (l.weight_scale, 0),
    ));
    tensors.push(tensor(
        fbb,
        &format!("fc{i}/bias"),
        &[l.outputs as i32],
        tfl::TensorType::INT32,
        buffer + 1,
        (scale_in * l.weight_scale, 0),
    ));
    tensors.push(tensor(
        fbb,
        &format!("fc{i}/out"),
        &[batch, l.outputs as i32],
        tfl::TensorType::INT8,
        0,
        (l.output_scale, i64::from(l.output_zero_point)),
    ));
    [first, first + 1, first + 2]
}

/// The FULLY_CONNECTED operator of layer `l` from tensors (activation,
/// weights, bias) to tensor `output`.
fn fully_connected<'a>(
    fbb: &mut FlatBufferBuilder<'a>,
    l: &QuantizedDense,
    inputs: [i32; 3],
    output: i32,
) -> WIPOffset<tfl::Operator<'a>> {
    let options = tfl::FullyConnectedOptions::create(
        fbb,
        &tfl::FullyConnectedOptionsArgs {
            fused_activation_function: if l.relu {
                tfl::ActivationFunctionType::RELU
            } else {
                tfl::ActivationFunctionType::NONE
            },
            weights_format: tfl::FullyConnectedOptionsWeightsFormat::DEFAULT,
            keep_num_dims: false,
            asymmetric_quantize_inputs: false,
        },
    );
    let inputs = fbb.create_vector(&inputs);
    let outputs = fbb.create_vector(&[output]);
    tfl::Operator::create(
        fbb,
        &tfl::OperatorArgs {
            opcode_index: 0,
            inputs: Some(inputs),
            outputs: Some(outputs),
            builtin_options_type: tfl::BuiltinOptions::FullyConnectedOptions,
            builtin_options: Some(options.as_union_value()),
            ..Default::default()
        },
    )
}

/// The input tensor, then every layer's tensors and operator.
fn graph<'a>(fbb: &mut FlatBufferBuilder<'a>, model: &QuantizedMlp) -> Graph<'a> {
    let batch = model.batch as i32;
    let input = tensor(
        fbb,
        "input",
        &[batch, model.layers[0].inputs as i32],
        tfl::TensorType::INT8,
        0,
        (model.input_scale, i64::from(model.input_zero_point)),
    );
    let mut graph = Graph {
        tensors: vec![input],
        operators: Vec::new(),
        output: 0,
    };
    let mut scale_in = model.input_scale;
    for (i, l) in model.layers.iter().enumerate() {
        let [w, b, o] = push_layer_tensors(fbb, &mut graph.tensors, (i, l), batch, scale_in);
        let operator = fully_connected(fbb, l, [graph.output, w, b], o);
        graph.operators.push(operator);
        graph.output = o;
        scale_in = l.output_scale;
    }
    graph
}

/// The subgraph `main` of `graph`, input tensor 0.
fn subgraph<'a>(
    fbb: &mut FlatBufferBuilder<'a>,
    graph: &Graph<'a>,
) -> WIPOffset<tfl::SubGraph<'a>> {
    let tensors = fbb.create_vector(&graph.tensors);
    let inputs = fbb.create_vector(&[0i32]);
    let outputs = fbb.create_vector(&[graph.output]);
    let operators = fbb.create_vector(&graph.operators);
    let name = fbb.create_string("main");
    tfl::SubGraph::create(
        fbb,
        &tfl::SubGraphArgs {
            tensors: Some(tensors),
            inputs: Some(inputs),
            outputs: Some(outputs),
            operators: Some(operators),
            name: Some(name),
        },
    )
}

/// The model as TFLite flatbuffer bytes.
pub fn write(model: &QuantizedMlp, description: &str) -> Result<Vec<u8>, ShapeError> {
    check_shapes(model)?;
    let mut fbb = FlatBufferBuilder::with_capacity(4096);
    let buffers = buffers(&mut fbb, model);
    let graph = graph(&mut fbb, model);
    let subgraph = subgraph(&mut fbb, &graph);
    let code = tfl::OperatorCode::create(
        &mut fbb,
        &tfl::OperatorCodeArgs {
            deprecated_builtin_code: tfl::BuiltinOperator::FULLY_CONNECTED.0 as i8,
            builtin_code: tfl::BuiltinOperator::FULLY_CONNECTED,
            version: 4,
            custom_code: None,
        },
    );
    let codes = fbb.create_vector(&[code]);
    let subgraphs = fbb.create_vector(&[subgraph]);
    let buffers = fbb.create_vector(&buffers);
    let description = fbb.create_string(description);
    let root = tfl::Model::create(
        &mut fbb,
        &tfl::ModelArgs {
            version: 3,
            operator_codes: Some(codes),
            subgraphs: Some(subgraphs),
            description: Some(description),
            buffers: Some(buffers),
            ..Default::default()
        },
    );
    tfl::finish_model_buffer(&mut fbb, root);
    Ok(fbb.finished_data().to_vec())
}

/// Reads back the description string of a model written by [`write()`]
/// (checks the file with the flatbuffers verifier).
pub fn description(bytes: &[u8]) -> Option<String> {
    let model = tfl::root_as_model(bytes).ok()?;
    model.description().map(str::to_string)
}

/// Reads back a model written by [`write()`]: its layers, scales and zero
/// points (the flatbuffers verifier checks the file first).
pub fn read(bytes: &[u8]) -> Result<QuantizedMlp, ReadError> {
    let bad = ReadError::Unsupported;
    let model = tfl::root_as_model(bytes)?;
    let buffers = model.buffers().ok_or_else(|| bad("no buffers"))?;
    let subgraph = model
        .subgraphs()
        .and_then(|s| s.iter().next())
        .ok_or_else(|| bad("no subgraph"))?;
    let tensors = subgraph.tensors().ok_or_else(|| bad("no tensors"))?;
    let quant = |index: i32| -> Result<(f32, i64), ReadError> {
        let t = tensors.get(index as usize);
        let q = t
            .quantization()
            .ok_or_else(|| bad("a tensor without quantization"))?;
        let scale = q
            .scale()
            .and_then(|s| s.iter().next())
            .ok_or_else(|| bad("no scale"))?;
        let zero = q.zero_point().and_then(|z| z.iter().next()).unwrap_or(0);
        Ok((scale, zero))
    };
    let data = |index: i32| -> Vec<u8> {
        let t = tensors.get(index as usize);
        buffers
            .get(t.buffer() as usize)
            .data()
            .map(|d| d.bytes().to_vec())
            .unwrap_or_default()
    };
    let input = subgraph
        .inputs()
        .and_then(|i| i.iter().next())
        .ok_or_else(|| bad("no input"))?;
    let shape: Vec<i32> = tensors
        .get(input as usize)
        .shape()
        .map(|s| s.iter().collect())
        .unwrap_or_default();
    let (input_scale, input_zero) = quant(input)?;
    let mut layers = Vec::new();
    for op in subgraph.operators().ok_or_else(|| bad("no operators"))? {
        let ins: Vec<i32> = op.inputs().map(|v| v.iter().collect()).unwrap_or_default();
        let outs: Vec<i32> = op.outputs().map(|v| v.iter().collect()).unwrap_or_default();
        let (&[_, w, b], &[o]) = (ins.as_slice(), outs.as_slice()) else {
            return Err(bad(
                "an operator that is not (activation, weights, bias) -> output",
            ));
        };
        let w_shape: Vec<i32> = tensors
            .get(w as usize)
            .shape()
            .map(|s| s.iter().collect())
            .unwrap_or_default();
        let &[outputs, inputs] = w_shape.as_slice() else {
            return Err(bad("weights that are not 2-D"));
        };
        let relu = op
            .builtin_options_as_fully_connected_options()
            .is_some_and(|o| o.fused_activation_function() == tfl::ActivationFunctionType::RELU);
        let bias: Vec<i32> = data(b)
            .chunks_exact(4)
            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let (output_scale, output_zero) = quant(o)?;
        let (weight_scale, weight_zero) = quant(w)?;
        if weight_zero != 0 {
            return Err(bad("weights with a zero point other than 0"));
        }
        layers.push(QuantizedDense {
            inputs: inputs as usize,
            outputs: outputs as usize,
            weights: data(w).iter().map(|b| *b as i8).collect(),
            weight_scale,
            bias,
            output_scale,
            output_zero_point: output_zero as i8,
            relu,
        });
    }
    Ok(QuantizedMlp {
        batch: shape.first().copied().unwrap_or(1) as usize,
        input_scale,
        input_zero_point: input_zero as i8,
        layers,
    })
}

impl QuantizedMlp {
    /// The quantized network evaluated with integer accumulation and float
    /// requantization, as an int8 runtime does: the reference the compiled
    /// actor is checked against.
    pub fn evaluate(&self, x: &[f32]) -> Vec<f32> {
        let quantize = |v: f32, scale: f32, zero: i8| {
            ((v / scale).round() + f32::from(zero)).clamp(-128.0, 127.0) as i32
        };
        let mut act: Vec<i32> = x
            .iter()
            .map(|v| quantize(*v, self.input_scale, self.input_zero_point))
            .collect();
        let (mut scale, mut zero) = (self.input_scale, self.input_zero_point);
        for l in &self.layers {
            act = (0..l.outputs)
                .map(|o| {
                    let row = &l.weights[o * l.inputs..(o + 1) * l.inputs];
                    let acc: i32 = row
                        .iter()
                        .zip(&act)
                        .map(|(w, a)| i32::from(*w) * (a - i32::from(zero)))
                        .sum::<i32>()
                        + l.bias[o];
                    let y = (acc as f32 * scale * l.weight_scale / l.output_scale).round()
                        + f32::from(l.output_zero_point);
                    let y = y.clamp(-128.0, 127.0) as i32;
                    if l.relu {
                        y.max(i32::from(l.output_zero_point))
                    } else {
                        y
                    }
                })
                .collect();
            scale = l.output_scale;
            zero = l.output_zero_point;
        }
        act.iter()
            .map(|a| (a - i32::from(zero)) as f32 * scale)
            .collect()
    }
}
