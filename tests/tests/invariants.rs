//! Property tests of the simulator's invariants, on all three sites and all
//! baseline policies, over random seeds and team sizes.

use proptest::prelude::*;
use runtime::spread::ignition_probabilities;
use runtime::world::{AssignmentStatus, NodeState};
use sim_host::metrics::EpisodeMetrics;
use sim_host::policy::{by_name, host_policies};
use sim_host::{Episode, EventKind, Scenario};

fn scenarios() -> &'static [Scenario] {
    use std::sync::OnceLock;
    static CACHE: OnceLock<Vec<Scenario>> = OnceLock::new();
    CACHE.get_or_init(|| sim_host::builtin::all().unwrap())
}

/// Runs one episode (at most `limit` steps) and checks every invariant after
/// every step.
fn check_episode(
    scenario: &Scenario,
    policy: &str,
    agents: usize,
    incidents: usize,
    seed: u64,
    limit: u16,
) {
    let mut policy = by_name(policy).unwrap();
    policy.reset(seed);
    let mut episode = Episode::new(scenario, agents, incidents, seed, true);
    let site = &scenario.site;
    let initial_assets: u64 = episode.nodes().iter().map(|n| u64::from(n.assets)).sum();
    let mut scrapped: Vec<bool> = episode
        .nodes()
        .iter()
        .map(|n| n.state == NodeState::Scrapped)
        .collect();
    let mut cells = episode.vehicle_cells();
    let mut p = vec![0.0f32; site.node_count()];
    let mut seen_events = episode.trace().map_or(0, <[_]>::len);
    while !episode.is_done() && episode.t() < limit {
        episode.step(policy.as_mut());
        let t = episode.t();

        // Assets are never created: on nodes + on vehicles + destroyed = initial.
        let on_nodes: u64 = episode.nodes().iter().map(|n| u64::from(n.assets)).sum();
        let carried: u64 = episode.vehicles().iter().map(|v| u64::from(v.load)).sum();
        assert_eq!(
            on_nodes + carried + episode.tally().assets_lost,
            initial_assets,
            "assets changed at t={t}"
        );

        // A destroyed node stays destroyed, never burns again, never completes
        // an assignment.
        let events = episode.trace().unwrap();
        let (assignments, status) = episode.assignments();
        for event in &events[seen_events..] {
            match event.kind {
                EventKind::Ignited { node } => {
                    assert!(!scrapped[usize::from(node)], "scrapped node {node} ignited")
                }
                // A caught ignition is at a normal node a vehicle guards.
                EventKind::Caught { node, guards } => {
                    let id = runtime::world::NodeId(node);
                    let guarding = episode
                        .vehicles()
                        .iter()
                        .filter(|v| {
                            v.at == id
                                && v.heading.is_none()
                                && v.action.is_some_and(|a| {
                                    a.target == id && a.kind == runtime::world::ActionKind::Guard
                                })
                        })
                        .count();
                    assert!(guards >= 1 && guarding >= 1, "node {node} caught unguarded");
                    assert_eq!(episode.nodes()[usize::from(node)].state, NodeState::Normal);
                }
                EventKind::Completed { assignment, .. } => {
                    let node = assignments[usize::from(assignment)].node;
                    assert!(
                        !scrapped[node.index()],
                        "assignment at scrapped node {} completed",
                        node.0
                    );
                }
                _ => {}
            }
        }
        seen_events = events.len();
        for (i, node) in episode.nodes().iter().enumerate() {
            if scrapped[i] {
                assert_eq!(
                    node.state,
                    NodeState::Scrapped,
                    "node {i} left the scrapped state"
                );
                assert_eq!(node.assets, 0);
            }
            scrapped[i] = node.state == NodeState::Scrapped;
        }
        for (a, s) in assignments.iter().zip(status) {
            if let AssignmentStatus::Completed { at, .. } = s {
                assert!(*at <= a.deadline, "completed after its deadline");
                assert!(*at >= a.release, "completed before its release");
            }
        }

        // Every P_j lies in [0, 1], on the true state and on the team's view.
        ignition_probabilities(site, episode.nodes(), &scenario.incident, &mut p);
        assert!(
            p.iter().all(|x| (0.0..=1.0).contains(x)),
            "P_j out of [0, 1]: {p:?}"
        );
        let observed = episode.observation().ignition_probabilities();
        assert!(observed.iter().all(|x| (0.0..=1.0).contains(x)));

        // Vehicles move along G, at most one cell per step.
        let now = episode.vehicle_cells();
        for (v, (before, after)) in cells.iter().zip(&now).enumerate() {
            assert!(
                before.manhattan(*after) <= 1,
                "vehicle {v} jumped from {before:?} to {after:?} at t={t}"
            );
        }
        for v in episode.vehicles() {
            if let Some(next) = v.heading {
                let length = site.operation.lane_length(v.at, next);
                assert!(
                    length.is_some(),
                    "vehicle on a lane {}-{} that is not in G",
                    v.at.0,
                    next.0
                );
                assert!(v.travelled >= 1 && Some(v.travelled) < length);
            } else {
                assert_eq!(v.travelled, 0);
            }
        }
        cells = now;
    }
    let metrics = EpisodeMetrics::of(&episode, seed);
    for (name, value) in &metrics.values {
        if *name != "reward" {
            assert!(
                (0.0..=1.0).contains(value),
                "{name} = {value} out of [0, 1]"
            );
        } else {
            assert!(value.is_finite());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn invariants_hold(site in 0usize..3, policy in prop::sample::select(host_policies()), team in 1usize..=4, seed in any::<u64>()) {
        let scenario = &scenarios()[site];
        // Storage episodes are long: a prefix of them keeps the test quick.
        let limit = if site == 0 { 300 } else { u16::MAX };
        check_episode(scenario, policy, team, 2 * team, seed, limit);
    }
}

/// The factory with every node holding 100 million assets: 40 nodes, 4e9 in
/// all, just inside the u32 total a scenario may hold. Salvage loads and
/// unloads of that size must not wrap (they did at unloading).
fn factory_with_large_assets() -> &'static Scenario {
    use std::sync::OnceLock;
    static CACHE: OnceLock<Scenario> = OnceLock::new();
    CACHE.get_or_init(|| {
        let text = sim_host::builtin::find("factory").unwrap().text;
        let large: String = text
            .lines()
            .map(|l| {
                if l.starts_with("assets = ") {
                    "assets = 100000000".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        sim_host::scenario::parse_str(&large, "factory-large.toml").unwrap()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn assets_are_conserved_when_they_are_near_the_u32_limit(policy in prop::sample::select(host_policies()), team in 1usize..=4, seed in any::<u64>()) {
        let scenario = factory_with_large_assets();
        let total: u64 = scenario.site.nodes.iter().map(|n| u64::from(n.assets)).sum();
        prop_assert!(total >= 4_000_000_000 && total <= u64::from(u32::MAX));
        check_episode(scenario, policy, team, 2 * team, seed, u16::MAX);
    }
}

#[test]
fn a_full_storage_episode_keeps_the_invariants() {
    for policy in host_policies() {
        check_episode(&scenarios()[0], policy, 4, 8, 7, u16::MAX);
    }
}
