//! The MADDPG learner (Lowe et al. 2017) for the runtime's discrete
//! candidate actions, in burn.
//!
//! * Actor: the runtime's candidate scorer exactly (16 -> 16 -> 16 -> 1,
//!   ReLU), shared by every vehicle (the runtime ships one actor); a
//!   vehicle's policy is the softmax of the scores over its candidates.
//! * Critic: centralised, Q(s, u_1..u_N), over every vehicle's observation
//!   (the mean and the maximum of its candidate rows) and action (the
//!   feature row of the chosen candidate, or the Gumbel-softmax-weighted sum
//!   of rows while the actor learns). The team shares one reward, so one
//!   critic serves every vehicle.
//! * Critic target: R + d Q'(s', u'), R the transition's (n-step) return,
//!   d its bootstrap discount (gamma^n, 0 at the end) and u' the target
//!   actor's argmax.
//! * Actor loss, per vehicle i: the exact expectation of the critic over
//!   the vehicle's candidates, -sum_k pi_k Q(s, u_-i, row_k) with the
//!   others' actions from the buffer (at most 16 candidates, so nothing is
//!   sampled and no estimator bias enters), minus an entropy bonus, plus
//!   the cross-entropy to the teacher's label where the state has one (the
//!   anchor that keeps the teacher as the floor) and a small penalty on the
//!   scores.
//! * Target networks follow by Polyak averaging.
//!
//! Parameters carry fixed ids, so an optimizer's state saved in a
//! checkpoint finds its parameters again after a restart.

use burn::module::{Module, Param, ParamId};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::{Device, Tensor};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use runtime::candidates::{ACTOR_FEATURES, MAX_CANDIDATES};

use super::replay::Batch;
use crate::tensors::{tensor, values};
use crate::tflite::Dense;

const K: usize = MAX_CANDIDATES;
const X: usize = ACTOR_FEATURES;
/// Critic inputs per vehicle: mean row, maximum row, action row.
pub const CRITIC_FEATURES_PER_AGENT: usize = 3 * X;
/// Score added to padding candidates so they never win.
const PAD: f32 = -1.0e4;

/// A dense layer with its weights `[in, out]` (x W + b).
#[derive(Module, Debug)]
pub struct Layer {
    /// W.
    pub w: Param<Tensor<2>>,
    /// b.
    pub b: Param<Tensor<1>>,
}

/// A ReLU MLP (no activation after the last layer).
#[derive(Module, Debug)]
pub struct Net {
    /// The layers, input first.
    pub layers: Vec<Layer>,
}

fn param<const D: usize>(id: u64, value: Tensor<D>) -> Param<Tensor<D>> {
    Param::initialized(ParamId::from(id), value.set_require_grad(true))
}

impl Net {
    /// The network of `layers` (weights `[out][in]` as the TFLite writer
    /// takes them), with parameter ids from `first_id`.
    pub fn from_dense(layers: &[Dense], device: &Device, first_id: u64) -> Self {
        let layers = layers
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let mut w = vec![0.0; l.inputs * l.outputs];
                for o in 0..l.outputs {
                    for j in 0..l.inputs {
                        w[j * l.outputs + o] = l.weights[o * l.inputs + j];
                    }
                }
                Layer {
                    w: param(
                        first_id + 2 * i as u64,
                        tensor(w, [l.inputs, l.outputs], device),
                    ),
                    b: param(
                        first_id + 2 * i as u64 + 1,
                        tensor(l.bias.clone(), [l.outputs], device),
                    ),
                }
            })
            .collect();
        Self { layers }
    }

    /// The layers as the TFLite writer takes them.
    pub fn to_dense(&self) -> Vec<Dense> {
        let count = self.layers.len();
        self.layers
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let [inputs, outputs] = l.w.val().dims();
                let w = values(l.w.val());
                let mut weights = vec![0.0; inputs * outputs];
                for o in 0..outputs {
                    for j in 0..inputs {
                        weights[o * inputs + j] = w[j * outputs + o];
                    }
                }
                Dense {
                    inputs,
                    outputs,
                    weights,
                    bias: values(l.b.val()),
                    relu: i + 1 < count,
                }
            })
            .collect()
    }

    /// Every parameter's values, in layer order (w, b, ...), for checkpoints.
    pub fn flat(&self) -> Vec<Vec<f32>> {
        self.layers
            .iter()
            .flat_map(|l| [values(l.w.val()), values(l.b.val())])
            .collect()
    }

    /// `rows [M, in]` to `[M, out]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let count = self.layers.len();
        let mut h = x;
        for (i, l) in self.layers.iter().enumerate() {
            h = h.matmul(l.w.val()) + l.b.val().unsqueeze::<2>();
            if i + 1 < count {
                h = relu(h);
            }
        }
        h
    }

    /// A copy with every parameter `(1 - tau) self + tau online`, kept out
    /// of the gradient graph.
    pub fn soft_update(&self, online: &Net, tau: f32) -> Net {
        let mix =
            |t: Tensor<2>, o: Tensor<2>| (t.mul_scalar(1.0 - tau) + o.mul_scalar(tau)).detach();
        let mix1 =
            |t: Tensor<1>, o: Tensor<1>| (t.mul_scalar(1.0 - tau) + o.mul_scalar(tau)).detach();
        Net {
            layers: self
                .layers
                .iter()
                .zip(&online.layers)
                .map(|(t, o)| Layer {
                    w: Param::initialized(t.w.id, mix(t.w.val(), o.w.val())),
                    b: Param::initialized(t.b.id, mix1(t.b.val(), o.b.val())),
                })
                .collect(),
        }
    }

    /// A detached copy (a target network) with parameter ids from
    /// `first_id`.
    pub fn frozen(&self, first_id: u64) -> Net {
        Net {
            layers: self
                .layers
                .iter()
                .enumerate()
                .map(|(i, l)| Layer {
                    w: Param::initialized(
                        ParamId::from(first_id + 2 * i as u64),
                        l.w.val().detach(),
                    ),
                    b: Param::initialized(
                        ParamId::from(first_id + 2 * i as u64 + 1),
                        l.b.val().detach(),
                    ),
                })
                .collect(),
        }
    }

    /// The network of `flat` values (as [`Net::flat`] gives) shaped like
    /// `self`, with the same ids; `None` if the shapes differ.
    pub fn with_values(&self, flat: &[Vec<f32>], trainable: bool) -> Option<Net> {
        if flat.len() != 2 * self.layers.len() {
            return None;
        }
        let device = self.layers.first()?.w.val().device();
        let mut layers = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            let dims = l.w.val().dims();
            let (w, b) = (&flat[2 * i], &flat[2 * i + 1]);
            if w.len() != dims[0] * dims[1] || b.len() != dims[1] {
                return None;
            }
            let wt = tensor(w.clone(), dims, &device);
            let bt = tensor(b.clone(), [dims[1]], &device);
            layers.push(if trainable {
                Layer {
                    w: Param::initialized(l.w.id, wt.set_require_grad(true)),
                    b: Param::initialized(l.b.id, bt.set_require_grad(true)),
                }
            } else {
                Layer {
                    w: Param::initialized(l.w.id, wt),
                    b: Param::initialized(l.b.id, bt),
                }
            });
        }
        Some(Net { layers })
    }
}

/// Glorot-uniform layers with zero biases (`sizes` input to output).
pub fn glorot(sizes: &[usize], seed: u64) -> Vec<Dense> {
    crate::mlp::Mlp::new(sizes, seed).layers
}

/// Why the learner's state could not be saved or restored.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// A network of the checkpoint has another shape than the learner's.
    #[error("the {network}'s shape differs from the checkpoint's")]
    Shape {
        /// `actor`, `critic`, `target actor` or `target critic`.
        network: &'static str,
    },
    /// An optimizer's state did not encode or decode.
    #[error("{which} optimizer state: {source}")]
    Optimizer {
        /// `actor` or `critic`.
        which: &'static str,
        /// What burn reported.
        source: burn::store::RecordError,
    },
}

/// Adam with the gradient norm clipped at 1.
fn adam() -> ModuleOptimizer {
    AdamConfig::new()
        .with_grad_clipping(Some(
            burn::optim::grad_clipping::GradientClippingConfig::Norm(1.0),
        ))
        .init()
}

/// Hyper-parameters of the updates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hyper {
    /// Polyak factor of the target networks.
    pub tau: f32,
    /// Actor learning rate.
    pub actor_lr: f64,
    /// Critic learning rate.
    pub critic_lr: f64,
    /// Weight of the policy's entropy in the actor loss.
    pub entropy: f32,
    /// Weight of the cross-entropy to the teacher's labels.
    pub imitation: f32,
    /// Weight of the score penalty in the actor loss.
    pub score_penalty: f32,
}

/// The networks, their targets and their optimizers.
pub struct Learner {
    device: Device,
    /// The actor.
    pub actor: Net,
    /// The centralised critic.
    pub critic: Net,
    /// The target actor.
    pub target_actor: Net,
    /// The target critic.
    pub target_critic: Net,
    actor_optimizer: ModuleOptimizer,
    critic_optimizer: ModuleOptimizer,
    /// Hyper-parameters.
    pub hyper: Hyper,
}

/// Losses of one update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Losses {
    /// Mean squared TD error.
    pub critic: f32,
    /// -E_pi(Q) - entropy + imitation + penalty (NaN when the actor was
    /// not updated).
    pub actor: f32,
    /// Mean Q of the batch.
    pub q: f32,
}

const ACTOR_IDS: u64 = 1_000;
const CRITIC_IDS: u64 = 2_000;
const TARGET_ACTOR_IDS: u64 = 3_000;
const TARGET_CRITIC_IDS: u64 = 4_000;

impl Learner {
    /// A learner with the actor starting from `actor` and the critic from
    /// `critic` (whose input width fixes the team size, see
    /// [`Learner::critic_sizes`]).
    pub fn new(actor: &[Dense], critic: &[Dense], hyper: Hyper) -> Self {
        let device = Device::flex().autodiff();
        let actor = Net::from_dense(actor, &device, ACTOR_IDS);
        let critic = Net::from_dense(critic, &device, CRITIC_IDS);
        Self {
            target_actor: actor.frozen(TARGET_ACTOR_IDS),
            target_critic: critic.frozen(TARGET_CRITIC_IDS),
            actor,
            critic,
            actor_optimizer: adam(),
            critic_optimizer: adam(),
            device,
            hyper,
        }
    }

    /// The critic's layer widths for a team of `agents`.
    pub fn critic_sizes(agents: usize, hidden: usize) -> [usize; 4] {
        [agents * CRITIC_FEATURES_PER_AGENT, hidden, hidden, 1]
    }

    /// Scores `[B, N, K]` of rows `[B, N, K, X]` by `net`, padding at
    /// [`PAD`].
    fn scores(net: &Net, rows: Tensor<4>, mask: Tensor<3>) -> Tensor<3> {
        let [b, n, k, x] = rows.dims();
        let s = net.forward(rows.reshape([b * n * k, x])).reshape([b, n, k]);
        s + mask.sub_scalar(1.0).mul_scalar(-PAD)
    }

    /// Per-vehicle observation features `[B, N, 2X]`: mean and maximum of
    /// the real candidate rows (zero without candidates).
    fn observe(rows: Tensor<4>, mask: Tensor<3>) -> Tensor<3> {
        let [b, n, k, x] = rows.dims();
        let m4: Tensor<4> = mask.clone().reshape([b, n, k, 1]).expand([b, n, k, x]);
        let count = mask.clone().sum_dim(2).reshape([b, n, 1]);
        let active = count.clone().clamp_max(1.0);
        let mean = (rows.clone() * m4.clone()).sum_dim(2).reshape([b, n, x])
            / count.clamp_min(1.0).expand([b, n, x]);
        let max = (rows + (m4.sub_scalar(1.0)).mul_scalar(10.0))
            .max_dim(2)
            .reshape([b, n, x])
            * active.expand([b, n, x]);
        Tensor::cat(vec![mean, max], 2)
    }

    /// The action rows `[B, N, X]` of weights `[B, N, K]` over rows.
    fn act(rows: Tensor<4>, weights: Tensor<3>) -> Tensor<3> {
        let [b, n, k, x] = rows.dims();
        weights
            .reshape([b, n, 1, k])
            .matmul(rows)
            .reshape([b, n, x])
    }

    fn q(critic: &Net, observed: Tensor<3>, actions: Tensor<3>) -> Tensor<1> {
        let [b, n, _] = observed.dims();
        let input =
            Tensor::cat(vec![observed, actions], 2).reshape([b, n * CRITIC_FEATURES_PER_AGENT]);
        critic.forward(input).reshape([b])
    }

    fn one_hot_best(scores: &[f32], b: usize, n: usize) -> Vec<f32> {
        let mut out = vec![0.0; b * n * K];
        for g in 0..b * n {
            let row = &scores[g * K..(g + 1) * K];
            if row.iter().all(|s| *s <= PAD * 0.5) {
                continue;
            }
            out[g * K + crate::team::best(row)] = 1.0;
        }
        out
    }

    /// Q of the batch's taken actions by the online critic (for the
    /// critic-quality figures).
    pub fn q_taken(&self, batch: &Batch) -> Vec<f32> {
        let (b, n) = (batch.size, batch.agents);
        let d = &self.device;
        let rows: Tensor<4> = tensor(batch.rows.clone(), [b, n, K, X], d);
        let mask: Tensor<3> = tensor(batch.mask.clone(), [b, n, K], d);
        let chosen: Tensor<3> = tensor(batch.chosen.clone(), [b, n, K], d);
        let observed = Self::observe(rows.clone(), mask);
        values(Self::q(&self.critic, observed, Self::act(rows, chosen)).detach())
    }

    /// One update of the critic and, with `update_actor`, of the actor;
    /// then the targets follow.
    pub fn update(&mut self, batch: &Batch, update_actor: bool) -> Losses {
        let (b, n) = (batch.size, batch.agents);
        let d = &self.device;
        let rows: Tensor<4> = tensor(batch.rows.clone(), [b, n, K, X], d);
        let mask: Tensor<3> = tensor(batch.mask.clone(), [b, n, K], d);
        let chosen: Tensor<3> = tensor(batch.chosen.clone(), [b, n, K], d);
        let rewards: Tensor<1> = tensor(batch.rewards.clone(), [b], d);
        let discount: Tensor<1> = tensor(batch.discount.clone(), [b], d);
        let next_rows: Tensor<4> = tensor(batch.next_rows.clone(), [b, n, K, X], d);
        let next_mask: Tensor<3> = tensor(batch.next_mask.clone(), [b, n, K], d);

        // Critic.
        let next_scores = values(Self::scores(
            &self.target_actor,
            next_rows.clone(),
            next_mask.clone(),
        ));
        let next_choice: Tensor<3> = tensor(Self::one_hot_best(&next_scores, b, n), [b, n, K], d);
        let next_q = Self::q(
            &self.target_critic,
            Self::observe(next_rows.clone(), next_mask),
            Self::act(next_rows, next_choice),
        )
        .detach();
        let target = (rewards + discount * next_q).detach();
        let observed = Self::observe(rows.clone(), mask.clone()).detach();
        let taken = Self::act(rows.clone(), chosen).detach();
        let q = Self::q(&self.critic, observed.clone(), taken.clone());
        let q_mean = q.clone().mean().into_scalar::<f32>();
        let critic_loss = (q - target).square().mean();
        let critic_value = critic_loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(critic_loss.backward(), &self.critic);
        let critic = std::mem::replace(&mut self.critic, Net { layers: Vec::new() });
        self.critic = self
            .critic_optimizer
            .step(self.hyper.critic_lr, critic, grads);

        // Actor.
        let mut actor_value = f32::NAN;
        if update_actor {
            let q_rows = self.candidate_q(observed, taken, rows.clone());
            let actor_loss = self.actor_loss(batch, rows, mask, q_rows);
            actor_value = actor_loss.clone().into_scalar::<f32>();
            let grads = GradientsParams::from_grads(actor_loss.backward(), &self.actor);
            let actor = std::mem::replace(&mut self.actor, Net { layers: Vec::new() });
            self.actor = self.actor_optimizer.step(self.hyper.actor_lr, actor, grads);
        }

        self.target_critic = self.target_critic.soft_update(&self.critic, self.hyper.tau);
        if update_actor {
            self.target_actor = self.target_actor.soft_update(&self.actor, self.hyper.tau);
        }
        Losses {
            critic: critic_value,
            actor: actor_value,
            q: q_mean,
        }
    }

    /// Q(s, u_-i, row_ik) `[B, N, K]` for every vehicle i and candidate k,
    /// the others' actions as taken, outside the gradient graph. The first
    /// layer is linear in each vehicle's action row, so only vehicle i's
    /// slice of it is recomputed per candidate: z_ik = z + (row_ik - a_i)
    /// W_a_i.
    fn candidate_q(&self, observed: Tensor<3>, taken: Tensor<3>, rows: Tensor<4>) -> Tensor<3> {
        let [b, n, k, x] = rows.dims();
        let Some((first, rest)) = self.critic.layers.split_first() else {
            return Tensor::zeros([b, n, k], &self.device);
        };
        let w = first.w.val().detach();
        let hidden = w.dims()[1];
        let input = Tensor::cat(vec![observed, taken.clone()], 2)
            .reshape([b, n * CRITIC_FEATURES_PER_AGENT]);
        let z = input.matmul(w.clone()) + first.b.val().detach().unsqueeze::<2>();
        let w_a: Tensor<3> = Tensor::stack(
            (0..n)
                .map(|i| {
                    w.clone()
                        .narrow(0, i * CRITIC_FEATURES_PER_AGENT + 2 * X, X)
                })
                .collect(),
            0,
        );
        // [N, B*K, X] x [N, X, H] -> [N, B*K, H].
        let by_agent = rows.swap_dims(0, 1).reshape([n, b * k, x]);
        let delta = by_agent.matmul(w_a.clone()).reshape([n, b, k, hidden]);
        let own = taken.swap_dims(0, 1).matmul(w_a).reshape([n, b, 1, hidden]);
        let z4 = z.reshape([1, b, 1, hidden]).expand([n, b, k, hidden]);
        let pre = z4 + delta - own.expand([n, b, k, hidden]);
        let mut h = relu(pre).swap_dims(0, 1).reshape([b * n * k, hidden]);
        let count = rest.len();
        for (i, l) in rest.iter().enumerate() {
            h = h.matmul(l.w.val().detach()) + l.b.val().detach().unsqueeze::<2>();
            if i + 1 < count {
                h = relu(h);
            }
        }
        h.reshape([b, n, k])
    }

    /// The actor's loss on a batch, given every candidate's Q.
    fn actor_loss(
        &self,
        batch: &Batch,
        rows: Tensor<4>,
        mask: Tensor<3>,
        q_rows: Tensor<3>,
    ) -> Tensor<1> {
        let (b, n) = (batch.size, batch.agents);
        let d = &self.device;
        let active: Tensor<2> = tensor(batch.active.clone(), [b, n], d);
        let label: Tensor<3> = tensor(batch.label.clone(), [b, n, K], d);
        let labelled: Tensor<2> = tensor(batch.labelled.clone(), [b, n], d);
        let scores = Self::scores(&self.actor, rows, mask.clone());
        let log_pi = log_softmax(scores.clone(), 2);
        let pi = log_pi.clone().exp();
        let expected_q = (pi.clone() * q_rows.detach()).sum_dim(2).reshape([b, n]);
        let entropy = (pi * log_pi.clone() * mask.clone())
            .sum_dim(2)
            .reshape([b, n])
            .neg();
        let weight = active.clone().sum().add_scalar(1e-6);
        let policy =
            ((expected_q + entropy.mul_scalar(self.hyper.entropy)) * active).sum() / weight;
        let cross = (label * log_pi).sum_dim(2).reshape([b, n]).neg();
        let labels = labelled.clone().sum().add_scalar(1e-6);
        let imitation = (cross * labelled).sum() / labels;
        let valid = mask.clone().sum().add_scalar(1e-6);
        let penalty = (scores * mask).square().sum() / valid;
        policy.neg()
            + imitation.mul_scalar(self.hyper.imitation)
            + penalty.mul_scalar(self.hyper.score_penalty)
    }

    /// The optimizers' states, for a checkpoint.
    pub fn optimizer_bytes(&self) -> Result<[Vec<u8>; 2], StateError> {
        let state = |which: &'static str| {
            move |source: burn::store::RecordError| StateError::Optimizer { which, source }
        };
        let a = self.actor_optimizer.into_bytes().map_err(state("actor"))?;
        let c = self
            .critic_optimizer
            .into_bytes()
            .map_err(state("critic"))?;
        Ok([a.to_vec(), c.to_vec()])
    }

    /// Restores networks and optimizer states from a checkpoint's parts.
    pub fn restore(
        &mut self,
        nets: &[Vec<Vec<f32>>; 4],
        optimizers: &[Vec<u8>; 2],
    ) -> Result<(), StateError> {
        let shape = |network: &'static str| move || StateError::Shape { network };
        self.actor = self
            .actor
            .with_values(&nets[0], true)
            .ok_or_else(shape("actor"))?;
        self.critic = self
            .critic
            .with_values(&nets[1], true)
            .ok_or_else(shape("critic"))?;
        self.target_actor = self
            .target_actor
            .with_values(&nets[2], false)
            .ok_or_else(shape("target actor"))?;
        self.target_critic = self
            .target_critic
            .with_values(&nets[3], false)
            .ok_or_else(shape("target critic"))?;
        let load = |opt: ModuleOptimizer, bytes: &[u8], which: &'static str| {
            opt.from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes.to_vec()))
                .map_err(|source| StateError::Optimizer { which, source })
        };
        let actor_opt = std::mem::replace(&mut self.actor_optimizer, adam());
        self.actor_optimizer = load(actor_opt, &optimizers[0], "actor")?;
        let critic_opt = std::mem::replace(&mut self.critic_optimizer, adam());
        self.critic_optimizer = load(critic_opt, &optimizers[1], "critic")?;
        Ok(())
    }

    /// The networks' values: actor, critic, target actor, target critic.
    pub fn nets(&self) -> [Vec<Vec<f32>>; 4] {
        [
            self.actor.flat(),
            self.critic.flat(),
            self.target_actor.flat(),
            self.target_critic.flat(),
        ]
    }
}

/// Random draws for the learner's batches and noise, from a per-round seed.
pub fn round_rng(seed: u64, round: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ round)
}
