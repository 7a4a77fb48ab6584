//! Imitation weights: the runtime's defaults until reinforcement-learned
//! weights exist. They are fitted to hand-made rules, not trained, and say so
//! in their headers.
//!
//! * Predictor: the GRU is fitted to the analytic P_j of the spread model
//!   (binary cross-entropy against P_j computed from the true state), from
//!   the features a vehicle computes from the team's view. The fit uses the
//!   new gate only (reset and recurrent weights zero, update gate closed), so
//!   the GRU acts as a per-node tanh layer; training all gates is the RL
//!   trainer's job.
//! * Actor: the candidate scorer is fitted to the choices of the assignment
//!   baseline (softmax cross-entropy over the runtime's own candidate rows).
//!
//! Data come from episodes of the assignment baseline on all nine
//! configurations, with seeds from [`crate::seeds::IMITATION`].

use std::sync::Arc;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use runtime::decision::{Options, Runtime};
use runtime::features::FEATURES;
use runtime::message::VehicleOutput;
use runtime::predictor::FloatGru;
use runtime::weights::{GRU_GATES, GRU_HIDDEN, GruWeights, Provenance, WeightKind};
use runtime::world::Action;
use sim_host::Episode;
use sim_host::link::{initial_incidents, mission, vehicle_input};
use sim_host::paper::CONFIGURATIONS;
use sim_host::policy::{AssignmentPolicy, Policy};
use sim_host::scenario::Scenario;

use crate::mlp::Mlp;
use crate::predictor::{ASSETS_SCALE, THRESHOLD};
use crate::{predictor, tflite};
use rayon::prelude::*;

use runtime::actor::ACTOR_SIZES;

/// How the imitation fit is run.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Episodes per site and configuration.
    pub episodes: u64,
    /// Seed of the fits.
    pub seed: u64,
    /// Epochs of the actor fit.
    pub epochs: usize,
    /// Revision recorded in the headers.
    pub commit: String,
}

/// A candidate-choice sample: the runtime's rows and the teacher's pick.
pub type ChoiceSample = (Vec<Vec<f32>>, usize);

/// Every step's (features, P_j from the true state) pair of the nodes that
/// count (normal in truth and in the view), every `stride` steps, step by
/// step.
fn predictor_rows(
    scenarios: &[Scenario],
    settings: &Settings,
    stride: usize,
) -> Vec<([f32; FEATURES], f32)> {
    let mut rows = Vec::new();
    for scenario in scenarios {
        let s = crate::seeds::site_slot(scenario);
        for (c, &(agents, incidents)) in CONFIGURATIONS.iter().enumerate() {
            for e in 0..settings.episodes {
                let seed = crate::seeds::IMITATION + (s * 100 + c as u64 * 10) * 1000 + e;
                let sequence = predictor::rollout(scenario, agents, incidents, seed);
                for t in (0..sequence.steps).step_by(stride) {
                    for i in 0..sequence.nodes {
                        let at = i * sequence.steps + t;
                        if sequence.mask[at] > 0.0 {
                            let mut row = [0.0f32; FEATURES];
                            row.copy_from_slice(
                                &sequence.features[at * FEATURES..(at + 1) * FEATURES],
                            );
                            rows.push((row, sequence.truth[at]));
                        }
                    }
                }
            }
        }
    }
    rows
}

/// Fits the new gate and head of the GRU to P_j by full-batch Adam on the
/// binary cross-entropy; returns the float model.
pub fn fit_predictor(rows: &[([f32; FEATURES], f32)], seed: u64, iterations: usize) -> FloatGru {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut uniform = move || sim_host::draws::uniform_unit(&mut rng) * 2.0 - 1.0;
    // Parameters: W_n (H x 4), b_n (H), c (H), b_c.
    let mut w: Vec<f32> = (0..GRU_HIDDEN * FEATURES).map(|_| uniform()).collect();
    let mut b = [0.0f32; GRU_HIDDEN];
    let mut c: Vec<f32> = (0..GRU_HIDDEN).map(|_| uniform()).collect();
    let mut bc = -2.0f32;
    let mut params_m = vec![0.0f32; w.len() + 2 * GRU_HIDDEN + 1];
    let mut params_v = params_m.clone();
    for step in 1..=iterations {
        let mut gw = vec![0.0f32; w.len()];
        let mut gb = [0.0f32; GRU_HIDDEN];
        let mut gc = [0.0f32; GRU_HIDDEN];
        let mut gbc = 0.0f32;
        for (x, y) in rows {
            let n: Vec<f32> = (0..GRU_HIDDEN)
                .map(|j| {
                    (b[j]
                        + (0..FEATURES)
                            .map(|k| w[j * FEATURES + k] * x[k])
                            .sum::<f32>())
                    .tanh()
                })
                .collect();
            let logit = bc + n.iter().zip(&c).map(|(a, b)| a * b).sum::<f32>();
            let p = 1.0 / (1.0 + (-logit).exp());
            let d = p - y;
            gbc += d;
            for j in 0..GRU_HIDDEN {
                gc[j] += d * n[j];
                let dpre = d * c[j] * (1.0 - n[j] * n[j]);
                gb[j] += dpre;
                for k in 0..FEATURES {
                    gw[j * FEATURES + k] += dpre * x[k];
                }
            }
        }
        let scale = 1.0 / rows.len().max(1) as f32;
        let mut params: Vec<&mut f32> = w
            .iter_mut()
            .chain(b.iter_mut())
            .chain(c.iter_mut())
            .chain(std::iter::once(&mut bc))
            .collect();
        let grads: Vec<f32> = gw
            .iter()
            .chain(&gb)
            .chain(&gc)
            .chain(std::iter::once(&gbc))
            .map(|g| g * scale)
            .collect();
        let (b1, b2, lr) = (0.9f32, 0.999f32, 0.05f32);
        for (i, p) in params.iter_mut().enumerate() {
            params_m[i] = b1 * params_m[i] + (1.0 - b1) * grads[i];
            params_v[i] = b2 * params_v[i] + (1.0 - b2) * grads[i] * grads[i];
            let mh = params_m[i] / (1.0 - b1.powi(step as i32));
            let vh = params_v[i] / (1.0 - b2.powi(step as i32));
            **p -= lr * mh / (vh.sqrt() + 1e-8);
        }
    }
    let mut input_weights = [[0.0f32; FEATURES]; GRU_GATES];
    let mut input_bias = [0.0f32; GRU_GATES];
    for j in 0..GRU_HIDDEN {
        // Update gate closed: z = sigmoid(-8), so h' = n.
        input_bias[GRU_HIDDEN + j] = -8.0;
        for k in 0..FEATURES {
            input_weights[2 * GRU_HIDDEN + j][k] = w[j * FEATURES + k];
        }
        input_bias[2 * GRU_HIDDEN + j] = b[j];
    }
    FloatGru {
        input_weights,
        recurrent_weights: [[0.0; GRU_HIDDEN]; GRU_GATES],
        input_bias,
        recurrent_bias: [0.0; GRU_GATES],
        head: core::array::from_fn(|j| c[j]),
        head_bias: bc,
    }
}

/// Candidate-choice samples: the assignment baseline drives the episodes;
/// a shadow runtime per vehicle (with `weights`) gives the candidate rows.
fn choice_samples(
    scenarios: &[Scenario],
    settings: &Settings,
    weights: &GruWeights,
) -> Vec<ChoiceSample> {
    let mut samples = Vec::new();
    for scenario in scenarios {
        let s = crate::seeds::site_slot(scenario);
        for (c, &(agents, incidents)) in CONFIGURATIONS.iter().enumerate() {
            for e in 0..settings.episodes {
                let seed = crate::seeds::IMITATION + (s * 100 + c as u64 * 10) * 1000 + 500 + e;
                let mut teacher = AssignmentPolicy::guarding();
                let mut episode = Episode::new(scenario, agents, incidents, seed, false);
                let plan = Arc::new(mission(
                    scenario,
                    episode.assignments().0,
                    initial_incidents(&episode.observation()),
                ));
                let mut shadows: Vec<_> = (0..agents)
                    .map(|v| {
                        let options = Options::deployed(v as u8);
                        Runtime::new(Arc::clone(&plan), weights.clone(), options)
                    })
                    .collect();
                let mut last: Vec<Option<VehicleOutput>> = vec![None; agents];
                while !episode.is_done() {
                    episode.perceive();
                    let observation = episode.observation();
                    let mut actions: Vec<Option<Action>> =
                        observation.vehicles.iter().map(|v| v.action).collect();
                    teacher.decide(&observation, &mut actions);
                    let mut outputs = Vec::new();
                    for (v, shadow) in shadows.iter_mut().enumerate() {
                        let input = vehicle_input(&observation, v, &last, &actions);
                        let output = match shadow.prepare(&input) {
                            Ok(prepared) => {
                                let label = prepared
                                    .candidates
                                    .iter()
                                    .position(|c| Some(c.action) == actions[v]);
                                if let (Some(label), true) = (label, prepared.candidates.len() > 1)
                                {
                                    let rows = prepared
                                        .candidates
                                        .iter()
                                        .map(|c| c.features.to_vec())
                                        .collect();
                                    samples.push((rows, label));
                                }
                                VehicleOutput {
                                    t: input.t,
                                    decision: actions[v],
                                    next: None,
                                    reason: runtime::message::DecisionReason::Policy,
                                    predicted: prepared.predicted,
                                    changes: prepared.changes,
                                }
                            }
                            Err(safe) => safe,
                        };
                        outputs.push(Some(output));
                    }
                    last = outputs;
                    episode.apply(&actions);
                }
            }
        }
    }
    samples
}

/// Fits the actor to the samples; returns the network and the mean loss of
/// the first and last epochs.
pub fn fit_actor(samples: &[ChoiceSample], seed: u64, epochs: usize) -> (Mlp, f32, f32) {
    let mut mlp = Mlp::new(&ACTOR_SIZES, seed);
    let (first, last) = fit_actor_into(&mut mlp, samples, (seed, epochs), 0.0);
    (mlp, first, last)
}

/// Fits `mlp` further to the samples for `epochs` epochs shuffled by
/// `seed` (softmax cross-entropy over each decision's candidates,
/// minibatches of 64, the learning rate falling from 0.01 to 0.001, the
/// weights decayed by `decay` times the learning rate each step); returns
/// the mean loss of the first and last epochs.
pub fn fit_actor_into(
    mlp: &mut Mlp,
    samples: &[ChoiceSample],
    (seed, epochs): (u64, usize),
    decay: f32,
) -> (f32, f32) {
    let mut order: Vec<usize> = (0..samples.len()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xac70);
    let (mut first, mut last) = (f32::NAN, f32::NAN);
    for epoch in 0..epochs {
        for i in (1..order.len()).rev() {
            order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        let lr = 0.01 * (1.0 - epoch as f32 / epochs.max(1) as f32).max(0.1);
        let mut total = 0.0;
        for batch in order.chunks(64) {
            // Four parts on the cores, summed in order: the same result
            // whatever the scheduling.
            let parts: Vec<(crate::mlp::Gradients, f32)> = batch
                .par_chunks(16)
                .map(|part| {
                    let mut grads = mlp.zero_gradients();
                    let mut loss = 0.0;
                    for &k in part {
                        let (rows, label) = &samples[k];
                        loss += mlp.choice_loss(rows, *label, &mut grads);
                    }
                    (grads, loss)
                })
                .collect();
            let mut grads = mlp.zero_gradients();
            for (part, loss) in parts {
                total += loss;
                for ((w, b), (pw, pb)) in grads.iter_mut().zip(part) {
                    w.iter_mut().zip(pw).for_each(|(a, x)| *a += x);
                    b.iter_mut().zip(pb).for_each(|(a, x)| *a += x);
                }
            }
            mlp.apply(&grads, batch.len(), lr);
            if decay > 0.0 {
                mlp.decay(lr * decay);
            }
        }
        let mean = total / samples.len().max(1) as f32;
        if epoch == 0 {
            first = mean;
        }
        last = mean;
    }
    (first, last)
}

/// Why [`run`] could not make its files.
#[derive(Debug, thiserror::Error)]
pub enum ImitateError {
    /// The predictor's weights did not encode.
    #[error("cannot encode the predictor weights: {0}")]
    Predictor(runtime::weights::WeightError),
    /// The actor's model could not be written.
    #[error(transparent)]
    Actor(#[from] tflite::ShapeError),
}

/// What [`run`] made.
pub struct Imitation {
    /// The predictor weights file.
    pub gru: Vec<u8>,
    /// The actor TFLite file.
    pub actor: Vec<u8>,
    /// A report for the user.
    pub report: String,
}

/// Fits both networks on the given sites and returns their files.
pub fn run(
    scenarios: &[Scenario],
    settings: &Settings,
    progress: &dyn Fn(&str),
) -> Result<Imitation, ImitateError> {
    let started = std::time::Instant::now();
    let (weights, gru, node_steps) = imitation_predictor(scenarios, settings, started, progress)?;
    let (actor, fit) = imitation_actor(scenarios, settings, &weights, started, progress)?;
    let report = format!(
        "predictor: {node_steps} node-steps; actor: {fit}; {:.0} s",
        started.elapsed().as_secs_f64()
    );
    Ok(Imitation { gru, actor, report })
}

/// The episodes of both fits on `scenarios` (each fit its own).
fn imitation_episodes(scenarios: &[Scenario], settings: &Settings) -> u64 {
    (scenarios.len() * CONFIGURATIONS.len()) as u64 * settings.episodes
}

/// The predictor fitted to the analytic P_j, quantized: its weights, their
/// file and the node-steps fitted on.
fn imitation_predictor(
    scenarios: &[Scenario],
    settings: &Settings,
    started: std::time::Instant,
    progress: &dyn Fn(&str),
) -> Result<(GruWeights, Vec<u8>, usize), ImitateError> {
    progress("collecting predictor data");
    let rows = predictor_rows(scenarios, settings, 5);
    progress(&format!(
        "fitting the predictor on {} node-steps",
        rows.len()
    ));
    let float = fit_predictor(&rows, settings.seed, 300);
    let text =
        |s: &str| heapless::String::<96>::try_from(&s[..s.len().min(96)]).unwrap_or_default();
    let episodes = imitation_episodes(scenarios, settings);
    let provenance = |note: &str| Provenance {
        kind: WeightKind::Imitation,
        seed: settings.seed,
        episodes: u32::try_from(2 * episodes).unwrap_or(u32::MAX),
        wall_seconds: started.elapsed().as_secs() as u32,
        commit: heapless::String::try_from(&settings.commit[..settings.commit.len().min(40)])
            .unwrap_or_default(),
        note: text(note),
    };
    let weights = float.quantize(
        provenance("imitation of the analytic P_j (trainer imitate)"),
        THRESHOLD,
        ASSETS_SCALE,
    );
    let mut buffer = vec![0u8; 4096];
    let n = weights
        .to_bytes(&mut buffer)
        .map_err(ImitateError::Predictor)?;
    buffer.truncate(n);
    Ok((weights, buffer, rows.len()))
}

/// The actor fitted to the assignment baseline (the vehicles running the
/// `weights` predictor), quantized: its TFLite file and a line on the fit.
fn imitation_actor(
    scenarios: &[Scenario],
    settings: &Settings,
    weights: &GruWeights,
    started: std::time::Instant,
    progress: &dyn Fn(&str),
) -> Result<(Vec<u8>, String), ImitateError> {
    progress("collecting actor data");
    let samples = choice_samples(scenarios, settings, weights);
    progress(&format!("fitting the actor on {} decisions", samples.len()));
    let (mlp, first, last) = fit_actor(&samples, settings.seed, settings.epochs);
    let agree = samples
        .iter()
        .filter(|(rows, label)| {
            let best = rows
                .iter()
                .enumerate()
                .max_by(|a, b| mlp.score(a.1).total_cmp(&mlp.score(b.1)))
                .map(|(k, _)| k);
            best == Some(*label)
        })
        .count();
    let calibration: Vec<Vec<f32>> = samples
        .iter()
        .flat_map(|(rows, _)| rows.iter().cloned())
        .step_by(7)
        .collect();
    let quantized = tflite::quantize(&mlp.layers, &calibration, runtime::actor::ACTOR_ROWS);
    let description = format!(
        "edei-actor kind=imitation seed={} episodes={} wall_seconds={} commit={} note=imitation of the assignment baseline (trainer imitate)",
        settings.seed,
        2 * imitation_episodes(scenarios, settings),
        started.elapsed().as_secs(),
        settings.commit
    );
    let actor = tflite::write(&quantized, &description)?;
    let fit = format!(
        "{} decisions, loss {first:.3} -> {last:.3}, agrees with the teacher on {:.1}% (float, training data)",
        samples.len(),
        100.0 * agree as f64 / samples.len().max(1) as f64,
    );
    Ok((actor, fit))
}
