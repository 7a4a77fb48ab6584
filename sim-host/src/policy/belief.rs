//! The team's belief about incidents it has not seen, from its own view and
//! the rules of the site (known in advance): the analytic prediction behind
//! `assignment-guard`.
//!
//! Per node it keeps the probability that an incident burns there unseen,
//! and that incident's expected severity. At the start every node where an
//! initial incident may be drawn holds K / (number of such nodes); each step
//! an unseen normal node catches fire from the incidents the team knows (at
//! their severity extrapolated since they were last seen) and from the
//! unseen ones (weighted by their probability), by the spread model of
//! Eq. Pj; a node seen this step is known and holds 0.

use runtime::world::{NodeId, NodeState};

use crate::episode::Observation;

/// The belief of one episode.
#[derive(Clone, Debug, Default)]
pub(crate) struct Belief {
    hidden: Vec<f64>,
    severity: Vec<f64>,
    t: Option<u16>,
}

impl Belief {
    /// Brings the belief to the observation's step (a step earlier than the
    /// last one starts a new episode).
    pub fn update(&mut self, observation: &Observation<'_>) {
        match self.t {
            Some(t) if t == observation.t => return,
            Some(t) if t < observation.t => {
                for _ in t..observation.t {
                    self.spread(observation);
                }
            }
            _ => self.start(observation),
        }
        for (i, seen) in observation.last_seen.iter().enumerate() {
            if *seen == observation.t {
                self.hidden[i] = 0.0;
            }
        }
        self.t = Some(observation.t);
    }

    /// Probability that node i burns unseen.
    pub fn hidden(&self, i: usize) -> f64 {
        self.hidden.get(i).copied().unwrap_or(0.0)
    }

    /// Expected severity of node i's unseen incident, if it has one.
    pub fn hidden_severity(&self, i: usize) -> f32 {
        self.severity.get(i).copied().unwrap_or(0.0) as f32
    }

    fn start(&mut self, observation: &Observation<'_>) {
        let scenario = observation.scenario;
        let n = observation.view.len();
        self.hidden = vec![0.0; n];
        self.severity = vec![f64::from(scenario.incident.initial_severity); n];
        let candidates = &scenario.incident_candidates;
        if !candidates.is_empty() {
            let prior = (observation.initial_incidents as f64 / candidates.len() as f64).min(1.0);
            for c in candidates {
                if let Some(h) = self.hidden.get_mut(c.index()) {
                    *h = prior;
                }
            }
        }
    }

    /// One step of unseen growth and spread.
    fn spread(&mut self, observation: &Observation<'_>) {
        let params = &observation.scenario.incident;
        let mut hazard = vec![0.0f64; self.hidden.len()];
        for i in observation.known_incidents() {
            if let Some(severity) = estimated_severity(observation, i) {
                add_hazard(observation, i, severity, 1.0, &mut hazard);
            }
        }
        for i in 0..self.hidden.len() {
            if self.hidden[i] > 0.0 {
                let source = NodeId(i as u16);
                add_hazard(
                    observation,
                    source,
                    self.severity[i] as f32,
                    self.hidden[i],
                    &mut hazard,
                );
            }
        }
        let f0 = f64::from(params.initial_severity);
        let growth = 1.0 + f64::from(params.growth);
        for (i, node) in observation.view.iter().enumerate() {
            if node.state != NodeState::Normal {
                self.hidden[i] = 0.0;
                continue;
            }
            // The unseen incident grows; past tau it has destroyed the node
            // and spreads no more.
            self.severity[i] *= growth;
            if self.severity[i] > f64::from(params.tau) {
                self.hidden[i] = 0.0;
                self.severity[i] = f0;
            }
            let caught = (1.0 - self.hidden[i]) * (1.0 - (-hazard[i]).exp());
            if caught > 0.0 {
                let total = self.hidden[i] + caught;
                self.severity[i] = (self.hidden[i] * self.severity[i] + caught * f0) / total;
                self.hidden[i] = total.min(1.0);
            }
        }
    }
}

/// Adds `weight` times the spread hazard -ln(1 - g_ij) of a source at node
/// `from` with `severity` to each of its G' out-neighbours j in `hazard`.
pub(crate) fn add_hazard(
    observation: &Observation<'_>,
    from: NodeId,
    severity: f32,
    weight: f64,
    hazard: &mut [f64],
) {
    let site = &observation.scenario.site;
    let params = &observation.scenario.incident;
    for &(to, coupling) in site.spread.out_edges(from) {
        let g = params.spread_probability(severity, coupling, site.flammability(to));
        if let Some(h) = hazard.get_mut(to.index()) {
            *h += weight * -(1.0 - f64::from(g)).max(1e-9).ln();
        }
    }
}

/// The severity of known incident `i` now: its last seen severity grown
/// (unfought) for the steps since it was seen, or `None` when that passes
/// tau (it has probably destroyed the node).
pub(crate) fn estimated_severity(observation: &Observation<'_>, i: NodeId) -> Option<f32> {
    let params = &observation.scenario.incident;
    let seen = observation
        .last_seen
        .get(i.index())
        .copied()?
        .min(observation.t);
    let age = i32::from(observation.t - seen);
    let severity = observation.view.get(i.index())?.severity * (1.0 + params.growth).powi(age);
    (severity <= params.tau).then_some(severity)
}
