//! Simulator speed: environment steps per second on each site with the
//! greedy policy (whole episodes, so throughput is steps per second).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sim_host::builtin;
use sim_host::policy::GreedyPolicy;
use sim_host::run::run_episode;

fn steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("greedy_episode");
    for site in builtin::names() {
        let scenario = builtin::resolve(site).unwrap_or_else(|e| panic!("{e}"));
        let (agents, incidents) = scenario.default_team;
        group.throughput(Throughput::Elements(u64::from(scenario.steps)));
        let mut seed = 0u64;
        group.bench_function(site, |b| {
            b.iter(|| {
                seed += 1;
                run_episode(&scenario, agents, incidents, &mut GreedyPolicy, seed, false)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, steps);
criterion_main!(benches);
