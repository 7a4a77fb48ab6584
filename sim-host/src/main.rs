//! `sim-host`: run, compare, validate, calibrate and draw EDEI episodes.
//!
//! With no subcommand it runs the main job: the storage site with 4 agents
//! and 8 initial incidents, every built-in policy, seeds 0..50, and prints the
//! comparison table.

use std::ops::Range;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use rayon::prelude::*;
use sim_host::Scenario;
use sim_host::metrics::Summary;
use sim_host::run::{Progress, run_seeds};
use sim_host::scenario::check_team;
use sim_host::{builtin, calibrate, policy, prediction, render, report};

#[derive(Parser)]
#[command(
    name = "sim-host",
    version,
    about = "Simulator of emergency decision-making for spreading incidents (P-MADDPG paper)"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run policies over a range of seeds and print every metric as mean and 95% CI.
    Run {
        #[command(flatten)]
        team: Team,
        /// Policies, comma separated (default: all built-in).
        #[arg(long, value_delimiter = ',')]
        policy: Vec<String>,
        /// Half-open seed range A..B (seeds A to B-1).
        #[arg(long, default_value = "0..50", value_parser = parse_seeds)]
        seeds: Range<u64>,
        /// Also give, per metric, each policy's mean paired difference
        /// against this one on the same seeds, with its 95% CI.
        #[arg(long)]
        paired_with: Option<String>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// List the built-in sites.
    Scenarios,
    /// Print the capacities a controller needs for a site, as the
    /// EDEI_CAPACITY line that sizes a firmware build to it
    /// (`EDEI_CAPACITY=$(sim-host capacity --scenario storage) cargo build ...`).
    Capacity {
        /// A built-in site or a scenario file.
        #[arg(long)]
        scenario: String,
    },
    /// Check a scenario file and report the first problem in it.
    Validate {
        /// The file.
        file: PathBuf,
    },
    /// Draw one episode as an SVG strip of frames.
    Render {
        #[command(flatten)]
        team: Team,
        /// Episode seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Policy.
        #[arg(long, default_value = "greedy")]
        policy: String,
        /// Frames in the strip.
        #[arg(long, default_value_t = 6)]
        frames: usize,
        /// Output SVG file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Record one episode driven by the on-board runtime: the mission file
    /// and every frame each vehicle received and sent, for replay on a
    /// controller.
    Record {
        #[command(flatten)]
        team: Team,
        /// Episode seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Directory to write mission.bin, v<i>.in and v<i>.out into.
        #[arg(long)]
        out: PathBuf,
        /// Also write v<i>.worst: this many worst-case input frames per
        /// vehicle (every node on incident, a full candidate list), for
        /// cost measurements.
        #[arg(long)]
        worst_case: Option<u16>,
    },
    /// Run one episode with each vehicle's runtime in its own process, over
    /// iceoryx2 shared memory, in lockstep (hardware in the loop).
    Hil {
        #[command(flatten)]
        team: Team,
        /// Episode seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[command(flatten)]
        link: HilArgs,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// One vehicle of a hardware-in-the-loop run: the firmware's controller
    /// on the run's shared-memory link, until the simulator is gone.
    Vehicle {
        /// The run id the simulator uses.
        #[arg(long)]
        run: String,
        /// The vehicle id, 0..agents.
        #[arg(long)]
        id: u8,
        /// Hold every answer back this many milliseconds (a fault to
        /// inject: a slow vehicle).
        #[arg(long, default_value_t = 0)]
        delay_ms: u64,
        /// Poll the link this many microseconds after each answer for a
        /// correction before sleeping on its event (0: sleep at once, for
        /// a simulator run with --sequential).
        #[arg(long, default_value_t = sim_host::hil::vehicle::CORRECTION_POLL.as_micros() as u64)]
        poll_us: u64,
    },
    /// Score the runtime's incident predictions (precision, recall, AUC)
    /// against what really ignites, beside the analytic P_j.
    Predictions {
        #[command(flatten)]
        team: Team,
        /// Half-open seed range A..B.
        #[arg(long, default_value = "0..10", value_parser = parse_seeds)]
        seeds: Range<u64>,
        /// A predictor weight file (gru.bin) to score instead of the
        /// embedded one.
        #[arg(long)]
        weights: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Search incident and detection parameters on two targets: greedy near
    /// the paper's greedy, and the full-information oracle at the paper's
    /// best on the 4/8 configuration. Every list defaults to the site's value.
    Calibrate {
        /// A built-in site or a scenario file.
        #[arg(long)]
        scenario: String,
        /// Initial severities f0 to try, comma separated.
        #[arg(long, value_delimiter = ',')]
        severity: Vec<f32>,
        /// Growth rates to try, comma separated.
        #[arg(long, value_delimiter = ',')]
        growth: Vec<f32>,
        /// Spread rates to try, comma separated.
        #[arg(long, value_delimiter = ',')]
        spread: Vec<f32>,
        /// Rescue rates to try, comma separated.
        #[arg(long, value_delimiter = ',')]
        rescue: Vec<f32>,
        /// Perception radii to try, comma separated.
        #[arg(long, value_delimiter = ',')]
        radius: Vec<u16>,
        /// Smoke radii (cells at severity tau) to try, comma separated.
        #[arg(long, value_delimiter = ',')]
        smoke: Vec<f32>,
        /// Calibration seeds (kept apart from the seeds of reported runs).
        #[arg(long, default_value = "1000000..1000024", value_parser = parse_seeds)]
        seeds: Range<u64>,
        /// Points to print, best first.
        #[arg(long, default_value_t = 5)]
        top: usize,
    },
}

/// The site and the team to run on it.
/// How `sim-host hil` meets its vehicles.
#[derive(Args)]
struct HilArgs {
    /// Run id in every service name (default: from the process id and the clock).
    #[arg(long)]
    run: Option<String>,
    /// Wait for vehicles started elsewhere (`sim-host vehicle --run RUN
    /// --id I`) instead of starting them; needs --run.
    #[arg(long, requires = "run")]
    attach: bool,
    /// Milliseconds to wait for each vehicle's answer each step.
    #[arg(long, default_value_t = 200)]
    deadline_ms: u64,
    /// Seconds to wait for every vehicle to connect.
    #[arg(long, default_value_t = 30)]
    connect_s: u64,
    /// Reach the vehicles over byte streams instead (the serial bridge):
    /// one HOST:PORT per vehicle, comma separated, such as QEMU's
    /// `-serial tcp:HOST:PORT,server=on,wait=off`.
    #[arg(long, value_delimiter = ',')]
    serial: Vec<String>,
    /// Over --serial, send each vehicle its boot preamble first (its id and
    /// the mission file), for boards without files (docs/PROTOCOL.md).
    #[arg(long, requires = "serial")]
    preamble: bool,
    /// Send each vehicle its input only once the lower ids have decided
    /// (no guesses, no corrections), for vehicles that know only input and
    /// output frames (docs/PROTOCOL.md, Corrections).
    #[arg(long)]
    sequential: bool,
}

#[derive(Args)]
struct Team {
    /// A built-in site (storage, factory, airport) or a scenario file.
    #[arg(long, default_value = "storage")]
    scenario: String,
    /// Vehicles (default: the site's).
    #[arg(long)]
    agents: Option<usize>,
    /// Initial incidents (default: the site's).
    #[arg(long)]
    incidents: Option<usize>,
}

impl Team {
    /// The scenario, vehicles and initial incidents, checked against each other.
    fn resolve(&self) -> Result<(Scenario, usize, usize), Failure> {
        let scenario = builtin::resolve(&self.scenario).map_err(bad_input)?;
        let agents = self.agents.unwrap_or(scenario.default_team.0);
        let incidents = self.incidents.unwrap_or(scenario.default_team.1);
        check_team(&scenario, agents, incidents).map_err(bad_input)?;
        Ok((scenario, agents, incidents))
    }
}

fn parse_seeds(text: &str) -> Result<Range<u64>, String> {
    let (a, b) = text
        .split_once("..")
        .ok_or("expected A..B, for example 0..20")?;
    let a: u64 = a
        .trim()
        .parse()
        .map_err(|e| format!("bad start `{a}`: {e}"))?;
    let b: u64 = b
        .trim()
        .parse()
        .map_err(|e| format!("bad end `{b}`: {e}"))?;
    if a >= b {
        return Err(format!(
            "empty range {a}..{b}: the end must be greater than the start"
        ));
    }
    if b - a > MAX_SEEDS {
        return Err(format!(
            "{} seeds in {a}..{b}: at most {MAX_SEEDS} per run (split the range)",
            b - a
        ));
    }
    Ok(a..b)
}

/// Most seeds one command runs: every episode's metrics are kept until the
/// summary, so a range is bounded rather than allowed to exhaust memory.
const MAX_SEEDS: u64 = 1_000_000;

/// Writes to standard output; a closed pipe or a full disk is a failure
/// (exit 1 with one line), not a panic.
macro_rules! out {
    ($($arg:tt)*) => {
        write_out(&format!($($arg)*))?
    };
}

/// [`out!`] with a newline.
macro_rules! outln {
    ($($arg:tt)*) => {
        write_out(&format!("{}\n", format_args!($($arg)*)))?
    };
}

fn write_out(text: &str) -> Result<(), Failure> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
        .map_err(|e| Failure(1, format!("cannot write the output: {e}")))
}

/// A failure and the exit code it gets: 2 for bad input, 1 otherwise.
struct Failure(u8, String);

fn bad_input(message: impl ToString) -> Failure {
    Failure(2, message.to_string())
}

/// A failure that is not the input's (exit code 1).
fn failed(error: impl ToString) -> Failure {
    Failure(1, error.to_string())
}

/// The policies of the main job, in table order: the baselines, the
/// full-information reference, and the shipped MADDPG and P-MADDPG actors
/// running through the runtime.
const MAIN_JOB_POLICIES: &[&str] = &[
    "greedy",
    "urgency",
    "assignment",
    "assignment-guard",
    "oracle",
    "maddpg",
    "p-maddpg",
];

fn main() -> ExitCode {
    let cli = Cli::parse();
    let command = cli.command.unwrap_or(Command::Run {
        team: Team {
            scenario: "storage".to_string(),
            agents: Some(4),
            incidents: Some(8),
        },
        policy: MAIN_JOB_POLICIES.iter().map(|p| p.to_string()).collect(),
        seeds: 0..50,
        paired_with: Some("assignment".to_string()),
        json: false,
    });
    match execute(command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(code, message)) => {
            eprintln!("error: {message}");
            ExitCode::from(code)
        }
    }
}

/// `sim-host hil`: one episode over shared memory, then the same table or
/// JSON as `run`, with each vehicle's faults and round trips.
fn hil(team: Team, seed: u64, link: HilArgs, json: bool) -> Result<(), Failure> {
    use sim_host::hil::HilPolicy;
    let (scenario, agents, incidents) = team.resolve()?;
    let deadline_ms = link.deadline_ms;
    let over_serial = !link.serial.is_empty();
    let settings = hil_settings(link)?;
    let run = settings.run.clone();
    let mut policy = HilPolicy::new(settings);
    let (metrics, _) =
        sim_host::run::run_episode(&scenario, agents, incidents, &mut policy, seed, false);
    if let Some(e) = policy.error() {
        return Err(Failure(1, format!("hardware in the loop: {e}")));
    }
    let summary = Summary::of(
        &scenario.name,
        scenario.metrics,
        agents,
        incidents,
        "runtime",
        &[metrics],
    );
    let stats = policy.stats().to_vec();
    let (steps, stepping) = policy.stepping();
    policy.shut_down();
    let link = LinkReport {
        run,
        deadline_ms,
        steps,
        steps_per_second: steps as f64 / stepping.as_secs_f64().max(1e-9),
        over_serial,
        stats,
    };
    if json {
        hil_json(&summary, &link)
    } else {
        hil_text(&summary, &link, seed)
    }
}

/// What a HIL run's link did, for the report.
struct LinkReport {
    run: String,
    deadline_ms: u64,
    steps: u64,
    steps_per_second: f64,
    over_serial: bool,
    stats: Vec<sim_host::hil::VehicleStats>,
}

/// The HIL settings of the command line: a fresh run name unless one is
/// given, and the vehicles spawned unless they attach (or are on serial).
fn hil_settings(link: HilArgs) -> Result<sim_host::hil::HilSettings, Failure> {
    let attach = link.attach || !link.serial.is_empty();
    let run = link.run.unwrap_or_else(|| {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        format!("{}-{nanos}", std::process::id())
    });
    let spawn = if attach {
        None
    } else {
        Some(std::env::current_exe().map_err(failed)?)
    };
    Ok(sim_host::hil::HilSettings {
        run,
        deadline: std::time::Duration::from_millis(link.deadline_ms),
        spawn,
        connect_timeout: std::time::Duration::from_secs(link.connect_s),
        serial: link.serial,
        preamble: link.preamble,
        speculative: !link.sequential,
    })
}

/// The HIL report as JSON: the summary as `run --json` serializes it (no
/// round trip through parsed numbers), with the link's figures after.
fn hil_json(summary: &Summary, link: &LinkReport) -> Result<(), Failure> {
    #[derive(serde::Serialize)]
    struct WithLink<'a> {
        #[serde(flatten)]
        summary: &'a Summary,
        hil: serde_json::Value,
    }
    let vehicles: Vec<serde_json::Value> = link
        .stats
        .iter()
        .enumerate()
        .map(|(v, s)| {
            serde_json::json!({"vehicle": v, "answered": s.answered, "corrected": s.corrected, "missed": s.missed, "late": s.late,
                "bad_frames": s.bad_frames, "round_trip_us": {"median": s.quantile(0.5), "p99": s.quantile(0.99)}})
        })
        .collect();
    let hil = serde_json::json!({"run": link.run, "deadline_ms": link.deadline_ms, "steps": link.steps,
        "steps_per_second": link.steps_per_second, "vehicles": vehicles});
    let rows = [WithLink { summary, hil }];
    outln!(
        "{}",
        serde_json::to_string_pretty(&rows)
            .map_err(|e| Failure(1, format!("the JSON report: {e}")))?
    );
    Ok(())
}

/// The HIL report as a table and a line per vehicle.
fn hil_text(summary: &Summary, link: &LinkReport, seed: u64) -> Result<(), Failure> {
    out!("{}", report::table(std::slice::from_ref(summary)));
    outln!(
        "seed {seed}, run {}, deadline {} ms; {} lockstep steps at {:.0} steps/s; vehicles over {}:",
        link.run,
        link.deadline_ms,
        link.steps,
        link.steps_per_second,
        if link.over_serial {
            "serial links"
        } else {
            "shared memory"
        }
    );
    for (v, s) in link.stats.iter().enumerate() {
        outln!(
            "  vehicle {v}: answered {}, corrected {}, missed {}, late {}, bad frames {}; round trip median {:.1} us, p99 {:.1} us",
            s.answered,
            s.corrected,
            s.missed,
            s.late,
            s.bad_frames,
            s.quantile(0.5),
            s.quantile(0.99)
        );
    }
    Ok(())
}

/// `sim-host run`: every policy on every seed, the table (or JSON), and the
/// paired differences against `paired_with` when given.
fn run(
    team: Team,
    policies: Vec<String>,
    seeds: Range<u64>,
    paired_with: Option<String>,
    json: bool,
) -> Result<(), Failure> {
    let (scenario, agents, incidents) = team.resolve()?;
    let mut policies: Vec<String> = if policies.is_empty() {
        policy::host_policies()
            .into_iter()
            .map(str::to_string)
            .collect()
    } else {
        policies
    };
    if let Some(reference) = &paired_with
        && !policies.contains(reference)
    {
        policies.push(reference.clone());
    }
    for name in &policies {
        policy::by_name(name).map_err(bad_input)?;
    }
    let total = (seeds.end - seeds.start).saturating_mul(policies.len() as u64);
    let progress = Progress::new(total, "running", true);
    let mut runs = Vec::new();
    for name in &policies {
        progress.label(name);
        let episodes = run_seeds(&scenario, agents, incidents, name, seeds.clone(), &progress)
            .map_err(bad_input)?;
        runs.push((name.clone(), episodes));
    }
    progress.finish();
    let reference = paired_with.and_then(|r| runs.iter().find(|(n, _)| *n == r).cloned());
    let summaries: Vec<Summary> = runs
        .iter()
        .map(|(name, episodes)| {
            let mut s = Summary::of(
                &scenario.name,
                scenario.metrics,
                agents,
                incidents,
                name,
                episodes,
            );
            if let Some((against, reference)) = &reference {
                s.pair_with(episodes, against, reference);
            }
            s
        })
        .collect();
    if json {
        outln!("{}", report::json(&summaries));
        return Ok(());
    }
    out!("{}", report::table(&summaries));
    outln!("seeds {}..{}", seeds.start, seeds.end);
    let paired = report::paired_lines(&summaries);
    if !paired.is_empty() {
        outln!("paired differences on the same seeds (mean [95% CI]):");
        out!("{paired}");
        out!("{}", report::reading(&summaries));
    }
    let runtime_used = policies
        .iter()
        .any(|p| policy::entry(p).is_some_and(|e| e.kind == policy::PolicyKind::Runtime));
    if runtime_used {
        outln!("{}", policy::onboard::provenance_line());
    }
    Ok(())
}

/// The paper's figures as `metric 12.3%, ...`, or `-` when there are none.
fn figures(list: &[(&str, f64)]) -> String {
    if list.is_empty() {
        return "-".to_string();
    }
    list.iter()
        .map(|(n, v)| format!("{n} {:.1}%", v * 100.0))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `sim-host calibrate`: the grid search, best points first.
fn calibration(
    scenario: &str,
    grid: &calibrate::Grid,
    seeds: Range<u64>,
    top: usize,
) -> Result<(), Failure> {
    let scenario = builtin::resolve(scenario).map_err(bad_input)?;
    check_calibration(&scenario, grid)?;
    let points = grid.points(&scenario).len() as u64;
    let total = points
        .saturating_mul(calibrate::EPISODES_PER_SEED)
        .saturating_mul(seeds.end - seeds.start);
    let progress = Progress::new(total, "calibrating", true);
    let points = calibrate::search(&scenario, grid, seeds.clone(), &progress);
    progress.finish();
    if points.is_empty() {
        return Err(bad_input(
            "no point of the grid is a valid incident model (see `sim-host validate`)",
        ));
    }
    for point in points.iter().take(top) {
        print_calibration_point(point, &seeds)?;
    }
    Ok(())
}

/// A site the paper reports on, its configurations valid on it, and
/// finite numbers in the grid.
fn check_calibration(scenario: &Scenario, grid: &calibrate::Grid) -> Result<(), Failure> {
    let reported = sim_host::paper::CONFIGURATIONS
        .iter()
        .any(|&(a, k)| sim_host::paper::greedy(&scenario.name, a, k).is_some());
    if !reported {
        return Err(bad_input(format!(
            "the paper reports no figures for a site named `{}`: calibration targets the paper's storage, factory and airport",
            scenario.name
        )));
    }
    for &(agents, incidents) in &sim_host::paper::CONFIGURATIONS {
        check_team(scenario, agents, incidents).map_err(|e| {
            bad_input(format!(
                "the paper's configuration ({agents}, {incidents}): {e}"
            ))
        })?;
    }
    for value in grid
        .initial_severity
        .iter()
        .chain(&grid.growth)
        .chain(&grid.spread_rate)
        .chain(&grid.rescue_rate)
        .chain(&grid.smoke)
    {
        if !value.is_finite() {
            return Err(bad_input(format!("{value} is not a finite number")));
        }
    }
    Ok(())
}

/// The rates of a summary as `metric 12.3%, ...` (reward left out).
fn percent(s: &Summary) -> String {
    s.metrics
        .iter()
        .filter(|(n, _)| *n != "reward")
        .map(|(n, e)| format!("{n} {:.1}%", e.mean * 100.0))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One point of the calibration: its loss, greedy against the paper, the
/// rescue times, and the oracle against the paper's best.
fn print_calibration_point(point: &calibrate::Point, seeds: &Range<u64>) -> Result<(), Failure> {
    outln!(
        "{}: loss {:.5} = greedy {:.5} + oracle {:.5} (seeds {}..{})",
        point.params.flags(),
        point.loss(),
        point.greedy_loss,
        point.reference_loss,
        seeds.start,
        seeds.end
    );
    for s in &point.greedy {
        let paper = sim_host::paper::greedy(&s.scenario, s.agents, s.incidents);
        outln!(
            "  greedy ({}, {}): ours {} | paper greedy {}",
            s.agents,
            s.incidents,
            percent(s),
            figures(paper.unwrap_or(&[]))
        );
    }
    let r = &point.reference;
    let best = sim_host::paper::best(&r.scenario);
    let rescue = point.rescue;
    outln!(
        "  incidents found at severity {:.1} (median, greedy 4/8): one vehicle needs {} steps, two {}",
        rescue.found_at,
        rescue.one,
        rescue.two
    );
    outln!(
        "  oracle, full information ({}, {}): {} | paper best {}",
        r.agents,
        r.incidents,
        percent(r),
        figures(best.as_ref().map_or(&[][..], |b| &b[..]))
    );
    Ok(())
}

fn execute(command: Command) -> Result<(), Failure> {
    match command {
        Command::Run {
            team,
            policy,
            seeds,
            paired_with,
            json,
        } => run(team, policy, seeds, paired_with, json),
        Command::Scenarios => scenarios(),
        Command::Capacity { scenario } => {
            let s = builtin::resolve(&scenario).map_err(bad_input)?;
            outln!("{}", sim_host::link::capacity(&s));
            Ok(())
        }
        Command::Validate { file } => validate(&file),
        Command::Render {
            team,
            seed,
            policy,
            frames,
            out,
        } => render_strip(team, seed, &policy, frames, &out),
        Command::Hil {
            team,
            seed,
            link,
            json,
        } => hil(team, seed, link, json),
        Command::Vehicle {
            run,
            id,
            delay_ms,
            poll_us,
        } => vehicle(&run, id, delay_ms, poll_us),
        Command::Record {
            team,
            seed,
            out,
            worst_case,
        } => record(team, seed, &out, worst_case),
        Command::Predictions {
            team,
            seeds,
            weights,
            json,
        } => predictions(team, seeds, weights, json),
        Command::Calibrate {
            scenario,
            severity,
            growth,
            spread,
            rescue,
            radius,
            smoke,
            seeds,
            top,
        } => {
            let grid = calibrate::Grid {
                initial_severity: severity,
                growth,
                spread_rate: spread,
                rescue_rate: rescue,
                radius,
                smoke,
            };
            calibration(&scenario, &grid, seeds, top)
        }
    }
}

/// `sim-host scenarios`: one line per built-in site.
fn scenarios() -> Result<(), Failure> {
    for site in builtin::SITES {
        let name = site.name;
        let s = site.scenario().map_err(failed)?;
        outln!(
            "{name:<8} {}x{} grid, {} nodes, {} steps, default {} agents / {} incidents: {}",
            s.site.height,
            s.site.width,
            s.site.node_count(),
            s.steps,
            s.default_team.0,
            s.default_team.1,
            s.description
        );
    }
    Ok(())
}

/// `sim-host validate FILE`.
fn validate(file: &std::path::Path) -> Result<(), Failure> {
    let s = sim_host::scenario::load_file(file).map_err(bad_input)?;
    outln!(
        "{}: ok ({} nodes, {} lanes, {} spread edges, {} assignments for {} vehicles)",
        file.display(),
        s.site.node_count(),
        s.site.operation.edge_count(),
        s.site.spread.edge_count(),
        s.assignment_sequence(s.default_team.0).len(),
        s.default_team.0
    );
    Ok(())
}

/// `sim-host render`: one episode as an SVG strip.
fn render_strip(
    team: Team,
    seed: u64,
    name: &str,
    frames: usize,
    out: &std::path::Path,
) -> Result<(), Failure> {
    let (scenario, agents, incidents) = team.resolve()?;
    let mut policy = policy::by_name(name).map_err(bad_input)?;
    let (svg, metrics) =
        render::render_episode(&scenario, agents, incidents, policy.as_mut(), seed, frames);
    std::fs::write(out, svg)
        .map_err(|e| Failure(1, format!("cannot write {}: {e}", out.display())))?;
    let values: Vec<String> = metrics
        .values
        .iter()
        .map(|(n, v)| format!("{n}={v:.4}"))
        .collect();
    outln!("wrote {} ({})", out.display(), values.join(", "));
    Ok(())
}

/// `sim-host vehicle`: one vehicle of a HIL run, until the simulator is gone.
fn vehicle(run: &str, id: u8, delay_ms: u64, poll_us: u64) -> Result<(), Failure> {
    if usize::from(id) >= runtime::world::MAX_VEHICLES {
        return Err(bad_input(format!(
            "vehicle id {id}: a run has vehicles 0..{} at most",
            runtime::world::MAX_VEHICLES
        )));
    }
    let timing = sim_host::hil::vehicle::Timing {
        delay: std::time::Duration::from_millis(delay_ms),
        poll: std::time::Duration::from_micros(poll_us),
    };
    let report = sim_host::hil::vehicle::run(run, id, timing).map_err(failed)?;
    eprintln!(
        "vehicle {id}: decided {}, missed {}, bad frames {}",
        report.decided, report.missed, report.bad_frames
    );
    Ok(())
}

/// `sim-host record`: the mission file and every vehicle's frames (and,
/// with `--worst-case`, a worst-case input stream per vehicle).
fn record(
    team: Team,
    seed: u64,
    out: &std::path::Path,
    worst_case: Option<u16>,
) -> Result<(), Failure> {
    let (scenario, agents, incidents) = team.resolve()?;
    let recorded = sim_host::record::record(&scenario, agents, incidents, seed).map_err(failed)?;
    recorded.write(out).map_err(failed)?;
    if let Some(frames) = worst_case {
        write_worst_cases(&recorded, out, frames)?;
    }
    let frames: usize = recorded
        .vehicles
        .iter()
        .map(|v| v.inputs.iter().filter(|b| **b == 0).count())
        .sum();
    outln!(
        "recorded {} seed {seed}: {agents} vehicles, {frames} input frames, mission {} bytes, in {}",
        scenario.name,
        recorded.mission.len(),
        out.display()
    );
    Ok(())
}

/// `v{N}.worst`: each vehicle's worst-case input stream of `frames` frames.
fn write_worst_cases(
    recorded: &sim_host::record::Recorded,
    out: &std::path::Path,
    frames: u16,
) -> Result<(), Failure> {
    let mission = runtime::mission::Mission::from_bytes(&recorded.mission).map_err(failed)?;
    for (v, vehicle) in recorded.vehicles.iter().enumerate() {
        let stream =
            sim_host::record::worst_case(&mission, &vehicle.inputs, v, frames).map_err(failed)?;
        let path = out.join(format!("v{v}.worst"));
        std::fs::write(&path, stream)
            .map_err(|e| Failure(1, format!("{}: {e}", path.display())))?;
    }
    Ok(())
}

/// The GRU weights of `--weights`, or the embedded ones.
fn predictor_weights(path: Option<PathBuf>) -> Result<runtime::weights::GruWeights, Failure> {
    match path {
        None => runtime::weights::GruWeights::embedded()
            .map_err(|e| Failure(1, format!("the embedded predictor weights: {e}"))),
        Some(path) => {
            let bytes =
                std::fs::read(&path).map_err(|e| Failure(2, format!("{}: {e}", path.display())))?;
            runtime::weights::GruWeights::from_bytes(&bytes)
                .map_err(|e| Failure(2, format!("{}: {e}", path.display())))
        }
    }
}

/// `sim-host predictions`: the runtime's GRU, and P_j from the team's view
/// and from the true state, scored against what ignites.
fn predictions(
    team: Team,
    seeds: Range<u64>,
    weights: Option<PathBuf>,
    json: bool,
) -> Result<(), Failure> {
    let (scenario, agents, incidents) = team.resolve()?;
    let weights = predictor_weights(weights)?;
    let threshold = weights.threshold;
    let progress = Progress::new(seeds.end - seeds.start, "predicting", true);
    let parts: Vec<_> = seeds
        .clone()
        .into_par_iter()
        .map(|seed| {
            let mut policy = sim_host::policy::RuntimePolicy::new(weights.clone(), true);
            let samples =
                prediction::collect(&scenario, agents, incidents, seed..seed + 1, &mut policy);
            progress.tick();
            samples
        })
        .collect();
    progress.finish();
    let mut all = prediction::PredictionSamples::default();
    for part in parts {
        all.runtime.extend(part.runtime);
        all.view.extend(part.view);
        all.oracle.extend(part.oracle);
    }
    let rows = [
        ("runtime GRU", &all.runtime),
        ("P_j from the team's view", &all.view),
        ("P_j from the true state", &all.oracle),
    ];
    if json {
        return prediction_json(&rows, threshold);
    }
    outln!(
        "{} with {agents} agents, {incidents} initial incidents, seeds {}..{}: predicted incident at t+1 (threshold {threshold})",
        scenario.name,
        seeds.start,
        seeds.end
    );
    prediction_table(&rows, threshold)?;
    outln!("{}", sim_host::policy::onboard::provenance_line());
    Ok(())
}

type PredictionRow<'a> = (&'a str, &'a prediction::Samples);

/// The prediction scores as JSON.
fn prediction_json(rows: &[PredictionRow<'_>], threshold: f32) -> Result<(), Failure> {
    let values: Vec<serde_json::Value> = rows
        .iter()
        .map(|(name, s)| {
            let score = s.score(threshold);
            serde_json::json!({"predictor": name, "samples": s.len(), "ignitions": s.positives(),
                "threshold": threshold, "precision": score.precision, "recall": score.recall, "auc": score.auc})
        })
        .collect();
    outln!(
        "{}",
        serde_json::to_string_pretty(&values).unwrap_or_default()
    );
    Ok(())
}

/// The prediction scores as a table.
fn prediction_table(rows: &[PredictionRow<'_>], threshold: f32) -> Result<(), Failure> {
    outln!(
        "{:<26} {:>9} {:>9} {:>10} {:>8} {:>7}",
        "predictor",
        "samples",
        "ignited",
        "precision",
        "recall",
        "AUC"
    );
    for (name, s) in rows {
        let score = s.score(threshold);
        outln!(
            "{name:<26} {:>9} {:>9} {:>10.3} {:>8.3} {:>7.3}",
            s.len(),
            s.positives(),
            score.precision,
            score.recall,
            score.auc
        );
    }
    Ok(())
}
