//! The runtime's int8 actor kernel scores exactly as microflow's compiled
//! network (the reference), bit for bit: on every candidate row of recorded
//! episodes of each site, and on random rows far outside the features'
//! range (where quantization saturates).

use std::sync::Arc;

use proptest::prelude::*;
use runtime::actor::{Actor, ActorModel};
use runtime::candidates::ACTOR_FEATURES;
use runtime::decision::{Options, Runtime};
use runtime::weights::GruWeights;
use sim_host::Episode;
use sim_host::builtin::resolve;
use sim_host::link::{initial_incidents, mission, vehicle_input};

const MODELS: [ActorModel; 2] = [ActorModel::PMaddpg, ActorModel::Maddpg];

fn same_bits(rows: &[[f32; ACTOR_FEATURES]]) -> Result<(), String> {
    for model in MODELS {
        let actor = Actor::new(model);
        let (kernel, reference) = (actor.scores(rows), actor.reference_scores(rows));
        for (i, (k, r)) in kernel.iter().zip(&reference).enumerate() {
            if k.to_bits() != r.to_bits() {
                return Err(format!("{model:?} row {i}: kernel {k}, microflow {r}"));
            }
        }
    }
    Ok(())
}

#[test]
fn the_kernel_scores_every_recorded_candidate_as_microflow() {
    let mut rows_seen = 0;
    for site in ["storage", "factory", "airport"] {
        let scenario = resolve(site).unwrap();
        let (agents, incidents) = scenario.default_team;
        let mut policy = sim_host::policy::by_name("assignment-guard").unwrap();
        policy.reset(3);
        let mut episode = Episode::new(&scenario, agents, incidents, 3, false);
        let plan = Arc::new(mission(
            &scenario,
            episode.assignments().0,
            initial_incidents(&episode.observation()),
        ));
        let mut runtime = Runtime::new(plan, GruWeights::embedded().unwrap(), Options::deployed(0));
        while !episode.is_done() {
            episode.perceive();
            let input = vehicle_input(&episode.observation(), 0, &[], &[]);
            if let Ok(prepared) = runtime.prepare(&input) {
                let rows: Vec<_> = prepared.candidates.iter().map(|c| c.features).collect();
                rows_seen += rows.len();
                same_bits(&rows).unwrap();
            }
            episode.step(policy.as_mut());
        }
    }
    assert!(rows_seen > 10_000, "only {rows_seen} rows");
}

proptest! {
    #[test]
    fn the_kernel_scores_any_row_as_microflow(
        rows in prop::collection::vec(prop::array::uniform16(-40.0f32..40.0), 1..33),
    ) {
        prop_assert_eq!(same_bits(&rows), Ok(()));
    }
}

#[test]
fn the_kernel_saturates_and_maps_nan_as_microflow() {
    let rows = [
        [f32::MAX; ACTOR_FEATURES],
        [f32::MIN; ACTOR_FEATURES],
        [f32::NAN; ACTOR_FEATURES],
        [f32::INFINITY; ACTOR_FEATURES],
        [0.0; ACTOR_FEATURES],
    ];
    same_bits(&rows).unwrap();
}
