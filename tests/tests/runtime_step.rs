//! The on-vehicle runtime driven by the simulator: determinism, the safe
//! rule and its reasons, and valid decisions on every site.

use std::sync::Arc;

use runtime::candidates::{Candidate, FAR_SERVES, GUARD_RISK, MAX_GUARDS};
use runtime::decision::{Budget, Options, Prediction, Runtime};
use runtime::message::{DecisionReason, VehicleInput};
use runtime::mission::Mission;
use runtime::weights::GruWeights;
use runtime::world::{ActionKind, NodeId};
use sim_host::builtin::resolve;
use sim_host::link::{initial_incidents, mission, vehicle_input};
use sim_host::metrics::EpisodeMetrics;
use sim_host::policy::RuntimePolicy;
use sim_host::run::run_episode;
use sim_host::{Episode, Scenario};

fn options(budget: Budget) -> Options {
    Options {
        budget,
        ..Options::deployed(0)
    }
}

/// Inputs of vehicle 0 over the first `steps` steps of a greedy episode.
fn inputs(scenario: &Scenario, steps: u16) -> (Arc<Mission>, Vec<VehicleInput>) {
    let mut policy = sim_host::policy::GreedyPolicy;
    let mut episode = Episode::new(scenario, 3, 6, 5, false);
    let plan = Arc::new(mission(
        scenario,
        episode.assignments().0,
        initial_incidents(&episode.observation()),
    ));
    let mut out = Vec::new();
    while episode.t() < steps {
        episode.perceive();
        out.push(vehicle_input(&episode.observation(), 0, &[], &[]));
        episode.step(&mut policy);
    }
    (plan, out)
}

fn runtime(plan: &Arc<Mission>, budget: Budget) -> Runtime<Arc<Mission>> {
    Runtime::new(
        Arc::clone(plan),
        GruWeights::embedded().unwrap(),
        options(budget),
    )
}

#[test]
fn same_inputs_same_outputs() {
    let scenario = resolve("factory").unwrap();
    let (plan, inputs) = inputs(&scenario, 120);
    let mut a = runtime(&plan, Budget::worst_case());
    let mut b = runtime(&plan, Budget::worst_case());
    let mut policy_steps = 0;
    for input in &inputs {
        let (x, y) = (a.step(input), b.step(input));
        assert_eq!(x, y);
        assert_eq!(a.predicted(), b.predicted());
        policy_steps += usize::from(x.reason == DecisionReason::Policy);
    }
    assert!(
        policy_steps > 60,
        "the policy decided only {policy_steps} times"
    );
}

#[test]
fn stale_and_invalid_inputs_get_the_safe_rule() {
    let scenario = resolve("storage").unwrap();
    let (plan, inputs) = inputs(&scenario, 40);
    let mut rt = runtime(&plan, Budget::worst_case());
    for input in &inputs[..30] {
        rt.step(input);
    }
    // The same step again, and an older one.
    assert_eq!(rt.step(&inputs[29]).reason, DecisionReason::StaleInput);
    assert_eq!(rt.step(&inputs[10]).reason, DecisionReason::StaleInput);
    // A node id out of range, a severity that is not a number, a lane that is not in G.
    let mut bad = inputs[30].clone();
    bad.perceived[0].node = NodeId(4000);
    let out = rt.step(&bad);
    assert_eq!(out.reason, DecisionReason::InvalidInput);
    let mut bad = inputs[30].clone();
    bad.perceived[0].severity = f32::NAN;
    assert_eq!(rt.step(&bad).reason, DecisionReason::InvalidInput);
    let mut bad = inputs[30].clone();
    bad.position.heading = Some(NodeId(223));
    bad.position.travelled = 1;
    let out = rt.step(&bad);
    assert_eq!(out.reason, DecisionReason::InvalidInput);
    assert_eq!(out.decision, None, "an unusable position stops the vehicle");
    // A good input is decided by the policy again.
    assert_eq!(rt.step(&inputs[30]).reason, DecisionReason::Policy);
}

#[test]
fn over_budget_gets_the_greedy_rule() {
    let scenario = resolve("airport").unwrap();
    let (plan, inputs) = inputs(&scenario, 20);
    let budget = Budget { instructions: 1000 };
    let mut rt = runtime(&plan, budget);
    let out = rt.step(&inputs[5]);
    assert_eq!(out.reason, DecisionReason::OverBudget);
    // The greedy rule still gives a target: the nearest open assignment or incident.
    assert!(out.decision.is_some());
    assert!(rt.last_cost().instructions() > budget.instructions);
}

#[test]
fn a_loaded_vehicle_keeps_delivering() {
    let scenario = resolve("storage").unwrap();
    let (plan, inputs) = inputs(&scenario, 3);
    let mut rt = runtime(&plan, Budget::worst_case());
    let mut input = inputs[2].clone();
    input.position.load = 50;
    let delivery = runtime::world::Action {
        target: NodeId(30),
        kind: ActionKind::Salvage,
    };
    input.position.current = Some(delivery);
    let out = rt.step(&input);
    assert_eq!(out.reason, DecisionReason::Delivering);
    assert_eq!(out.decision, Some(delivery));
}

#[test]
fn the_runtime_drives_every_site_with_valid_decisions() {
    for site in ["storage", "factory", "airport"] {
        let scenario = resolve(site).unwrap();
        let (agents, incidents) = scenario.default_team;
        let run = |seed| {
            let mut policy = RuntimePolicy::embedded(true).unwrap();
            let (metrics, trace) =
                run_episode(&scenario, agents, incidents, &mut policy, seed, true);
            assert_eq!(policy.frame_errors(), 0);
            (metrics, trace)
        };
        let (metrics, trace): (EpisodeMetrics, _) = run(2);
        assert_eq!(
            metrics.rejected_actions, 0,
            "{site}: the runtime gave invalid decisions"
        );
        assert!(metrics.completed > 0, "{site}: nothing completed");
        assert_eq!(
            (metrics.clone(), trace.clone()),
            run(2),
            "{site}: not deterministic"
        );
    }
}

/// Guard candidates exist only with a prediction: the same input, with a
/// teammate's T_{t+1} naming normal nodes, gives guard rows to the runtime
/// that uses its predictor (P-MADDPG) and none to the one that does not
/// (MADDPG); the guard row is marked by its kind feature.
#[test]
fn guard_candidates_appear_only_with_a_prediction() {
    let scenario = resolve("factory").unwrap();
    let (plan, inputs) = inputs(&scenario, 30);
    let mut input = inputs[29].clone();
    let normal: Vec<NodeId> = (0..scenario.site.node_count() as u16)
        .map(NodeId)
        .filter(|n| {
            !input
                .incidents
                .iter()
                .any(|r| r.node == *n && r.state != runtime::world::NodeState::Normal)
        })
        .take(3)
        .collect();
    for node in &normal {
        input.teammates[0].predicted.insert(*node);
    }
    let guards = |prediction: Prediction| {
        let options = Options {
            prediction,
            ..options(Budget::worst_case())
        };
        let mut rt = Runtime::new(Arc::clone(&plan), GruWeights::embedded().unwrap(), options);
        for earlier in &inputs[..29] {
            rt.step(earlier);
        }
        let Ok(prepared) = rt.prepare(&input) else {
            panic!("the input is valid")
        };
        let predicted = input
            .teammates
            .iter()
            .fold(prepared.predicted, |acc, m| acc.union(&m.predicted));
        prepared
            .candidates
            .iter()
            .filter(|c| c.action.kind == ActionKind::Guard)
            .map(|c| {
                let predicted = predicted.contains(c.action.target);
                (
                    predicted,
                    c.features[15].powi(2) >= GUARD_RISK * 0.999,
                    c.features[10],
                )
            })
            .collect::<Vec<_>>()
    };
    let with = guards(Prediction::Gru);
    assert!(!with.is_empty(), "no guard candidate with a prediction");
    for (in_predicted_set, at_risk, kind) in &with {
        assert!(
            *in_predicted_set || *at_risk,
            "a guard outside T_{{t+1}} and not at risk"
        );
        assert_eq!(*kind, 1.0);
    }
    let from_belief = with.iter().filter(|(p, _, _)| !p).count();
    assert!(
        from_belief <= MAX_GUARDS,
        "{from_belief} guards from the belief"
    );
    assert!(
        guards(Prediction::Off).is_empty(),
        "guard candidates without prediction"
    );
}

/// Issue: `load_steps` above 32767 overflowed `2 * load_steps` in the
/// candidate features and the assignment planner (a panic in a debug build,
/// and in the firmware). A whole airport episode with the largest value now
/// runs through the runtime and the planners.
#[test]
fn the_largest_load_steps_never_overflows() {
    let mut scenario = resolve("airport").unwrap();
    scenario.load_steps = u16::MAX;
    let mut runtime = RuntimePolicy::embedded(true).unwrap();
    let (metrics, _) = run_episode(&scenario, 4, 8, &mut runtime, 2, false);
    assert_eq!(runtime.frame_errors(), 0);
    assert!(metrics.get("rate_f").is_some_and(f64::is_finite));
    for name in ["assignment", "assignment-guard"] {
        let mut policy = sim_host::policy::by_name(name).unwrap();
        let (metrics, _) = run_episode(&scenario, 4, 8, policy.as_mut(), 2, false);
        assert!(metrics.get("rate_f").is_some_and(f64::is_finite));
    }
}

/// Issue: with a perception radius over the whole site the perceived list
/// was cut to node ids 0-63; it now holds the 64 nearest nodes.
#[test]
fn a_wide_perception_sends_the_nearest_nodes() {
    let mut scenario = resolve("storage").unwrap();
    scenario.perception_radius = 200;
    let mut episode = Episode::new(&scenario, 2, 4, 1, false);
    episode.perceive();
    let observation = episode.observation();
    let input = vehicle_input(&observation, 1, &[], &[]);
    let max = runtime::message::MAX_PERCEIVED;
    assert_eq!(input.perceived.len(), max);
    let here = observation.vehicles[1].cell(&scenario.site);
    let distance = |n: NodeId| here.manhattan(scenario.site.nodes[n.index()].cell);
    let mut all: Vec<u16> = scenario.site.node_ids().map(distance).collect();
    all.sort_unstable();
    let sent = input
        .perceived
        .iter()
        .map(|r| distance(r.node))
        .max()
        .unwrap();
    assert_eq!(
        sent,
        all[max - 1],
        "a farther node was sent before a nearer one"
    );
    assert!(input.perceived.iter().any(|r| r.node.index() >= max));
}

#[test]
fn a_vehicle_reports_the_incidents_it_sees_that_the_shared_set_lacks() {
    let scenario = resolve("airport").unwrap();
    let (plan, inputs) = inputs(&scenario, 180);
    let mut checked = 0;
    for input in &inputs {
        let Some(seen) = input
            .perceived
            .iter()
            .find(|r| r.state != runtime::world::NodeState::Normal)
        else {
            continue;
        };
        // As the simulator sends it, V^f already holds what the vehicle sees.
        let mut fresh = runtime(&plan, Budget::worst_case());
        assert!(fresh.step(input).changes.is_empty());
        // V^f lagging by the node the vehicle sees: that node is a change.
        let mut lagging = input.clone();
        lagging.incidents.retain(|r| r.node != seen.node);
        let mut behind = runtime(&plan, Budget::worst_case());
        let output = behind.step(&lagging);
        assert!(
            output.changes.iter().any(|r| r == seen),
            "step {}: {:?} not among the changes {:?}",
            input.t,
            seen,
            output.changes
        );
        checked += 1;
    }
    assert!(checked > 10, "only {checked} steps saw an incident");
}

#[test]
fn teammate_reports_hold_what_the_spec_says() {
    use runtime::message::{NodeSet, VehicleOutput};
    use runtime::world::Action;
    let scenario = resolve("factory").unwrap();
    let mut episode = Episode::new(&scenario, 3, 6, 2, false);
    let mut policy = sim_host::policy::GreedyPolicy;
    for _ in 0..20 {
        episode.step(&mut policy);
    }
    episode.perceive();
    let observation = episode.observation();
    // Last step's outputs: each vehicle predicted the node of its own id.
    let last: Vec<Option<VehicleOutput>> = (0..3)
        .map(|u| {
            let mut predicted = NodeSet::default();
            predicted.insert(NodeId(u as u16));
            Some(VehicleOutput {
                t: observation.t - 1,
                decision: None,
                next: None,
                reason: DecisionReason::Policy,
                predicted,
                changes: Default::default(),
            })
        })
        .collect();
    // This step: vehicle 0 has decided to serve node 9; 1 and 2 have not.
    let decided_by_0 = Some(Action {
        target: NodeId(9),
        kind: ActionKind::Serve,
    });
    let decided = [decided_by_0, None, None];
    let input = vehicle_input(&observation, 1, &last, &decided);
    let mates: Vec<_> = input.teammates.iter().collect();
    assert_eq!(mates.iter().map(|m| m.vehicle).collect::<Vec<_>>(), [0, 2]);
    // A lower id: its decision of this step.
    assert_eq!(mates[0].decision, decided_by_0);
    // A higher id: its current action, not a broadcast.
    assert_eq!(mates[1].decision, observation.vehicles[2].action);
    // Both: the predicted set of their output of step t - 1.
    assert!(mates[0].predicted.contains(NodeId(0)));
    assert!(mates[1].predicted.contains(NodeId(2)));
    assert_eq!(mates[1].at, observation.vehicles[2].at);
}

/// Before anything is seen, the initial incidents may burn at any incident
/// site: with prediction the runtime offers guards there (a search), each
/// with the prior K / sites as its risk at least; without, none.
#[test]
fn unseen_incidents_make_guard_candidates_at_their_possible_sites() {
    let scenario = resolve("airport").unwrap();
    let (plan, inputs) = inputs(&scenario, 1);
    let prior = f32::from(plan.initial_incidents) / plan.incident_sites.len() as f32;
    let offered = |prediction: Prediction| {
        let options = Options {
            prediction,
            ..options(Budget::worst_case())
        };
        let mut rt = Runtime::new(Arc::clone(&plan), GruWeights::embedded().unwrap(), options);
        let Ok(prepared) = rt.prepare(&inputs[0]) else {
            panic!("the input is valid")
        };
        prepared
            .candidates
            .iter()
            .filter(|c| c.action.kind == ActionKind::Guard)
            .map(|c| (c.action.target, c.features[15].powi(2)))
            .collect::<Vec<_>>()
    };
    let guards = offered(Prediction::Gru);
    let unseen_sites: Vec<_> = guards
        .iter()
        .filter(|(node, _)| plan.incident_sites.contains(*node))
        .collect();
    assert!(
        !unseen_sites.is_empty(),
        "no search of an incident site: {guards:?}"
    );
    for (node, risk) in &unseen_sites {
        assert!(
            *risk >= prior * 0.999 && *risk <= 1.0,
            "node {}: risk {risk}, prior {prior}",
            node.0
        );
    }
    assert!(offered(Prediction::Off).is_empty());
}

/// A runtime of `plan` with the prediction from `prediction`, stepped
/// through all but the last of `inputs`.
fn stepped(
    plan: &Arc<Mission>,
    inputs: &[VehicleInput],
    prediction: Prediction,
) -> Runtime<Arc<Mission>> {
    let options = Options {
        prediction,
        ..options(Budget::worst_case())
    };
    let mut rt = Runtime::new(Arc::clone(plan), GruWeights::embedded().unwrap(), options);
    for input in &inputs[..inputs.len() - 1] {
        rt.step(input);
    }
    rt
}

/// The analytic rung's probabilities are Eq. Pj over the vehicle's own
/// view, and differ from the GRU's.
#[test]
fn the_analytic_prediction_is_eq_pj_over_the_view() {
    let scenario = resolve("factory").unwrap();
    let (plan, inputs) = inputs(&scenario, 80);
    let mut analytic = stepped(&plan, &inputs, Prediction::Analytic);
    let mut gru = stepped(&plan, &inputs, Prediction::Gru);
    let last = &inputs[inputs.len() - 1];
    assert!(analytic.prepare(last).is_ok() && gru.prepare(last).is_ok());
    let mut expected = vec![0.0f32; plan.site.node_count()];
    runtime::spread::ignition_probabilities(
        &plan.site,
        analytic.view(),
        &plan.incident,
        &mut expected,
    );
    assert!(
        expected.iter().any(|p| *p > 0.0),
        "no known incident spreads by step 80"
    );
    assert_eq!(analytic.predicted(), &expected[..]);
    assert_ne!(analytic.predicted(), gru.predicted());
}

/// The given rung uses exactly what the host gives (clamped to [0, 1], NaN
/// as 0), in T_{t+1} and in candidate feature 8; the belief rung has no
/// probabilities at t+1 but keeps the belief's guards.
#[test]
fn given_and_belief_predictions_feed_the_candidates_as_documented() {
    let scenario = resolve("airport").unwrap();
    let (plan, inputs) = inputs(&scenario, 1);
    let n = plan.site.node_count();
    let mut given = stepped(&plan, &inputs, Prediction::Given);
    let normal: Vec<usize> = (0..n)
        .filter(|&i| given.view()[i].state == runtime::world::NodeState::Normal)
        .take(3)
        .collect();
    let mut p = vec![0.0f32; n];
    p[normal[0]] = 2.0;
    p[normal[1]] = f32::NAN;
    p[normal[2]] = -1.0;
    given.give_prediction(&p);
    let Ok(prepared) = given.prepare(&inputs[0]) else {
        panic!("the input is valid")
    };
    assert_eq!(given.predicted()[normal[0]], 1.0);
    assert_eq!(given.predicted()[normal[1]], 0.0);
    assert_eq!(given.predicted()[normal[2]], 0.0);
    let target = NodeId(normal[0] as u16);
    assert!(prepared.predicted.contains(target));
    assert_eq!(prepared.predicted.len(), 1);
    if let Some(c) = prepared
        .candidates
        .iter()
        .find(|c| c.action.target == target)
    {
        assert_eq!(c.features[8], 1.0);
    }

    let mut belief = stepped(&plan, &inputs, Prediction::Belief);
    let Ok(prepared) = belief.prepare(&inputs[0]) else {
        panic!("the input is valid")
    };
    assert!(belief.predicted().iter().all(|p| *p == 0.0));
    assert_eq!(prepared.predicted.len(), 0);
    let guards: Vec<_> = prepared
        .candidates
        .iter()
        .filter(|c| c.action.kind == ActionKind::Guard)
        .collect();
    assert!(!guards.is_empty(), "the belief's guards are gone");
    assert!(
        guards
            .iter()
            .all(|c| c.features[8] == 0.0 && c.features[9] == 0.0)
    );
}

/// The cost model grows with every size, the default budget is the cost at
/// capacity, and a budget in time converts at the controller's rate
/// (saturating).
#[test]
fn the_cost_model_grows_with_the_sizes_and_budgets_convert_from_time() {
    use runtime::decision::{Cost, Sizes};
    use runtime::probe::Part;
    let small = Cost::of(Sizes {
        nodes: 31,
        incidents: 2,
        edges: 54,
        spread_edges: 60,
        candidates: runtime::candidates::MAX_CANDIDATES,
        reports: 10,
        assignments: 40,
    });
    let worst = Cost::worst_case();
    assert!(small.instructions() < worst.instructions());
    for part in Part::ALL {
        assert!(small.part_instructions(part) <= worst.part_instructions(part));
    }
    assert!(worst.safe_instructions() < worst.instructions());
    assert_eq!(Budget::worst_case().instructions, worst.instructions());
    assert_eq!(Budget::from_micros(4_000, 31).instructions, 124_000);
    assert_eq!(Budget::from_micros(u32::MAX, 200).instructions, u32::MAX);
}

/// The serves vehicle 0 could make in time at step `input.t`, by the
/// assignments, the finished set and its routes: (value per step of travel
/// and service, node, route length), most value per step first (ties
/// nearest first, then by node). Assumes no node is scrapped.
fn serves_by_value_per_step(
    plan: &Mission,
    input: &VehicleInput,
    routes: &runtime::route::Routes,
) -> Vec<(f32, u16, u16)> {
    let t = input.t;
    let service = f32::from(plan.service_steps);
    let mut serves = Vec::new();
    for node in 0..plan.site.node_count() as u16 {
        // The node's earliest open assignment.
        let open = plan
            .assignments
            .iter()
            .enumerate()
            .filter(|(k, a)| {
                a.node == NodeId(node)
                    && a.release <= t
                    && a.deadline >= t
                    && !input.finished.contains(*k)
            })
            .min_by_key(|(_, a)| a.deadline);
        let (Some((_, a)), Some(d)) = (open, routes.distance(NodeId(node))) else {
            continue;
        };
        let steps = f32::from(d) + service;
        if f32::from(a.deadline) - f32::from(t) >= steps {
            serves.push((a.value as f32 / steps.max(1.0), node, d));
        }
    }
    serves.sort_by(|a, b| b.0.total_cmp(&a.0).then((a.2, a.1).cmp(&(b.2, b.1))));
    serves
}

/// When more candidates are valid than the list holds, the [`FAR_SERVES`]
/// serves of most value per step (travel and service) that can be made in
/// time stay in it, however far; the list stays in (distance, kind, node)
/// order. Checked on every step of vehicle 0 of a storage episode until a
/// node is scrapped (so that every node with an open assignment may be
/// served), and the episode must have steps where such a serve is farther
/// than every other candidate (the nearest list alone would have left it
/// out).
#[test]
fn far_serves_worth_the_trip_stay_candidates() {
    let scenario = resolve("storage").unwrap();
    let mut policy = sim_host::policy::GreedyPolicy;
    let mut episode = Episode::new(&scenario, 4, 8, 3, false);
    let plan = Arc::new(mission(
        &scenario,
        episode.assignments().0,
        initial_incidents(&episode.observation()),
    ));
    let mut rt = runtime(&plan, Budget::worst_case());
    let (mut full, mut beyond) = (0, 0);
    let scrapped = |e: &Episode| {
        e.nodes()
            .iter()
            .any(|n| n.state == runtime::world::NodeState::Scrapped)
    };
    while !episode.is_done() && !scrapped(&episode) {
        episode.perceive();
        let input = vehicle_input(&episode.observation(), 0, &[], &[]);
        let Ok(prepared) = rt.prepare(&input) else {
            episode.step(&mut policy);
            continue;
        };
        let list = &prepared.candidates;
        let key = |c: &Candidate| (c.distance, c.action.kind as u8, c.action.target.0);
        assert!(
            list.windows(2).all(|w| key(&w[0]) < key(&w[1])),
            "out of order"
        );
        if list.is_full() {
            full += 1;
            let serves = serves_by_value_per_step(&plan, &input, &prepared.routes);
            for (_, node, d) in serves.iter().take(FAR_SERVES) {
                let serve = |c: &Candidate| {
                    c.action.kind == ActionKind::Serve && c.action.target.0 == *node
                };
                assert!(
                    list.iter().any(serve),
                    "t {}: the serve at node {node} ({d} away) is left out",
                    input.t
                );
                let others = list.iter().filter(|c| c.action.target.0 != *node);
                if others.map(|c| c.distance).all(|other| other < *d) {
                    beyond += 1;
                }
            }
        }
        episode.step(&mut policy);
    }
    assert!(
        full > 0 && beyond > 0,
        "{full} full lists, {beyond} far serves beyond the rest"
    );
}
