//! The paper's greedy results (Sec. VI tables), the only data about its world:
//! the calibration target and the column printed beside ours.

/// `(metric, value)` pairs of one reported configuration.
pub type Figures = &'static [(&'static str, f64)];

/// `(site, agents, incidents, figures)` of the paper's greedy runs.
pub const PAPER_GREEDY: &[(&str, usize, usize, Figures)] = &[
    ("storage", 2, 4, &[("rate_s", 0.769), ("rate_f", 0.610)]),
    ("storage", 3, 6, &[("rate_s", 0.765), ("rate_f", 0.779)]),
    ("storage", 4, 8, &[("rate_s", 0.595), ("rate_f", 0.799)]),
    ("factory", 2, 4, &[("TP", 0.207), ("rate_f", 0.617)]),
    ("factory", 3, 6, &[("TP", 0.196), ("rate_f", 0.480)]),
    ("factory", 4, 8, &[("TP", 0.199), ("rate_f", 0.674)]),
    (
        "airport",
        2,
        4,
        &[("TE", 0.069), ("IT", 0.056), ("rate_f", 0.761)],
    ),
    (
        "airport",
        3,
        6,
        &[("TE", 0.049), ("IT", 0.043), ("rate_f", 0.895)],
    ),
    (
        "airport",
        4,
        8,
        &[("TE", 0.025), ("IT", 0.025), ("rate_f", 0.793)],
    ),
];

/// The paper's (agents, incidents) configurations, run on every site.
pub const CONFIGURATIONS: [(usize, usize); 3] = [(2, 4), (3, 6), (4, 8)];

/// The paper's greedy figures for one configuration, if it reports them.
pub fn greedy(
    site: &str,
    agents: usize,
    incidents: usize,
) -> Option<&'static [(&'static str, f64)]> {
    PAPER_GREEDY
        .iter()
        .find(|(s, a, k, _)| *s == site && *a == agents && *k == incidents)
        .map(|(_, _, _, values)| *values)
}
