//! The paper's results (Sec. VI tables): greedy, MADDPG and P-MADDPG on the
//! nine configurations. Greedy's figures are the only data about the
//! paper's world (the first calibration target); P-MADDPG's figures on each
//! site's 4/8 configuration are what a full-information reference must reach
//! (the second); all three are printed beside ours.

/// `(metric, value)` pairs of one reported configuration (rates as
/// fractions; `reward` as the paper prints it).
pub type Figures = &'static [(&'static str, f64)];

/// One algorithm's rows: `(site, agents, incidents, figures)`.
pub type Rows = &'static [(&'static str, usize, usize, Figures)];

/// The paper's greedy runs.
pub const PAPER_GREEDY: Rows = &[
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

/// The paper's MADDPG runs.
pub const PAPER_MADDPG: Rows = &[
    (
        "storage",
        2,
        4,
        &[("rate_s", 0.790), ("rate_f", 0.438), ("reward", -745.0)],
    ),
    (
        "storage",
        3,
        6,
        &[("rate_s", 0.761), ("rate_f", 0.461), ("reward", -1247.5)],
    ),
    (
        "storage",
        4,
        8,
        &[("rate_s", 0.806), ("rate_f", 0.298), ("reward", -1131.9)],
    ),
    (
        "factory",
        2,
        4,
        &[("TP", 0.221), ("rate_f", 0.589), ("reward", -9718.2)],
    ),
    (
        "factory",
        3,
        6,
        &[("TP", 0.245), ("rate_f", 0.453), ("reward", -8956.8)],
    ),
    (
        "factory",
        4,
        8,
        &[("TP", 0.221), ("rate_f", 0.558), ("reward", -13593.1)],
    ),
    (
        "airport",
        2,
        4,
        &[
            ("TE", 0.089),
            ("IT", 0.125),
            ("rate_f", 0.718),
            ("reward", -515.3),
        ],
    ),
    (
        "airport",
        3,
        6,
        &[
            ("TE", 0.087),
            ("IT", 0.117),
            ("rate_f", 0.825),
            ("reward", -663.9),
        ],
    ),
    (
        "airport",
        4,
        8,
        &[
            ("TE", 0.091),
            ("IT", 0.125),
            ("rate_f", 0.598),
            ("reward", -962.6),
        ],
    ),
];

/// The paper's P-MADDPG runs.
pub const PAPER_P_MADDPG: Rows = &[
    (
        "storage",
        2,
        4,
        &[("rate_s", 0.884), ("rate_f", 0.368), ("reward", -197.9)],
    ),
    (
        "storage",
        3,
        6,
        &[("rate_s", 0.877), ("rate_f", 0.413), ("reward", -295.4)],
    ),
    (
        "storage",
        4,
        8,
        &[("rate_s", 0.886), ("rate_f", 0.182), ("reward", -341.3)],
    ),
    (
        "factory",
        2,
        4,
        &[("TP", 0.237), ("rate_f", 0.564), ("reward", -2240.6)],
    ),
    (
        "factory",
        3,
        6,
        &[("TP", 0.283), ("rate_f", 0.312), ("reward", -4182.3)],
    ),
    (
        "factory",
        4,
        8,
        &[("TP", 0.233), ("rate_f", 0.526), ("reward", -4720.9)],
    ),
    (
        "airport",
        2,
        4,
        &[
            ("TE", 0.090),
            ("IT", 0.127),
            ("rate_f", 0.678),
            ("reward", -195.7),
        ],
    ),
    (
        "airport",
        3,
        6,
        &[
            ("TE", 0.089),
            ("IT", 0.122),
            ("rate_f", 0.761),
            ("reward", -311.8),
        ],
    ),
    (
        "airport",
        4,
        8,
        &[
            ("TE", 0.092),
            ("IT", 0.115),
            ("rate_f", 0.494),
            ("reward", -327.0),
        ],
    ),
];

/// The paper's algorithms with their table labels.
pub const ALGORITHMS: [(&str, Rows); 3] = [
    ("paper greedy", PAPER_GREEDY),
    ("paper MADDPG", PAPER_MADDPG),
    ("paper P-MADDPG", PAPER_P_MADDPG),
];

/// The paper's (agents, incidents) configurations, run on every site.
pub const CONFIGURATIONS: [(usize, usize); 3] = [(2, 4), (3, 6), (4, 8)];

/// The configuration on which the full-information reference is held to
/// the paper's best figures.
pub const REFERENCE_CONFIGURATION: (usize, usize) = (4, 8);

/// One algorithm's figures for one configuration, if the paper reports them.
pub fn figures(rows: Rows, site: &str, agents: usize, incidents: usize) -> Option<Figures> {
    rows.iter()
        .find(|(s, a, k, _)| *s == site && *a == agents && *k == incidents)
        .map(|(_, _, _, values)| *values)
}

/// The paper's greedy figures for one configuration, if it reports them.
pub fn greedy(site: &str, agents: usize, incidents: usize) -> Option<Figures> {
    figures(PAPER_GREEDY, site, agents, incidents)
}

/// The paper's best figures on a site's 4/8 configuration, the target of
/// the full-information reference: P-MADDPG's task metric (rate_s, TP or
/// TE: at least this) and rate_f (at most this).
///
/// ```
/// let target = sim_host::paper::best("storage").unwrap();
/// assert_eq!(target, [("rate_s", 0.886), ("rate_f", 0.182)]);
/// ```
pub fn best(site: &str) -> Option<[(&'static str, f64); 2]> {
    let (agents, incidents) = REFERENCE_CONFIGURATION;
    let rows = figures(PAPER_P_MADDPG, site, agents, incidents)?;
    let task = rows.first().copied()?;
    let rate_f = rows.iter().find(|(n, _)| *n == "rate_f").copied()?;
    Some([task, rate_f])
}
