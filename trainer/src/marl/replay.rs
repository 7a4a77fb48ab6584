//! The replay buffer: a ring of transitions in flat arrays, so a sampled
//! batch goes to tensors without reshaping, and the whole buffer goes into a
//! checkpoint as it is.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::Rng;
use runtime::candidates::{ACTOR_FEATURES, MAX_CANDIDATES};
use serde::{Deserialize, Serialize};

use super::rollout::Transition;
use crate::team::Choice;

const K: usize = MAX_CANDIDATES;
const X: usize = ACTOR_FEATURES;

/// A ring of at most `capacity` transitions of a team of `agents`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    agents: usize,
    capacity: usize,
    len: usize,
    next: usize,
    /// `[capacity][agents][K][X]` candidate rows at t (zero past the count).
    rows: Vec<f32>,
    /// `[capacity][agents]` candidates at t (0: the vehicle had no choice).
    counts: Vec<u8>,
    /// `[capacity][agents]` chosen candidate.
    chosen: Vec<u8>,
    /// `[capacity][agents]` the teacher's candidate ([`NO_LABEL`]: none).
    labels: Vec<u8>,
    /// `[capacity]` team reward.
    rewards: Vec<f32>,
    /// `[capacity][agents][K][X]` candidate rows at t+1.
    next_rows: Vec<f32>,
    /// `[capacity][agents]` candidates at t+1.
    next_counts: Vec<u8>,
    /// `[capacity]` discount of the bootstrap value (0: the episode ended).
    discounts: Vec<f32>,
    /// `[capacity]` discounted return to the end of the episode.
    to_go: Vec<f32>,
}

/// A vehicle's label when the teacher's choice was not a candidate.
const NO_LABEL: u8 = u8::MAX;

/// A sampled batch, flat, in the layouts the learner's tensors take.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// Transitions in the batch.
    pub size: usize,
    /// Vehicles.
    pub agents: usize,
    /// `[B][N][K][X]`.
    pub rows: Vec<f32>,
    /// `[B][N][K]`: 1 for a real candidate.
    pub mask: Vec<f32>,
    /// `[B][N][K]`: one-hot of the choice (all zero without a choice).
    pub chosen: Vec<f32>,
    /// `[B][N]`: 1 if the vehicle had a choice.
    pub active: Vec<f32>,
    /// `[B][N][K]`: one-hot of the teacher's choice (all zero without one).
    pub label: Vec<f32>,
    /// `[B][N]`: 1 if the vehicle has a teacher's label.
    pub labelled: Vec<f32>,
    /// `[B]`.
    pub rewards: Vec<f32>,
    /// `[B][N][K][X]`.
    pub next_rows: Vec<f32>,
    /// `[B][N][K]`.
    pub next_mask: Vec<f32>,
    /// `[B]`: discount of the bootstrap value (0 at the end of the
    /// episode).
    pub discount: Vec<f32>,
    /// `[B]`: discounted return to the end of the episode.
    pub return_to_go: Vec<f32>,
}

impl Replay {
    /// An empty buffer.
    pub fn new(agents: usize, capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            agents,
            capacity,
            len: 0,
            next: 0,
            rows: vec![0.0; capacity * agents * K * X],
            counts: vec![0; capacity * agents],
            chosen: vec![0; capacity * agents],
            labels: vec![NO_LABEL; capacity * agents],
            rewards: vec![0.0; capacity],
            next_rows: vec![0.0; capacity * agents * K * X],
            next_counts: vec![0; capacity * agents],
            discounts: vec![0.0; capacity],
            to_go: vec![0.0; capacity],
        }
    }

    /// Whether the buffer is laid out as [`Replay::new`] lays one out for
    /// `agents` vehicles and `capacity` transitions, at this build's
    /// candidates per vehicle and features per row, and holds only what
    /// [`Replay::push`] writes (counts at most the candidates, a choice
    /// and a label within the count): a buffer read back from a checkpoint
    /// is used only then.
    pub fn fits(&self, agents: usize, capacity: usize) -> bool {
        let capacity = capacity.max(1);
        let (slots, rows) = (capacity * agents, capacity * agents * K * X);
        let counts = || self.counts.iter();
        self.agents == agents
            && self.capacity == capacity
            && self.len <= capacity
            && self.next < capacity
            && self.rows.len() == rows
            && self.next_rows.len() == rows
            && [&self.counts, &self.chosen, &self.labels, &self.next_counts]
                .iter()
                .all(|v| v.len() == slots)
            && [&self.rewards, &self.discounts, &self.to_go]
                .iter()
                .all(|v| v.len() == capacity)
            && counts()
                .chain(&self.next_counts)
                .all(|n| usize::from(*n) <= K)
            // A vehicle without candidates has choice 0 (push's clamp).
            && counts()
                .zip(&self.chosen)
                .all(|(n, c)| c < n || *c == 0)
            && counts()
                .zip(&self.labels)
                .all(|(n, l)| l < n || *l == NO_LABEL)
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn write(rows: &mut [f32], counts: &mut [u8], choices: &[Choice]) {
        rows.iter_mut().for_each(|v| *v = 0.0);
        for (a, count) in counts.iter_mut().enumerate() {
            let choice = choices.get(a);
            let n = choice.map_or(0, |c| c.rows.len().min(K));
            *count = n as u8;
            if let Some(c) = choice {
                for (k, row) in c.rows.iter().take(K).enumerate() {
                    let at = (a * K + k) * X;
                    rows[at..at + X].copy_from_slice(row);
                }
            }
        }
    }

    /// Adds a transition, replacing the oldest when full.
    pub fn push(&mut self, t: &Transition) {
        let i = self.next;
        let (n, span) = (self.agents, self.agents * K * X);
        Self::write(
            &mut self.rows[i * span..(i + 1) * span],
            &mut self.counts[i * n..(i + 1) * n],
            &t.choices,
        );
        for a in 0..n {
            let count = usize::from(self.counts[i * n + a]);
            let chosen = t.choices.get(a).map_or(0, |c| c.chosen);
            self.chosen[i * n + a] = chosen.min(count.saturating_sub(1)) as u8;
            let label = t
                .choices
                .get(a)
                .and_then(|c| c.label)
                .filter(|l| *l < count);
            self.labels[i * n + a] = label.map_or(NO_LABEL, |l| l as u8);
        }
        self.rewards[i] = t.reward;
        Self::write(
            &mut self.next_rows[i * span..(i + 1) * span],
            &mut self.next_counts[i * n..(i + 1) * n],
            &t.next,
        );
        self.discounts[i] = t.discount;
        self.to_go[i] = t.return_to_go;
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// `size` transitions drawn uniformly (with replacement).
    pub fn sample(&self, size: usize, rng: &mut ChaCha8Rng) -> Batch {
        let picks: Vec<usize> = (0..size)
            .map(|_| (rng.next_u64() % self.len.max(1) as u64) as usize)
            .collect();
        self.gather(&picks)
    }

    /// Every transition held, oldest slot first.
    pub fn everything(&self) -> Batch {
        self.gather(&(0..self.len).collect::<Vec<_>>())
    }

    /// The batch of the transitions in slots `picks`.
    fn gather(&self, picks: &[usize]) -> Batch {
        let size = picks.len();
        let (n, span) = (self.agents, self.agents * K * X);
        let mut b = Batch {
            size,
            agents: n,
            rows: Vec::with_capacity(size * span),
            mask: vec![0.0; size * n * K],
            chosen: vec![0.0; size * n * K],
            active: vec![0.0; size * n],
            label: vec![0.0; size * n * K],
            labelled: vec![0.0; size * n],
            rewards: Vec::with_capacity(size),
            next_rows: Vec::with_capacity(size * span),
            next_mask: vec![0.0; size * n * K],
            discount: Vec::with_capacity(size),
            return_to_go: Vec::with_capacity(size),
        };
        for (j, &i) in picks.iter().enumerate() {
            b.rows
                .extend_from_slice(&self.rows[i * span..(i + 1) * span]);
            b.next_rows
                .extend_from_slice(&self.next_rows[i * span..(i + 1) * span]);
            b.rewards.push(self.rewards[i]);
            b.discount.push(self.discounts[i]);
            b.return_to_go.push(self.to_go[i]);
            for a in 0..n {
                let count = usize::from(self.counts[i * n + a]);
                let next_count = usize::from(self.next_counts[i * n + a]);
                let at = (j * n + a) * K;
                b.mask[at..at + count].iter_mut().for_each(|m| *m = 1.0);
                b.next_mask[at..at + next_count]
                    .iter_mut()
                    .for_each(|m| *m = 1.0);
                if count > 0 {
                    b.active[j * n + a] = 1.0;
                    b.chosen[at + usize::from(self.chosen[i * n + a])] = 1.0;
                }
                let label = self.labels[i * n + a];
                if label != NO_LABEL {
                    b.labelled[j * n + a] = 1.0;
                    b.label[at + usize::from(label)] = 1.0;
                }
            }
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::SeedableRng;

    fn choice(count: usize, chosen: usize, value: f32) -> Choice {
        Choice {
            rows: (0..count).map(|k| [value + k as f32; X]).collect(),
            chosen,
            label: (count > 0).then_some(0),
        }
    }

    #[test]
    fn a_sampled_transition_is_the_one_pushed() {
        let mut replay = Replay::new(2, 3);
        let t = Transition {
            choices: vec![choice(3, 2, 1.0), Choice::default()],
            reward: 0.5,
            next: vec![choice(1, 0, 7.0), choice(2, 1, 9.0)],
            discount: 0.0,
            return_to_go: 2.0,
        };
        replay.push(&t);
        let b = replay.sample(1, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(b.rows[0], 1.0);
        assert_eq!(b.rows[2 * X], 3.0);
        assert_eq!(b.rows[3 * X], 0.0);
        assert_eq!(&b.mask[..K][..4], &[1.0, 1.0, 1.0, 0.0]);
        assert_eq!(b.chosen[2], 1.0);
        assert_eq!(b.active, vec![1.0, 0.0]);
        assert_eq!(b.rewards, vec![0.5]);
        assert_eq!(b.discount, vec![0.0]);
        assert_eq!(b.return_to_go, vec![2.0]);
        assert_eq!(b.labelled, vec![1.0, 0.0]);
        assert_eq!(&b.label[..3], &[1.0, 0.0, 0.0]);
        assert_eq!(b.next_rows[K * X + X], 10.0);
        assert_eq!(b.next_mask[K..K + 3], [1.0, 1.0, 0.0]);
    }

    /// A buffer fits the run it was made for, and not one of other
    /// vehicles or capacity, nor one holding more candidates than the
    /// runtime's (a checkpoint of a longer candidate list).
    #[test]
    fn a_buffer_fits_only_its_own_layout() {
        let mut replay = Replay::new(2, 3);
        replay.push(&Transition {
            choices: vec![choice(3, 2, 1.0), Choice::default()],
            reward: 0.5,
            next: vec![choice(1, 0, 7.0), choice(2, 1, 9.0)],
            discount: 0.0,
            return_to_go: 2.0,
        });
        assert!(replay.fits(2, 3));
        assert!(!replay.fits(3, 3));
        assert!(!replay.fits(2, 4));
        let mut longer = replay.clone();
        longer.counts[0] = K as u8 + 1;
        assert!(!longer.fits(2, 3));
        let mut wider = replay.clone();
        wider.rows.extend([0.0; X]);
        assert!(!wider.fits(2, 3));
        let mut chosen = replay.clone();
        chosen.chosen[0] = 3;
        assert!(!chosen.fits(2, 3));
        let mut label = replay;
        label.labels[0] = 3;
        assert!(!label.fits(2, 3));
    }

    #[test]
    fn the_ring_keeps_the_newest() {
        let mut replay = Replay::new(1, 2);
        for r in 0..5 {
            replay.push(&Transition {
                choices: vec![choice(1, 0, 0.0)],
                reward: r as f32,
                next: vec![Choice::default()],
                discount: 0.9,
                return_to_go: 0.0,
            });
        }
        assert_eq!(replay.len(), 2);
        let b = replay.sample(64, &mut ChaCha8Rng::seed_from_u64(2));
        assert!(b.rewards.iter().all(|r| *r == 3.0 || *r == 4.0));
        assert!(b.rewards.contains(&3.0) && b.rewards.contains(&4.0));
    }
}
