//! Hardware in the loop with real processes: the same episode gives the same
//! metrics over shared memory as in process; a vehicle killed mid-episode is
//! caught at its deadline, the run goes on and the restarted vehicle rejoins;
//! a killed simulator leaves nothing that blocks the next run. Every run id
//! is unique to its test, every wait has a deadline, every process is reaped.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use sim_host::builtin::resolve;
use sim_host::episode::Episode;
use sim_host::hil::{HilPolicy, HilSettings};
use sim_host::policy::Policy;

fn exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_sim-host"))
}

fn run_id(test: &str) -> String {
    format!("test-{}-{test}", std::process::id())
}

/// Runs `sim-host ARGS` to the end (at most two minutes) and returns its stdout.
fn sim_host(args: &[&str]) -> String {
    let mut child = Command::new(exe())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = wait_for(&mut child, Duration::from_secs(120));
    let out = child.wait_with_output().unwrap();
    assert!(
        status,
        "sim-host {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Waits for `child` at most `limit` (then kills it); whether it succeeded.
fn wait_for(child: &mut Child, limit: Duration) -> bool {
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status.success();
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("a process did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn metrics(json: &str) -> Value {
    let value: Value = serde_json::from_str(json).unwrap();
    value[0]["metrics"].clone()
}

#[test]
fn hil_gives_the_same_metrics_as_the_runtime_in_process() {
    // The factory's run in sequence (no guesses), the others speculative.
    for (site, seed, sequential) in [
        ("airport", "0", false),
        ("factory", "1", true),
        ("storage", "2", false),
    ] {
        let run = run_id(&format!("same-{site}"));
        let mut args = vec![
            "hil",
            "--scenario",
            site,
            "--seed",
            seed,
            "--run",
            &run,
            "--json",
        ];
        if sequential {
            args.push("--sequential");
        }
        let hil = sim_host(&args);
        // A clean run ends in order: its vehicles exit by themselves and
        // no node of the run, alive or dead, is left in shared memory.
        assert_eq!(
            sim_host::hil::transport::nodes_of_run(&run),
            0,
            "run {run} left nodes behind"
        );
        let seeds = format!("{seed}..{}", seed.parse::<u64>().unwrap() + 1);
        let local = sim_host(&[
            "run",
            "--scenario",
            site,
            "--policy",
            "runtime",
            "--seeds",
            &seeds,
            "--json",
        ]);
        assert_eq!(metrics(&hil), metrics(&local), "{site} seed {seed}");
        // Bit for bit: the summary is the same text as `run --json`'s, the
        // link's figures come after it.
        let link_at = hil.find(",\n    \"hil\": ").expect("a hil block");
        let end = local.rfind("\n  }").expect("a summary object");
        assert_eq!(&hil[..link_at], &local[..end], "{site} seed {seed}");
        let value: Value = serde_json::from_str(&hil).unwrap();
        let vehicles = value[0]["hil"]["vehicles"].as_array().unwrap();
        for vehicle in vehicles {
            assert_eq!(vehicle["missed"], 0, "{vehicle}");
            assert!(vehicle["answered"].as_u64().unwrap() > 0);
        }
        // The speculative lockstep's corrections were taken (vehicle 0
        // never needs one): the same texts hold with them, and without.
        let corrected = |v: &Value| v["corrected"].as_u64().unwrap();
        let corrections: u64 = vehicles.iter().map(corrected).sum();
        assert_eq!(corrected(&vehicles[0]), 0);
        assert_eq!(
            corrections == 0,
            sequential,
            "{site}: {corrections} corrections"
        );
    }
}

fn vehicle(run: &str, id: usize) -> Child {
    Command::new(exe())
        .args(["vehicle", "--run", run, "--id", &id.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn a_killed_vehicle_is_caught_at_its_deadline_and_a_restarted_one_rejoins() {
    let scenario = resolve("factory").unwrap();
    let (agents, incidents) = scenario.default_team;
    let run = run_id("kill");
    let mut policy = HilPolicy::new(HilSettings {
        run: run.clone(),
        deadline: Duration::from_millis(50),
        spawn: Some(exe()),
        connect_timeout: Duration::from_secs(30),
        serial: Vec::new(),
        preamble: false,
        speculative: true,
    });
    policy.reset(4);
    let mut episode = Episode::new(&scenario, agents, incidents, 4, false);
    let (kill_at, restart_at) = (100u16, 110u16);
    let mut restarted: Option<Child> = None;
    let mut answered_before_restart = 0;
    while !episode.is_done() {
        let t = episode.t();
        if t == kill_at {
            let child = &mut policy.children()[1];
            child.kill().unwrap();
            child.wait().unwrap();
        }
        if t == restart_at {
            answered_before_restart = policy.stats()[1].answered;
            restarted = Some(vehicle(&run, 1));
        }
        episode.step(&mut policy);
    }
    assert!(policy.error().is_none(), "{:?}", policy.error());
    let stats = policy.stats().to_vec();
    policy.shut_down();
    if let Some(mut child) = restarted {
        let _ = child.kill();
        let _ = child.wait();
    }
    eprintln!(
        "vehicle 1 after a kill at step {kill_at} and a restart at {restart_at}: {:?}",
        (stats[1].answered, stats[1].missed, stats[1].late)
    );
    let steps = u64::from(scenario.steps);
    // Vehicle 1 answered every step before the kill, none while dead, and
    // answered again after its restart.
    assert_eq!(answered_before_restart, u64::from(kill_at), "{stats:?}");
    assert!(
        stats[1].missed >= u64::from(restart_at - kill_at),
        "{stats:?}"
    );
    assert!(
        stats[1].answered > answered_before_restart,
        "it never rejoined: {stats:?}"
    );
    assert!(
        stats[1].missed <= u64::from(restart_at - kill_at) + 20,
        "it took too long to rejoin: {stats:?}"
    );
    assert_eq!(stats[1].answered + stats[1].missed, steps);
    for v in [0, 2] {
        assert_eq!(stats[v].missed, 0, "vehicle {v}: {:?}", stats[v]);
        assert_eq!(stats[v].answered, steps);
    }
}

#[test]
fn a_killed_simulator_leaves_nothing_that_blocks_the_next_run() {
    let run = run_id("restart");
    // A simulator waiting for vehicles that never come has its node, the
    // mission and every vehicle service open; kill it there.
    let mut waiting = Command::new(exe())
        .args([
            "hil",
            "--scenario",
            "airport",
            "--run",
            &run,
            "--attach",
            "--connect-s",
            "60",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    waiting.kill().unwrap();
    waiting.wait().unwrap();
    // The next run with the same id starts, meets its vehicles and finishes.
    let hil = sim_host(&[
        "hil",
        "--scenario",
        "airport",
        "--seed",
        "2",
        "--run",
        &run,
        "--json",
    ]);
    let local = sim_host(&[
        "run",
        "--scenario",
        "airport",
        "--policy",
        "runtime",
        "--seeds",
        "2..3",
        "--json",
    ]);
    assert_eq!(metrics(&hil), metrics(&local));
}

#[test]
fn a_late_vehicle_gets_the_safe_state_for_each_late_step_and_is_counted() {
    let scenario = resolve("airport").unwrap();
    let run = run_id("late");
    let mut policy = HilPolicy::new(HilSettings {
        run: run.clone(),
        deadline: Duration::from_millis(10),
        spawn: None,
        connect_timeout: Duration::from_secs(30),
        serial: Vec::new(),
        preamble: false,
        speculative: true,
    });
    let mut vehicles: Vec<Child> = (0..2)
        .map(|v| {
            let mut command = Command::new(exe());
            command.args(["vehicle", "--run", &run, "--id", &v.to_string()]);
            if v == 1 {
                command.args(["--delay-ms", "25"]);
            }
            command
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let _ = sim_host::run::run_episode(&scenario, 2, 4, &mut policy, 6, false);
    let error = policy.error().map(ToString::to_string);
    let stats = policy.stats().to_vec();
    policy.shut_down();
    for child in &mut vehicles {
        let _ = child.kill();
        let _ = child.wait();
    }
    assert_eq!(error, None);
    let steps = u64::from(scenario.steps);
    assert_eq!(stats[0].answered, steps, "{:?}", stats[0]);
    assert_eq!(stats[1].answered, 0, "{:?}", stats[1]);
    assert_eq!(stats[1].missed, steps);
    assert!(
        stats[1].late > steps / 2,
        "late answers not counted: {:?}",
        stats[1]
    );
}

#[test]
fn a_vehicle_whose_simulator_goes_away_before_the_mission_stops_waiting() {
    use iceoryx2::prelude::*;
    use sim_host::hil::transport::{self, MissionPacket};
    let run = run_id("orphan");
    let node = transport::node(&transport::node_name("test-simulator", &run)).unwrap();
    let missions =
        transport::pubsub::<MissionPacket>(&node, &format!("edei/{run}/mission"), 1).unwrap();
    let publisher = missions.publisher_builder().create().unwrap();
    let mut child = Command::new(exe())
        .args(["vehicle", "--run", &run, "--id", "0"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The vehicle is waiting for the mission once it has subscribed.
    let started = Instant::now();
    while missions.dynamic_config().number_of_subscribers() == 0 {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the vehicle never subscribed"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(publisher);
    let succeeded = wait_for(&mut child, Duration::from_secs(25));
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!succeeded);
    // It stopped because the simulator went away, not at the end of its
    // 30 s wait for the mission.
    assert!(stderr.contains("went away"), "{stderr}");
}

#[test]
fn outside_observers_on_a_vehicles_services_do_not_stop_the_run() {
    use sim_host::hil::transport::{self, OBSERVERS, Packet};
    let scenario = resolve("airport").unwrap();
    let run = run_id("observers");
    // OBSERVERS outside processes' worth of subscribers and listeners on
    // vehicle 0's output, opened before the run starts.
    let node = transport::node(&transport::node_name("test-observer", &run)).unwrap();
    let [_, output, _, wake_out] = transport::names(&run, 0);
    let frames = transport::pubsub::<Packet>(&node, &output, 0).unwrap();
    let wakes = transport::events(&node, &wake_out).unwrap();
    let subscribers: Vec<_> = (0..OBSERVERS)
        .map(|_| frames.subscriber_builder().create().unwrap())
        .collect();
    let listeners: Vec<_> = (0..OBSERVERS)
        .map(|_| wakes.listener_builder().create().unwrap())
        .collect();
    let mut policy = HilPolicy::new(HilSettings {
        run: run.clone(),
        deadline: Duration::from_millis(200),
        spawn: Some(exe()),
        connect_timeout: Duration::from_secs(30),
        serial: Vec::new(),
        preamble: false,
        speculative: true,
    });
    policy.reset(0);
    let mut episode = Episode::new(&scenario, 2, 4, 0, false);
    while !episode.is_done() {
        episode.step(&mut policy);
    }
    assert!(policy.error().is_none(), "{:?}", policy.error());
    // The observers see vehicle 0's answers.
    let seen = subscribers[0].receive().unwrap().is_some();
    let stats = policy.stats().to_vec();
    policy.shut_down();
    drop((subscribers, listeners));
    assert!(seen, "an observer got no frame");
    for (v, s) in stats.iter().enumerate() {
        assert_eq!(s.missed, 0, "vehicle {v}: {s:?}");
        assert_eq!(s.answered, u64::from(scenario.steps), "vehicle {v}");
    }
}

#[test]
fn a_simulator_killed_at_start_up_leaves_a_rerun_that_works_or_says_the_way_out() {
    // Killed at several moments of its start-up (before, while and after it
    // creates its services), then the same run id again.
    for delay_ms in [0u64, 1, 2, 4, 8, 16, 32] {
        let run = run_id(&format!("startup-{delay_ms}"));
        let team = ["--scenario", "airport", "--agents", "1", "--incidents", "2"];
        let mut starting = Command::new(exe())
            .args(["hil", "--run", &run, "--attach", "--connect-s", "60"])
            .args(team)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        starting.kill().unwrap();
        starting.wait().unwrap();
        let mut rerun = Command::new(exe())
            .args(["hil", "--run", &run, "--seed", "0"])
            .args(team)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let succeeded = wait_for(&mut rerun, Duration::from_secs(120));
        let out = rerun.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            succeeded || (stderr.contains("half-created") && stderr.contains("--run")),
            "killed after {delay_ms} ms, the rerun failed without the way out: {stderr}"
        );
    }
}
