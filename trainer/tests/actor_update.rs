//! The actor update on a bandit: one state, four candidates, the reward the
//! value of one feature of the chosen row. Started from large score gaps in
//! favour of the worst row, the exact-expectation update must move the
//! policy to the best row; the teacher's cross-entropy alone must move it
//! to the labelled row.

use runtime::actor::ACTOR_SIZES;
use runtime::candidates::{ACTOR_FEATURES, MAX_CANDIDATES};
use trainer::marl::learner::{Hyper, Learner, glorot};
use trainer::marl::policy::float_scores;
use trainer::marl::replay::Batch;
use trainer::team::{Row, best};
use trainer::tflite::Dense;

const K: usize = MAX_CANDIDATES;
const X: usize = ACTOR_FEATURES;
const ROWS: usize = 4;
/// The feature the reward reads.
const PAYOFF: usize = 0;

/// Four rows: features from a fixed pattern, the payoff feature set later.
fn rows() -> Vec<Row> {
    (0..ROWS)
        .map(|k| core::array::from_fn(|j| ((k * 7 + j * 3) % 11) as f32 / 10.0))
        .collect()
}

/// A Glorot actor blind to the payoff feature, its last layer scaled so
/// that its scores of `rows` span at least `gap`.
fn blind_actor(rows: &[Row], gap: f32) -> Vec<Dense> {
    let mut actor = glorot(&ACTOR_SIZES, 11);
    for o in 0..actor[0].outputs {
        actor[0].weights[o * X + PAYOFF] = 0.0;
    }
    let scores = float_scores(&actor, rows);
    let span = scores.iter().cloned().fold(f32::MIN, f32::max)
        - scores.iter().cloned().fold(f32::MAX, f32::min);
    let last = actor.len() - 1;
    let factor = gap / span.max(1e-6);
    actor[last].weights.iter_mut().for_each(|w| *w *= factor);
    actor[last].bias.iter_mut().for_each(|b| *b *= factor);
    actor
}

/// A batch of `size` plays of the bandit, each row chosen in turn, the
/// reward the chosen row's payoff; `label` marks one row as the teacher's.
fn batch(rows: &[Row], size: usize, label: Option<usize>) -> Batch {
    let mut b = Batch {
        size,
        agents: 1,
        rows: vec![0.0; size * K * X],
        mask: vec![0.0; size * K],
        chosen: vec![0.0; size * K],
        active: vec![1.0; size],
        label: vec![0.0; size * K],
        labelled: vec![0.0; size],
        rewards: Vec::new(),
        next_rows: vec![0.0; size * K * X],
        next_mask: vec![0.0; size * K],
        discount: vec![0.0; size],
        return_to_go: vec![0.0; size],
    };
    for j in 0..size {
        for (k, row) in rows.iter().enumerate() {
            b.rows[(j * K + k) * X..(j * K + k + 1) * X].copy_from_slice(row);
            b.mask[j * K + k] = 1.0;
        }
        let chosen = j % rows.len();
        b.chosen[j * K + chosen] = 1.0;
        b.rewards.push(rows[chosen][PAYOFF]);
        b.return_to_go[j] = rows[chosen][PAYOFF];
        if let Some(l) = label {
            b.label[j * K + l] = 1.0;
            b.labelled[j] = 1.0;
        }
    }
    b
}

fn hyper(imitation: f32) -> Hyper {
    Hyper {
        tau: 0.05,
        actor_lr: 3e-3,
        critic_lr: 3e-3,
        entropy: 0.01,
        imitation,
        score_penalty: 0.0,
    }
}

/// The rows with payoffs that make the initially best row the worst, and
/// the actor; returns (rows, actor, the initially preferred row, the row of
/// the highest payoff).
fn setup() -> (Vec<Row>, Vec<Dense>, usize, usize) {
    let mut rows = rows();
    let actor = blind_actor(&rows, 8.0);
    let scores = float_scores(&actor, &rows);
    let mut order: Vec<usize> = (0..ROWS).collect();
    order.sort_by(|a, b| scores[*b].total_cmp(&scores[*a]));
    // Payoff rises as the initial score falls: the preferred row pays least.
    for (rank, &k) in order.iter().enumerate() {
        rows[k][PAYOFF] = 0.2 + 0.25 * rank as f32;
    }
    let preferred = order[0];
    let right = order[ROWS - 1];
    (rows, actor, preferred, right)
}

#[test]
fn the_exact_expectation_update_moves_the_policy_to_the_best_row() {
    let (rows, actor, preferred, right) = setup();
    assert_eq!(best(&float_scores(&actor, &rows)), preferred);
    assert_ne!(preferred, right);
    let critic = glorot(&Learner::critic_sizes(1, 64), 5);
    let mut learner = Learner::new(&actor, &critic, hyper(0.0));
    let plays = batch(&rows, 64, None);
    for _ in 0..200 {
        learner.update(&plays, false);
    }
    // The critic has learnt the payoffs.
    let q = learner.q_taken(&plays);
    for (j, value) in q.iter().take(ROWS).enumerate() {
        let payoff = rows[j % ROWS][PAYOFF];
        assert!(
            (value - payoff).abs() < 0.05,
            "Q {value} for payoff {payoff}"
        );
    }
    for _ in 0..600 {
        learner.update(&plays, true);
    }
    let scores = float_scores(&learner.actor.to_dense(), &rows);
    assert_eq!(best(&scores), right, "scores {scores:?}");
}

#[test]
fn the_teachers_cross_entropy_moves_the_policy_to_the_label() {
    let (rows, actor, preferred, _) = setup();
    let label = (preferred + 1) % ROWS;
    let critic = glorot(&Learner::critic_sizes(1, 64), 5);
    // A critic that knows nothing (no critic-only updates) and a strong
    // anchor: the label wins.
    let mut learner = Learner::new(&actor, &critic, hyper(5.0));
    let plays = batch(&rows, 64, Some(label));
    for _ in 0..400 {
        learner.update(&plays, true);
    }
    let scores = float_scores(&learner.actor.to_dense(), &rows);
    assert_eq!(best(&scores), label, "scores {scores:?}");
}
