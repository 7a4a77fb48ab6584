//! Running episodes: one at a time, or many seeds in parallel with progress.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::episode::{Episode, Event};
use crate::metrics::EpisodeMetrics;
use crate::policy::{self, Policy};
use crate::scenario::Scenario;

/// Runs one whole episode; with `record`, also returns its event trace.
pub fn run_episode(
    scenario: &Scenario,
    agents: usize,
    incidents: usize,
    policy: &mut dyn Policy,
    seed: u64,
    record: bool,
) -> (EpisodeMetrics, Option<Vec<Event>>) {
    policy.reset(seed);
    let mut episode = Episode::new(scenario, agents, incidents, seed, record);
    while !episode.is_done() {
        episode.step(policy);
    }
    (
        EpisodeMetrics::of(&episode, seed),
        episode.trace().map(<[Event]>::to_vec),
    )
}

/// Runs policy `name` on every seed of `seeds` (in parallel; results in seed
/// order, so the output does not depend on the number of threads).
pub fn run_seeds(
    scenario: &Scenario,
    agents: usize,
    incidents: usize,
    name: &str,
    seeds: Range<u64>,
    progress: &Progress,
) -> Result<Vec<EpisodeMetrics>, policy::PolicyError> {
    policy::by_name(name)?;
    let make = || policy::by_name(name).unwrap_or_else(|_| unreachable!("checked above"));
    Ok(run_seeds_of(
        scenario, agents, incidents, &make, seeds, progress,
    ))
}

/// Runs a fresh policy from `make` on every seed of `seeds` (in parallel;
/// results in seed order): for policies that are not built in, such as a
/// trained actor.
pub fn run_seeds_of(
    scenario: &Scenario,
    agents: usize,
    incidents: usize,
    make: &(dyn Fn() -> Box<dyn Policy> + Sync),
    seeds: Range<u64>,
    progress: &Progress,
) -> Vec<EpisodeMetrics> {
    seeds
        .into_par_iter()
        .map(|seed| {
            let mut policy = make();
            let (metrics, _) =
                run_episode(scenario, agents, incidents, policy.as_mut(), seed, false);
            progress.tick();
            metrics
        })
        .collect()
}

/// A progress bar on stderr that only appears once the work has taken more
/// than a second, so quick runs print nothing extra.
pub struct Progress {
    bar: ProgressBar,
    shown: AtomicBool,
    enabled: bool,
}

impl Progress {
    /// Progress over `total` units of work, labelled `label`; `enabled` false
    /// keeps it silent.
    pub fn new(total: u64, label: &str, enabled: bool) -> Self {
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        if let Ok(style) = ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} episodes, {elapsed} (eta {eta})",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(label.to_string());
        Self {
            bar,
            shown: AtomicBool::new(false),
            enabled,
        }
    }

    /// A progress that never shows.
    pub fn silent() -> Self {
        Self::new(0, "", false)
    }

    /// Changes the label.
    pub fn label(&self, label: &str) {
        self.bar.set_message(label.to_string());
    }

    /// One unit done.
    pub fn tick(&self) {
        self.bar.inc(1);
        if self.enabled
            && self.bar.elapsed() > Duration::from_secs(1)
            && !self.shown.swap(true, Ordering::Relaxed)
        {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
