//! One runtime decision at 224 nodes (the storage site), on the host: a
//! typical state (an episode driven by the runtime, at step 300) and the
//! worst case (every node on incident, every candidate slot full).

use std::sync::Arc;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use runtime::decision::{Options, Runtime};
use runtime::message::NodeReport;
use runtime::weights::GruWeights;
use runtime::world::{NodeId, NodeState};
use sim_host::Episode;
use sim_host::builtin::resolve;
use sim_host::link::{initial_incidents, mission, vehicle_input};
use sim_host::policy::RuntimePolicy;

fn decision(c: &mut Criterion) {
    let scenario = resolve("storage").unwrap_or_else(|e| panic!("{e}"));
    let weights = GruWeights::embedded().unwrap_or_else(|e| panic!("{e}"));
    let mut policy = RuntimePolicy::new(weights.clone(), true);
    let mut episode = Episode::new(&scenario, 4, 8, 1, false);
    while episode.t() < 300 {
        episode.step(&mut policy);
    }
    episode.perceive();
    let observation = episode.observation();
    let input = vehicle_input(&observation, 0, &[], &[]);
    let plan = Arc::new(mission(
        &scenario,
        observation.assignments,
        initial_incidents(&observation),
    ));
    let options = Options::deployed(0);
    let runtime = Runtime::new(Arc::clone(&plan), weights, options);

    let mut group = c.benchmark_group("decision_224_nodes");
    group.bench_function("typical", |b| {
        b.iter_batched(
            || (runtime.clone(), input.clone()),
            |(mut rt, input)| rt.step(&input),
            BatchSize::SmallInput,
        )
    });
    let mut worst = input.clone();
    worst.incidents.clear();
    for i in 0..scenario.site.node_count() {
        let _ = worst.incidents.push(NodeReport {
            node: NodeId(i as u16),
            state: NodeState::Incident,
            severity: 50.0,
            assets: 100,
            seen_at: worst.t,
        });
    }
    worst.perceived.clear();
    group.bench_function("worst_case", |b| {
        b.iter_batched(
            || (runtime.clone(), worst.clone()),
            |(mut rt, input)| rt.step(&input),
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

criterion_group!(benches, decision);
criterion_main!(benches);
