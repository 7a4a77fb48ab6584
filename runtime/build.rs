//! Compiles the actor networks in `models/actor.tflite` (P-MADDPG) and
//! `models/actor-maddpg.tflite` (MADDPG) into the crate, twice: as
//! microflow's networks (the reference), and as the parameters of the
//! runtime's own int8 kernel (`actor_kernel.rs`: weights, and the constants
//! microflow precomputes, computed here the same way in f32).
//!
//! It also writes the build's capacities (`capacity.rs`): the general ones,
//! or those `EDEI_CAPACITY` names for one deployment (see [`capacities`]).
//!
//! microflow's `#[microflow::model("...")]` reads the file relative to rustc's
//! working directory and does not ask cargo to rebuild when the file changes,
//! so this script writes the attribute with the file's absolute path (into
//! OUT_DIR, never into the source tree) and asks for a rebuild when the
//! model changes.

use std::path::PathBuf;
use std::{env, fs};

// The GRU's non-linearities, the runtime's own definitions.
#[allow(dead_code)]
#[path = "src/activation.rs"]
mod activation;

fn main() {
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::write(out.join("capacity.rs"), capacities()).expect("OUT_DIR is writable");
    for (file, f) in [
        ("sigmoid_cells.rs", activation::sigmoid as fn(f32) -> f32),
        ("tanh_cells.rs", activation::tanh),
    ] {
        fs::write(out.join(file), table_source(f)).expect("OUT_DIR is writable");
    }
    println!("cargo:rerun-if-changed=src/activation.rs");
    let manifest =
        PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    println!("cargo:rerun-if-changed=models/gru.bin");
    let mut source = String::new();
    let mut kernel = String::new();
    for (file, network, variable, constant) in [
        (
            "actor.tflite",
            "ActorNetwork",
            "EDEI_ACTOR_PROVENANCE",
            "PMADDPG",
        ),
        (
            "actor-maddpg.tflite",
            "MaddpgNetwork",
            "EDEI_MADDPG_ACTOR_PROVENANCE",
            "MADDPG",
        ),
    ] {
        let model = manifest.join("models").join(file);
        println!("cargo:rerun-if-changed={}", model.display());
        let bytes = fs::read(&model).unwrap_or_default();
        println!("cargo:rustc-env={variable}={}", provenance(&bytes));
        let model = model.canonicalize().unwrap_or_else(|e| {
            panic!(
                "the actor model {} is missing ({e}); `trainer imitate` or scripts/reproduce.sh writes it",
                model.display()
            )
        });
        let parsed = tflite_mlp::read(&bytes).unwrap_or_else(|e| {
            panic!(
                "the actor model {} is not an int8 MLP file: {e}",
                model.display()
            )
        });
        kernel.push_str(&network_source(file, constant, &parsed));
        let path = model.to_str().expect("the model path is UTF-8");
        source.push_str(&format!(
            "/// The actor network compiled from `models/{file}` by microflow.\n\
             #[microflow::model({path:?})]\n\
             pub struct {network};\n"
        ));
    }
    fs::write(out.join("actor_model.rs"), source).expect("OUT_DIR is writable");
    fs::write(out.join("actor_kernel.rs"), kernel).expect("OUT_DIR is writable");
}

/// An f32 as an exact Rust expression.
fn float(x: f32) -> String {
    format!("f32::from_bits({:#010x})", x.to_bits())
}

/// The kernel's `Network` constant for one model: per layer the weights
/// `[outputs][inputs]` and microflow's constants (microflow-macros 0.1.1,
/// `ops/fully_connected.rs`, `preprocess`), in f32 as it computes them:
/// `offset[j] = output zero point + (bias scale / output scale) * bias[j]`,
/// `scale = input scale * weight scale / output scale`,
/// `correction[j] = input zero point * sum_k w[j][k]` (weights have zero
/// point 0, so microflow's other two terms vanish). The bias scale is the
/// input scale times the weight scale, as the writer stores it. A model of
/// another shape than the runtime's `Network` does not compile.
fn network_source(file: &str, constant: &str, model: &tflite_mlp::QuantizedMlp) -> String {
    let mut layers = Vec::new();
    let mut input_scale = model.input_scale;
    let mut input_zero = model.input_zero_point;
    for l in &model.layers {
        let bias_scale = input_scale * l.weight_scale;
        let ratio = bias_scale / l.output_scale;
        // Each row widened to i16 and packed in pairs, as SMLAD takes them
        // (an odd row's last weight pairs with 0).
        let rows: Vec<String> = l
            .weights
            .chunks(l.inputs.max(1))
            .map(|row| {
                let pairs: Vec<String> = row
                    .chunks(2)
                    .map(|pair| {
                        let high = pair.get(1).copied().unwrap_or(0);
                        format!(
                            "{:#010x}",
                            runtime_dsp::pack_i16(pair[0].into(), high.into())
                        )
                    })
                    .collect();
                format!("[{}]", pairs.join(", "))
            })
            .collect();
        let offsets: Vec<String> = l
            .bias
            .iter()
            .map(|b| float(f32::from(l.output_zero_point) + ratio * *b as f32))
            .collect();
        let corrections: Vec<String> = l
            .weights
            .chunks(l.inputs.max(1))
            .map(|row| {
                let sum: i32 = row.iter().map(|w| i32::from(*w)).sum();
                (sum * i32::from(input_zero)).to_string()
            })
            .collect();
        layers.push(format!(
            "Layer {{ pairs: [{}], offset: [{}], scale: {}, correction: [{}], zero_point: {}, relu: {} }}",
            rows.join(", "),
            offsets.join(", "),
            float(input_scale * l.weight_scale / l.output_scale),
            corrections.join(", "),
            l.output_zero_point,
            l.relu
        ));
        input_scale = l.output_scale;
        input_zero = l.output_zero_point;
    }
    let [first, second, last] = layers.as_slice() else {
        panic!("the actor model {file} has {} layers, not 3", layers.len());
    };
    format!(
        "/// The int8 parameters of `models/{file}`.\n\
         pub const {constant}: Network = Network {{ input_scale: {}, input_zero_point: {}, \
         output_scale: {}, output_zero_point: {}, first: {first}, second: {second}, output: {last} }};\n",
        float(model.input_scale),
        model.input_zero_point,
        float(input_scale),
        input_zero,
    )
}

/// The description string the trainer writes into the model
/// (`edei-actor kind=... seed=...`), or a note that there is none.
fn provenance(bytes: &[u8]) -> String {
    let marker = b"edei-actor";
    let Some(start) = bytes.windows(marker.len()).position(|w| w == marker) else {
        return "unknown (the model carries no edei-actor description)".to_string();
    };
    let end = bytes[start..]
        .iter()
        .position(|b| *b == 0)
        .map_or(bytes.len(), |n| start + n);
    String::from_utf8_lossy(&bytes[start..end]).replace(['\n', '\r'], " ")
}

/// The capacities a build can size, each with the general build's value
/// (the largest, and what the wire's node and assignment sets are sized
/// for), its constant and its meaning.
const CAPACITIES: [(&str, usize, &str, &str); 4] = [
    (
        "nodes",
        256,
        "MAX_NODES",
        "Most nodes a site may have. Node ids are `0..MAX_NODES`.",
    ),
    (
        "lanes",
        768,
        "MAX_OPERATION_EDGES",
        "Most undirected edges of the operation graph G.",
    ),
    (
        "spread",
        1536,
        "MAX_SPREAD_EDGES",
        "Most directed edges of the spread graph G'.",
    ),
    (
        "assignments",
        1024,
        "MAX_ASSIGNMENTS",
        "Most primary assignments in one episode's sequence O.",
    ),
];

/// The source of `capacity.rs`: the general capacities, or, when the
/// environment variable `EDEI_CAPACITY` is set, those it names
/// (`nodes=224,lanes=418,spread=786,assignments=168`; a capacity it leaves
/// out keeps its general value; `sim-host capacity --scenario S` prints the
/// line for a site). A capacity above the general one, zero, or a name or
/// number that does not read fails the build with a message saying which.
fn capacities() -> String {
    println!("cargo:rerun-if-env-changed=EDEI_CAPACITY");
    let mut values = CAPACITIES.map(|(_, general, ..)| general);
    let spec = env::var("EDEI_CAPACITY").unwrap_or_default();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let known = CAPACITIES.map(|c| c.0).join(", ");
        let Some((name, value)) = item.split_once('=') else {
            panic!("EDEI_CAPACITY: `{item}` is not NAME=NUMBER (names: {known})");
        };
        let Some(i) = CAPACITIES.iter().position(|c| c.0 == name.trim()) else {
            panic!(
                "EDEI_CAPACITY: unknown capacity `{}` (names: {known})",
                name.trim()
            );
        };
        let general = CAPACITIES[i].1;
        let value: usize = value.trim().parse().unwrap_or_else(|_| {
            panic!(
                "EDEI_CAPACITY: `{item}`: `{}` is not a number",
                value.trim()
            )
        });
        if value == 0 || value > general {
            panic!("EDEI_CAPACITY: `{item}` is outside 1..={general} (the general build's)");
        }
        values[i] = value;
    }
    let line: Vec<String> = CAPACITIES
        .iter()
        .zip(values)
        .map(|((name, ..), v)| format!("{name}={v}"))
        .collect();
    let mut source = format!(
        "/// This build's capacities, as `EDEI_CAPACITY` would name them \
         (the general build: `{}`).\npub const CAPACITY: &str = \"{}\";\n",
        CAPACITIES
            .map(|(name, general, ..)| format!("{name}={general}"))
            .join(","),
        line.join(",")
    );
    for ((name, general, constant, doc), value) in CAPACITIES.iter().zip(values) {
        source.push_str(&format!(
            "/// {doc} This build: {value} (`{name}` of `EDEI_CAPACITY`; {general} in the general build).\n\
             pub const {constant}: usize = {value};\n\
             /// [`{constant}`] of the general build, whatever this build's.\n\
             pub const GENERAL_{constant}: usize = {general};\n"
        ));
    }
    source
}

/// The cells of a table of `f` as a Rust array expression, each value
/// by its bits (so the table holds exactly what `f` gave here).
fn table_source(f: fn(f32) -> f32) -> String {
    let points: Vec<String> = activation::cells(f)
        .iter()
        .map(|p| format!("f32::from_bits(0x{:08x})", p.to_bits()))
        .collect();
    format!("[{}]\n", points.join(", "))
}
