//! Scenario files: the TOML format of a site, its parsing and its validation.
//!
//! The format is documented in `docs/SCENARIOS.md`. Every error names the file,
//! the line and column, and the field at fault, and never panics: a scenario
//! file is user input.

use std::fmt;
use std::ops::Range;
use std::path::Path;

use runtime::spread::IncidentParams;
use runtime::world::{
    AssetCategory, Assignment, Cell, MAX_ASSIGNMENTS, MAX_GRID_SIDE, Node, NodeId, NodeState,
    OperationEdge, Site, SpreadEdge,
};
use serde::Deserialize;
use toml::Spanned;

use crate::paths::Paths;

/// Which of the paper's metric families a site reports (Sec. VI).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MetricKind {
    /// rate_s, rate_f, reward (unmanned storage, Sec. VI-A).
    Storage,
    /// TP, rate_f, reward (factory assembly line, Sec. VI-B).
    Factory,
    /// TE, IT, rate_f, reward (civil airport baggage, Sec. VI-C).
    Airport,
}

/// Largest magnitude of a reward weight.
const MAX_REWARD_WEIGHT: f64 = 1e6;

/// Weights of the three reward parts (see `docs/MODEL.md`, Reward).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardWeights {
    /// Weight of W_succ (assignments completed minus assignments failed).
    #[serde(default = "one")]
    pub succ: f64,
    /// Weight of W_is (severity-weighted assets on incident).
    #[serde(default = "one")]
    pub spread: f64,
    /// Weight of W_r (value lost from the remaining nodes).
    #[serde(default = "one")]
    pub remaining: f64,
}

fn one() -> f64 {
    1.0
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            succ: 1.0,
            spread: 1.0,
            remaining: 1.0,
        }
    }
}

/// How the primary assignment sequence O is made for a team of N vehicles.
#[derive(Clone, Debug, PartialEq)]
pub enum AssignmentPlan {
    /// `per_vehicle` tasks per vehicle over the listed nodes: task k (from 0)
    /// is at `nodes[(k * stride) % len]` with deadline
    /// `first_deadline + (k / N) * interval`, released `window` steps before
    /// its deadline (from step 0 when there is no window).
    Rule {
        /// The primary-assignment nodes.
        nodes: Vec<NodeId>,
        /// Tasks per vehicle (the paper's n_O).
        per_vehicle: u16,
        /// Deadline of the first round of N tasks.
        first_deadline: u16,
        /// Steps between the deadlines of two rounds.
        interval: u16,
        /// Step through the node list (coprime with its length spreads tasks).
        stride: u16,
        /// Steps before its deadline at which a task is released.
        window: Option<u16>,
    },
    /// A fixed list, the same for every team size.
    Fixed(Vec<Assignment>),
}

/// A validated scenario: the site and every rule and constant of its episodes.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Short name (`storage`, `factory`, `airport`, or the file's).
    pub name: String,
    /// One line about the site.
    pub description: String,
    /// Where it was read from (a path, or `builtin:NAME`).
    pub source: String,
    /// The site in its initial state (all nodes normal).
    pub site: Box<Site>,
    /// Area names, indexed by [`Node::area`].
    pub areas: Vec<String>,
    /// Shortest paths over the operation graph.
    pub paths: Paths,
    /// Episode length t_max in steps.
    pub steps: u16,
    /// A vehicle perceives every node within this Manhattan radius (cells).
    pub perception_radius: u16,
    /// Detection of incidents from further away as they grow (smoke): an
    /// incident of severity f is seen from `perception_radius + smoke_radius
    /// * f / tau` cells. 0 sees incidents only within the perception radius.
    pub smoke_radius: f32,
    /// The primary assignment sequence rule.
    pub assignments: AssignmentPlan,
    /// Steps of work at a node to finish a primary assignment (Delta t).
    pub service_steps: u16,
    /// Nodes where vehicles start, in order (vehicle i starts at i mod len).
    pub start_nodes: Vec<NodeId>,
    /// Assets one vehicle carries per salvage trip.
    pub carry_capacity: u32,
    /// Steps to load or unload a salvage.
    pub load_steps: u16,
    /// The incident model.
    pub incident: IncidentParams,
    /// Nodes where initial incidents may start.
    pub incident_candidates: Vec<NodeId>,
    /// Reward weights.
    pub reward: RewardWeights,
    /// Which metrics the site reports.
    pub metrics: MetricKind,
    /// Flow-line segments k of the factory throughput TP.
    pub segments: u16,
    /// The paper's default (agents, incidents) for this site.
    pub default_team: (usize, usize),
}

impl Scenario {
    /// The primary assignment sequence O for a team of `agents` vehicles,
    /// ordered by deadline.
    pub fn assignment_sequence(&self, agents: usize) -> Vec<Assignment> {
        let mut sequence = match &self.assignments {
            AssignmentPlan::Fixed(list) => list.clone(),
            AssignmentPlan::Rule {
                nodes,
                per_vehicle,
                first_deadline,
                interval,
                stride,
                window,
            } => {
                let agents = agents.max(1);
                let total = (usize::from(*per_vehicle) * agents).min(MAX_ASSIGNMENTS);
                (0..total)
                    .filter_map(|k| {
                        let node = *nodes.get((k * usize::from(*stride)) % nodes.len().max(1))?;
                        let round = u16::try_from(k / agents).unwrap_or(u16::MAX);
                        let deadline =
                            first_deadline.saturating_add(round.saturating_mul(*interval));
                        let release = window.map_or(0, |w| deadline.saturating_sub(w));
                        Some(Assignment {
                            node,
                            release,
                            deadline,
                            value: self.task_value(node),
                        })
                    })
                    .collect()
            }
        };
        sequence.sort_by_key(|a| a.deadline);
        sequence
    }

    fn task_value(&self, node: NodeId) -> u32 {
        self.site.node(node).map_or(0, |n| n.assets)
    }

    /// Whether a vehicle on cell `here` perceives `node` (its true state):
    /// every node within the perception radius, and an incident also from
    /// as far as its smoke is seen (`docs/MODEL.md`, Perception).
    pub fn perceives(&self, here: Cell, node: &Node) -> bool {
        let d = here.manhattan(node.cell);
        if d <= self.perception_radius {
            return true;
        }
        node.state == NodeState::Incident
            && f32::from(d)
                <= f32::from(self.perception_radius)
                    + self.smoke_radius * node.severity / self.incident.tau
    }
}

/// A problem with a scenario file, located in it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScenarioError {
    /// The file (or `builtin:NAME`).
    pub file: String,
    /// 1-based line and column, when the problem has a place in the text.
    pub position: Option<(usize, usize)>,
    /// The field at fault, as a dotted path (`incident.growth`, `node[3].area`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.position {
            Some((line, column)) => write!(f, "{}:{line}:{column}: ", self.file)?,
            None => write!(f, "{}: ", self.file)?,
        }
        if self.field.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.field, self.message)
        }
    }
}

impl std::error::Error for ScenarioError {}

// ---------------------------------------------------------------- file schema

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    grid: GridSpec,
    steps: Spanned<u16>,
    perception_radius: u16,
    #[serde(default)]
    smoke_radius: Option<Spanned<f32>>,
    metrics: MetricsSpec,
    defaults: TeamSpec,
    #[serde(rename = "category")]
    categories: Vec<CategorySpec>,
    #[serde(rename = "area")]
    areas: Vec<AreaSpec>,
    #[serde(rename = "node", default)]
    nodes: Vec<NodeSpec>,
    operation_graph: OperationSpec,
    spread_graph: SpreadSpec,
    assignments: AssignmentSpec,
    vehicles: VehicleSpec,
    incident: Spanned<IncidentSpec>,
    #[serde(default)]
    reward: Option<RewardWeights>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridSpec {
    width: Spanned<u16>,
    height: Spanned<u16>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MetricsSpec {
    kind: MetricKind,
    #[serde(default)]
    segments: Option<Spanned<u16>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TeamSpec {
    agents: usize,
    incidents: usize,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CategorySpec {
    name: Spanned<String>,
    flammability: Spanned<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AreaSpec {
    name: Spanned<String>,
    assets: u32,
    category: Spanned<String>,
    /// A lattice of nodes: every (x, y) of `xs` x `ys`, row by row.
    #[serde(default)]
    lattice: Option<Spanned<LatticeSpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LatticeSpec {
    xs: Vec<u16>,
    ys: Vec<u16>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeSpec {
    area: Spanned<String>,
    at: Spanned<[u16; 2]>,
    #[serde(default)]
    assets: Option<u32>,
    #[serde(default)]
    category: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OperationSpec {
    /// Lattice rule: link each node to the nearest node straight right of it
    /// and straight below it, if within `link_gap` cells.
    #[serde(default)]
    link_gap: Option<u16>,
    #[serde(default)]
    edges: Vec<Spanned<[u16; 2]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpreadSpec {
    /// Rule: link every two nodes of the same area within `radius` cells, both
    /// ways, with coupling `coupling / d`.
    #[serde(default)]
    radius: Option<u16>,
    #[serde(default = "unit_f32")]
    coupling: f32,
    #[serde(default)]
    edges: Vec<Spanned<SpreadEdgeSpec>>,
}

fn unit_f32() -> f32 {
    1.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpreadEdgeSpec {
    from: u16,
    to: u16,
    coupling: f32,
    #[serde(default = "yes")]
    both_ways: bool,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AssignmentSpec {
    service_steps: Spanned<u16>,
    #[serde(default)]
    nodes: Option<Spanned<Vec<u16>>>,
    #[serde(default)]
    per_vehicle: Option<u16>,
    #[serde(default)]
    first_deadline: Option<u16>,
    #[serde(default)]
    interval: Option<u16>,
    #[serde(default)]
    stride: Option<u16>,
    #[serde(default)]
    window: Option<u16>,
    #[serde(default)]
    sequence: Option<Spanned<Vec<FixedAssignmentSpec>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FixedAssignmentSpec {
    node: u16,
    #[serde(default)]
    release: u16,
    deadline: u16,
    #[serde(default)]
    value: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VehicleSpec {
    start_area: Spanned<String>,
    carry_capacity: u32,
    load_steps: u16,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IncidentSpec {
    initial_severity: f32,
    growth: f32,
    tau: f32,
    spread_rate: f32,
    rescue_rate: f32,
    extinguish_below: f32,
    #[serde(default)]
    initial_areas: Option<Spanned<Vec<String>>>,
}

// ---------------------------------------------------------------- parsing

/// Reads and validates a scenario file.
pub fn load_file(path: &Path) -> Result<Scenario, ScenarioError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ScenarioError {
        file: file.clone(),
        position: None,
        field: String::new(),
        message: format!("cannot read the file: {e}"),
    })?;
    parse_bytes(&bytes, &file)
}

/// Validates scenario text given as bytes; `file` names it in errors.
pub fn parse_bytes(bytes: &[u8], file: &str) -> Result<Scenario, ScenarioError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        ScenarioError {
            file: file.to_string(),
            position: Some(line_column(&String::from_utf8_lossy(bytes), at)),
            field: String::new(),
            message: format!("the file is not UTF-8 text (bad byte at offset {at})"),
        }
    })?;
    parse_str(text, file)
}

/// Validates scenario text; `file` names it in errors.
pub fn parse_str(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
    let raw: ScenarioFile = toml::from_str(text).map_err(|e| {
        let span = e.span();
        let field = span
            .as_ref()
            .map(|s| field_at(text, s.start))
            .unwrap_or_default();
        let message = e.message().trim().to_string();
        match missing_section(&message, span.as_ref()) {
            Some(section) => ScenarioError {
                file: file.to_string(),
                position: None,
                field: String::new(),
                message: format!("the file has no [{section}] section, which every scenario needs"),
            },
            None => ScenarioError {
                file: file.to_string(),
                position: span.map(|s| line_column(text, s.start)),
                field,
                message,
            },
        }
    })?;
    Builder { text, file }.build(raw)
}

/// The top-level tables of a scenario file.
const SECTIONS: [&str; 9] = [
    "metrics",
    "category",
    "area",
    "operation_graph",
    "spread_graph",
    "assignments",
    "vehicles",
    "incident",
    "reward",
];

/// The section a top-level "missing field" error is about (the parser
/// reports it at the start of the file, as if a key were missing there).
fn missing_section(message: &str, span: Option<&Range<usize>>) -> Option<&'static str> {
    let name = message.strip_prefix("missing field `")?.strip_suffix('`')?;
    let at_top = span.is_none_or(|s| s.start == 0);
    SECTIONS.iter().find(|s| **s == name && at_top).copied()
}

/// 1-based line and column of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset.min(text.len())).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Best-effort dotted field path at a byte offset: the last table header
/// before it and the key on its line.
fn field_at(text: &str, offset: usize) -> String {
    let before = text.get(..offset.min(text.len())).unwrap_or(text);
    let header = before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text
        .get(line_start..)
        .and_then(|l| l.lines().next())
        .unwrap_or("");
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim())
        .filter(|k| !k.is_empty() && !k.starts_with('[') && !k.contains(' '))
        .map(str::to_string)
        .or_else(|| inline_key(before));
    match (header, key) {
        (Some(h), Some(k)) => format!("{h}.{k}"),
        (Some(h), None) => h,
        (None, Some(k)) => k.to_string(),
        (None, None) => String::new(),
    }
}

/// The key of an inline table's entry that `before` ends inside, as
/// `array[index].key` (a line such as `{ area = "a", at = [-1, 0] },` in
/// `node = [ ... ]`), or `None`.
fn inline_key(before: &str) -> Option<String> {
    let line = before.rsplit('\n').next()?;
    if !line.trim_start().starts_with('{') {
        return None;
    }
    let assign = line.rfind('=')?;
    let key: String = line[..assign]
        .trim_end()
        .chars()
        .rev()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    if key.is_empty() {
        return None;
    }
    // The array the inline table belongs to, and its index in it.
    let mut index = 0usize;
    for earlier in before.lines().rev().skip(1) {
        let trimmed = earlier.trim();
        if trimmed.starts_with('{') {
            index += 1;
        } else if let Some((array, rest)) = trimmed.split_once('=')
            && rest.trim_start().starts_with('[')
        {
            return Some(format!("{}[{index}].{key}", array.trim()));
        } else if !trimmed.is_empty() && !trimmed.starts_with('#') {
            break;
        }
    }
    Some(key)
}

struct Builder<'a> {
    text: &'a str,
    file: &'a str,
}

impl Builder<'_> {
    fn error(
        &self,
        span: Option<Range<usize>>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError {
            file: self.file.to_string(),
            position: span.map(|s| line_column(self.text, s.start)),
            field: field.into(),
            message: message.into(),
        }
    }

    /// Index of `name` in `names`, or an error naming the known ones.
    fn lookup(
        &self,
        names: &[String],
        what: &str,
        name: &Spanned<String>,
        field: &str,
    ) -> Result<u8, ScenarioError> {
        names
            .iter()
            .position(|n| n == name.get_ref())
            .map(|i| i as u8)
            .ok_or_else(|| {
                self.error(
                    Some(name.span()),
                    field,
                    format!(
                        "unknown {what} `{}` (known: {})",
                        name.get_ref(),
                        names.join(", ")
                    ),
                )
            })
    }

    /// A name or text may not hold control characters (they would break
    /// the tables, the SVG and the JSON readers downstream).
    fn check_name(
        &self,
        text: &str,
        span: Option<Range<usize>>,
        field: &str,
    ) -> Result<(), ScenarioError> {
        match text.chars().find(|c| c.is_control()) {
            Some(c) => Err(self.error(span, field, format!("holds the control character {:?}", c))),
            None => Ok(()),
        }
    }

    /// Limits checked before anything is built from them: names, reward
    /// weights, the number of areas (an area index is a byte), the number
    /// of nodes the lattices and node entries would make, and the site's
    /// total assets (they must fit a u32 wherever salvage carries them).
    fn check_sizes(&self, raw: &ScenarioFile) -> Result<(), ScenarioError> {
        self.check_name(&raw.name, None, "name")?;
        self.check_name(&raw.description, None, "description")?;
        if let Some(w) = &raw.reward {
            for (field, value) in [
                ("reward.succ", w.succ),
                ("reward.spread", w.spread),
                ("reward.remaining", w.remaining),
            ] {
                if !(value.is_finite() && value.abs() <= MAX_REWARD_WEIGHT) {
                    return Err(self.error(
                        None,
                        field,
                        format!("must be a finite number in [-{MAX_REWARD_WEIGHT}, {MAX_REWARD_WEIGHT}], not {value}"),
                    ));
                }
            }
        }
        self.check_counts(raw)?;
        self.check_total_assets(raw)
    }

    /// Areas (an area index is a byte) and the nodes the lattices and the
    /// node entries would make.
    fn check_counts(&self, raw: &ScenarioFile) -> Result<(), ScenarioError> {
        if raw.areas.len() > usize::from(u8::MAX) + 1 {
            return Err(self.error(
                None,
                "area",
                format!(
                    "{} areas, more than the 256 a site may have",
                    raw.areas.len()
                ),
            ));
        }
        let lattice_nodes = raw.areas.iter().fold(0usize, |sum, a| {
            let n = a.lattice.as_ref().map_or(0, |l| {
                l.get_ref().xs.len().saturating_mul(l.get_ref().ys.len())
            });
            sum.saturating_add(n)
        });
        let count = lattice_nodes.saturating_add(raw.nodes.len());
        if count > runtime::world::MAX_NODES {
            return Err(self.error(
                None,
                "node",
                format!(
                    "the lattices and nodes make {count} nodes, more than the {} a site may have",
                    runtime::world::MAX_NODES
                ),
            ));
        }
        Ok(())
    }

    /// The site's total assets fit a u32 wherever salvage carries them.
    fn check_total_assets(&self, raw: &ScenarioFile) -> Result<(), ScenarioError> {
        let area_assets = |name: &str| {
            raw.areas
                .iter()
                .find(|a| a.name.get_ref() == name)
                .map_or(0, |a| u64::from(a.assets))
        };
        let total: u64 = raw
            .areas
            .iter()
            .map(|a| {
                let n = a
                    .lattice
                    .as_ref()
                    .map_or(0, |l| l.get_ref().xs.len() * l.get_ref().ys.len());
                u64::from(a.assets) * n as u64
            })
            .chain(raw.nodes.iter().map(|n| {
                n.assets
                    .map_or_else(|| area_assets(n.area.get_ref()), u64::from)
            }))
            .sum();
        if total > u64::from(u32::MAX) {
            return Err(self.error(
                None,
                "assets",
                format!(
                    "the site's assets add up to {total}, more than {}",
                    u32::MAX
                ),
            ));
        }
        Ok(())
    }

    fn build(&self, raw: ScenarioFile) -> Result<Scenario, ScenarioError> {
        self.check_grid(&raw)?;
        self.check_sizes(&raw)?;
        let (category_names, categories) = self.categories(&raw.categories)?;
        let area_names = self.area_names(&raw.areas)?;
        let (nodes, node_spans) = self.nodes(&raw, &category_names, &area_names)?;
        let lanes = self.lanes(&raw.operation_graph, &nodes)?;
        let spread = self.spread(&raw.spread_graph, &nodes)?;
        let (width, height) = (*raw.grid.width.get_ref(), *raw.grid.height.get_ref());
        let site = Site::new(width, height, &nodes, &categories, &lanes, &spread)
            .map_err(|e| self.error(None, "", format!("the site cannot be built: {e}")))?;
        let paths = Paths::new(&site);
        self.check_connected(&site, &paths, &nodes, &node_spans)?;
        let (service_steps, assignments) = self.assignments(&raw.assignments, &nodes)?;
        let (start_area, start_nodes) = self.vehicles(&raw.vehicles, &area_names, &site, &nodes)?;
        let (incident, incident_candidates) =
            self.incidents(&raw.incident, &area_names, start_area, &site, &nodes)?;
        let segments = self.segments(&raw.metrics)?;
        let smoke_radius = self.smoke_radius(raw.smoke_radius.as_ref())?;
        let defaults = (raw.defaults.agents, raw.defaults.incidents);
        let scenario = Scenario {
            name: raw.name,
            description: raw.description,
            source: self.file.to_string(),
            site: Box::new(site),
            areas: area_names,
            paths,
            steps: *raw.steps.get_ref(),
            perception_radius: raw.perception_radius,
            smoke_radius,
            assignments,
            service_steps,
            start_nodes,
            carry_capacity: raw.vehicles.carry_capacity,
            load_steps: raw.vehicles.load_steps,
            incident,
            incident_candidates,
            reward: raw.reward.unwrap_or_default(),
            metrics: raw.metrics.kind,
            segments,
            default_team: defaults,
        };
        self.check_airport_tasks(&scenario)?;
        check_team(&scenario, defaults.0, defaults.1)
            .map_err(|e| self.error(None, "defaults", e.to_string()))?;
        Ok(scenario)
    }

    /// `[grid]` sides and `steps`.
    fn check_grid(&self, raw: &ScenarioFile) -> Result<(), ScenarioError> {
        for (name, side) in [
            ("grid.width", &raw.grid.width),
            ("grid.height", &raw.grid.height),
        ] {
            if *side.get_ref() == 0 || *side.get_ref() > MAX_GRID_SIDE {
                return Err(self.error(
                    Some(side.span()),
                    name,
                    format!("must be between 1 and {MAX_GRID_SIDE} cells"),
                ));
            }
        }
        if *raw.steps.get_ref() == 0 {
            return Err(self.error(Some(raw.steps.span()), "steps", "must be at least 1"));
        }
        Ok(())
    }

    /// `[[category]]`: the names (for lookups) and the categories.
    fn categories(
        &self,
        specs: &[CategorySpec],
    ) -> Result<(Vec<String>, Vec<AssetCategory>), ScenarioError> {
        let mut names: Vec<String> = Vec::new();
        let mut categories = Vec::new();
        for (i, c) in specs.iter().enumerate() {
            let field = format!("category[{i}]");
            if names.contains(c.name.get_ref()) {
                return Err(self.error(
                    Some(c.name.span()),
                    format!("{field}.name"),
                    "duplicate category name",
                ));
            }
            self.check_name(
                c.name.get_ref(),
                Some(c.name.span()),
                &format!("{field}.name"),
            )?;
            let flammability = *c.flammability.get_ref();
            if !(0.0..=1.0).contains(&flammability) {
                return Err(self.error(
                    Some(c.flammability.span()),
                    format!("{field}.flammability"),
                    "must lie in [0, 1]",
                ));
            }
            names.push(c.name.get_ref().clone());
            categories.push(AssetCategory { flammability });
        }
        if categories.is_empty() {
            return Err(self.error(None, "category", "at least one [[category]] is needed"));
        }
        Ok((names, categories))
    }

    /// The `[[area]]` names, in order (an area's index is its position).
    fn area_names(&self, areas: &[AreaSpec]) -> Result<Vec<String>, ScenarioError> {
        let mut names: Vec<String> = Vec::new();
        for (i, a) in areas.iter().enumerate() {
            self.check_name(
                a.name.get_ref(),
                Some(a.name.span()),
                &format!("area[{i}].name"),
            )?;
            if names.contains(a.name.get_ref()) {
                return Err(self.error(
                    Some(a.name.span()),
                    format!("area[{i}].name"),
                    "duplicate area name",
                ));
            }
            names.push(a.name.get_ref().clone());
        }
        Ok(names)
    }

    /// The cell at `(x, y)`, if it is on the grid.
    fn place(
        &self,
        grid: &GridSpec,
        (x, y): (u16, u16),
        span: &Range<usize>,
        field: &str,
    ) -> Result<Cell, ScenarioError> {
        let (width, height) = (*grid.width.get_ref(), *grid.height.get_ref());
        if x >= width || y >= height {
            return Err(self.error(
                Some(span.clone()),
                field,
                format!("cell ({x}, {y}) is outside the {width} x {height} grid"),
            ));
        }
        Ok(Cell::new(x as u8, y as u8))
    }

    /// The nodes: lattice nodes first, area by area, then the `[[node]]`
    /// entries; with where each was defined, for error messages.
    fn nodes(
        &self,
        raw: &ScenarioFile,
        category_names: &[String],
        area_names: &[String],
    ) -> Result<(Vec<Node>, NodeSpans), ScenarioError> {
        let mut nodes: Vec<Node> = Vec::new();
        let mut spans: NodeSpans = Vec::new();
        for (i, a) in raw.areas.iter().enumerate() {
            let field = format!("area[{i}].lattice");
            let Some(lattice) = &a.lattice else { continue };
            let category = self.lookup(
                category_names,
                "category",
                &a.category,
                &format!("area[{i}].category"),
            )?;
            for &y in &lattice.get_ref().ys {
                for &x in &lattice.get_ref().xs {
                    let cell = self.place(&raw.grid, (x, y), &lattice.span(), &field)?;
                    nodes.push(Node {
                        cell,
                        area: i as u8,
                        category,
                        assets: a.assets,
                        ..Node::default()
                    });
                    spans.push((lattice.span(), field.clone()));
                }
            }
        }
        for (i, n) in raw.nodes.iter().enumerate() {
            let field = format!("node[{i}]");
            let area = self.lookup(area_names, "area", &n.area, &format!("{field}.area"))?;
            let area_spec = raw.areas.get(usize::from(area));
            let category = match (&n.category, area_spec) {
                (Some(c), _) => {
                    self.lookup(category_names, "category", c, &format!("{field}.category"))?
                }
                (None, Some(a)) => self.lookup(
                    category_names,
                    "category",
                    &a.category,
                    &format!("{field}.area"),
                )?,
                (None, None) => 0,
            };
            let [x, y] = *n.at.get_ref();
            let cell = self.place(&raw.grid, (x, y), &n.at.span(), &format!("{field}.at"))?;
            let assets = n.assets.or(area_spec.map(|a| a.assets)).unwrap_or(0);
            nodes.push(Node {
                cell,
                area,
                category,
                assets,
                ..Node::default()
            });
            spans.push((n.at.span(), format!("{field}.at")));
        }
        self.check_node_count(&nodes)?;
        self.check_distinct_cells(&nodes, &spans)?;
        Ok((nodes, spans))
    }

    /// At least one node, at most `MAX_NODES`.
    fn check_node_count(&self, nodes: &[Node]) -> Result<(), ScenarioError> {
        if nodes.is_empty() {
            return Err(self.error(
                None,
                "node",
                "the site has no nodes (give [[node]] entries or an area lattice)",
            ));
        }
        if nodes.len() > runtime::world::MAX_NODES {
            return Err(self.error(
                None,
                "node",
                format!(
                    "{} nodes, more than the {} a site may have",
                    nodes.len(),
                    runtime::world::MAX_NODES
                ),
            ));
        }
        Ok(())
    }

    /// No two nodes on one cell.
    fn check_distinct_cells(&self, nodes: &[Node], spans: &NodeSpans) -> Result<(), ScenarioError> {
        for (j, node) in nodes.iter().enumerate() {
            if let Some(i) = nodes
                .iter()
                .take(j)
                .position(|other| other.cell == node.cell)
            {
                let (span, field) = spans.get(j).cloned().unwrap_or_default();
                return Err(self.error(
                    Some(span),
                    field,
                    format!(
                        "node {j} is on cell ({}, {}), already taken by node {i}",
                        node.cell.x, node.cell.y
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The node `raw_id` of a site of `count` nodes.
    fn node_id(
        &self,
        count: usize,
        raw_id: u16,
        span: Range<usize>,
        field: &str,
    ) -> Result<NodeId, ScenarioError> {
        if usize::from(raw_id) < count {
            Ok(NodeId(raw_id))
        } else {
            Err(self.error(
                Some(span),
                field,
                format!("unknown node id {raw_id} (the site has nodes 0..{count})"),
            ))
        }
    }

    /// The operation graph G: the lattice rule's lanes, then the listed ones.
    fn lanes(
        &self,
        spec: &OperationSpec,
        nodes: &[Node],
    ) -> Result<Vec<OperationEdge>, ScenarioError> {
        let mut lanes: Vec<OperationEdge> = Vec::new();
        let mut add_lane = |a: NodeId, b: NodeId| {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            if !lanes.iter().any(|l| l.a == lo && l.b == hi) {
                let length = nodes[lo.index()].cell.manhattan(nodes[hi.index()].cell);
                lanes.push(OperationEdge {
                    a: lo,
                    b: hi,
                    length,
                });
            }
        };
        if let Some(gap) = spec.link_gap {
            for (i, j) in lattice_neighbours(nodes, gap) {
                add_lane(i, j);
            }
        }
        for (k, e) in spec.edges.iter().enumerate() {
            let field = format!("operation_graph.edges[{k}]");
            let [a, b] = *e.get_ref();
            let a = self.node_id(nodes.len(), a, e.span(), &field)?;
            let b = self.node_id(nodes.len(), b, e.span(), &field)?;
            if a == b {
                return Err(self.error(
                    Some(e.span()),
                    field,
                    "a lane must join two different nodes",
                ));
            }
            add_lane(a, b);
        }
        Ok(lanes)
    }

    /// The spread graph G': the radius rule's edges, then the listed ones.
    fn spread(&self, spec: &SpreadSpec, nodes: &[Node]) -> Result<Vec<SpreadEdge>, ScenarioError> {
        let mut spread: Vec<SpreadEdge> = Vec::new();
        if let Some(radius) = spec.radius {
            let base = spec.coupling;
            if !(base > 0.0 && base <= 1.0) {
                return Err(self.error(None, "spread_graph.coupling", "must lie in (0, 1]"));
            }
            for (i, a) in nodes.iter().enumerate() {
                for (j, b) in nodes.iter().enumerate() {
                    let d = a.cell.manhattan(b.cell);
                    if i != j && a.area == b.area && d <= radius {
                        spread.push(SpreadEdge {
                            from: NodeId(i as u16),
                            to: NodeId(j as u16),
                            coupling: base / f32::from(d),
                        });
                    }
                }
            }
        }
        for (k, e) in spec.edges.iter().enumerate() {
            let field = format!("spread_graph.edges[{k}]");
            let edge = e.get_ref();
            let from = self.node_id(nodes.len(), edge.from, e.span(), &field)?;
            let to = self.node_id(nodes.len(), edge.to, e.span(), &field)?;
            if from == to {
                return Err(self.error(
                    Some(e.span()),
                    field,
                    "a spread edge must join two different nodes",
                ));
            }
            if !(edge.coupling > 0.0 && edge.coupling <= 1.0) {
                return Err(self.error(
                    Some(e.span()),
                    format!("{field}.coupling"),
                    "must lie in (0, 1]",
                ));
            }
            let coupling = edge.coupling;
            spread.push(SpreadEdge { from, to, coupling });
            if edge.both_ways {
                spread.push(SpreadEdge {
                    from: to,
                    to: from,
                    coupling,
                });
            }
        }
        Ok(spread)
    }

    /// G must be connected: every node reachable from node 0.
    fn check_connected(
        &self,
        site: &Site,
        paths: &Paths,
        nodes: &[Node],
        spans: &NodeSpans,
    ) -> Result<(), ScenarioError> {
        let Some(lonely) = site
            .node_ids()
            .find(|n| paths.distance(NodeId(0), *n).is_none())
        else {
            return Ok(());
        };
        let (span, field) = spans.get(lonely.index()).cloned().unwrap_or_default();
        Err(self.error(
            Some(span),
            format!("operation_graph ({field})"),
            format!(
                "the operation graph is disconnected: node {} at ({}, {}) cannot be reached from node 0",
                lonely.0,
                nodes[lonely.index()].cell.x,
                nodes[lonely.index()].cell.y
            ),
        ))
    }

    /// `[assignments]`: the service time and the plan (a rule or a list).
    fn assignments(
        &self,
        spec: &AssignmentSpec,
        nodes: &[Node],
    ) -> Result<(u16, AssignmentPlan), ScenarioError> {
        let service_steps = *spec.service_steps.get_ref();
        if service_steps == 0 {
            return Err(self.error(
                Some(spec.service_steps.span()),
                "assignments.service_steps",
                "must be at least 1",
            ));
        }
        let plan = match (&spec.nodes, &spec.sequence) {
            (Some(_), Some(sequence)) => {
                return Err(self.error(
                    Some(sequence.span()),
                    "assignments.sequence",
                    "give either `nodes` (a rule) or `sequence` (a fixed list), not both",
                ));
            }
            (None, None) => {
                return Err(self.error(
                    None,
                    "assignments",
                    "give `nodes` (with per_vehicle, first_deadline, interval) or `sequence`",
                ));
            }
            (Some(list), None) => self.assignment_rule(spec, list, nodes.len())?,
            (None, Some(sequence)) => self.assignment_list(sequence, nodes)?,
        };
        Ok((service_steps, plan))
    }

    /// The `nodes` rule of `[assignments]`.
    fn assignment_rule(
        &self,
        spec: &AssignmentSpec,
        list: &Spanned<Vec<u16>>,
        node_count: usize,
    ) -> Result<AssignmentPlan, ScenarioError> {
        let mut ids = Vec::new();
        for &raw_id in list.get_ref() {
            ids.push(self.node_id(node_count, raw_id, list.span(), "assignments.nodes")?);
        }
        if ids.is_empty() {
            return Err(self.error(
                Some(list.span()),
                "assignments.nodes",
                "needs at least one node",
            ));
        }
        let need = |value: Option<u16>, name: &str| {
            value.ok_or_else(|| {
                self.error(
                    None,
                    format!("assignments.{name}"),
                    "missing: the `nodes` rule needs it",
                )
            })
        };
        let per_vehicle = need(spec.per_vehicle, "per_vehicle")?;
        let stride = spec.stride.unwrap_or(1);
        if stride == 0 {
            return Err(self.error(None, "assignments.stride", "must be at least 1"));
        }
        Ok(AssignmentPlan::Rule {
            nodes: ids,
            per_vehicle,
            first_deadline: need(spec.first_deadline, "first_deadline")?,
            interval: need(spec.interval, "interval")?,
            stride,
            window: spec.window,
        })
    }

    /// The `sequence` list of `[assignments]`.
    fn assignment_list(
        &self,
        sequence: &Spanned<Vec<FixedAssignmentSpec>>,
        nodes: &[Node],
    ) -> Result<AssignmentPlan, ScenarioError> {
        let mut list = Vec::new();
        for (k, a) in sequence.get_ref().iter().enumerate() {
            let node = self.node_id(
                nodes.len(),
                a.node,
                sequence.span(),
                &format!("assignments.sequence[{k}].node"),
            )?;
            let value = a.value.unwrap_or(nodes[node.index()].assets);
            if a.release > a.deadline {
                return Err(self.error(
                    Some(sequence.span()),
                    format!("assignments.sequence[{k}].release"),
                    "a task cannot be released after its deadline",
                ));
            }
            list.push(Assignment {
                node,
                release: a.release,
                deadline: a.deadline,
                value,
            });
        }
        if list.len() > MAX_ASSIGNMENTS {
            return Err(self.error(
                Some(sequence.span()),
                "assignments.sequence",
                format!("more than {MAX_ASSIGNMENTS} assignments"),
            ));
        }
        Ok(AssignmentPlan::Fixed(list))
    }

    /// `[vehicles]`: the start area and its nodes.
    fn vehicles(
        &self,
        spec: &VehicleSpec,
        area_names: &[String],
        site: &Site,
        nodes: &[Node],
    ) -> Result<(u8, Vec<NodeId>), ScenarioError> {
        let start_area =
            self.lookup(area_names, "area", &spec.start_area, "vehicles.start_area")?;
        let start_nodes: Vec<NodeId> = site
            .node_ids()
            .filter(|n| nodes[n.index()].area == start_area)
            .collect();
        if start_nodes.is_empty() {
            return Err(self.error(
                Some(spec.start_area.span()),
                "vehicles.start_area",
                "the area has no nodes",
            ));
        }
        if spec.carry_capacity == 0 {
            return Err(self.error(None, "vehicles.carry_capacity", "must be at least 1"));
        }
        Ok((start_area, start_nodes))
    }

    /// `[incident]`: the spread's parameters and the nodes an initial
    /// incident may start on.
    fn incidents(
        &self,
        spec: &Spanned<IncidentSpec>,
        area_names: &[String],
        start_area: u8,
        site: &Site,
        nodes: &[Node],
    ) -> Result<(IncidentParams, Vec<NodeId>), ScenarioError> {
        let inc = spec.get_ref();
        let incident = IncidentParams {
            initial_severity: inc.initial_severity,
            growth: inc.growth,
            tau: inc.tau,
            spread_rate: inc.spread_rate,
            rescue_rate: inc.rescue_rate,
            extinguish_below: inc.extinguish_below,
        };
        incident
            .validate()
            .map_err(|m| self.error(Some(spec.span()), "incident", m))?;
        let allowed: Vec<u8> = match &inc.initial_areas {
            None => (0..area_names.len())
                .map(|a| a as u8)
                .filter(|a| *a != start_area)
                .collect(),
            Some(names) => {
                let mut allowed = Vec::new();
                for name in names.get_ref() {
                    let index = area_names.iter().position(|a| a == name).ok_or_else(|| {
                        self.error(
                            Some(names.span()),
                            "incident.initial_areas",
                            format!("unknown area `{name}`"),
                        )
                    })?;
                    allowed.push(index as u8);
                }
                allowed
            }
        };
        let candidates: Vec<NodeId> = site
            .node_ids()
            .filter(|n| allowed.contains(&nodes[n.index()].area))
            .collect();
        if candidates.is_empty() {
            return Err(self.error(
                None,
                "incident.initial_areas",
                "no node may hold an initial incident",
            ));
        }
        Ok((incident, candidates))
    }

    /// `metrics.segments`: the factory's k, 1 elsewhere by default.
    fn segments(&self, spec: &MetricsSpec) -> Result<u16, ScenarioError> {
        match (&spec.segments, spec.kind) {
            (Some(s), _) if *s.get_ref() == 0 => {
                Err(self.error(Some(s.span()), "metrics.segments", "must be at least 1"))
            }
            (Some(s), _) => Ok(*s.get_ref()),
            (None, MetricKind::Factory) => Err(self.error(
                None,
                "metrics.segments",
                "the factory metric TP needs the number of flow-line segments k",
            )),
            (None, _) => Ok(1),
        }
    }

    /// `smoke_radius`: 0 when absent.
    fn smoke_radius(&self, spec: Option<&Spanned<f32>>) -> Result<f32, ScenarioError> {
        match spec {
            None => Ok(0.0),
            Some(r) if r.get_ref().is_finite() && (0.0..=1000.0).contains(r.get_ref()) => {
                Ok(*r.get_ref())
            }
            Some(r) => Err(self.error(
                Some(r.span()),
                "smoke_radius",
                "must be a number in [0, 1000] (cells at severity tau)",
            )),
        }
    }

    /// An airport task carries 1 or 2 bags, or TE would leave [0, 1].
    fn check_airport_tasks(&self, scenario: &Scenario) -> Result<(), ScenarioError> {
        if scenario.metrics != MetricKind::Airport {
            return Ok(());
        }
        let bags = scenario.assignment_sequence(scenario.default_team.0.max(1));
        match bags.iter().find(|a| a.value == 0 || a.value > 2) {
            None => Ok(()),
            Some(a) => Err(self.error(
                None,
                "assignments",
                format!(
                    "airport tasks carry 1 or 2 bags (the node's assets), but node {} gives {} (TE would leave [0, 1])",
                    a.node.0, a.value
                ),
            )),
        }
    }
}

/// Where each node was defined (span and field), for error messages.
type NodeSpans = Vec<(Range<usize>, String)>;

/// The lattice rule of G: each node to the nearest node straight right of
/// it and straight below it, if within `gap` cells.
fn lattice_neighbours(nodes: &[Node], gap: u16) -> Vec<(NodeId, NodeId)> {
    let mut out = Vec::new();
    for (i, node) in nodes.iter().enumerate() {
        let right = nodes
            .iter()
            .enumerate()
            .filter(|(_, o)| o.cell.y == node.cell.y && o.cell.x > node.cell.x)
            .min_by_key(|(_, o)| o.cell.x);
        let below = nodes
            .iter()
            .enumerate()
            .filter(|(_, o)| o.cell.x == node.cell.x && o.cell.y > node.cell.y)
            .min_by_key(|(_, o)| o.cell.y);
        for (j, other) in right.into_iter().chain(below) {
            if node.cell.manhattan(other.cell) <= gap {
                out.push((NodeId(i as u16), NodeId(j as u16)));
            }
        }
    }
    out
}

/// Why a team cannot run on a scenario ([`check_team`]).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TeamError {
    /// No vehicle, or more than a mission holds.
    #[error("agents must be between 1 and {max}, not {agents}")]
    Agents {
        /// Vehicles asked for.
        agents: usize,
        /// [`runtime::world::MAX_VEHICLES`].
        max: usize,
    },
    /// More initial incidents than nodes that may hold one.
    #[error("{incidents} initial incidents asked for, but only {sites} nodes may hold one")]
    Incidents {
        /// Initial incidents asked for.
        incidents: usize,
        /// Nodes that may hold one.
        sites: usize,
    },
    /// The assignment rule makes more assignments than a mission holds.
    #[error(
        "{agents} vehicles with {per_vehicle} tasks each make {total} assignments, more than the {max} a mission holds"
    )]
    Assignments {
        /// Vehicles asked for.
        agents: usize,
        /// Tasks per vehicle of the rule.
        per_vehicle: u16,
        /// Assignments they make.
        total: usize,
        /// [`MAX_ASSIGNMENTS`].
        max: usize,
    },
    /// No primary assignment for this team.
    #[error("the primary assignment sequence is empty")]
    NoAssignments,
}

/// Checks that a team of `agents` vehicles with `incidents` initial incidents
/// can run on the scenario.
pub fn check_team(scenario: &Scenario, agents: usize, incidents: usize) -> Result<(), TeamError> {
    let max = runtime::world::MAX_VEHICLES;
    if agents == 0 || agents > max {
        return Err(TeamError::Agents { agents, max });
    }
    let sites = scenario.incident_candidates.len();
    if incidents > sites {
        return Err(TeamError::Incidents { incidents, sites });
    }
    if let AssignmentPlan::Rule { per_vehicle, .. } = &scenario.assignments {
        let total = usize::from(*per_vehicle) * agents;
        if total > MAX_ASSIGNMENTS {
            return Err(TeamError::Assignments {
                agents,
                per_vehicle: *per_vehicle,
                total,
                max: MAX_ASSIGNMENTS,
            });
        }
    }
    if scenario.assignment_sequence(agents).is_empty() {
        return Err(TeamError::NoAssignments);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_are_one_based() {
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
        assert_eq!(line_column("ab", 0), (1, 1));
    }

    #[test]
    fn field_path_comes_from_header_and_key() {
        let text = "[incident]\ngrowth = -1\n";
        assert_eq!(
            field_at(text, text.find("-1").unwrap_or(0)),
            "incident.growth"
        );
    }
}
