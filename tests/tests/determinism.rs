//! The same seed gives the same episode, bit for bit; other seeds differ.

use sim_host::builtin::resolve;
use sim_host::metrics::Summary;
use sim_host::policy::{by_name, host_policies};
use sim_host::report;
use sim_host::run::{Progress, run_episode, run_seeds};

#[test]
fn same_seed_same_trace_and_metrics() {
    for site in sim_host::builtin::names() {
        let scenario = resolve(site).unwrap();
        let (agents, incidents) = scenario.default_team;
        for name in host_policies() {
            let run = |seed| {
                let mut policy = by_name(name).unwrap();
                run_episode(&scenario, agents, incidents, policy.as_mut(), seed, true)
            };
            let (first_metrics, first_trace) = run(11);
            let (second_metrics, second_trace) = run(11);
            assert_eq!(first_metrics, second_metrics, "{site}/{name}");
            let first_trace = first_trace.unwrap();
            assert!(!first_trace.is_empty());
            assert_eq!(
                Some(first_trace.clone()),
                second_trace,
                "{site}/{name}: traces differ"
            );
            let (_, other_trace) = run(12);
            assert_ne!(
                Some(first_trace),
                other_trace,
                "{site}/{name}: seed makes no difference"
            );
        }
    }
}

#[test]
fn same_seeds_same_json() {
    let scenario = resolve("factory").unwrap();
    let json = || {
        let summaries: Vec<Summary> = host_policies()
            .into_iter()
            .map(|name| {
                let episodes = run_seeds(&scenario, 3, 6, name, 0..8, &Progress::silent()).unwrap();
                Summary::of(&scenario.name, scenario.metrics, 3, 6, name, &episodes)
            })
            .collect();
        report::json(&summaries)
    };
    let first = json();
    assert_eq!(first, json());
    let parsed: serde_json::Value = serde_json::from_str(&first).unwrap();
    assert_eq!(parsed.as_array().map(Vec::len), Some(host_policies().len()));
}
