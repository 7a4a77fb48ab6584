//! Printing results: the comparison table and its JSON form.

use std::fmt::Write;

use crate::metrics::Summary;
use crate::paper;

/// Whether a metric is a rate (printed as a percentage).
fn is_rate(name: &str) -> bool {
    name != "reward"
}

fn cell(name: &str, mean: f64, ci95: f64) -> String {
    if is_rate(name) {
        format!("{:.1}% ± {:.1}", mean * 100.0, ci95 * 100.0)
    } else {
        format!("{mean:.1} ± {ci95:.1}")
    }
}

/// The cells of the comparison: a header, one row per policy (every metric
/// as mean ± 95% CI half-width), and the paper's greedy, MADDPG and
/// P-MADDPG figures when the paper has them (its rewards are on its own
/// scale, not ours). `None` without summaries.
fn rows(summaries: &[Summary]) -> Option<Vec<Vec<String>>> {
    let first = summaries.first()?;
    let names: Vec<&str> = first.metrics.iter().map(|(n, _)| *n).collect();
    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut header = vec!["policy".to_string(), "episodes".to_string()];
    header.extend(names.iter().map(|n| n.to_string()));
    rows.push(header);
    for s in summaries {
        let mut row = vec![crate::policy::label(&s.policy), s.episodes.to_string()];
        row.extend(s.metrics.iter().map(|(n, e)| cell(n, e.mean, e.ci95)));
        rows.push(row);
    }
    for (label, algorithm) in paper::ALGORITHMS {
        let Some(values) =
            paper::figures(algorithm, &first.scenario, first.agents, first.incidents)
        else {
            continue;
        };
        let mut row = vec![label.to_string(), "-".to_string()];
        for name in &names {
            row.push(match values.iter().find(|(n, _)| n == name) {
                Some((n, v)) if is_rate(n) => format!("{:.1}%", v * 100.0),
                Some((_, v)) => format!("{v:.1}"),
                None => "-".to_string(),
            });
        }
        rows.push(row);
    }
    Some(rows)
}

/// The comparison table of one configuration: one row per policy, every
/// metric as mean ± 95% CI half-width, and the paper's greedy figures.
pub fn table(summaries: &[Summary]) -> String {
    let (Some(first), Some(rows)) = (summaries.first(), rows(summaries)) else {
        return String::new();
    };
    let widths: Vec<usize> = (0..rows[0].len())
        .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} with {} agents, {} initial incidents (mean ± 95% CI)",
        first.scenario, first.agents, first.incidents
    );
    for (i, row) in rows.iter().enumerate() {
        let line: Vec<String> = row
            .iter()
            .zip(&widths)
            .enumerate()
            .map(|(c, (text, w))| {
                if c == 0 {
                    format!("{text:<w$}")
                } else {
                    format!("{text:>w$}")
                }
            })
            .collect();
        let _ = writeln!(out, "{}", line.join("  ").trim_end());
        if i == 0 {
            let _ = writeln!(
                out,
                "{}",
                "-".repeat(widths.iter().sum::<usize>() + 2 * (widths.len() - 1))
            );
        }
    }
    out
}

/// The paired differences of the summaries that have them, one line each:
/// `policy - reference: metric +mean [low, high], ...` (95% CI).
pub fn paired_lines(summaries: &[Summary]) -> String {
    let mut out = String::new();
    for s in summaries {
        let Some(paired) = &s.paired else { continue };
        if paired.against == s.policy {
            continue;
        }
        let cells: Vec<String> = paired
            .metrics
            .iter()
            .map(|(name, e)| {
                let scale = if is_rate(name) { 100.0 } else { 1.0 };
                let unit = if is_rate(name) { " pp" } else { "" };
                format!(
                    "{name} {:+.1}{unit} [{:+.1}, {:+.1}]",
                    e.mean * scale,
                    (e.mean - e.ci95) * scale,
                    (e.mean + e.ci95) * scale
                )
            })
            .collect();
        let _ = writeln!(
            out,
            "{} - {}: {}",
            s.policy,
            paired.against,
            cells.join(", ")
        );
    }
    out
}

/// Whether a larger value of metric `name` is better (rate_f: smaller).
fn higher_is_better(name: &str) -> bool {
    name != "rate_f"
}

/// One line on which team-view policy is best on each metric, with its
/// paired difference against the reference (full-information policies are
/// left out: they are references, not candidates).
pub fn reading(summaries: &[Summary]) -> String {
    let Some(first) = summaries.first() else {
        return String::new();
    };
    let team_view: Vec<&Summary> = summaries
        .iter()
        .filter(|s| {
            crate::policy::entry(&s.policy)
                .is_none_or(|e| e.kind != crate::policy::PolicyKind::FullInformation)
        })
        .collect();
    let cells: Vec<String> = first
        .metrics
        .iter()
        .filter_map(|(name, _)| {
            let mean = |s: &Summary| s.get(name).map_or(f64::NAN, |e| e.mean);
            let best = team_view.iter().copied().max_by(|a, b| {
                let order = mean(a).total_cmp(&mean(b));
                if higher_is_better(name) {
                    order
                } else {
                    order.reverse()
                }
            })?;
            let paired = best.paired.as_ref()?;
            let diff = paired.metrics.iter().find(|(n, _)| n == name)?.1;
            let scale = if is_rate(name) { 100.0 } else { 1.0 };
            Some(format!(
                "{name}: {} ({:+.1} [{:+.1}, {:+.1}] vs {})",
                best.policy,
                diff.mean * scale,
                (diff.mean - diff.ci95) * scale,
                (diff.mean + diff.ci95) * scale,
                paired.against
            ))
        })
        .collect();
    if cells.is_empty() {
        return String::new();
    }
    format!("best team-view policy per metric: {}\n", cells.join("; "))
}

/// The JSON form: an array of objects with `scenario`, `agents`,
/// `incidents`, `policy`, `episodes` and `metrics` (name -> {mean, ci95}).
pub fn json(summaries: &[Summary]) -> String {
    serde_json::to_string_pretty(summaries).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// The comparison table of one configuration as a Markdown table (with the
/// paper's greedy row when the paper has one), for result documents.
pub fn markdown(summaries: &[Summary]) -> String {
    let Some(rows) = rows(summaries) else {
        return String::new();
    };
    let mut out = String::new();
    for (i, row) in rows.iter().enumerate() {
        let _ = writeln!(out, "| {} |", row.join(" | "));
        if i == 0 {
            let _ = writeln!(out, "|{}", "---|".repeat(row.len()));
        }
    }
    out
}
