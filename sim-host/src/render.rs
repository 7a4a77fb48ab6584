//! A picture of an episode: a strip of frames of the grid over time, with
//! nodes coloured by state, the spread edges of burning nodes, pending
//! assignments and the vehicles' paths since the previous frame.

use runtime::world::{ActionKind, AssignmentStatus, Cell, NodeState};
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

fn draw(
    scenario: &Scenario,
    history: &[Frame],
    picks: &[usize],
    policy: &str,
    seed: u64,
    metrics: &EpisodeMetrics,
) -> String {
    let site = &scenario.site;
    let cell_px = (420.0 / f64::from(site.width)).clamp(8.0, 24.0);
    let frame_w = f64::from(site.width) * cell_px;
    let frame_h = f64::from(site.height) * cell_px;
    let columns = picks.len().min(3);
    let rows = picks.len().div_ceil(columns);
    let gap = 16.0;
    let title_h = 22.0;
    let header = 44.0;
    let legend_h = 36.0;
    let width = columns as f64 * (frame_w + gap) + gap;
    let height = header + rows as f64 * (frame_h + title_h + gap) + legend_h;
    let centre = |c: Cell| {
        (
            (f64::from(c.x) + 0.5) * cell_px,
            (f64::from(c.y) + 0.5) * cell_px,
        )
    };
    let points = |cells: &mut dyn Iterator<Item = Cell>| -> String {
        let pairs: Vec<String> = cells
            .map(|c| {
                let (x, y) = centre(c);
                format!("{x:.1},{y:.1}")
            })
            .collect();
        pairs.join(" ")
    };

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
    let mut doc = Document::new()
        .set("viewBox", (0, 0, width, height))
        .set("width", width)
        .set("height", height)
        .set("font-family", "sans-serif")
        .add(
            Rectangle::new()
                .set("width", width)
                .set("height", height)
                .set("fill", "white"),
        )
        .add(
            Text::new(format!(
                "{}: {} vehicles, policy {policy}, seed {seed}",
                scenario.name,
                history[0].vehicles.len()
            ))
            .set("x", gap)
            .set("y", 18)
            .set("font-size", 15),
        )
        .add(
            Text::new(summary.join("   "))
                .set("x", gap)
                .set("y", 36)
                .set("font-size", 12),
        );

    for (k, &index) in picks.iter().enumerate() {
        let frame = &history[index];
        let x0 = gap + (k % columns) as f64 * (frame_w + gap);
        let y0 = header + (k / columns) as f64 * (frame_h + title_h + gap);
        let mut g = Group::new().set("transform", format!("translate({x0},{})", y0 + title_h));
        g = g.add(
            Rectangle::new()
                .set("width", frame_w)
                .set("height", frame_h)
                .set("fill", "#fafafa")
                .set("stroke", "#999"),
        );
        // Lanes of G, L-shaped as vehicles drive them.
        for a in site.node_ids() {
            for &(b, _) in site.operation.neighbours(a) {
                if b < a {
                    continue;
                }
                let (ca, cb) = (site.nodes[a.index()].cell, site.nodes[b.index()].cell);
                let corner = Cell::new(cb.x, ca.y);
                g = g.add(
                    Polyline::new()
                        .set("points", points(&mut [ca, corner, cb].into_iter()))
                        .set("fill", "none")
                        .set("stroke", "#d0d0d0")
                        .set("stroke-width", 1),
                );
            }
        }
        // Spread edges out of burning nodes.
        for a in site.node_ids() {
            if frame.states[a.index()].0 != NodeState::Incident {
                continue;
            }
            for &(b, coupling) in site.spread.out_edges(a) {
                if frame.states[b.index()].0 != NodeState::Normal {
                    continue;
                }
                let (x1, y1) = centre(site.nodes[a.index()].cell);
                let (x2, y2) = centre(site.nodes[b.index()].cell);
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
        // Nodes.
        for id in site.node_ids() {
            let node = &site.nodes[id.index()];
            let (state, severity) = frame.states[id.index()];
            let (x, y) = centre(node.cell);
            let fill = match state {
                NodeState::Normal => {
                    AREA_COLOURS[usize::from(node.area) % AREA_COLOURS.len()].to_string()
                }
                NodeState::Incident => severity_colour(severity, scenario.incident.tau),
                NodeState::Scrapped => "#333333".to_string(),
            };
            let stroke = if frame.pending[id.index()] {
                "#000"
            } else {
                "#888"
            };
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
                    .set("r", cell_px * 0.38)
                    .set("fill", fill)
                    .set("stroke", stroke)
                    .set(
                        "stroke-width",
                        if frame.pending[id.index()] { 1.6 } else { 0.6 },
                    )
                    .add(Title::new(label)),
            );
        }
        // Vehicle paths since the previous frame, and positions.
        let since = if k == 0 { 0 } else { picks[k - 1] };
        for v in 0..frame.vehicles.len() {
            let colour = VEHICLE_COLOURS[v % VEHICLE_COLOURS.len()];
            let mut trail = history[since..=index].iter().map(|f| f.vehicles[v]);
            g = g.add(
                Polyline::new()
                    .set("points", points(&mut trail))
                    .set("fill", "none")
                    .set("stroke", colour)
                    .set("stroke-opacity", 0.55)
                    .set("stroke-width", 2),
            );
            let (x, y) = centre(frame.vehicles[v]);
            let half = cell_px * 0.42;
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
                        .set("r", cell_px * 0.75)
                        .set("fill", "none")
                        .set("stroke", colour)
                        .set("stroke-width", 2)
                        .set("stroke-dasharray", "3,2")
                        .add(Title::new(format!("vehicle {v} guarding"))),
                );
            }
        }
        let burning = frame
            .states
            .iter()
            .filter(|s| s.0 == NodeState::Incident)
            .count();
        let scrapped = frame
            .states
            .iter()
            .filter(|s| s.0 == NodeState::Scrapped)
            .count();
        doc = doc
            .add(
                Text::new(format!(
                    "t = {}   on incident {burning}, scrapped {scrapped}",
                    frame.t
                ))
                .set("x", x0)
                .set("y", y0 + 15.0)
                .set("font-size", 13),
            )
            .add(g);
    }
    // Legend.
    let ly = height - legend_h + 14.0;
    let mut legend = Group::new().set("font-size", 12);
    let mut lx = gap;
    let swatch = |fill: &str, stroke: &str, x: f64| {
        Circle::new()
            .set("cx", x)
            .set("cy", ly)
            .set("r", 6)
            .set("fill", fill.to_string())
            .set("stroke", stroke.to_string())
    };
    for (fill, stroke, text) in [
        (AREA_COLOURS[0], "#888", "normal (tint = area)"),
        ("#000000", "#000", ""),
        ("rgb(255,200,0)", "#888", "incident, low"),
        ("rgb(180,0,0)", "#888", "incident, near tau"),
        ("#333333", "#888", "scrapped"),
        ("white", "#000", "open assignment (black ring)"),
    ] {
        if text.is_empty() {
            continue;
        }
        legend = legend.add(swatch(fill, stroke, lx + 6.0));
        legend = legend.add(Text::new(text).set("x", lx + 16.0).set("y", ly + 4.0));
        lx += 30.0 + 7.0 * text.len() as f64;
    }
    legend = legend.add(
        Text::new(
            "squares: vehicles (dashed ring: guarding a predicted node), coloured lines: their paths since the previous frame; red lines: spread edges of burning nodes",
        )
        .set("x", gap)
        .set("y", ly + 20.0),
    );
    doc = doc.add(legend);
    doc.to_string()
}
