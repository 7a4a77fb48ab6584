//! Training the runtime's GRU incident predictor (Sec. V-B) with burn.
//!
//! Data: simulator rollouts driven by the assignment baseline (the feature
//! rows a vehicle computes from the team's view) or by the runtime itself
//! (the rows vehicle 0's runtime computes from its own view), and for every
//! node that is normal whether it ignites within the horizon (at t+1 for a
//! horizon of 1). Loss: binary cross-entropy
//! over those nodes, through whole episodes (back-propagation through time
//! from step 0, where the runtime's hidden state starts). The network is the
//! runtime's GRU, with the same gate equations and order, so its weights go
//! into `runtime::predictor::FloatGru` and are quantized by the runtime's own
//! code.

use burn::module::{Module, Param};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::activation::{log_sigmoid, sigmoid, tanh};
use burn::tensor::{Device, Tensor};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use runtime::features::{FEATURES, node_features};
use runtime::predictor::{FloatGru, Predictor};
use runtime::spread::ignition_probabilities;
use runtime::weights::{GRU_GATES, GRU_HIDDEN};
use runtime::world::NodeState;
use sim_host::Episode;
use sim_host::policy::{AssignmentPolicy, Policy, RuntimePolicy};
use sim_host::prediction::Samples;
use sim_host::scenario::Scenario;

use crate::tensors::{tensor, values};

const H: usize = GRU_HIDDEN;

/// Assets mapped to feature value 1 in the weights the trainer writes.
pub const ASSETS_SCALE: f32 = 200.0;
/// Predicted probability above which a node joins T_{t+1}, in the weights
/// the trainer writes.
pub const THRESHOLD: f32 = 0.1;

/// One episode's data: per node and step the feature row, the label and
/// whether the step counts (the node is normal, in truth and in the view).
#[derive(Clone, Debug)]
pub struct Sequence {
    /// Nodes.
    pub nodes: usize,
    /// Steps.
    pub steps: usize,
    /// `[nodes][steps][FEATURES]`, flattened.
    pub features: Vec<f32>,
    /// 1 if the node ignites within the horizon (at t+1 for a horizon of 1).
    pub labels: Vec<f32>,
    /// 1 if the sample counts.
    pub mask: Vec<f32>,
    /// P_j from the team's view (the analytic baseline predictor).
    pub analytic: Vec<f32>,
    /// The chance the node ignites within the horizon by the simulator's
    /// own P_j along the episode: 1 - prod over the steps of (1 - P_j from
    /// the true state) (for a horizon of 1, the probability the simulator
    /// draws with).
    pub truth: Vec<f32>,
}

/// How [`rollout_with`] records an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Recording {
    /// Drive the episode with the runtime itself (the embedded actor and
    /// GRU; the rows from vehicle 0's own view) instead of the assignment
    /// baseline (the rows from the team's view).
    pub runtime: bool,
    /// Steps ahead: a sample's label is whether the node ignites within
    /// this many steps (1: at t+1).
    pub horizon: usize,
}

impl Default for Recording {
    fn default() -> Self {
        Self {
            runtime: false,
            horizon: 1,
        }
    }
}

/// What drives a recorded episode.
enum Driver {
    Assignment(AssignmentPolicy),
    Runtime(Box<RuntimePolicy>),
}

impl Driver {
    fn policy(&mut self) -> &mut dyn Policy {
        match self {
            Driver::Assignment(p) => p,
            Driver::Runtime(p) => p.as_mut(),
        }
    }
}

impl Sequence {
    /// The values fitted to: `[nodes][steps]`.
    fn targets(&self, targets: Targets) -> &[f32] {
        match targets {
            Targets::Ignitions => &self.labels,
            Targets::Probabilities => &self.truth,
        }
    }

    /// Every node's feature row at step `t`, into `rows`.
    pub fn rows_at(&self, t: usize, rows: &mut [[f32; FEATURES]]) {
        for (i, row) in rows.iter_mut().enumerate().take(self.nodes) {
            let at = (i * self.steps + t) * FEATURES;
            row.copy_from_slice(&self.features[at..at + FEATURES]);
        }
    }
}

/// Records one episode of the assignment baseline, labelled at t+1.
pub fn rollout(scenario: &Scenario, agents: usize, incidents: usize, seed: u64) -> Sequence {
    let mut driver = Driver::Assignment(AssignmentPolicy::plain());
    record(scenario, agents, incidents, seed, &mut driver, 1)
}

/// Records one episode as `recording` says.
pub fn rollout_with(
    scenario: &Scenario,
    agents: usize,
    incidents: usize,
    seed: u64,
    recording: Recording,
) -> Result<Sequence, crate::SimulatorError> {
    let mut driver = if recording.runtime {
        let policy = RuntimePolicy::embedded(true).map_err(crate::SimulatorError::new)?;
        Driver::Runtime(Box::new(policy))
    } else {
        Driver::Assignment(AssignmentPolicy::plain())
    };
    Ok(record(
        scenario,
        agents,
        incidents,
        seed,
        &mut driver,
        recording.horizon,
    ))
}

fn record(
    scenario: &Scenario,
    agents: usize,
    incidents: usize,
    seed: u64,
    driver: &mut Driver,
    horizon: usize,
) -> Sequence {
    let n = scenario.site.node_count();
    let t_max = usize::from(scenario.steps);
    let mut s = Sequence {
        nodes: n,
        steps: t_max,
        features: vec![0.0; n * t_max * FEATURES],
        labels: vec![0.0; n * t_max],
        mask: vec![0.0; n * t_max],
        analytic: vec![0.0; n * t_max],
        truth: vec![0.0; n * t_max],
    };
    driver.policy().reset(seed);
    let mut episode = Episode::new(scenario, agents, incidents, seed, false);
    let mut rows = vec![[0.0f32; FEATURES]; n];
    let mut from_view = vec![0.0f32; n];
    while !episode.is_done() {
        let t = usize::from(episode.t());
        episode.perceive();
        let observation = episode.observation();
        let mut actions: Vec<_> = observation.vehicles.iter().map(|v| v.action).collect();
        driver.policy().decide(&observation, &mut actions);
        let view = match driver {
            Driver::Runtime(p) => p.view(0).unwrap_or(observation.view),
            Driver::Assignment(_) => observation.view,
        };
        node_features(
            &scenario.site,
            view,
            scenario.incident.tau,
            ASSETS_SCALE,
            &mut rows,
        );
        ignition_probabilities(&scenario.site, view, &scenario.incident, &mut from_view);
        let truth = episode.true_ignition_probabilities();
        let counts: Vec<bool> = (0..n)
            .map(|i| {
                episode.nodes()[i].state == NodeState::Normal && view[i].state == NodeState::Normal
            })
            .collect();
        for i in 0..n {
            let at = i * t_max + t;
            s.features[at * FEATURES..(at + 1) * FEATURES].copy_from_slice(&rows[i]);
            s.mask[at] = f32::from(u8::from(counts[i]));
            s.analytic[at] = from_view[i];
            s.truth[at] = truth[i];
        }
        episode.apply(&actions);
        for (i, counted) in counts.iter().enumerate() {
            let ignited = *counted && episode.nodes()[i].state == NodeState::Incident;
            s.labels[i * t_max + t] = f32::from(u8::from(ignited));
        }
    }
    s.extend_horizon(horizon);
    s
}

impl Sequence {
    /// Turns the labels and the true probabilities at t+1 into "within
    /// `horizon` steps": a label is 1 if the node ignites at any of the next
    /// `horizon` steps, the truth 1 - prod (1 - P_j) over them (cut at the
    /// episode's end).
    fn extend_horizon(&mut self, horizon: usize) {
        if horizon <= 1 {
            return;
        }
        let t_max = self.steps;
        for i in 0..self.nodes {
            let row = i * t_max..(i + 1) * t_max;
            let (labels, truth) = (
                self.labels[row.clone()].to_vec(),
                self.truth[row.clone()].to_vec(),
            );
            for t in 0..t_max {
                let ahead = t..(t + horizon).min(t_max);
                self.labels[row.start + t] =
                    f32::from(u8::from(labels[ahead.clone()].iter().any(|y| *y > 0.5)));
                let stays = truth[ahead].iter().fold(1.0f32, |acc, p| acc * (1.0 - p));
                self.truth[row.start + t] = 1.0 - stays;
            }
        }
    }
}

/// The runtime's GRU in burn: fused gates `[r | z | n]` along the 3H axis.
#[derive(Module, Debug)]
pub struct GruModel {
    /// W, `[4, 3H]` (x W).
    pub w: Param<Tensor<2>>,
    /// U, `[H, 3H]` (h U).
    pub u: Param<Tensor<2>>,
    /// b_i, `[3H]`.
    pub b_i: Param<Tensor<1>>,
    /// b_h, `[3H]`.
    pub b_h: Param<Tensor<1>>,
    /// The head c, `[H, 1]`.
    pub c: Param<Tensor<2>>,
    /// The head bias, `[1]`.
    pub b_c: Param<Tensor<1>>,
}

impl GruModel {
    /// Uniform(-1/sqrt(H), 1/sqrt(H)) weights from `seed` (as PyTorch's GRU).
    pub fn new(device: &Device, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let k = 1.0 / (H as f32).sqrt();
        let mut draw = |n: usize| -> Vec<f32> {
            (0..n)
                .map(|_| (sim_host::draws::uniform_unit(&mut rng) * 2.0 - 1.0) * k)
                .collect()
        };
        Self {
            w: Param::from_tensor(tensor(
                draw(FEATURES * GRU_GATES),
                [FEATURES, GRU_GATES],
                device,
            )),
            u: Param::from_tensor(tensor(draw(H * GRU_GATES), [H, GRU_GATES], device)),
            b_i: Param::from_tensor(tensor(draw(GRU_GATES), [GRU_GATES], device)),
            b_h: Param::from_tensor(tensor(draw(GRU_GATES), [GRU_GATES], device)),
            c: Param::from_tensor(tensor(draw(H), [H, 1], device)),
            b_c: Param::from_tensor(tensor(draw(1), [1], device)),
        }
    }

    /// Logits of an incident at t+1, `[N, T]`, for inputs `[N, T, 4]` from a
    /// zero hidden state.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        let [n, t, _] = x.dims();
        let device = x.device();
        let xp =
            x.reshape([n * t, FEATURES]).matmul(self.w.val()) + self.b_i.val().unsqueeze::<2>();
        let xp = xp.reshape([n, t, GRU_GATES]);
        let u = self.u.val();
        let b_h = self.b_h.val().unsqueeze::<2>();
        let mut h: Tensor<2> = Tensor::zeros([n, H], &device);
        let mut states = Vec::with_capacity(t);
        for s in 0..t {
            let xs = xp
                .clone()
                .slice([0..n, s..s + 1, 0..GRU_GATES])
                .reshape([n, GRU_GATES]);
            let hp = h.clone().matmul(u.clone()) + b_h.clone();
            let rz =
                sigmoid(xs.clone().slice([0..n, 0..2 * H]) + hp.clone().slice([0..n, 0..2 * H]));
            let r = rz.clone().slice([0..n, 0..H]);
            let z = rz.slice([0..n, H..2 * H]);
            let new = tanh(xs.slice([0..n, 2 * H..3 * H]) + r * hp.slice([0..n, 2 * H..3 * H]));
            h = z.clone().neg().add_scalar(1.0) * new + z * h;
            states.push(h.clone());
        }
        let hs: Tensor<3> = Tensor::stack(states, 1);
        (hs.reshape([n * t, H]).matmul(self.c.val()) + self.b_c.val().unsqueeze::<2>())
            .reshape([n, t])
    }

    /// The weights in the runtime's layout.
    pub fn to_float(&self) -> FloatGru {
        let w = values(self.w.val());
        let u = values(self.u.val());
        let b_i = values(self.b_i.val());
        let b_h = values(self.b_h.val());
        let c = values(self.c.val());
        let b_c = values(self.b_c.val());
        let at = |v: &[f32], i: usize| v.get(i).copied().unwrap_or(0.0);
        FloatGru {
            input_weights: core::array::from_fn(|g| {
                core::array::from_fn(|i| at(&w, i * GRU_GATES + g))
            }),
            recurrent_weights: core::array::from_fn(|g| {
                core::array::from_fn(|i| at(&u, i * GRU_GATES + g))
            }),
            input_bias: core::array::from_fn(|g| at(&b_i, g)),
            recurrent_bias: core::array::from_fn(|g| at(&b_h, g)),
            head: core::array::from_fn(|j| at(&c, j)),
            head_bias: at(&b_c, 0),
        }
    }
}

/// Masked binary cross-entropy from logits.
fn loss(logits: Tensor<2>, labels: Tensor<2>, mask: Tensor<2>) -> Tensor<1> {
    let per = labels.clone().neg().add_scalar(1.0) * logits.clone() - log_sigmoid(logits);
    let total = mask.clone().sum().add_scalar(1e-6);
    (per * mask).sum() / total
}

/// What the predictor is fitted to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Targets {
    /// Whether the node ignited at t+1 (0 or 1).
    Ignitions,
    /// The probability the simulator drew that ignition with (P_j from the
    /// true state): the same minimiser of the cross-entropy in expectation,
    /// without the draw's noise.
    Probabilities,
}

/// The rows `nodes` of `s` as tensors: inputs `[n, T, 4]`, targets and mask
/// `[n, T]`.
fn batch(
    s: &Sequence,
    nodes: std::ops::Range<usize>,
    targets: Targets,
    device: &Device,
) -> (Tensor<3>, Tensor<2>, Tensor<2>) {
    let (a, b) = (nodes.start * s.steps, nodes.end * s.steps);
    let y = s.targets(targets);
    let n = nodes.len();
    (
        tensor(
            s.features[a * FEATURES..b * FEATURES].to_vec(),
            [n, s.steps, FEATURES],
            device,
        ),
        tensor(y[a..b].to_vec(), [n, s.steps], device),
        tensor(s.mask[a..b].to_vec(), [n, s.steps], device),
    )
}

/// How [`train`] runs.
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    /// Passes over the training sequences.
    pub epochs: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Nodes per Adam step: each sequence is cut into blocks of this many
    /// nodes (whole episodes each, so back-propagation still runs from step 0).
    pub nodes_per_step: usize,
    /// Seed of the initialization and of the order of the blocks.
    pub seed: u64,
}

/// The mean target over the counted samples: the head bias starts at its
/// logit, so the first steps are not spent learning the base rate.
fn base_rate(sequences: &[Sequence], targets: Targets) -> f32 {
    let (mut sum, mut count) = (0.0f64, 0.0f64);
    for s in sequences {
        for (y, m) in s.targets(targets).iter().zip(s.mask.iter()) {
            sum += f64::from(y * m);
            count += f64::from(*m);
        }
    }
    (sum / count.max(1.0)).clamp(1e-4, 0.5) as f32
}

/// Trains on blocks of nodes in a seeded random order; returns the model and
/// the mean loss of each epoch. `progress` gets the epoch and its loss.
pub fn train(
    sequences: &[Sequence],
    targets: Targets,
    schedule: Schedule,
    progress: &dyn Fn(usize, f32),
) -> (GruModel, Vec<f32>) {
    let device = Device::flex().autodiff();
    device.seed(schedule.seed);
    let mut model = GruModel::new(&device, schedule.seed);
    let p = base_rate(sequences, targets);
    model.b_c = Param::from_tensor(tensor(vec![(p / (1.0 - p)).ln()], [1], &device));
    let width = schedule.nodes_per_step.max(1);
    let mut blocks: Vec<(usize, std::ops::Range<usize>)> = sequences
        .iter()
        .enumerate()
        .flat_map(|(k, s)| {
            (0..s.nodes)
                .step_by(width)
                .map(move |a| (k, a..(a + width).min(s.nodes)))
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(schedule.seed ^ 0x5eed);
    let mut optimizer = AdamConfig::new().init();
    let mut curve = Vec::new();
    for epoch in 0..schedule.epochs {
        for i in (1..blocks.len()).rev() {
            let j = (rng.next_u64() % (i as u64 + 1)) as usize;
            blocks.swap(i, j);
        }
        let (mut total, mut weight) = (0.0f64, 0.0f64);
        for (k, nodes) in &blocks {
            let Some(s) = sequences.get(*k) else { continue };
            let (x, y, m) = batch(s, nodes.clone(), targets, &device);
            let counted = f64::from(m.clone().sum().into_scalar::<f32>());
            if counted == 0.0 {
                continue;
            }
            let l = loss(model.forward(x), y, m);
            total += f64::from(l.clone().into_scalar::<f32>()) * counted;
            weight += counted;
            let grads = GradientsParams::from_grads(l.backward(), &model);
            model = optimizer.step(schedule.learning_rate, model, grads);
        }
        let mean = (total / weight.max(1.0)) as f32;
        progress(epoch, mean);
        curve.push(mean);
    }
    (model, curve)
}

/// The samples of the runtime's int8 predictor with `weights` on held-out
/// sequences (for instance the embedded weights, to compare a new fit with).
pub fn int8_samples(weights: &runtime::weights::GruWeights, sequences: &[Sequence]) -> Samples {
    let mut out = Samples::default();
    for s in sequences {
        let mut predictor = Predictor::new(weights.clone());
        let mut rows = vec![[0.0f32; FEATURES]; s.nodes];
        let mut p = vec![0.0f32; s.nodes];
        for t in 0..s.steps {
            s.rows_at(t, &mut rows);
            predictor.step(&rows, &mut p);
            for (i, p) in p.iter().enumerate() {
                let at = i * s.steps + t;
                if s.mask[at] > 0.0 {
                    out.push(*p, s.labels[at] > 0.5);
                }
            }
        }
    }
    out
}

/// The samples of three predictors on held-out sequences: the float model,
/// the runtime's int8 predictor with `quantized` weights, and the analytic
/// P_j from the view.
pub fn evaluate(
    model: &FloatGru,
    quantized: &runtime::weights::GruWeights,
    sequences: &[Sequence],
) -> [Samples; 3] {
    let int8 = int8_samples(quantized, sequences);
    let (mut float, mut analytic) = (Samples::default(), Samples::default());
    for s in sequences {
        let mut hidden = vec![[0.0f32; H]; s.nodes];
        let mut rows = vec![[0.0f32; FEATURES]; s.nodes];
        for t in 0..s.steps {
            s.rows_at(t, &mut rows);
            for (i, (row, h)) in rows.iter().zip(hidden.iter_mut()).enumerate() {
                let p = model.step(row, h);
                let at = i * s.steps + t;
                if s.mask[at] > 0.0 {
                    let y = s.labels[at] > 0.5;
                    float.push(p, y);
                    analytic.push(s.analytic[at], y);
                }
            }
        }
    }
    [float, int8, analytic]
}
