//! Calibration of a site's incident parameters against the paper's greedy
//! figures: a grid search over the growth rate, the spread rate and the
//! perception radius.
//!
//! For every (growth, spread_rate, radius) triple, greedy runs on the paper's three
//! configurations over the calibration seeds; the loss is the summed squared
//! difference between greedy's mean metrics and the paper's (every metric the
//! paper reports for greedy on that site). See `docs/MODEL.md`, Calibration.

use std::ops::Range;

use crate::metrics::Summary;
use crate::paper;
use crate::run::{Progress, run_seeds};
use crate::scenario::Scenario;

/// Seeds used for calibration, kept apart from the seeds of reported runs.
pub const CALIBRATION_SEEDS: Range<u64> = 1_000_000..1_000_024;

/// One point of the search.
#[derive(Clone, Debug)]
pub struct Point {
    /// Growth per step.
    pub growth: f32,
    /// Spread rate beta.
    pub spread_rate: f32,
    /// Perception radius in cells.
    pub radius: u16,
    /// Summed squared error against the paper.
    pub loss: f64,
    /// Greedy's results on each configuration.
    pub summaries: Vec<Summary>,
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

/// Greedy on the paper's three configurations.
pub fn greedy_on_configurations(
    scenario: &Scenario,
    seeds: Range<u64>,
    progress: &Progress,
) -> Vec<Summary> {
    paper::CONFIGURATIONS
        .iter()
        .map(|&(agents, incidents)| {
            let episodes = run_seeds(
                scenario,
                agents,
                incidents,
                "greedy",
                seeds.clone(),
                progress,
            )
            .unwrap_or_default();
            Summary::of(
                &scenario.name,
                scenario.metrics,
                agents,
                incidents,
                "greedy",
                &episodes,
            )
        })
        .collect()
}

/// Runs the grid search; points come back best first.
pub fn search(
    scenario: &Scenario,
    growths: &[f32],
    spread_rates: &[f32],
    radii: &[u16],
    seeds: Range<u64>,
    progress: &Progress,
) -> Vec<Point> {
    let mut points = Vec::new();
    for &radius in radii {
        for &growth in growths {
            for &spread_rate in spread_rates {
                progress.label(&format!(
                    "radius {radius}, growth {growth}, spread {spread_rate}"
                ));
                let mut candidate = scenario.clone();
                candidate.incident.growth = growth;
                candidate.incident.spread_rate = spread_rate;
                candidate.perception_radius = radius;
                if candidate.incident.validate().is_err() {
                    continue;
                }
                let summaries = greedy_on_configurations(&candidate, seeds.clone(), progress);
                points.push(Point {
                    growth,
                    spread_rate,
                    radius,
                    loss: loss(&summaries),
                    summaries,
                });
            }
        }
    }
    points.sort_by(|a, b| a.loss.total_cmp(&b.loss));
    points
}
