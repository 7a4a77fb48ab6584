//! A picture of an episode: a strip of frames of the grid over time, with
//! nodes coloured by state, the spread edges of burning nodes, pending
//! assignments and the vehicles' paths since the previous frame.

use runtime::world::{ActionKind, AssignmentStatus, Cell, NodeState, Site};
use svg::Document;
use svg::node::element::{Circle, Group, Line, Polyline, Rectangle, Text, Title};

use crate::episode::Episode;
use crate::metrics::EpisodeMetrics;
use crate::policy::Policy;
use crate::scenario::Scenario;

/// One recorded step.
struct Frame {
    t: u16,
    states: Vec<(NodeState, f32)>,
    pending: Vec<bool>,
    vehicles: Vec<Cell>,
    /// Per vehicle: whether it is guarding (at the normal node it guards).
    guarding: Vec<bool>,
}

/// Vehicle colours (up to eight vehicles).
const VEHICLE_COLOURS: [&str; 8] = [
    "#1f77b4", "#2ca02c", "#9467bd", "#17becf", "#e377c2", "#8c564b", "#bcbd22", "#7f7f7f",
];
/// Area tints for normal nodes.
const AREA_COLOURS: [&str; 8] = [
    "#cfe3f7", "#d9f0d3", "#fde9c9", "#e8dcf5", "#d5f2f0", "#f7d9e6", "#e9e9c7", "#e0e0e0",
];

/// Runs one episode and draws `frames` evenly spaced frames of it as an SVG
/// document; returns the document and the episode's metrics.
pub fn render_episode(
    scenario: &Scenario,
    agents: usize,
    incidents: usize,
    policy: &mut dyn Policy,
    seed: u64,
    frames: usize,
) -> (String, EpisodeMetrics) {
    policy.reset(seed);
    let mut episode = Episode::new(scenario, agents, incidents, seed, false);
    let mut history: Vec<Frame> = vec![snapshot(&episode)];
    while !episode.is_done() {
        episode.step(policy);
        history.push(snapshot(&episode));
    }
    let metrics = EpisodeMetrics::of(&episode, seed);
    let frames = frames.clamp(1, history.len());
    let picks: Vec<usize> = (0..frames)
        .map(|k| {
            if frames == 1 {
                history.len() - 1
            } else {
                k * (history.len() - 1) / (frames - 1)
            }
        })
        .collect();
    (
        draw(scenario, &history, &picks, policy.name(), seed, &metrics),
        metrics,
    )
}

fn snapshot(episode: &Episode<'_>) -> Frame {
    let (assignments, status) = episode.assignments();
    let mut pending = vec![false; episode.nodes().len()];
    for (a, s) in assignments.iter().zip(status) {
        if *s == AssignmentStatus::Pending && a.release <= episode.t() {
            pending[a.node.index()] = true;
        }
    }
    Frame {
        t: episode.t(),
        states: episode
            .nodes()
            .iter()
            .map(|n| (n.state, n.severity))
            .collect(),
        pending,
        vehicles: episode.vehicle_cells(),
        guarding: episode
            .vehicles()
            .iter()
            .map(|v| {
                v.heading.is_none()
                    && v.action
                        .is_some_and(|a| a.kind == ActionKind::Guard && a.target == v.at)
            })
            .collect(),
    }
}

/// Yellow to dark red as severity goes from 0 to tau.
fn severity_colour(severity: f32, tau: f32) -> String {
    let x = (severity / tau).clamp(0.0, 1.0);
    let r = 255.0 - 75.0 * x;
    let g = 200.0 * (1.0 - x);
    format!("rgb({:.0},{:.0},0)", r, g)
}

/// Where things go on the strip: frame size and the space around frames.
struct Layout {
    cell_px: f64,
    frame_w: f64,
    frame_h: f64,
    columns: usize,
    width: f64,
    height: f64,
}

const GAP: f64 = 16.0;
const TITLE_H: f64 = 22.0;
const HEADER_H: f64 = 44.0;
const LEGEND_H: f64 = 36.0;

impl Layout {
    fn new(site: &Site, frames: usize) -> Layout {
        let cell_px = (420.0 / f64::from(site.width)).clamp(8.0, 24.0);
        let frame_w = f64::from(site.width) * cell_px;
        let frame_h = f64::from(site.height) * cell_px;
        let columns = frames.min(3);
        let rows = frames.div_ceil(columns);
        Layout {
            cell_px,
            frame_w,
            frame_h,
            columns,
            width: columns as f64 * (frame_w + GAP) + GAP,
            height: HEADER_H + rows as f64 * (frame_h + TITLE_H + GAP) + LEGEND_H,
        }
    }

    /// The top left corner of the `k`-th frame's title.
    fn origin(&self, k: usize) -> (f64, f64) {
        (
            GAP + (k % self.columns) as f64 * (self.frame_w + GAP),
            HEADER_H + (k / self.columns) as f64 * (self.frame_h + TITLE_H + GAP),
        )
    }

    fn centre(&self, c: Cell) -> (f64, f64) {
        (
            (f64::from(c.x) + 0.5) * self.cell_px,
            (f64::from(c.y) + 0.5) * self.cell_px,
        )
    }

    fn points(&self, cells: &mut dyn Iterator<Item = Cell>) -> String {
        let pairs: Vec<String> = cells
            .map(|c| {
                let (x, y) = self.centre(c);
                format!("{x:.1},{y:.1}")
            })
            .collect();
        pairs.join(" ")
    }
}

fn draw(
    scenario: &Scenario,
    history: &[Frame],
    picks: &[usize],
    policy: &str,
    seed: u64,
    metrics: &EpisodeMetrics,
) -> String {
    let layout = Layout::new(&scenario.site, picks.len());
    let title = format!(
        "{}: {} vehicles, policy {policy}, seed {seed}",
        scenario.name,
        history[0].vehicles.len()
    );
    let mut doc = header(&layout, &title, metrics);
    for (k, &index) in picks.iter().enumerate() {
        let frame = &history[index];
        let (x0, y0) = layout.origin(k);
        let since = if k == 0 { 0 } else { picks[k - 1] };
        let mut g = Group::new().set("transform", format!("translate({x0},{})", y0 + TITLE_H));
        g = g.add(
            Rectangle::new()
                .set("width", layout.frame_w)
                .set("height", layout.frame_h)
                .set("fill", "#fafafa")
                .set("stroke", "#999"),
        );
        g = draw_lanes(g, &layout, &scenario.site);
        g = draw_spread(g, &layout, &scenario.site, frame);
        g = draw_nodes(g, &layout, scenario, frame);
        g = draw_vehicles(g, &layout, &history[since..=index]);
        doc = doc.add(frame_title(frame, x0, y0)).add(g);
    }
    doc.add(legend(&layout)).to_string()
}

/// The page, its title and the episode's metrics.
fn header(layout: &Layout, title: &str, metrics: &EpisodeMetrics) -> Document {
    let summary: Vec<String> = metrics
        .values
        .iter()
        .map(|(n, v)| {
            if *n == "reward" {
                format!("{n} {v:.1}")
            } else {
                format!("{n} {:.1}%", v * 100.0)
            }
        })
        .collect();
    Document::new()
        .set("viewBox", (0, 0, layout.width, layout.height))
        .set("width", layout.width)
        .set("height", layout.height)
        .set("font-family", "sans-serif")
        .add(
            Rectangle::new()
                .set("width", layout.width)
                .set("height", layout.height)
                .set("fill", "white"),
        )
        .add(
            Text::new(title)
                .set("x", GAP)
                .set("y", 18)
                .set("font-size", 15),
        )
        .add(
            Text::new(summary.join("   "))
                .set("x", GAP)
                .set("y", 36)
                .set("font-size", 12),
        )
}

/// A frame's step and counts of burning and scrapped nodes.
fn frame_title(frame: &Frame, x0: f64, y0: f64) -> Text {
    let count = |state| frame.states.iter().filter(|s| s.0 == state).count();
    Text::new(format!(
        "t = {}   on incident {}, scrapped {}",
        frame.t,
        count(NodeState::Incident),
        count(NodeState::Scrapped)
    ))
    .set("x", x0)
    .set("y", y0 + 15.0)
    .set("font-size", 13)
}

/// Lanes of G, L-shaped as vehicles drive them.
fn draw_lanes(mut g: Group, layout: &Layout, site: &Site) -> Group {
    for a in site.node_ids() {
        for &(b, _) in site.operation.neighbours(a) {
            if b < a {
                continue;
            }
            let (ca, cb) = (site.nodes[a.index()].cell, site.nodes[b.index()].cell);
            let corner = Cell::new(cb.x, ca.y);
            g = g.add(
                Polyline::new()
                    .set("points", layout.points(&mut [ca, corner, cb].into_iter()))
                    .set("fill", "none")
                    .set("stroke", "#d0d0d0")
                    .set("stroke-width", 1),
            );
        }
    }
    g
}

/// Spread edges out of burning nodes into normal ones.
fn draw_spread(mut g: Group, layout: &Layout, site: &Site, frame: &Frame) -> Group {
    for a in site.node_ids() {
        if frame.states[a.index()].0 != NodeState::Incident {
            continue;
        }
        for (b, coupling) in site.spread.out_edges(a) {
            if frame.states[b.index()].0 != NodeState::Normal {
                continue;
            }
            let (x1, y1) = layout.centre(site.nodes[a.index()].cell);
            let (x2, y2) = layout.centre(site.nodes[b.index()].cell);
            g = g.add(
                Line::new()
                    .set("x1", x1)
                    .set("y1", y1)
                    .set("x2", x2)
                    .set("y2", y2)
                    .set("stroke", "#e4572e")
                    .set("stroke-opacity", 0.25 + 0.5 * f64::from(coupling))
                    .set("stroke-width", 1.5),
            );
        }
    }
    g
}

/// Nodes, coloured by state (and area), ringed when an assignment is open.
fn draw_nodes(mut g: Group, layout: &Layout, scenario: &Scenario, frame: &Frame) -> Group {
    for id in scenario.site.node_ids() {
        let node = &scenario.site.nodes[id.index()];
        let (state, severity) = frame.states[id.index()];
        let (x, y) = layout.centre(node.cell);
        let fill = match state {
            NodeState::Normal => {
                AREA_COLOURS[usize::from(node.area) % AREA_COLOURS.len()].to_string()
            }
            NodeState::Incident => severity_colour(severity, scenario.incident.tau),
            NodeState::Scrapped => "#333333".to_string(),
        };
        let pending = frame.pending[id.index()];
        let label = format!(
            "node {} ({}) {:?} f={severity:.1}",
            id.0,
            scenario
                .areas
                .get(usize::from(node.area))
                .map_or("?", String::as_str),
            state
        );
        g = g.add(
            Circle::new()
                .set("cx", x)
                .set("cy", y)
                .set("r", layout.cell_px * 0.38)
                .set("fill", fill)
                .set("stroke", if pending { "#000" } else { "#888" })
                .set("stroke-width", if pending { 1.6 } else { 0.6 })
                .add(Title::new(label)),
        );
    }
    g
}

/// Vehicle paths over `frames` (since the previous frame drawn), and where
/// each vehicle is at the last of them.
fn draw_vehicles(mut g: Group, layout: &Layout, frames: &[Frame]) -> Group {
    let Some(frame) = frames.last() else {
        return g;
    };
    for v in 0..frame.vehicles.len() {
        let colour = VEHICLE_COLOURS[v % VEHICLE_COLOURS.len()];
        let mut trail = frames.iter().map(|f| f.vehicles[v]);
        g = g.add(
            Polyline::new()
                .set("points", layout.points(&mut trail))
                .set("fill", "none")
                .set("stroke", colour)
                .set("stroke-opacity", 0.55)
                .set("stroke-width", 2),
        );
        let (x, y) = layout.centre(frame.vehicles[v]);
        let half = layout.cell_px * 0.42;
        g = g.add(
            Rectangle::new()
                .set("x", x - half)
                .set("y", y - half)
                .set("width", 2.0 * half)
                .set("height", 2.0 * half)
                .set("fill", colour)
                .set("stroke", "white")
                .set("stroke-width", 1)
                .add(Title::new(format!("vehicle {v}"))),
        );
        if frame.guarding[v] {
            // A guarding vehicle: a ring around its square.
            g = g.add(
                Circle::new()
                    .set("cx", x)
                    .set("cy", y)
                    .set("r", layout.cell_px * 0.75)
                    .set("fill", "none")
                    .set("stroke", colour)
                    .set("stroke-width", 2)
                    .set("stroke-dasharray", "3,2")
                    .add(Title::new(format!("vehicle {v} guarding"))),
            );
        }
    }
    g
}

/// The legend under the frames.
fn legend(layout: &Layout) -> Group {
    let ly = layout.height - LEGEND_H + 14.0;
    let mut legend = Group::new().set("font-size", 12);
    let mut lx = GAP;
    for (fill, stroke, text) in [
        (AREA_COLOURS[0], "#888", "normal (tint = area)"),
        ("rgb(255,200,0)", "#888", "incident, low"),
        ("rgb(180,0,0)", "#888", "incident, near tau"),
        ("#333333", "#888", "scrapped"),
        ("white", "#000", "open assignment (black ring)"),
    ] {
        legend = legend.add(
            Circle::new()
                .set("cx", lx + 6.0)
                .set("cy", ly)
                .set("r", 6)
                .set("fill", fill)
                .set("stroke", stroke),
        );
        legend = legend.add(Text::new(text).set("x", lx + 16.0).set("y", ly + 4.0));
        lx += 30.0 + 7.0 * text.len() as f64;
    }
    legend.add(
        Text::new(
            "squares: vehicles (dashed ring: guarding a predicted node), coloured lines: their paths since the previous frame; red lines: spread edges of burning nodes",
        )
        .set("x", GAP)
        .set("y", ly + 20.0),
    )
}
