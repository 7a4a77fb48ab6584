//! A small float MLP with hand-written gradients and Adam, for the imitation
//! fits only (a candidate scorer trained with a softmax over candidates).
//! Reinforcement learning uses a gradient library instead; this stays tiny
//! and is gradient-checked by a test.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use crate::tflite::Dense;

/// Adam state of one parameter vector.
///
/// The trainer's other fits use burn's `AdamConfig`; this one stays
/// because the imitation and DAgger fits work on plain `Vec<f32>` layers
/// with hand-written gradients, and burn's Adam computes the same update
/// in another order (the bias corrections folded into one factor, epsilon
/// scaled by `sqrt(1 - beta2^t)`) and with another default epsilon (1e-5,
/// here 1e-8): with it the fitted weights, and so the shipped imitation and
/// warm-start actors, would no longer be bit for bit the same.
#[derive(Clone, Debug)]
struct Moments {
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Moments {
    fn new(n: usize) -> Self {
        Self {
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32, t: i32) {
        let (b1, b2, eps) = (0.9f32, 0.999f32, 1e-8f32);
        let c1 = 1.0 - b1.powi(t);
        let c2 = 1.0 - b2.powi(t);
        for i in 0..params.len() {
            self.m[i] = b1 * self.m[i] + (1.0 - b1) * grads[i];
            self.v[i] = b2 * self.v[i] + (1.0 - b2) * grads[i] * grads[i];
            params[i] -= lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + eps);
        }
    }
}

/// Weight of the centring term of [`Mlp::choice_loss`]: small beside the
/// cross-entropy once the scores are centred, large against a level of tens.
pub const CENTRE_WEIGHT: f32 = 0.01;

/// An MLP of [`Dense`] layers (ReLU on all but the last) with Adam.
#[derive(Clone, Debug)]
pub struct Mlp {
    /// The layers.
    pub layers: Vec<Dense>,
    moments: Vec<(Moments, Moments)>,
    steps: i32,
}

/// Gradients of every layer: (weights, bias).
pub type Gradients = Vec<(Vec<f32>, Vec<f32>)>;

impl Mlp {
    /// Glorot-uniform weights and zero biases from `seed`; `sizes` are the
    /// widths from input to output.
    pub fn new(sizes: &[usize], seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut uniform = move |limit: f32| {
            let u = sim_host::draws::uniform_unit(&mut rng);
            (2.0 * u - 1.0) * limit
        };
        let layers: Vec<Dense> = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let limit = (6.0 / (w[0] + w[1]) as f32).sqrt();
                Dense {
                    inputs: w[0],
                    outputs: w[1],
                    weights: (0..w[0] * w[1]).map(|_| uniform(limit)).collect(),
                    bias: vec![0.0; w[1]],
                    relu: i + 2 < sizes.len(),
                }
            })
            .collect();
        let moments = layers
            .iter()
            .map(|l| (Moments::new(l.weights.len()), Moments::new(l.bias.len())))
            .collect();
        Self {
            layers,
            moments,
            steps: 0,
        }
    }

    /// Activations of every layer for one row (input first).
    fn activations(&self, x: &[f32]) -> Vec<Vec<f32>> {
        let mut out = vec![x.to_vec()];
        for l in &self.layers {
            let next = l.forward(out.last().map_or(&[][..], Vec::as_slice));
            out.push(next);
        }
        out
    }

    /// The scalar output for one row.
    pub fn score(&self, x: &[f32]) -> f32 {
        self.activations(x)
            .last()
            .and_then(|a| a.first().copied())
            .unwrap_or(0.0)
    }

    /// Zero gradients shaped like the parameters.
    pub fn zero_gradients(&self) -> Gradients {
        self.layers
            .iter()
            .map(|l| (vec![0.0; l.weights.len()], vec![0.0; l.bias.len()]))
            .collect()
    }

    /// Adds d(loss)/d(params) for one row whose output gradient is `upstream`.
    fn backward(&self, x: &[f32], upstream: f32, grads: &mut Gradients) {
        let acts = self.activations(x);
        let mut delta = vec![upstream];
        for (i, l) in self.layers.iter().enumerate().rev() {
            let input = &acts[i];
            let output = &acts[i + 1];
            if l.relu {
                for (d, y) in delta.iter_mut().zip(output) {
                    if *y <= 0.0 {
                        *d = 0.0;
                    }
                }
            }
            let (gw, gb) = &mut grads[i];
            let mut next = vec![0.0; l.inputs];
            for o in 0..l.outputs {
                gb[o] += delta[o];
                for j in 0..l.inputs {
                    gw[o * l.inputs + j] += delta[o] * input[j];
                    next[j] += delta[o] * l.weights[o * l.inputs + j];
                }
            }
            delta = next;
        }
    }

    /// Softmax cross-entropy of choosing `label` among `rows` (one score per
    /// row), plus [`CENTRE_WEIGHT`] times the square of the rows' mean score;
    /// adds its gradient to `grads` and returns the loss.
    ///
    /// The cross-entropy does not care where a decision's scores lie, only
    /// how far apart; left free, their level drifts with the state (the
    /// share of the episode left, the known incidents) and the int8 output,
    /// one range for every state, must cover all levels and loses the
    /// resolution that tells the best candidates apart. The centring term
    /// holds each decision's scores around 0 and leaves its choice alone.
    pub fn choice_loss(&self, rows: &[Vec<f32>], label: usize, grads: &mut Gradients) -> f32 {
        let scores: Vec<f32> = rows.iter().map(|r| self.score(r)).collect();
        let max = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let exp: Vec<f32> = scores.iter().map(|s| (s - max).exp()).collect();
        let total: f32 = exp.iter().sum();
        let count = rows.len().max(1) as f32;
        let mean = scores.iter().sum::<f32>() / count;
        let centring = 2.0 * CENTRE_WEIGHT * mean / count;
        for (k, row) in rows.iter().enumerate() {
            let p = exp[k] / total;
            let target = if k == label { 1.0 } else { 0.0 };
            self.backward(row, p - target + centring, grads);
        }
        -(exp[label] / total).ln() + CENTRE_WEIGHT * mean * mean
    }

    /// Shrinks every weight (not the biases) by the factor `1 - rate`
    /// (decoupled weight decay, as AdamW applies it).
    pub fn decay(&mut self, rate: f32) {
        for layer in &mut self.layers {
            layer.weights.iter_mut().for_each(|w| *w -= rate * *w);
        }
    }

    /// One Adam step with gradients averaged over `count` samples.
    pub fn apply(&mut self, grads: &Gradients, count: usize, lr: f32) {
        self.steps += 1;
        let scale = 1.0 / count.max(1) as f32;
        for ((layer, (mw, mb)), (gw, gb)) in self
            .layers
            .iter_mut()
            .zip(self.moments.iter_mut())
            .zip(grads)
        {
            let gw: Vec<f32> = gw.iter().map(|g| g * scale).collect();
            let gb: Vec<f32> = gb.iter().map(|g| g * scale).collect();
            mw.step(&mut layer.weights, &gw, lr, self.steps);
            mb.step(&mut layer.bias, &gb, lr, self.steps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradients_match_finite_differences() {
        let mlp = Mlp::new(&[3, 5, 4, 1], 3);
        let rows = vec![
            vec![0.3, -0.2, 0.9],
            vec![0.5, 0.1, -0.4],
            vec![-0.7, 0.8, 0.2],
        ];
        let mut grads = mlp.zero_gradients();
        mlp.choice_loss(&rows, 1, &mut grads);
        let mut worst = 0.0f32;
        for (layer, (analytic, _)) in grads.iter().enumerate() {
            for (i, grad) in analytic.iter().enumerate() {
                let eps = 1e-3;
                let mut plus = mlp.clone();
                plus.layers[layer].weights[i] += eps;
                let mut minus = mlp.clone();
                minus.layers[layer].weights[i] -= eps;
                let mut scratch = mlp.zero_gradients();
                let numeric = (plus.choice_loss(&rows, 1, &mut scratch)
                    - minus.choice_loss(&rows, 1, &mut scratch))
                    / (2.0 * eps);
                worst = worst.max((numeric - grad).abs());
            }
        }
        assert!(worst < 2e-3, "worst gradient error {worst}");
    }

    #[test]
    fn training_learns_a_simple_choice() {
        // Pick the row with the largest first feature.
        let mut mlp = Mlp::new(&[2, 8, 1], 1);
        let samples: Vec<(Vec<Vec<f32>>, usize)> = (0..64)
            .map(|i| {
                let rows: Vec<Vec<f32>> = (0..4)
                    .map(|k| vec![((i * 7 + k * 3) % 11) as f32 / 11.0, 0.5])
                    .collect();
                let label = (0..4)
                    .max_by(|a, b| rows[*a][0].total_cmp(&rows[*b][0]))
                    .unwrap_or(0);
                (rows, label)
            })
            .collect();
        let loss = |mlp: &Mlp| {
            let mut g = mlp.zero_gradients();
            samples
                .iter()
                .map(|(r, l)| mlp.choice_loss(r, *l, &mut g))
                .sum::<f32>()
                / samples.len() as f32
        };
        let before = loss(&mlp);
        for _ in 0..200 {
            let mut g = mlp.zero_gradients();
            for (rows, label) in &samples {
                mlp.choice_loss(rows, *label, &mut g);
            }
            mlp.apply(&g, samples.len(), 0.02);
        }
        let after = loss(&mlp);
        assert!(after < before * 0.5, "loss {before} -> {after}");
    }
}
