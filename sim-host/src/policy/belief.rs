//! The team's belief about incidents it has not seen, behind
//! `assignment-guard`: the runtime's [`runtime::belief::Belief`] (one model
//! of risk for the planner and the vehicles), fed with the team's exact
//! record of what it saw.

use runtime::belief::{Prior, View};

use crate::link::{incident_sites, initial_incidents};
use crate::observation::Observation;

/// The belief of one episode.
#[derive(Clone, Debug, Default)]
pub(crate) struct Belief {
    belief: Box<runtime::belief::Belief>,
}

impl Belief {
    /// Brings the belief to the observation's step (a step earlier than the
    /// last one starts a new episode).
    pub fn update(&mut self, observation: &Observation<'_>) {
        let sites = incident_sites(observation.scenario);
        let prior = Prior {
            sites: &sites,
            count: initial_incidents(observation),
        };
        self.belief.update(&view(observation), prior);
    }

    /// Probability that node i burns unseen.
    pub fn hidden(&self, i: usize) -> f32 {
        self.belief.hidden(i)
    }

    /// Per node, the chance to burn within `horizon` steps, with
    /// `rescuers(node)` vehicles on each known incident.
    pub fn risk(
        &self,
        observation: &Observation<'_>,
        horizon: u16,
        rescuers: impl Fn(runtime::world::NodeId) -> u16,
    ) -> Vec<f32> {
        let mut risk = vec![0.0; observation.view.len()];
        self.belief
            .risk(&view(observation), horizon, rescuers, &mut risk);
        risk
    }
}

/// The team's view as the belief reads it.
fn view<'a>(observation: &'a Observation<'a>) -> View<'a> {
    View {
        site: &observation.scenario.site,
        incident: &observation.scenario.incident,
        nodes: observation.view,
        seen_at: observation.last_seen,
        t: observation.t,
    }
}
