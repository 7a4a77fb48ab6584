//! The speculative lockstep's corrections in process: every vehicle of
//! each site decides each step from its input with the lower ids'
//! decisions guessed (their current actions), and, where a guess was
//! wrong, decides it again from the corrected input
//! (`Runtime::correct_into`); a second team decides the same steps in
//! sequence, as the simulator's lockstep does. Every answer that stands
//! is the sequential one, and so is every step after a correction.

use std::sync::Arc;

use runtime::decision::{Options, Runtime};
use runtime::message::VehicleOutput;
use runtime::mission::Mission;
use runtime::weights::GruWeights;
use runtime::world::Action;
use sim_host::Episode;
use sim_host::builtin::resolve;
use sim_host::link::{initial_incidents, mission, vehicle_input};
use sim_host::observation::Observation;
use sim_host::policy::Policy;

/// Two teams of runtimes over the same steps: `sequential` decides as the
/// lockstep does, `speculative` from guesses and corrections.
struct Twins {
    sequential: Vec<Runtime<Arc<Mission>>>,
    speculative: Vec<Runtime<Arc<Mission>>>,
    last: Vec<Option<VehicleOutput>>,
    corrections: usize,
    steps: usize,
}

impl Policy for Twins {
    fn name(&self) -> &'static str {
        "twins"
    }

    fn decide(&mut self, observation: &Observation<'_>, actions: &mut [Option<Action>]) {
        if self.sequential.is_empty() {
            let plan = Arc::new(mission(
                observation.scenario,
                observation.assignments,
                initial_incidents(observation),
            ));
            let team = || -> Vec<_> {
                (0..observation.agents())
                    .map(|v| {
                        let weights = GruWeights::embedded().unwrap();
                        Runtime::new(Arc::clone(&plan), weights, Options::deployed(v as u8))
                    })
                    .collect()
            };
            self.sequential = team();
            self.speculative = team();
            self.last = vec![None; observation.agents()];
        }
        let guessed: Vec<Option<Action>> = observation.vehicles.iter().map(|x| x.action).collect();
        for v in 0..actions.len() {
            let input = vehicle_input(observation, v, &self.last, actions);
            let expected = self.sequential[v].step(&input);
            let guess = vehicle_input(observation, v, &self.last, &guessed);
            let mut answer = self.speculative[v].step(&guess);
            if guessed[..v] != actions[..v] {
                self.corrections += 1;
                self.speculative[v]
                    .correct_into(&input, &mut (), &mut answer)
                    .unwrap();
            }
            assert_eq!(answer, expected, "vehicle {v}, step {}", observation.t);
            actions[v] = expected.decision;
            self.last[v] = Some(expected);
        }
        self.steps += 1;
    }
}

#[test]
fn corrected_answers_are_the_sequential_lockstep_s_on_every_site() {
    for (site, seed) in [("airport", 3), ("factory", 4), ("storage", 5)] {
        let scenario = resolve(site).unwrap();
        let (agents, incidents) = scenario.default_team;
        let mut twins = Twins {
            sequential: Vec::new(),
            speculative: Vec::new(),
            last: Vec::new(),
            corrections: 0,
            steps: 0,
        };
        let mut episode = Episode::new(&scenario, agents, incidents, seed, false);
        while !episode.is_done() {
            episode.step(&mut twins);
        }
        eprintln!(
            "{site}: {} steps of {agents} vehicles, {} corrections",
            twins.steps, twins.corrections
        );
        assert_eq!(twins.steps, usize::from(scenario.steps));
        assert!(
            twins.corrections > twins.steps / 10,
            "{site}: too few corrections to tell"
        );
    }
}

#[test]
fn a_correction_of_another_step_or_an_invalid_one_is_refused() {
    use runtime::decision::CorrectionError;
    let scenario = resolve("airport").unwrap();
    let (agents, incidents) = scenario.default_team;
    let recorded = sim_host::record::record(&scenario, agents, incidents, 0).unwrap();
    let plan = Mission::from_bytes(&recorded.mission).unwrap();
    let mut scratch = vec![0u8; runtime::frame::MAX_FRAME];
    let input = recorded.vehicles[1]
        .inputs
        .split(|b| *b == 0)
        .find(|f| !f.is_empty())
        .map(|f| {
            runtime::frame::decode_cobs::<runtime::message::VehicleInput>(f, &mut scratch)
                .unwrap()
                .1
        })
        .unwrap();
    let mut runtime = Runtime::new(&plan, GruWeights::embedded().unwrap(), Options::deployed(1));
    let mut output = VehicleOutput::none(0);
    assert_eq!(
        runtime.correct_into(&input, &mut (), &mut output),
        Err(CorrectionError::NotTheLastStep { last: None })
    );
    runtime.step_into(&input, &mut (), &mut output);
    let first = output.clone();
    let mut later = input.clone();
    later.t += 1;
    assert_eq!(
        runtime.correct_into(&later, &mut (), &mut output),
        Err(CorrectionError::NotTheLastStep {
            last: Some(input.t)
        })
    );
    let mut invalid = input.clone();
    invalid.teammates[0].decision = Some(Action {
        target: runtime::world::NodeId(u16::MAX),
        kind: runtime::world::ActionKind::Serve,
    });
    assert_eq!(
        runtime.correct_into(&invalid, &mut (), &mut output),
        Err(CorrectionError::InvalidInput)
    );
    // Refused, the output is as it was.
    assert_eq!(output, first);
}
