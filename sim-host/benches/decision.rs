//! One runtime decision at 224 nodes (the storage site), on the host: a
//! typical state (an episode driven by the runtime, at step 300, decided
//! by a runtime that starts there), the worst case (every node on
//! incident, every candidate slot full), and the mean over a whole
//! recorded episode (vehicle 0 of storage seed 0, one runtime deciding
//! its 700 inputs in turn, as the QEMU figures are taken: the time per
//! iteration divided by its decisions is the mean decision).

use std::sync::Arc;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use runtime::decision::{Options, Runtime};
use runtime::frame::{MAX_FRAME, decode_cobs};
use runtime::message::NodeReport;
use runtime::message::VehicleInput;
use runtime::mission::Mission;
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
        b.iter_batched_ref(
            || (runtime.clone(), input.clone()),
            |(rt, input)| rt.step(input),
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
        b.iter_batched_ref(
            || (runtime.clone(), worst.clone()),
            |(rt, input)| rt.step(input),
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

/// The mean decision over vehicle 0's inputs of a recorded storage episode.
fn episode(c: &mut Criterion) {
    let scenario = resolve("storage").unwrap_or_else(|e| panic!("{e}"));
    let (agents, incidents) = scenario.default_team;
    let recorded =
        sim_host::record::record(&scenario, agents, incidents, 0).unwrap_or_else(|e| panic!("{e}"));
    let plan = Arc::new(Mission::from_bytes(&recorded.mission).unwrap_or_else(|e| panic!("{e}")));
    let mut scratch = vec![0u8; MAX_FRAME];
    let inputs: Vec<VehicleInput> = recorded.vehicles[0]
        .inputs
        .split(|b| *b == 0)
        .filter(|frame| !frame.is_empty())
        .map(|frame| {
            decode_cobs::<VehicleInput>(frame, &mut scratch)
                .unwrap_or_else(|e| panic!("{e}"))
                .1
        })
        .collect();
    let weights = GruWeights::embedded().unwrap_or_else(|e| panic!("{e}"));
    let runtime = Runtime::new(plan, weights, Options::deployed(0));
    let mut group = c.benchmark_group("decision_224_nodes_episode");
    group.throughput(Throughput::Elements(inputs.len() as u64));
    group.sample_size(20);
    group.bench_function("mean_of_vehicle_0", |b| {
        b.iter_batched_ref(
            || runtime.clone(),
            |rt| {
                for input in &inputs {
                    std::hint::black_box(rt.step(input));
                }
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, decision, episode);
criterion_main!(benches);
