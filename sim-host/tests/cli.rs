//! The command line: outputs, JSON shape and exit codes.

use std::path::PathBuf;
use std::process::{Command, Output};

fn sim_host(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sim-host"))
        .args(args)
        .output()
        .expect("sim-host runs")
}

fn temp_file(name: &str, contents: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sim-host-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, contents).unwrap();
    path
}

#[test]
fn json_is_repeatable_and_has_the_documented_shape() {
    let args = [
        "run",
        "--scenario",
        "airport",
        "--agents",
        "2",
        "--incidents",
        "4",
        "--seeds",
        "3..9",
        "--json",
    ];
    let first = sim_host(&args);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert_eq!(first.stdout, sim_host(&args).stdout);
    let rows: serde_json::Value = serde_json::from_slice(&first.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), sim_host::policy::host_policies().len());
    for row in rows {
        for part in ["W_succ", "W_is", "W_r"] {
            let m = &row["reward_parts"][part];
            assert!(m["mean"].is_number(), "{part} in {row}");
        }
        assert_eq!(row["scenario"], "airport");
        assert_eq!(row["agents"], 2);
        assert_eq!(row["incidents"], 4);
        assert_eq!(row["episodes"], 6);
        for metric in ["rate_s", "rate_f", "reward", "TE", "IT"] {
            let m = &row["metrics"][metric];
            assert!(
                m["mean"].is_number() && m["ci95"].is_number(),
                "{metric} in {row}"
            );
        }
        for rate in ["rate_s", "rate_f", "TE", "IT"] {
            let x = row["metrics"][rate]["mean"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&x));
        }
    }
}

#[test]
fn table_has_a_row_per_policy() {
    let out = sim_host(&[
        "run",
        "--scenario",
        "factory",
        "--policy",
        "greedy,assignment",
        "--seeds",
        "0..4",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("TP") && text.contains("rate_f"));
    assert!(text.lines().any(|l| l.starts_with("greedy ")));
    assert!(text.lines().any(|l| l.starts_with("assignment ")));
    assert!(text.lines().any(|l| l.starts_with("paper greedy")));
}

#[test]
fn broken_scenario_exits_2_with_its_place() {
    let text = sim_host_builtin("storage").replacen("assets = 100", "assets = -100", 1);
    let path = temp_file("broken.toml", text.as_bytes());
    let out = sim_host(&["validate", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    let line = text
        .lines()
        .position(|l| l.contains("assets = -100"))
        .unwrap()
        + 1;
    assert!(stderr.contains(&format!("broken.toml:{line}:")), "{stderr}");
    assert!(stderr.contains("area.assets"), "{stderr}");

    let garbage = temp_file("garbage.toml", &[0x89, b'P', b'N', b'G', 0, 0, 0xff]);
    let out = sim_host(&[
        "run",
        "--scenario",
        garbage.to_str().unwrap(),
        "--seeds",
        "0..1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not UTF-8"));
}

#[test]
fn bad_arguments_exit_2() {
    for args in [
        &["run", "--seeds", "5..5"][..],
        &["run", "--seeds", "x"][..],
        &["run", "--policy", "nope", "--seeds", "0..1"][..],
        &["run", "--agents", "20", "--seeds", "0..1"][..],
        &["run", "--incidents", "1000", "--seeds", "0..1"][..],
        &["run", "--scenario", "no-such-site", "--seeds", "0..1"][..],
    ] {
        let out = sim_host(args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(!out.stderr.is_empty());
    }
}

#[test]
fn render_writes_an_svg() {
    let path = std::env::temp_dir().join(format!("sim-host-render-{}.svg", std::process::id()));
    let out = sim_host(&[
        "render",
        "--scenario",
        "factory",
        "--seed",
        "2",
        "--policy",
        "assignment",
        "--out",
        path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("t = 0") && svg.contains("t = 500"));
    let _ = std::fs::remove_file(path);
}

#[test]
fn scenarios_lists_the_three_sites() {
    let out = sim_host(&["scenarios"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for (site, size) in [
        ("storage", "24x36 grid, 224 nodes, 700 steps"),
        ("factory", "25x32 grid, 40 nodes, 500 steps"),
        ("airport", "13x21 grid, 31 nodes, 180 steps"),
    ] {
        assert!(text.contains(site) && text.contains(size), "{text}");
    }
}

#[test]
fn capacity_prints_the_line_that_sizes_a_build_to_a_site() {
    let out = sim_host(&["capacity", "--scenario", "factory"]);
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        "nodes=40,lanes=45,spread=84,assignments=176\n"
    );
    let out = sim_host(&["capacity", "--scenario", "no-such-site"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("no-such-site") && err.contains("not a built-in site"),
        "{err}"
    );
}

fn sim_host_builtin(name: &str) -> String {
    sim_host::builtin::find(name).unwrap().text.to_string()
}

#[test]
fn runtime_results_say_where_their_weights_come_from() {
    let out = sim_host(&[
        "run",
        "--scenario",
        "airport",
        "--policy",
        "runtime,runtime-nopred",
        "--seeds",
        "0..2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.lines().any(|l| l.starts_with("runtime ")), "{text}");
    let provenance = text
        .lines()
        .find(|l| l.starts_with("runtime weights:"))
        .expect("a provenance line");
    // The line names how the weights were made (imitation weights must never pass for trained).
    assert!(
        provenance.contains("predictor Imitation") || provenance.contains("predictor Trained"),
        "{provenance}"
    );
    assert!(
        provenance.contains("actor edei-actor kind="),
        "{provenance}"
    );
}

#[test]
fn predictions_are_scored_beside_the_analytic_spread() {
    let out = sim_host(&[
        "predictions",
        "--scenario",
        "airport",
        "--seeds",
        "0..2",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for row in rows {
        let auc = row["auc"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&auc), "{row}");
        assert!(row["samples"].as_u64().unwrap() > 0);
        assert_eq!(row["samples"], rows[0]["samples"]);
    }
}

#[test]
fn paired_with_gives_each_policy_its_paired_difference() {
    let out = sim_host(&[
        "run",
        "--scenario",
        "factory",
        "--policy",
        "greedy,assignment",
        "--paired-with",
        "assignment",
        "--seeds",
        "0..6",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let diff =
        |row: &serde_json::Value| row["paired"]["metrics"]["rate_s"]["mean"].as_f64().unwrap();
    assert_eq!(rows[0]["paired"]["against"], "assignment");
    // Against itself the difference is exactly zero; greedy's is its own
    // mean minus assignment's, seed by seed.
    assert_eq!(diff(&rows[1]), 0.0);
    let mean = |row: &serde_json::Value| row["metrics"]["rate_s"]["mean"].as_f64().unwrap();
    assert!((diff(&rows[0]) - (mean(&rows[0]) - mean(&rows[1]))).abs() < 1e-12);
    let table = sim_host(&[
        "run",
        "--scenario",
        "factory",
        "--policy",
        "greedy",
        "--paired-with",
        "assignment",
        "--seeds",
        "0..4",
    ]);
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(text.contains("greedy - assignment: TP"), "{text}");
    let bad = sim_host(&["run", "--paired-with", "nobody", "--seeds", "0..2"]);
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn calibrate_scores_both_targets_and_refuses_bad_numbers() {
    let out = sim_host(&[
        "calibrate",
        "--scenario",
        "airport",
        "--growth",
        "0.18,0.24",
        "--seeds",
        "1000000..1000002",
        "--top",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.matches(": loss ").count(), 2, "{text}");
    assert!(text.contains("= greedy "), "{text}");
    assert!(text.contains("oracle, full information (4, 8)"), "{text}");
    assert!(text.contains("paper best TE 9.2%, rate_f 49.4%"), "{text}");
    assert!(text.contains("incidents found at severity"), "{text}");
    let bad = sim_host(&["calibrate", "--scenario", "airport", "--growth", "nan"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("not a finite number"));
}

/// Issue: huge seed ranges aborted on allocation or overflowed; they are
/// now refused with a clear error (exit 2).
#[test]
fn a_huge_seed_range_is_refused_clearly() {
    for range in ["0..1000000000", "0..18446744073709551615"] {
        let out = sim_host(&["run", "--seeds", range]);
        assert_eq!(out.status.code(), Some(2), "{range}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("at most 1000000 per run"), "{err}");
    }
}

/// Issue: writing to a full disk or a closed pipe panicked (exit 101); it
/// is now a one-line error with exit 1.
#[test]
fn a_full_disk_is_an_error_not_a_panic() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        eprintln!("no /dev/full here: skipped");
        return;
    };
    let out = Command::new(env!("CARGO_BIN_EXE_sim-host"))
        .args([
            "run",
            "--scenario",
            "airport",
            "--policy",
            "greedy",
            "--seeds",
            "0..2",
            "--json",
        ])
        .stdout(full)
        .output()
        .expect("sim-host runs");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("cannot write the output"), "{err}");
}

/// Writing into a pipe whose reader is gone ends with exit 1, no panic.
#[test]
fn a_closed_pipe_is_an_error_not_a_panic() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sim-host"))
        .args(["scenarios"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("sim-host runs");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("sim-host ends");
    assert_ne!(
        out.status.code(),
        Some(101),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
}

/// Issue: calibrate on a site the paper does not report printed a loss of
/// "-0.00000", and a site with too few incident nodes was labelled (4, 8);
/// both are refused now. A vehicle id beyond the largest team is refused.
#[test]
fn calibrate_and_vehicle_refuse_what_they_cannot_do() {
    let renamed =
        sim_host::builtin::SITES[2]
            .text
            .replacen("name = \"airport\"", "name = \"harbour\"", 1);
    let file = temp_file("harbour.toml", renamed.as_bytes());
    let out = sim_host(&[
        "calibrate",
        "--scenario",
        file.to_str().unwrap(),
        "--seeds",
        "0..1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("reports no figures"));
    let few = sim_host::builtin::SITES[2].text.replacen(
        "initial_areas = [\"checkin\", \"security\", \"sorting\", \"cargo\", \"buildup\"]",
        "initial_areas = [\"checkin\"]",
        1,
    );
    assert_ne!(few, sim_host::builtin::SITES[2].text);
    let file = temp_file("few.toml", few.as_bytes());
    let out = sim_host(&[
        "calibrate",
        "--scenario",
        file.to_str().unwrap(),
        "--seeds",
        "0..1",
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("initial incidents asked for"));
    let out = sim_host(&["vehicle", "--run", "nobody", "--id", "9"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("vehicles 0..8"));
}

/// Issue: `per_vehicle x agents` above the mission's 1024 assignments was
/// cut without a word; such a team is refused now.
#[test]
fn a_team_with_too_many_assignments_is_refused() {
    let text =
        sim_host::builtin::SITES[0]
            .text
            .replacen("per_vehicle = 21", "per_vehicle = 200", 1);
    assert_ne!(text, sim_host::builtin::SITES[0].text);
    let file = temp_file("busy.toml", text.as_bytes());
    let path = file.to_str().unwrap();
    let out = sim_host(&[
        "run",
        "--scenario",
        path,
        "--agents",
        "8",
        "--seeds",
        "0..1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("1600 assignments, more than the 1024"),
        "{err}"
    );
    let fine = sim_host(&[
        "run",
        "--scenario",
        path,
        "--agents",
        "4",
        "--policy",
        "greedy",
        "--seeds",
        "0..1",
    ]);
    assert!(
        fine.status.success(),
        "{}",
        String::from_utf8_lossy(&fine.stderr)
    );
}

#[test]
fn a_serial_address_that_is_not_host_port_is_refused_at_once() {
    let out = sim_host(&[
        "hil",
        "--scenario",
        "airport",
        "--agents",
        "1",
        "--incidents",
        "2",
        "--serial",
        "not-an-address",
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Refused by the address check, not after the connection retries.
    assert!(stderr.contains("not HOST:PORT"), "{stderr}");
}
