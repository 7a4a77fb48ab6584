//! The guard action and the paired ignition draws: an ignition at a guarded
//! node is caught, and every policy run on one seed reads the same draws.

use runtime::world::{Action, ActionKind, NodeId, NodeState};
use sim_host::builtin::resolve;
use sim_host::policy::by_name;
use sim_host::{Episode, EventKind, Scenario};

/// Storage with one initial incident at a G' in-neighbour of vehicle 0's
/// start node, spreading so fast that the start node ignites at once.
fn exposed_start() -> (Scenario, NodeId) {
    let mut scenario = resolve("storage").unwrap();
    let start = scenario.start_nodes[0];
    let source = scenario
        .site
        .node_ids()
        .find(|&i| scenario.site.spread.out_edges(i).any(|(to, _)| to == start))
        .expect("the start node has a spread in-neighbour");
    scenario.incident_candidates = vec![source];
    scenario.incident.spread_rate = 1.0e6;
    (scenario, start)
}

fn first_step(scenario: &Scenario, action: Option<Action>) -> Vec<EventKind> {
    let mut episode = Episode::new(scenario, 1, 1, 3, true);
    episode.perceive();
    episode.apply(&[action]);
    episode.trace().unwrap().iter().map(|e| e.kind).collect()
}

#[test]
fn an_ignition_at_a_guarded_node_is_caught() {
    let (scenario, start) = exposed_start();
    // Unguarded, the start node catches fire in the first step.
    let events = first_step(&scenario, None);
    assert!(
        events.contains(&EventKind::Ignited { node: start.0 }),
        "{events:?}"
    );
    // Guarded by the vehicle standing on it, the same ignition is caught.
    let guard = Action {
        target: start,
        kind: ActionKind::Guard,
    };
    let events = first_step(&scenario, Some(guard));
    assert!(
        events.contains(&EventKind::Caught {
            node: start.0,
            guards: 1
        }),
        "{events:?}"
    );
    assert!(!events.contains(&EventKind::Ignited { node: start.0 }));
    let mut episode = Episode::new(&scenario, 1, 1, 3, false);
    episode.perceive();
    episode.apply(&[Some(guard)]);
    assert_eq!(episode.nodes()[start.index()].state, NodeState::Normal);
    assert_eq!(episode.vehicles()[0].action, Some(guard), "the guard stays");
}

#[test]
fn only_a_normal_node_can_be_guarded() {
    let (scenario, _) = exposed_start();
    let source = scenario.incident_candidates[0];
    let episode = Episode::new(&scenario, 1, 1, 3, false);
    let guard = |target| Action {
        target,
        kind: ActionKind::Guard,
    };
    // On the true state the source burns: no guard there, but at a normal node.
    let truth = episode.full_information();
    assert!(!truth.is_valid(&guard(source)));
    assert!(truth.is_valid(&guard(scenario.start_nodes[0])));
    assert!(!truth.is_valid(&guard(NodeId(9999))));
}

/// Every step's draws u(seed, t, node) of `policy` on `seed`.
fn draws(policy: &str, seed: u64, steps: u16) -> Vec<Vec<f32>> {
    let scenario = resolve("factory").unwrap();
    let mut policy = by_name(policy).unwrap();
    policy.reset(seed);
    let mut episode = Episode::new(&scenario, 3, 6, seed, false);
    let mut out = Vec::new();
    while episode.t() < steps {
        episode.step(policy.as_mut());
        out.push(episode.last_draws().to_vec());
    }
    out
}

#[test]
fn the_same_seed_gives_the_same_draws_to_every_policy() {
    let greedy = draws("greedy", 21, 200);
    let assignment = draws("assignment", 21, 200);
    let oracle = draws("oracle", 21, 200);
    assert_eq!(greedy, assignment);
    assert_eq!(greedy, oracle);
    assert_ne!(
        greedy,
        draws("greedy", 22, 200),
        "the seed makes no difference"
    );
    // Steps differ from each other, and nodes within a step.
    assert_ne!(greedy[0], greedy[1]);
    assert!(greedy[0].windows(2).any(|w| w[0] != w[1]));
}

/// Guard decisions come only from the policies that predict: on one airport
/// episode greedy, urgency and plain assignment never guard (nor catch an
/// ignition), assignment-guard does.
#[test]
fn only_predicting_policies_guard() {
    let scenario = resolve("airport").unwrap();
    let guards = |name: &str| {
        let mut policy = by_name(name).unwrap();
        policy.reset(4);
        let mut episode = Episode::new(&scenario, 4, 8, 4, true);
        let mut guard_steps = 0;
        while !episode.is_done() {
            episode.step(policy.as_mut());
            guard_steps += episode
                .vehicles()
                .iter()
                .filter(|v| v.action.is_some_and(|a| a.kind == ActionKind::Guard))
                .count();
        }
        let caught = episode
            .trace()
            .unwrap()
            .iter()
            .filter(|e| matches!(e.kind, EventKind::Caught { .. }))
            .count();
        (guard_steps, caught)
    };
    for name in ["greedy", "urgency", "assignment"] {
        assert_eq!(guards(name), (0, 0), "{name} guards");
    }
    let (steps, _) = guards("assignment-guard");
    assert!(steps > 0, "assignment-guard never guards");
}

/// A policy that asks for the true P_j and records what it is given.
struct TrueP {
    asks: bool,
    given: Vec<Vec<f32>>,
}

impl sim_host::policy::Policy for TrueP {
    fn name(&self) -> &'static str {
        "true-p"
    }

    fn true_prediction(&self) -> bool {
        self.asks
    }

    fn give_true_prediction(&mut self, p: &[f32]) {
        self.given.push(p.to_vec());
    }

    fn decide(&mut self, _: &sim_host::observation::Observation<'_>, _: &mut [Option<Action>]) {}
}

/// A policy that asks for the true P_j gets, before each decision, Eq. Pj on
/// the true state of that step (unseen incidents included); one that does
/// not ask never gets it.
#[test]
fn the_true_prediction_reaches_only_the_policy_that_asks() {
    let scenario = resolve("factory").unwrap();
    let mut episode = Episode::new(&scenario, 3, 6, 7, false);
    let mut asks = TrueP {
        asks: true,
        given: Vec::new(),
    };
    let mut expected = Vec::new();
    while episode.t() < 40 {
        let mut p = vec![0.0f32; scenario.site.node_count()];
        runtime::spread::ignition_probabilities(
            &scenario.site,
            episode.nodes(),
            &scenario.incident,
            &mut p,
        );
        expected.push(p);
        episode.step(&mut asks);
    }
    assert_eq!(asks.given, expected);
    assert!(expected.iter().flatten().any(|p| *p > 0.0));

    let mut quiet = TrueP {
        asks: false,
        given: Vec::new(),
    };
    let mut episode = Episode::new(&scenario, 3, 6, 7, false);
    while episode.t() < 40 {
        episode.step(&mut quiet);
    }
    assert!(quiet.given.is_empty());
}
