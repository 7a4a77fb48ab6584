//! The firmware on an emulated Cortex-M4 (QEMU mps2-an386, `-icount
//! shift=5`): it answers recorded episodes of all three sites with the same
//! bytes as the host runtime, a worst-case decision stays within the cost
//! budget, and flash and RAM stay within theirs.
//!
//! Needs `qemu-system-arm` and the `thumbv7em-none-eabihf` target (the
//! README's test command installs both); the firmware is built by the test.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use runtime::mission::Mission;
use sim_host::builtin::resolve;
use sim_host::record::{Recorded, record, worst_case};

/// Instructions a decision may take in the worst case at 224 nodes (every
/// node on incident, a full candidate list). Measured as SysTick ticks under
/// `-icount shift=5` and converted with the firmware's own calibration loop
/// (0.8 ticks per instruction); the counts are the same on every run.
/// Every budget here is the measured figure plus at most 10%, so that a
/// slowdown or growth fails the test (measured: 494,172).
const DECISION_BUDGET_INSTRUCTIONS: u64 = 541_000;
/// The aim of the fixed-budget work for the worst case at 224 nodes, at
/// most (measured 494,172).
const DECISION_AIM_INSTRUCTIONS: u64 = 500_000;
/// Mean instructions per decision of each site's recorded episode (seed 0,
/// every vehicle), at most: measured storage 247,150 (vehicle 1; vehicle
/// 0 244,221), factory 67,521 (vehicle 1), airport 43,553 (vehicle 3),
/// plus at most 10% of vehicle 0's. They
/// follow the shipped actors' decisions, so a new actor may move them.
const TYPICAL_BUDGET_INSTRUCTIONS: [(&str, u64); 3] = [
    ("storage", 269_000),
    ("factory", 72_400),
    ("airport", 46_000),
];
/// The aims of the fixed-budget work for a typical decision, the mean over
/// vehicle 0 of each site's recorded episode: at most 250,000 instructions
/// at 224 nodes (storage), 150,000 on the factory and the airport
/// (measured 244,221, 65,869 and 41,842).
const TYPICAL_AIM_INSTRUCTIONS: [(&str, u64); 3] = [
    ("storage", 250_000),
    ("factory", 150_000),
    ("airport", 150_000),
];
/// Flash: vector table, code, constants and initialized data, at most
/// 128 KiB, the aim (measured 125,944 bytes; sized for storage 125,772:
/// 3.9% below it).
const FLASH_BUDGET: u64 = 128 * 1024;
/// RAM: static data plus the stack's high-water mark, boot or steps
/// (measured 72,500 bytes), plus at most 5%: the stack is where a regression
/// hides (an out-of-line frame decoder once took 8,200 bytes more).
const RAM_BUDGET: u64 = 75_000;
/// RAM of the firmware sized to the storage site (`EDEI_CAPACITY`), on the
/// same run: at most 48 KiB, the storage deployment's goal (measured
/// 48,776 bytes: 376 below it).
const SIZED_RAM_BUDGET: u64 = 48 * 1024;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the workspace")
        .to_path_buf()
}

/// Builds the firmware's QEMU board (`firmware/boards/mps2-an386`) once
/// (release, Cortex-M4F) with the general capacities and returns its ELF.
fn firmware() -> &'static Path {
    static ELF: OnceLock<PathBuf> = OnceLock::new();
    ELF.get_or_init(|| build_firmware(None))
}

/// The same board sized to the storage site (`EDEI_CAPACITY` from
/// `sim_host::link::capacity`), built once into a target folder of its own.
fn storage_firmware() -> &'static Path {
    static ELF: OnceLock<PathBuf> = OnceLock::new();
    ELF.get_or_init(|| {
        let storage = resolve("storage").unwrap();
        build_firmware(Some(&sim_host::link::capacity(&storage)))
    })
}

/// Builds the QEMU board with `capacity` (an `EDEI_CAPACITY` line; `None`:
/// the general build, whatever the environment says, with the board's
/// `kernels` example beside it) and returns its ELF.
fn build_firmware(capacity: Option<&str>) -> PathBuf {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace().join("target"));
    let target = match capacity {
        Some(_) => target.join("sized"),
        None => target,
    };
    let mut command = Command::new(cargo);
    command
        .args([
            "build",
            "--release",
            "-p",
            "firmware-mps2-an386",
            "--target",
            "thumbv7em-none-eabihf",
            "--target-dir",
        ])
        .arg(&target)
        .current_dir(workspace());
    match capacity {
        Some(line) => command.env("EDEI_CAPACITY", line),
        None => command
            .env_remove("EDEI_CAPACITY")
            .args(["--bins", "--example", "kernels"]),
    };
    let status = command.status().expect("cargo runs");
    assert!(
        status.success(),
        "the firmware ({capacity:?}) does not build for thumbv7em-none-eabihf"
    );
    target.join("thumbv7em-none-eabihf/release/firmware-mps2-an386")
}

/// What one firmware run printed.
#[derive(Debug, Default)]
struct Run {
    decided: u32,
    by_policy: u32,
    bad_frames: u32,
    max_ticks: u32,
    mean_ticks: u32,
    ticks_per_million: u64,
    boot_stack: u64,
    step_stack: u64,
    /// Mean ticks per decision in each part of the step, in step order.
    parts: Vec<(String, u64)>,
    /// Decisions the cost model was checked on, and how many it did not
    /// bound.
    modelled: u32,
    over_model: u32,
    /// The largest measured / modelled instructions of a decision, per mille.
    model_per_mille: u64,
    /// With `samples`: per decision and part, (part, operations,
    /// instructions).
    samples: Vec<(String, u64, u64)>,
}

/// Runs the firmware in QEMU on `dir`'s mission and `inputs` for
/// `vehicle`; returns whether it exited with success and what it printed.
/// Fails the test after two minutes (the QEMU process is killed).
fn qemu(dir: &Path, vehicle: usize, inputs: &[u8]) -> (bool, String) {
    qemu_with(dir, vehicle, inputs, &[])
}

/// [`qemu`] with further command-line words for the firmware.
fn qemu_with(dir: &Path, vehicle: usize, inputs: &[u8], extra: &[&str]) -> (bool, String) {
    qemu_on(firmware(), dir, vehicle, inputs, extra)
}

/// [`qemu_with`] on the firmware `elf`.
fn qemu_on(
    elf: &Path,
    dir: &Path,
    vehicle: usize,
    inputs: &[u8],
    extra: &[&str],
) -> (bool, String) {
    let input = dir.join(format!("v{vehicle}.in"));
    let output = dir.join(format!("v{vehicle}.firmware.out"));
    std::fs::write(&input, inputs).unwrap();
    let mut config = String::from("enable=on,target=native,arg=firmware");
    for arg in [
        dir.join("mission.bin").display().to_string(),
        input.display().to_string(),
        output.display().to_string(),
        vehicle.to_string(),
    ]
    .into_iter()
    .chain(extra.iter().map(|w| w.to_string()))
    {
        assert!(!arg.contains(','), "QEMU's option syntax cannot take {arg}");
        config.push_str(",arg=");
        config.push_str(&arg);
    }
    let mut child = Command::new("qemu-system-arm")
        .args(["-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic"])
        .args([
            "-semihosting-config",
            &config,
            "-icount",
            "shift=5",
            "-kernel",
        ])
        .arg(elf)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("qemu-system-arm is installed (apt-get install qemu-system-arm)");
    // Read the output as it comes, so that a long report never fills the pipe.
    let drain = |pipe: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut text = String::new();
            if let Some(mut pipe) = pipe {
                let _ = std::io::Read::read_to_string(&mut pipe, &mut text);
            }
            text
        })
    };
    let stdout = drain(child.stdout.take().map(|p| Box::new(p) as _));
    let stderr = drain(child.stderr.take().map(|p| Box::new(p) as _));
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the firmware did not finish within two minutes");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = stdout.join().unwrap_or_default() + &stderr.join().unwrap_or_default();
    (status.success(), text)
}

/// Runs the firmware as [`qemu`] does and returns its report and output
/// frames; fails the test on a non-zero exit.
fn run(dir: &Path, vehicle: usize, inputs: &[u8]) -> (Run, Vec<u8>) {
    run_with(dir, vehicle, inputs, &[])
}

/// [`run`] with further command-line words for the firmware.
fn run_with(dir: &Path, vehicle: usize, inputs: &[u8], extra: &[&str]) -> (Run, Vec<u8>) {
    run_on(firmware(), dir, vehicle, inputs, extra)
}

/// [`run_with`] on the firmware `elf`.
fn run_on(elf: &Path, dir: &Path, vehicle: usize, inputs: &[u8], extra: &[&str]) -> (Run, Vec<u8>) {
    let (success, text) = qemu_on(elf, dir, vehicle, inputs, extra);
    assert!(success, "the firmware failed: {text}");
    let mut report = Run::default();
    for line in text.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        let number = |key: &str| {
            words
                .iter()
                .position(|w| *w == key)
                .and_then(|i| words.get(i + 1))
                .and_then(|v| v.parse::<u64>().ok())
        };
        match words.first() {
            Some(&"decided") => {
                report.decided = number("decided").unwrap() as u32;
                report.by_policy = number("policy").unwrap() as u32;
                report.bad_frames = number("bad-frames").unwrap() as u32;
            }
            Some(&"ticks-per-decision") => {
                report.mean_ticks = number("mean").unwrap() as u32;
                report.max_ticks = number("max").unwrap() as u32;
            }
            Some(&"ticks-per-million-instructions") => {
                report.ticks_per_million = number("ticks-per-million-instructions").unwrap();
            }
            Some(&"cost-model") => {
                report.modelled = number("decisions").unwrap() as u32;
                report.over_model = number("over").unwrap() as u32;
                report.model_per_mille = number("worst-per-mille").unwrap();
            }
            Some(&"cost-sample") => {
                if let [_, name, ops, spent] = words[..] {
                    report.samples.push((
                        name.to_string(),
                        ops.parse().unwrap(),
                        spent.parse().unwrap(),
                    ));
                }
            }
            Some(&"ticks-per-part") => {
                if let [_, name, ticks] = words[..] {
                    report
                        .parts
                        .push((name.to_string(), ticks.parse().unwrap()));
                }
            }
            Some(&"stack-high-water") => {
                report.boot_stack = number("boot").unwrap();
                report.step_stack = number("steps").unwrap();
            }
            _ => {}
        }
    }
    let output = dir.join(format!("v{vehicle}.firmware.out"));
    (report, std::fs::read(&output).unwrap())
}

impl Run {
    /// Instructions for `ticks`, by the firmware's calibration.
    fn instructions(&self, ticks: u32) -> u64 {
        assert!(self.ticks_per_million > 0, "no calibration line: {self:?}");
        u64::from(ticks) * 1_000_000 / self.ticks_per_million
    }

    /// The mean instructions per decision of each part, checked to account
    /// for the decision: the parts' sum is the mean decision, but for the
    /// last clock read and the rounding of the means; and the runtime's
    /// cost model checked to bound every decision.
    fn parts(&self) -> String {
        assert_eq!(self.modelled, self.decided, "{self:?}");
        assert_eq!(
            self.over_model, 0,
            "the cost model did not bound {} of {} decisions",
            self.over_model, self.modelled
        );
        let names: Vec<&str> = runtime::probe::Part::ALL.iter().map(|p| p.name()).collect();
        let got: Vec<&str> = self.parts.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(got, names, "the firmware's parts: {self:?}");
        let sum: u64 = self.parts.iter().map(|(_, t)| t).sum();
        let mean = u64::from(self.mean_ticks);
        assert!(
            sum <= mean && sum + mean / 50 + 50 >= mean,
            "the parts ({sum} ticks) do not account for the decision ({mean}): {self:?}"
        );
        let parts = self
            .parts
            .iter()
            .map(|(name, ticks)| format!("{name} {}", self.instructions(*ticks as u32)))
            .collect::<Vec<_>>()
            .join(", ");
        format!(
            "{parts}; the model bounds every decision, the closest at {:.1}% of its bound",
            self.model_per_mille as f64 / 10.0
        )
    }
}

fn recorded(site: &str, seed: u64) -> (Recorded, PathBuf) {
    // A folder per call: tests run at once, and two of them may replay the
    // same episode (each writes its own input and output files there).
    static CALLS: AtomicUsize = AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, Ordering::Relaxed);
    let scenario = resolve(site).unwrap();
    let (agents, incidents) = scenario.default_team;
    let recorded = record(&scenario, agents, incidents, seed).unwrap();
    let dir = std::env::temp_dir().join(format!(
        "edei-firmware-{}-{call}-{site}-{seed}",
        std::process::id()
    ));
    recorded.write(&dir).unwrap();
    (recorded, dir)
}

#[test]
fn the_firmware_answers_every_vehicle_of_each_site_with_the_host_runtimes_bytes() {
    for site in ["storage", "factory", "airport"] {
        let (recorded, dir) = recorded(site, 0);
        for (v, vehicle) in recorded.vehicles.iter().enumerate() {
            let frames = vehicle.inputs.iter().filter(|b| **b == 0).count() as u32;
            let (report, outputs) = run(&dir, v, &vehicle.inputs);
            assert_eq!(report.decided, frames, "{site} vehicle {v}: {report:?}");
            assert_eq!(report.bad_frames, 0);
            assert!(
                outputs == vehicle.outputs,
                "{site} vehicle {v}: the firmware's output frames differ from the host's"
            );
            let (mean, max) = (
                report.instructions(report.mean_ticks),
                report.instructions(report.max_ticks),
            );
            eprintln!(
                "{site} vehicle {v}: {frames} decisions identical; instructions per decision mean {mean} max {max}; mean by part: {}",
                report.parts()
            );
            let budget = of_site(&TYPICAL_BUDGET_INSTRUCTIONS, site);
            assert!(
                mean <= budget,
                "{site} vehicle {v}: {mean} instructions per decision on average, over the budget of {budget}"
            );
            let aim = of_site(&TYPICAL_AIM_INSTRUCTIONS, site);
            assert!(
                v != 0 || mean <= aim,
                "{site} vehicle 0: {mean} instructions per decision on average, over the aim of {aim}"
            );
            // The worst case's budget holds for every recorded decision
            // too (a step after a gap catches the belief up: at most
            // MAX_CATCH_UP spreads).
            assert!(
                max <= DECISION_BUDGET_INSTRUCTIONS,
                "{site} vehicle {v}: a decision of {max} instructions, over the worst case's budget of {DECISION_BUDGET_INSTRUCTIONS}"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// A site's figure in a table of them.
fn of_site(table: &[(&str, u64)], site: &str) -> u64 {
    table
        .iter()
        .find(|(s, _)| *s == site)
        .map(|(_, figure)| *figure)
        .unwrap()
}

/// The output frames a host runtime gives vehicle `vehicle` of `mission`
/// for the input frames `inputs` (as the recording's are made).
fn host_answers(mission: &Mission, vehicle: u8, inputs: &[u8]) -> Vec<u8> {
    use runtime::decision::{Options, Runtime};
    use runtime::frame::{self, FrameKind, Header, MAX_ENCODED, MAX_FRAME, Receiver};
    use runtime::message::VehicleInput;
    let weights = runtime::weights::GruWeights::embedded().unwrap();
    let mut runtime = Box::new(Runtime::new(mission, weights, Options::deployed(vehicle)));
    let mut receiver = Receiver::new(FrameKind::Input, vehicle);
    let (mut scratch, mut wire) = (vec![0u8; MAX_FRAME], vec![0u8; MAX_ENCODED]);
    let mut answers = Vec::new();
    for (seq, encoded) in inputs.split_inclusive(|b| *b == 0).enumerate() {
        let (input, _) = receiver
            .receive_cobs::<VehicleInput>(encoded, &mut scratch)
            .unwrap();
        let output = runtime.step(&input);
        let header = Header {
            kind: FrameKind::Output,
            vehicle,
            seq: seq as u32,
        };
        let n = frame::encode_cobs(header, &output, &mut scratch, &mut wire).unwrap();
        answers.extend_from_slice(&wire[..n]);
    }
    answers
}

/// Six decisions of every node on incident, each with new severities (so
/// each builds the exposures' sums from nothing): within the budget, and
/// the host runtime's answers, byte for byte.
#[test]
fn a_worst_case_decision_at_224_nodes_stays_within_the_budget() {
    let (recorded, dir) = recorded("storage", 1);
    let mission = Mission::from_bytes(&recorded.mission).unwrap();
    assert_eq!(mission.site.node_count(), 224);
    let inputs = worst_case(&mission, &recorded.vehicles[0].inputs, 0, 6).unwrap();
    let (report, outputs) = run(&dir, 0, &inputs);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(report.decided, 6, "{report:?}");
    assert!(
        outputs == host_answers(&mission, 0, &inputs),
        "the worst case's output frames differ from the host runtime's"
    );
    assert_eq!(
        report.by_policy, 6,
        "the worst case must be decided by the policy: {report:?}"
    );
    let worst = report.instructions(report.max_ticks);
    eprintln!(
        "worst case at 224 nodes: {worst} instructions per decision at most ({} ticks; budget {DECISION_BUDGET_INSTRUCTIONS}); mean by part: {}",
        report.max_ticks,
        report.parts()
    );
    assert!(
        worst <= DECISION_BUDGET_INSTRUCTIONS,
        "a worst-case decision took {worst} instructions, over the budget of {DECISION_BUDGET_INSTRUCTIONS}"
    );
    assert!(
        worst <= DECISION_AIM_INSTRUCTIONS,
        "a worst-case decision took {worst} instructions, over the aim of {DECISION_AIM_INSTRUCTIONS}"
    );
}

/// A budget stated in time, below what the policy's decisions cost: every
/// step takes the safe rule (over budget), and each stays within the stated
/// time (at QEMU's 31.25 instructions a microsecond under `-icount
/// shift=5`, 31 taken).
#[test]
fn a_budget_in_time_below_a_decisions_cost_takes_the_safe_rule_within_it() {
    let (recorded, dir) = recorded("storage", 4);
    let micros = 10_000;
    let budget = runtime::decision::Budget::from_micros(micros, 31);
    let word = format!("budget={micros}@31");
    let (report, _) = run_with(&dir, 0, &recorded.vehicles[0].inputs, &[&word]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(report.decided, 700, "{report:?}");
    assert_eq!(
        report.by_policy, 0,
        "a decision fit a budget below its cost: {report:?}"
    );
    eprintln!("over budget by part: {}", report.parts());
    let most = report.instructions(report.max_ticks);
    eprintln!(
        "budget {micros} us at 31 instructions a microsecond ({} instructions): every step over budget, the longest {most} instructions",
        budget.instructions
    );
    assert!(
        most <= u64::from(budget.instructions),
        "an over-budget step took {most} instructions, over the stated {}",
        budget.instructions
    );
}

/// Calibrates the cost model: every decision of every vehicle of a
/// recorded episode of each site, and the worst case at 224 nodes, by part;
/// prints, per part, the least per-operation and per-node sixteenths (a
/// grid over the per-node term) that bound every sample, and the same with a
/// 20% margin, for `runtime::decision::SIXTEENTHS_PER_OP` and
/// `SIXTEENTHS_PER_NODE`. Run with
/// `cargo test -p edei-tests --test firmware_qemu -- --ignored calibrate --nocapture`.
#[test]
#[ignore]
fn calibrate_the_cost_model() {
    let mut samples: Vec<(String, u64, u64, u64)> = Vec::new();
    let mut collect = |dir: &Path, nodes: u64, v: usize, inputs: &[u8], words: &[&str]| {
        let (report, _) = run_with(dir, v, inputs, words);
        for (part, ops, spent) in report.samples {
            samples.push((part, nodes, ops, spent));
        }
    };
    for site in ["storage", "factory", "airport"] {
        let (recorded, dir) = recorded(site, 0);
        let mission = Mission::from_bytes(&recorded.mission).unwrap();
        let nodes = mission.site.node_count() as u64;
        for (v, vehicle) in recorded.vehicles.iter().enumerate() {
            collect(&dir, nodes, v, &vehicle.inputs, &["samples"]);
        }
        // Every step over a tiny budget: the safe rule's samples.
        collect(
            &dir,
            nodes,
            0,
            &recorded.vehicles[0].inputs,
            &["samples", "budget=1000"],
        );
        if site == "storage" {
            let worst = worst_case(&mission, &recorded.vehicles[0].inputs, 0, 6).unwrap();
            collect(&dir, nodes, 0, &worst, &["samples"]);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    for part in runtime::probe::Part::ALL {
        let of: Vec<_> = samples.iter().filter(|s| s.0 == part.name()).collect();
        // Least total prediction over a grid of per-node terms.
        let most_per_node = of.iter().map(|s| s.3 * 16 / s.1.max(1)).max().unwrap_or(0);
        let mut best: Option<(u64, u64, u64)> = None;
        for step in 0..=200u64 {
            let per_node = most_per_node * step / 200;
            let per_op = of
                .iter()
                .map(|s| {
                    let rest = (s.3 * 16).saturating_sub(per_node * s.1);
                    if s.2 == 0 {
                        if rest > 0 { u64::MAX } else { 0 }
                    } else {
                        rest.div_ceil(s.2)
                    }
                })
                .max()
                .unwrap_or(0);
            if per_op == u64::MAX {
                continue;
            }
            let total: u64 = of.iter().map(|s| per_op * s.2 + per_node * s.1).sum();
            if best.is_none_or(|b| total < b.2) {
                best = Some((per_op, per_node, total));
            }
        }
        let (per_op, per_node, _) = best.unwrap_or((0, most_per_node, 0));
        eprintln!(
            "{:<10} samples {:>5}: sixteenths per op {per_op:>5} per node {per_node:>5}; with 20%: {:>5} {:>5}",
            part.name(),
            of.len(),
            (per_op * 12).div_ceil(10),
            (per_node * 12).div_ceil(10)
        );
    }
}

/// `(name, address, size, type, flags)` of every section of an ELF32 file.
fn sections(elf: &[u8]) -> Vec<(String, u32, u64, u32, u32)> {
    let u16_at = |at: usize| u16::from_le_bytes([elf[at], elf[at + 1]]) as usize;
    let u32_at = |at: usize| u32::from_le_bytes(elf[at..at + 4].try_into().unwrap());
    assert_eq!(&elf[..5], b"\x7fELF\x01", "not an ELF32 file");
    let (offset, size, count, names) = (
        u32_at(0x20) as usize,
        u16_at(0x2E),
        u16_at(0x30),
        u16_at(0x32),
    );
    let header = |i: usize| offset + i * size;
    let strings = u32_at(header(names) + 0x10) as usize;
    (0..count)
        .map(|i| {
            let h = header(i);
            let name_at = strings + u32_at(h) as usize;
            let end = elf[name_at..].iter().position(|b| *b == 0).unwrap();
            let name = String::from_utf8_lossy(&elf[name_at..name_at + end]).to_string();
            (
                name,
                u32_at(h + 0x0C),
                u64::from(u32_at(h + 0x14)),
                u32_at(h + 4),
                u32_at(h + 8),
            )
        })
        .collect()
}

/// Flash (vector table, code, constants, initial data) and static RAM of
/// the firmware `elf`, in bytes; prints its sections.
fn footprint(elf: &Path) -> (u64, u64) {
    let elf = std::fs::read(elf).unwrap();
    let (mut flash, mut ram) = (0u64, 0u64);
    for (name, address, size, kind, flags) in sections(&elf) {
        const ALLOC: u32 = 2;
        const NOBITS: u32 = 8;
        if flags & ALLOC == 0 || size == 0 {
            continue;
        }
        if address >= 0x2000_0000 {
            ram += size;
            if kind != NOBITS {
                flash += size; // initial values of .data live in flash
            }
        } else {
            flash += size;
        }
        eprintln!("{name:<16} {address:#010x} {size:>8}");
    }
    (flash, ram)
}

#[test]
fn flash_and_ram_stay_within_their_budgets() {
    let report = footprint_within(firmware(), "general build", RAM_BUDGET);
    // An episode the cost model was not calibrated on: it bounds it too.
    eprintln!("storage seed 2 vehicle 1 by part: {}", report.parts());
}

/// Runs the firmware `elf` on vehicle 1 of a storage episode (seed 2) for
/// its stack's high-water mark, prints its footprint, and fails the test
/// if its flash passes [`FLASH_BUDGET`] or its RAM (static + stack)
/// `ram_budget`; returns the run's report.
fn footprint_within(elf: &Path, label: &str, ram_budget: u64) -> Run {
    let (flash, ram) = footprint(elf);
    let (episode, dir) = recorded("storage", 2);
    let (report, _) = run_on(elf, &dir, 1, &episode.vehicles[1].inputs, &[]);
    let _ = std::fs::remove_dir_all(&dir);
    let stack = report.boot_stack.max(report.step_stack);
    eprintln!(
        "{label}: flash {flash} bytes (budget {FLASH_BUDGET}); static RAM {ram} + stack {stack} (boot {}, steps {}) = {} bytes (budget {ram_budget})",
        report.boot_stack,
        report.step_stack,
        ram + stack
    );
    assert!(
        flash <= FLASH_BUDGET,
        "{label}: flash {flash} over {FLASH_BUDGET}"
    );
    assert!(stack > 0, "{label}: no stack measurement: {report:?}");
    assert!(
        ram + stack <= ram_budget,
        "{label}: RAM {} over {ram_budget}",
        ram + stack
    );
    report
}

#[test]
fn a_firmware_sized_for_storage_answers_as_the_general_one_in_less_ram() {
    let elf = storage_firmware();
    let (episode, dir) = recorded("storage", 0);
    for (v, vehicle) in episode.vehicles.iter().enumerate() {
        let (report, outputs) = run_on(elf, &dir, v, &vehicle.inputs, &[]);
        assert!(
            outputs == vehicle.outputs,
            "storage vehicle {v}: the sized firmware's output frames differ from the host's"
        );
        assert_eq!(report.bad_frames, 0);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let label = format!(
        "sized for storage ({})",
        sim_host::link::capacity(&resolve("storage").unwrap())
    );
    footprint_within(elf, &label, SIZED_RAM_BUDGET);
}

/// `runtime-dsp`'s inline-assembly kernel gives its portable twin's
/// results on the Cortex-M4 (the board's `kernels` example; the parity
/// test checks only the decisions it feeds).
#[test]
fn the_dsp_kernel_gives_its_portable_twins_results_on_the_target() {
    let elf = firmware()
        .parent()
        .expect("the ELF sits in its profile's folder")
        .join("examples/kernels");
    let dir = std::env::temp_dir().join(format!("edei-kernels-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (success, text) = qemu_on(&elf, &dir, 0, &[], &[]);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(success, "{text}");
    assert!(
        text.contains("gather_pairs and gather_quads equal their twin in 1025 cases"),
        "{text}"
    );
}

#[test]
fn a_damaged_mission_file_stops_the_firmware_with_a_failure_exit() {
    let (recorded, dir) = recorded("airport", 3);
    let mut damaged = recorded.mission.clone();
    damaged[12] ^= 0x40;
    std::fs::write(dir.join("mission.bin"), &damaged).unwrap();
    let (success, text) = qemu(&dir, 0, &recorded.vehicles[0].inputs);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(!success, "the firmware accepted a damaged mission: {text}");
    assert!(text.contains("mission file corrupt"), "{text}");
}

#[test]
fn a_vehicle_id_outside_the_team_stops_the_firmware_with_a_failure_exit() {
    let (recorded, dir) = recorded("airport", 5);
    // Vehicle 0's frames, for a vehicle id no team has.
    let (success, text) = qemu(&dir, 9, &recorded.vehicles[0].inputs);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(!success, "the firmware ran as vehicle 9: {text}");
    assert!(text.contains("out of range"), "{text}");
}

#[test]
fn the_simulator_drives_the_firmware_in_qemu_over_its_uart() {
    drive_over_uart(false);
}

/// As above, with the board given no file at all: its vehicle id and the
/// mission come over the UART in the boot preamble the simulator sends.
#[test]
fn the_simulator_boots_the_firmware_in_qemu_by_its_preamble() {
    drive_over_uart(true);
}

/// The simulator drives the QEMU board over its UART (`hil --serial`), the
/// mission from a file or, with `preamble`, from the boot preamble; the
/// episode equals the in-process runtime's.
fn drive_over_uart(preamble: bool) {
    use sim_host::hil::{HilPolicy, HilSettings};
    use sim_host::policy::RuntimePolicy;
    use sim_host::run::run_episode;

    let scenario = resolve("airport").unwrap();
    let (agents, incidents, seed) = (1, 2, 0);
    let recorded = record(&scenario, agents, incidents, seed).unwrap();
    let dir = std::env::temp_dir().join(format!(
        "edei-firmware-{}-uart-{preamble}",
        std::process::id()
    ));
    recorded.write(&dir).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let address = format!("127.0.0.1:{port}");
    let (mission, vehicle) = if preamble {
        ("uart".to_string(), "-")
    } else {
        (dir.join("mission.bin").display().to_string(), "0")
    };
    assert!(!mission.contains(','));
    let mut qemu = Command::new("qemu-system-arm")
        .args(["-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic"])
        .arg("-semihosting-config")
        .arg(format!(
            "enable=on,target=native,arg=firmware,arg={mission},arg=uart,arg=none,arg={vehicle}"
        ))
        .arg("-serial")
        .arg(format!("tcp:{address},server=on,wait=off"))
        .args(["-icount", "shift=5", "-kernel"])
        .arg(firmware())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("qemu-system-arm is installed");
    let mut policy = HilPolicy::new(HilSettings {
        run: String::new(),
        deadline: Duration::from_secs(5),
        spawn: None,
        connect_timeout: Duration::from_secs(30),
        serial: vec![address],
        preamble,
        speculative: true,
    });
    let (over_uart, _) = run_episode(&scenario, agents, incidents, &mut policy, seed, false);
    let error = policy.error().map(ToString::to_string);
    let stats = policy.stats().to_vec();
    policy.shut_down();
    let _ = qemu.kill();
    let _ = qemu.wait();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(error, None);
    let mut local = RuntimePolicy::embedded(true).unwrap();
    let (in_process, _) = run_episode(&scenario, agents, incidents, &mut local, seed, false);
    eprintln!(
        "over QEMU's UART: {} steps answered, {} missed; round trip median {:.1} ms",
        stats[0].answered,
        stats[0].missed,
        stats[0].quantile(0.5) / 1000.0
    );
    assert_eq!(stats[0].missed, 0, "{:?}", stats[0]);
    assert_eq!(over_uart, in_process);
}
