//! Calibration of a site's incident and detection parameters on two targets
//! at once, over the calibration seeds:
//!
//! 1. greedy near the paper's greedy figures on the three configurations
//!    (the summed squared error of every metric the paper reports for
//!    greedy on the site);
//! 2. the full-information reference (`oracle`) reaching at least the
//!    paper's best figures on the site's 4/8 configuration
//!    ([`paper::best`]): the squared shortfall of its task metric and the
//!    squared excess of its rate_f, zero once both are reached.
//!
//! The loss is the sum of both. The grid spans what the paper leaves open:
//! initial severity, growth, spread rate, rescue rate, perception radius and
//! the smoke radius of the detection model. See `docs/MODEL.md`, Calibration.

use std::ops::Range;

use rayon::prelude::*;

use crate::EventKind;
use crate::metrics::{EpisodeMetrics, Summary};
use crate::paper;
use crate::policy::GreedyPolicy;
use crate::run::{Progress, run_episode, run_seeds};
use crate::scenario::Scenario;

/// Seeds used for calibration, kept apart from the seeds of reported runs.
pub const CALIBRATION_SEEDS: Range<u64> = 1_000_000..1_000_024;

/// The full-information reference the second target is measured on.
pub const REFERENCE: &str = "oracle";

/// The values to try of each parameter (an empty list keeps the site's).
#[derive(Clone, Debug, Default)]
pub struct Grid {
    /// Initial severity f0.
    pub initial_severity: Vec<f32>,
    /// Growth alpha per step.
    pub growth: Vec<f32>,
    /// Spread rate beta.
    pub spread_rate: Vec<f32>,
    /// Rescue rate rho per vehicle and step.
    pub rescue_rate: Vec<f32>,
    /// Perception radius (cells).
    pub radius: Vec<u16>,
    /// Smoke radius (cells at severity tau).
    pub smoke: Vec<f32>,
}

/// One parameter point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Initial severity f0.
    pub initial_severity: f32,
    /// Growth alpha per step.
    pub growth: f32,
    /// Spread rate beta.
    pub spread_rate: f32,
    /// Rescue rate rho.
    pub rescue_rate: f32,
    /// Perception radius (cells).
    pub radius: u16,
    /// Smoke radius (cells at severity tau).
    pub smoke: f32,
}

impl Params {
    /// The site's own values.
    pub fn of(scenario: &Scenario) -> Self {
        Self {
            initial_severity: scenario.incident.initial_severity,
            growth: scenario.incident.growth,
            spread_rate: scenario.incident.spread_rate,
            rescue_rate: scenario.incident.rescue_rate,
            radius: scenario.perception_radius,
            smoke: scenario.smoke_radius,
        }
    }

    /// `scenario` with these values, or `None` when they are not a valid
    /// incident model (for example f0 below the extinction threshold m).
    pub fn apply(&self, scenario: &Scenario) -> Option<Scenario> {
        let mut s = scenario.clone();
        s.incident.initial_severity = self.initial_severity;
        s.incident.growth = self.growth;
        s.incident.spread_rate = self.spread_rate;
        s.incident.rescue_rate = self.rescue_rate;
        s.perception_radius = self.radius;
        s.smoke_radius = self.smoke;
        let valid = s.incident.validate().is_ok() && self.smoke.is_finite() && self.smoke >= 0.0;
        valid.then_some(s)
    }

    /// The values as `sim-host calibrate` flags.
    pub fn flags(&self) -> String {
        format!(
            "--severity {} --growth {} --spread {} --rescue {} --radius {} --smoke {}",
            self.initial_severity,
            self.growth,
            self.spread_rate,
            self.rescue_rate,
            self.radius,
            self.smoke
        )
    }
}

impl Grid {
    /// Every point of the grid, the site's value where a list is empty.
    pub fn points(&self, scenario: &Scenario) -> Vec<Params> {
        let site = Params::of(scenario);
        let or = |list: &[f32], own: f32| {
            if list.is_empty() {
                vec![own]
            } else {
                list.to_vec()
            }
        };
        let radii = if self.radius.is_empty() {
            vec![site.radius]
        } else {
            self.radius.clone()
        };
        let mut out = Vec::new();
        for &initial_severity in &or(&self.initial_severity, site.initial_severity) {
            for &growth in &or(&self.growth, site.growth) {
                for &spread_rate in &or(&self.spread_rate, site.spread_rate) {
                    for &rescue_rate in &or(&self.rescue_rate, site.rescue_rate) {
                        for &radius in &radii {
                            for &smoke in &or(&self.smoke, site.smoke) {
                                out.push(Params {
                                    initial_severity,
                                    growth,
                                    spread_rate,
                                    rescue_rate,
                                    radius,
                                    smoke,
                                });
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

/// One scored point of the search.
#[derive(Clone, Debug)]
pub struct Point {
    /// The parameters.
    pub params: Params,
    /// Greedy's summed squared error against the paper's greedy.
    pub greedy_loss: f64,
    /// The reference's squared shortfall from the paper's best.
    pub reference_loss: f64,
    /// Greedy's results on each configuration.
    pub greedy: Vec<Summary>,
    /// The reference's results on the 4/8 configuration.
    pub reference: Summary,
    /// How hard rescue is where incidents are found ([`Rescue`]), from the
    /// greedy episodes of the 4/8 configuration.
    pub rescue: Rescue,
}

/// The median severity at which greedy's team finds an incident (4/8
/// configuration), and the steps one and two vehicles need to put such an
/// incident out: rescue is not trivial when one vehicle takes several steps
/// and two about half as many (CT_i / n).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescue {
    /// Median severity at discovery.
    pub found_at: f32,
    /// Steps one vehicle needs from there.
    pub one: u16,
    /// Steps two vehicles need.
    pub two: u16,
}

impl Rescue {
    /// From the severities at which incidents were found.
    pub fn from_found(scenario: &Scenario, mut found: Vec<f32>) -> Self {
        found.sort_by(f32::total_cmp);
        let found_at = found
            .get(found.len() / 2)
            .copied()
            .unwrap_or(scenario.incident.initial_severity);
        let params = &scenario.incident;
        Self {
            found_at,
            one: params.steps_to_extinguish(found_at, 1),
            two: params.steps_to_extinguish(found_at, 2),
        }
    }
}

impl Point {
    /// The loss the points are ranked by: both targets.
    pub fn loss(&self) -> f64 {
        self.greedy_loss + self.reference_loss
    }
}

/// Loss of greedy results against the paper's greedy figures.
pub fn loss(summaries: &[Summary]) -> f64 {
    summaries
        .iter()
        .filter_map(|s| {
            let target = paper::greedy(&s.scenario, s.agents, s.incidents)?;
            Some(
                target
                    .iter()
                    .filter_map(|(name, value)| s.get(name).map(|e| (e.mean - value).powi(2)))
                    .sum::<f64>(),
            )
        })
        .sum()
}

/// Shortfall of the reference from the paper's best figures on its site:
/// 0 once its task metric is at least the paper's and its rate_f at most
/// the paper's (no target for a site the paper does not report).
pub fn reference_loss(summary: &Summary) -> f64 {
    let Some([(task, task_target), (_, rate_f_target)]) = paper::best(&summary.scenario) else {
        return 0.0;
    };
    let mean = |name: &str| summary.get(name).map_or(f64::NAN, |e| e.mean);
    let short = (task_target - mean(task)).max(0.0);
    let over = (mean("rate_f") - rate_f_target).max(0.0);
    short * short + over * over
}

/// `policy` on one configuration over `seeds`.
fn summary(
    scenario: &Scenario,
    (agents, incidents): (usize, usize),
    policy: &str,
    seeds: Range<u64>,
    progress: &Progress,
) -> Summary {
    let episodes =
        run_seeds(scenario, agents, incidents, policy, seeds, progress).unwrap_or_default();
    Summary::of(
        &scenario.name,
        scenario.metrics,
        agents,
        incidents,
        policy,
        &episodes,
    )
}

/// Greedy on one configuration over `seeds` (in parallel, in seed order);
/// with `record`, also the severities at which its team found incidents.
fn greedy_on(
    scenario: &Scenario,
    (agents, incidents): (usize, usize),
    seeds: Range<u64>,
    progress: &Progress,
    record: bool,
) -> (Summary, Vec<f32>) {
    let runs: Vec<(EpisodeMetrics, Vec<f32>)> = seeds
        .into_par_iter()
        .map(|seed| {
            let mut policy = GreedyPolicy;
            let (metrics, trace) =
                run_episode(scenario, agents, incidents, &mut policy, seed, record);
            progress.tick();
            let found = trace
                .iter()
                .flatten()
                .filter_map(|e| match e.kind {
                    EventKind::Discovered { severity, .. } => Some(severity),
                    _ => None,
                })
                .collect();
            (metrics, found)
        })
        .collect();
    let (episodes, found): (Vec<EpisodeMetrics>, Vec<Vec<f32>>) = runs.into_iter().unzip();
    let summary = Summary::of(
        &scenario.name,
        scenario.metrics,
        agents,
        incidents,
        "greedy",
        &episodes,
    );
    (summary, found.concat())
}

/// Greedy on the paper's three configurations, and the severities at which
/// its team found incidents on the reference configuration (4/8).
pub fn greedy_on_configurations(
    scenario: &Scenario,
    seeds: Range<u64>,
    progress: &Progress,
) -> (Vec<Summary>, Vec<f32>) {
    let mut found = Vec::new();
    let summaries = paper::CONFIGURATIONS
        .iter()
        .map(|&team| {
            let reference = team == paper::REFERENCE_CONFIGURATION;
            let (summary, severities) =
                greedy_on(scenario, team, seeds.clone(), progress, reference);
            if reference {
                found = severities;
            }
            summary
        })
        .collect();
    (summaries, found)
}

/// Scores one point on both targets.
pub fn score(params: Params, scenario: &Scenario, seeds: Range<u64>, progress: &Progress) -> Point {
    let (greedy, found) = greedy_on_configurations(scenario, seeds.clone(), progress);
    let team = paper::REFERENCE_CONFIGURATION;
    let reference = summary(scenario, team, REFERENCE, seeds, progress);
    Point {
        params,
        greedy_loss: loss(&greedy),
        reference_loss: reference_loss(&reference),
        greedy,
        reference,
        rescue: Rescue::from_found(scenario, found),
    }
}

/// Episodes one point runs per seed (greedy on three configurations, the
/// reference on one), for progress bars.
pub const EPISODES_PER_SEED: u64 = 4;

/// Runs the grid search; points come back best first. Points that are not
/// a valid incident model are skipped.
pub fn search(
    scenario: &Scenario,
    grid: &Grid,
    seeds: Range<u64>,
    progress: &Progress,
) -> Vec<Point> {
    let mut points: Vec<Point> = grid
        .points(scenario)
        .into_iter()
        .filter_map(|params| {
            progress.label(&params.flags());
            let candidate = params.apply(scenario)?;
            Some(score(params, &candidate, seeds.clone(), progress))
        })
        .collect();
    points.sort_by(|a, b| a.loss().total_cmp(&b.loss()));
    points
}
