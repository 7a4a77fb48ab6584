//! A trained actor as a simulator policy: the runtime prepares each
//! vehicle's step and the actor (float, or int8 as the runtime computes it)
//! picks the candidate with the best score.

use runtime::decision::Prediction;
use runtime::weights::GruWeights;
use runtime::world::Action;
use sim_host::observation::Observation;
use sim_host::policy::Policy;

use crate::team::{Row, Team, best};
use crate::tflite::{Dense, QuantizedMlp, forward};

/// How candidates are scored.
#[derive(Clone, Debug)]
pub enum Scorer {
    /// The float network, as trained.
    Float(Vec<Dense>),
    /// The int8 network of a TFLite file, with integer accumulation (the
    /// reference the compiled runtime actor is tested against).
    Int8(QuantizedMlp),
}

impl Scorer {
    /// The score of every row.
    pub fn scores(&self, rows: &[Row]) -> Vec<f32> {
        match self {
            Scorer::Float(layers) => float_scores(layers, rows),
            Scorer::Int8(model) => rows.iter().map(|r| first(&model.evaluate(r))).collect(),
        }
    }
}

fn first(outputs: &[f32]) -> f32 {
    outputs.first().copied().unwrap_or(f32::NEG_INFINITY)
}

/// The float actor's score of every row (training rollouts use it too).
pub fn float_scores(actor: &[Dense], rows: &[Row]) -> Vec<f32> {
    rows.iter().map(|r| first(&forward(actor, r))).collect()
}

/// Every vehicle runs the runtime's preparation and `scorer`.
pub struct ActorPolicy {
    name: &'static str,
    scorer: Scorer,
    weights: GruWeights,
    prediction: Prediction,
    truth: Vec<f32>,
    team: Option<Team>,
}

impl ActorPolicy {
    /// A policy named `name` (as the result tables print it).
    pub fn new(
        name: &'static str,
        scorer: Scorer,
        weights: GruWeights,
        prediction: Prediction,
    ) -> Self {
        Self {
            name,
            scorer,
            weights,
            prediction,
            truth: Vec::new(),
            team: None,
        }
    }
}

impl Policy for ActorPolicy {
    fn name(&self) -> &'static str {
        self.name
    }

    fn reset(&mut self, _seed: u64) {
        self.team = None;
    }

    fn true_prediction(&self) -> bool {
        self.prediction == Prediction::Given
    }

    fn give_true_prediction(&mut self, p: &[f32]) {
        self.truth.clear();
        self.truth.extend_from_slice(p);
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        let (weights, prediction) = (&self.weights, self.prediction);
        let team = self
            .team
            .get_or_insert_with(|| Team::new(observation, weights, prediction));
        if prediction == Prediction::Given {
            team.give_prediction(&self.truth);
        }
        let scorer = &self.scorer;
        team.decide(observation, actions, &mut |_, rows, _| {
            best(&scorer.scores(rows))
        });
    }
}
