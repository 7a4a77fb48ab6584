//! A team of on-vehicle runtimes whose actor is replaced by a chooser: the
//! runtime prepares each vehicle's step (checks, view, prediction, routes,
//! candidate rows) exactly as on a vehicle, and the trainer's network (or a
//! teacher) picks the candidate. Imitation, training and evaluation all
//! drive vehicles through this one type.

use std::sync::Arc;

use runtime::candidates::ACTOR_FEATURES;
use runtime::decision::{Options, Prediction, Runtime};
use runtime::message::{DecisionReason, VehicleOutput};
use runtime::mission::Mission;
use runtime::weights::GruWeights;
use runtime::world::Action;
use sim_host::link::{initial_incidents, mission, vehicle_input};
use sim_host::observation::Observation;

/// One candidate's feature row.
pub type Row = [f32; ACTOR_FEATURES];

/// What one vehicle saw and chose in one step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Choice {
    /// The candidate rows, nearest first; empty when the runtime gave its
    /// safe decision (delivering, invalid input) and the policy had no say.
    pub rows: Vec<Row>,
    /// Index of the chosen row (0 when `rows` is empty).
    pub chosen: usize,
    /// Index of the row a teacher chose in the same state (imitation and
    /// the learner's anchor), when a teacher was asked and its choice is a
    /// candidate.
    pub label: Option<usize>,
}

/// A chooser: `(vehicle, candidate rows, the actions they stand for)` to
/// the index of the chosen row.
pub type Chooser<'c> = dyn FnMut(usize, &[Row], &[Action]) -> usize + 'c;

/// The vehicles' runtimes for one episode.
pub struct Team {
    runtimes: Vec<Runtime<Arc<Mission>>>,
    last: Vec<Option<VehicleOutput>>,
}

impl Team {
    /// Runtimes for every vehicle of the episode `observation` belongs to.
    pub fn new(
        observation: &Observation<'_>,
        weights: &GruWeights,
        prediction: Prediction,
    ) -> Self {
        let plan = Arc::new(mission(
            observation.scenario,
            observation.assignments,
            initial_incidents(observation),
        ));
        let agents = observation.agents();
        let runtimes = (0..agents)
            .map(|v| {
                let options = Options {
                    prediction,
                    ..Options::deployed(v as u8)
                };
                Runtime::new(Arc::clone(&plan), weights.clone(), options)
            })
            .collect();
        Self {
            runtimes,
            last: vec![None; agents],
        }
    }

    /// Gives every vehicle this step's probabilities of an incident at t+1
    /// (used under [`Prediction::Given`]: the true P_j of the ladder's
    /// full-information rung). Call before [`Team::decide`].
    pub fn give_prediction(&mut self, p: &[f32]) {
        for runtime in &mut self.runtimes {
            runtime.give_prediction(p);
        }
    }

    /// One step: vehicles decide in id order (each sees the decisions of
    /// lower ids, as on the link); `choose(v, rows, actions)` picks vehicle
    /// `v`'s candidate from its rows and the actions they stand for. `actions` holds the current decisions on entry and the new
    /// ones on return.
    pub fn decide(
        &mut self,
        observation: &Observation<'_>,
        actions: &mut [Option<Action>],
        choose: &mut Chooser<'_>,
    ) -> Vec<Choice> {
        let mut choices = Vec::with_capacity(self.runtimes.len());
        let mut outputs = Vec::with_capacity(self.runtimes.len());
        for v in 0..self.runtimes.len() {
            let input = vehicle_input(observation, v, &self.last, actions);
            let output = match self.runtimes[v].prepare(&input) {
                Ok(prepared) => {
                    let rows: Vec<Row> = prepared.candidates.iter().map(|c| c.features).collect();
                    let targets: Vec<Action> =
                        prepared.candidates.iter().map(|c| c.action).collect();
                    let chosen = if rows.is_empty() {
                        0
                    } else {
                        choose(v, &rows, &targets).min(rows.len() - 1)
                    };
                    let decision = prepared.candidates.get(chosen).map(|c| c.action);
                    choices.push(Choice {
                        rows,
                        chosen,
                        label: None,
                    });
                    VehicleOutput {
                        t: input.t,
                        decision,
                        next: None,
                        reason: DecisionReason::Policy,
                        predicted: prepared.predicted,
                        changes: prepared.changes,
                    }
                }
                Err(safe) => {
                    choices.push(Choice::default());
                    safe
                }
            };
            if let Some(slot) = actions.get_mut(v) {
                *slot = output.decision;
            }
            outputs.push(Some(output));
        }
        self.last = outputs;
        choices
    }
}

/// Index of the best score, the first of equals (the runtime's rule).
pub fn best(scores: &[f32]) -> usize {
    let mut best = 0;
    for (k, s) in scores.iter().enumerate() {
        if *s > scores[best] {
            best = k;
        }
    }
    best
}
