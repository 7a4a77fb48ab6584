//! MADDPG / P-MADDPG training end to end: the `trainer train` command on a
//! small budget, its critic loss going down, and a run killed with SIGKILL
//! and resumed from its checkpoint ending exactly where an uninterrupted run
//! ends.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use trainer::marl::files::FloatActor;

fn trainer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_trainer"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("edei-marl-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The small run of the acceptance test: P-MADDPG on the factory, 3 vehicles
/// and 6 incidents, 16 episodes (8 rounds of 2).
fn small_run(out: &Path, resume: bool) -> Command {
    run_of(out, resume, "16")
}

fn run_of(out: &Path, resume: bool, episodes: &str) -> Command {
    let mut c = trainer();
    c.args([
        "train",
        "--algo",
        "p-maddpg",
        "--scenario",
        "factory",
        "--agents",
        "3",
        "--incidents",
        "6",
        "--episodes",
        episodes,
        "--updates",
        "24",
        "--checkpoint-every",
        "1",
        "--validate-every",
        "4",
        "--validation-episodes",
        "2",
        "--teacher",
        "assignment-guard",
        "--imitation",
        "0.5",
        "--out",
    ])
    .arg(out);
    if resume {
        c.arg("--resume");
    }
    c
}

/// The finite values of a curve column.
fn column(out: &Path, name: &str) -> Vec<f64> {
    let csv = std::fs::read_to_string(out.join("curve.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(column).unwrap().parse::<f64>().unwrap())
        .filter(|v| v.is_finite())
        .collect()
}

fn critic_losses(out: &Path) -> Vec<f64> {
    column(out, "critic_loss")
}

#[test]
fn a_small_p_maddpg_run_trains_exports_and_resumes_exactly_after_a_kill() {
    // Uninterrupted.
    let whole = scratch("whole");
    let output = small_run(&whole, false).output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("int8 agrees with float"), "{stdout}");
    for file in [
        "actor.float",
        "actor.tflite",
        "curve.csv",
        "curve.svg",
        "checkpoint.bin",
    ] {
        assert!(whole.join(file).exists(), "{file} missing");
    }
    let losses = critic_losses(&whole);
    assert!(losses.len() >= 4, "too few rounds with updates: {losses:?}");
    let head = (losses[0] + losses[1]) / 2.0;
    let tail = (losses[losses.len() - 2] + losses[losses.len() - 1]) / 2.0;
    assert!(
        tail < head,
        "critic loss did not go down: {losses:?} ({head} -> {tail})"
    );
    // The critic-quality figure is logged at each validation (rounds 4, 8)
    // and is an R^2: at most 1.
    let r2 = column(&whole, "critic_r2");
    assert_eq!(r2.len(), 2, "critic R^2 per validation: {r2:?}");
    assert!(r2.iter().all(|r| *r <= 1.0), "{r2:?}");

    // Killed with SIGKILL once a few checkpoints exist, then resumed.
    let killed = scratch("killed");
    let mut child = small_run(&killed, false)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let checkpoint = killed.join("checkpoint.bin");
    let started = Instant::now();
    let mut seen = 0;
    let mut last_len = 0;
    while started.elapsed() < Duration::from_secs(600) {
        // Each checkpoint is longer than the last (its curve has grown).
        if let Ok(meta) = std::fs::metadata(&checkpoint)
            && meta.len() != last_len
        {
            last_len = meta.len();
            seen += 1;
        }
        if seen >= 3 || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "the run finished before it could be killed; the test needs a longer run"
    );
    assert!(
        checkpoint.exists(),
        "no checkpoint was written before the kill"
    );
    let resumed = small_run(&killed, true).output().unwrap();
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let a = FloatActor::load(&whole.join("actor.float")).unwrap();
    let b = FloatActor::load(&killed.join("actor.float")).unwrap();
    assert_eq!(a.layers, b.layers, "the resumed run's actor differs");
    let drop_wall = |csv: String| -> Vec<String> {
        csv.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(3);
                f.join(",")
            })
            .collect()
    };
    assert_eq!(
        drop_wall(std::fs::read_to_string(whole.join("curve.csv")).unwrap()),
        drop_wall(std::fs::read_to_string(killed.join("curve.csv")).unwrap()),
        "the resumed run's curve differs"
    );
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&killed);
}

#[test]
fn a_checkpoint_from_other_settings_is_refused() {
    let out = scratch("mismatch");
    let output = run_of(&out, false, "2").output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let again = small_run(&out, false).output().unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));
    let mut other = small_run(&out, true);
    other.args(["--seed", "2"]);
    let refused = other.output().unwrap();
    assert!(!refused.status.success());
    let message = String::from_utf8_lossy(&refused.stderr);
    assert!(message.contains("other settings"), "{message}");
    let _ = std::fs::remove_dir_all(&out);
}
