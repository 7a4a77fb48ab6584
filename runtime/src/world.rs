//! World types shared by the vehicle runtime, the simulator and the trainer.
//!
//! The site is a grid of cells. Nodes (work areas, Def. 1 of the paper) sit on
//! distinct cells. The operation graph G connects nodes by physical lanes whose
//! length `d_ij` is counted in grid cells; vehicles move one cell per step along
//! it. The spread graph G' (Sec. IV-B) is a separate, directed graph along which
//! an incident spreads (pipes, circuits, conveyors), with a coupling weight per
//! edge.
//!
//! Capacities are fixed so the types can live on a vehicle controller without a
//! heap. Construction checks every capacity and every id and returns a
//! [`WorldError`] instead of panicking.
//!
//! The general build holds any site up to 256 nodes, 768 lanes, 1,536 spread
//! edges and 1,024 assignments. A deployment can size the build to its site
//! instead: `EDEI_CAPACITY=nodes=224,lanes=418,spread=786,assignments=168`
//! when building (`sim-host capacity --scenario storage` prints that line),
//! and [`CAPACITY`] says which build this is. Only the capacities change:
//! a site that fits is decided the same, bit for bit, and the wire format
//! stays the general one ([`crate::message::WIRE_NODES`]), so a sized
//! controller talks to a general simulator.

use heapless::Vec;
use serde::{Deserialize, Serialize};

// MAX_NODES, MAX_OPERATION_EDGES, MAX_SPREAD_EDGES, MAX_ASSIGNMENTS and
// CAPACITY: the general capacities, or one deployment's (`EDEI_CAPACITY`
// at build time; build.rs); GENERAL_MAX_NODES and the others: the general
// build's, whatever this one's.
include!(concat!(env!("OUT_DIR"), "/capacity.rs"));
/// Most vehicles (agents) in one team.
pub const MAX_VEHICLES: usize = 8;
/// Most asset categories (f_c) a site may define.
pub const MAX_CATEGORIES: usize = 8;
/// Largest grid side, in cells (cell coordinates are `u8`).
pub const MAX_GRID_SIDE: u16 = 255;

/// Index of a node of the site, `0..node_count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct NodeId(pub u16);

impl NodeId {
    /// The node's index into per-node arrays.
    #[inline]
    pub const fn index(self) -> usize {
        self.0 as usize
    }
}

/// Index of a vehicle of the team, `0..MAX_VEHICLES`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct VehicleId(pub u8);

impl VehicleId {
    /// The vehicle's index into per-vehicle arrays.
    #[inline]
    pub const fn index(self) -> usize {
        self.0 as usize
    }
}

/// A grid cell: `x` is the column, `y` the row, both from 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Cell {
    /// Column.
    pub x: u8,
    /// Row.
    pub y: u8,
}

impl Cell {
    /// A cell from its column and row.
    pub const fn new(x: u8, y: u8) -> Self {
        Self { x, y }
    }

    /// Manhattan distance in cells: the length of a shortest lane between two
    /// cells on the grid, and the distance `d_ij` used by F_xi (Eq. 5-1).
    #[inline]
    pub fn manhattan(self, other: Cell) -> u16 {
        // One `USAD8` on the Cortex-M4; at most 510, so the cast is exact.
        runtime_dsp::sad_u8x2(self.packed(), other.packed()) as u16
    }

    /// The cell in two bytes, `x` low ([`runtime_dsp::pack_cell`]).
    #[inline(always)]
    pub const fn packed(self) -> u16 {
        runtime_dsp::pack_cell(self.x, self.y)
    }
}

/// Incident state of a node (Def. 1): normal V^n, on incident V^f, scrapped V^s.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum NodeState {
    /// Not touched by an incident (V^n).
    #[default]
    Normal,
    /// Has an incident of severity `f_i(t) > 0` (V^f).
    Incident,
    /// Destroyed: severity went above tau; assets are lost for good (V^s).
    Scrapped,
}

/// An asset category f_c (Sec. V-B, asset feature F_r).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct AssetCategory {
    /// How readily a node holding this category ignites, in `[0, 1]`. It scales
    /// the spread probability into the node and is the category's numeric
    /// feature value f_c.
    pub flammability: f32,
}

/// A node of the operation graph with its asset and incident attributes.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Node {
    /// Where the node sits on the grid.
    pub cell: Cell,
    /// Index of the site area (inbound, storage, ...) the node belongs to.
    pub area: u8,
    /// Index of its asset category f_c into [`Site::categories`].
    pub category: u8,
    /// Asset count w_i.
    pub assets: u32,
    /// Incident severity f_i(t); 0 unless `state` is `Incident` or `Scrapped`.
    pub severity: f32,
    /// Normal, on incident or scrapped.
    pub state: NodeState,
}

/// An undirected lane of the operation graph G with its length `d_ij` in cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OperationEdge {
    /// One end.
    pub a: NodeId,
    /// The other end.
    pub b: NodeId,
    /// Lane length in cells, at least 1.
    pub length: u16,
}

/// A directed edge `from -> to` of the spread graph G' with its coupling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpreadEdge {
    /// Node whose incident spreads.
    pub from: NodeId,
    /// Node it may spread to.
    pub to: NodeId,
    /// Coupling kappa_ij in `(0, 1]`: how strongly the link carries the incident.
    pub coupling: f32,
}

/// Why a world could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WorldError {
    /// More nodes than [`MAX_NODES`].
    TooManyNodes {
        /// Nodes asked for.
        count: usize,
    },
    /// More edges than the graph's capacity.
    TooManyEdges {
        /// Edges asked for (directed entries for G', undirected for G).
        count: usize,
        /// The capacity.
        capacity: usize,
    },
    /// More categories than [`MAX_CATEGORIES`].
    TooManyCategories {
        /// Categories asked for.
        count: usize,
    },
    /// An edge names a node id that does not exist.
    UnknownNode {
        /// The offending id.
        node: NodeId,
    },
    /// A node names a category that does not exist.
    UnknownCategory {
        /// The node.
        node: NodeId,
        /// The category index it names.
        category: u8,
    },
    /// An edge joins a node to itself.
    SelfLoop {
        /// The node.
        node: NodeId,
    },
    /// An operation lane of length 0.
    ZeroLength {
        /// One end of the lane.
        a: NodeId,
        /// The other end.
        b: NodeId,
    },
    /// A spread coupling outside `(0, 1]` or not a number.
    BadCoupling {
        /// Source of the edge.
        from: NodeId,
        /// Target of the edge.
        to: NodeId,
    },
    /// A category flammability outside `[0, 1]` or not a number.
    BadFlammability {
        /// The category index.
        category: u8,
    },
    /// Two nodes on the same cell.
    SharedCell {
        /// The first node on the cell.
        first: NodeId,
        /// The second node on the cell.
        second: NodeId,
    },
}

impl core::fmt::Display for WorldError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::TooManyNodes { count } => {
                write!(f, "{count} nodes, more than the capacity of {MAX_NODES}")
            }
            Self::TooManyEdges { count, capacity } => {
                write!(f, "{count} edges, more than the capacity of {capacity}")
            }
            Self::TooManyCategories { count } => {
                write!(
                    f,
                    "{count} categories, more than the capacity of {MAX_CATEGORIES}"
                )
            }
            Self::UnknownNode { node } => write!(f, "unknown node id {}", node.0),
            Self::UnknownCategory { node, category } => {
                write!(f, "node {} names unknown category {category}", node.0)
            }
            Self::SelfLoop { node } => write!(f, "edge from node {} to itself", node.0),
            Self::ZeroLength { a, b } => write!(f, "lane {}-{} has length 0", a.0, b.0),
            Self::BadCoupling { from, to } => {
                write!(
                    f,
                    "spread edge {}->{} has a coupling outside (0, 1]",
                    from.0, to.0
                )
            }
            Self::BadFlammability { category } => {
                write!(f, "category {category} has a flammability outside [0, 1]")
            }
            Self::SharedCell { first, second } => {
                write!(f, "nodes {} and {} share a cell", first.0, second.0)
            }
        }
    }
}

impl core::error::Error for WorldError {}

/// Compressed adjacency: `targets[offsets[i]..offsets[i + 1]]` are node i's
/// out-edges. Built once; lookups never panic on a bad id (they return empty).
#[derive(Clone, Debug)]
struct Adjacency<E: Copy, const CAP: usize> {
    offsets: [u16; MAX_NODES + 1],
    entries: Vec<E, CAP>,
}

impl<E: Copy, const CAP: usize> Adjacency<E, CAP> {
    /// No nodes, no entries.
    const EMPTY: Self = Self {
        offsets: [0; MAX_NODES + 1],
        entries: Vec::new(),
    };

    /// Rebuilds the adjacency in place for `node_count` nodes from
    /// `(source, entry)` pairs produced twice by `pairs` (once to count, once
    /// to fill). On an error it is left empty.
    fn rebuild<I>(&mut self, node_count: usize, pairs: impl Fn() -> I) -> Result<(), WorldError>
    where
        I: Iterator<Item = (NodeId, E)>,
    {
        self.offsets = [0u16; MAX_NODES + 1];
        self.entries.clear();
        let mut count = 0usize;
        for (source, _) in pairs() {
            if source.index() >= node_count {
                self.offsets = [0u16; MAX_NODES + 1];
                return Err(WorldError::UnknownNode { node: source });
            }
            count += 1;
            if let Some(slot) = self.offsets.get_mut(source.index() + 1) {
                *slot = slot.saturating_add(1);
            }
        }
        if count > CAP {
            self.offsets = [0u16; MAX_NODES + 1];
            return Err(WorldError::TooManyEdges {
                count,
                capacity: CAP,
            });
        }
        for i in 1..self.offsets.len() {
            let previous = self.offsets.get(i - 1).copied().unwrap_or(0);
            if let Some(slot) = self.offsets.get_mut(i) {
                *slot = slot.saturating_add(previous);
            }
        }
        // Fill in source order, keeping the caller's order within a source:
        // size the list with copies of the first entry, then overwrite in place.
        if let Some((_, first)) = pairs().next() {
            let _ = self.entries.resize(count, first);
        }
        let mut cursor = self.offsets;
        for (source, entry) in pairs() {
            if let Some(position) = cursor.get_mut(source.index()) {
                if let Some(slot) = self.entries.get_mut(usize::from(*position)) {
                    *slot = entry;
                }
                *position = position.saturating_add(1);
            }
        }
        Ok(())
    }

    #[inline]
    fn of(&self, node: NodeId) -> &[E] {
        let start = self.offsets.get(node.index()).copied().unwrap_or(0);
        let end = self.offsets.get(node.index() + 1).copied().unwrap_or(0);
        self.entries
            .get(usize::from(start)..usize::from(end))
            .unwrap_or(&[])
    }
}

/// The operation graph G: undirected lanes with lengths `d_ij` in cells.
#[derive(Clone, Debug)]
pub struct OperationGraph {
    adjacency: Adjacency<(NodeId, u16), { 2 * MAX_OPERATION_EDGES }>,
    edge_count: usize,
    /// The length of the longest lane (0 without lanes).
    longest: u16,
}

impl OperationGraph {
    /// G with no nodes and no lanes.
    pub const EMPTY: Self = Self {
        adjacency: Adjacency::EMPTY,
        edge_count: 0,
        longest: 0,
    };

    /// Builds G over `node_count` nodes from undirected lanes.
    pub fn new(node_count: usize, edges: &[OperationEdge]) -> Result<Self, WorldError> {
        let mut graph = Self::EMPTY;
        graph.rebuild(node_count, || edges.iter().copied())?;
        Ok(graph)
    }

    /// Rebuilds G in place from the lanes `edges` yields (it is called more
    /// than once and must yield the same lanes each time); on an error G is
    /// left empty.
    pub fn rebuild<I>(&mut self, node_count: usize, edges: impl Fn() -> I) -> Result<(), WorldError>
    where
        I: Iterator<Item = OperationEdge>,
    {
        *self = Self::EMPTY;
        if node_count > MAX_NODES {
            return Err(WorldError::TooManyNodes { count: node_count });
        }
        let (mut count, mut longest) = (0usize, 0u16);
        for edge in edges() {
            count += 1;
            longest = longest.max(edge.length);
            if count > MAX_OPERATION_EDGES {
                return Err(WorldError::TooManyEdges {
                    count,
                    capacity: MAX_OPERATION_EDGES,
                });
            }
            for end in [edge.a, edge.b] {
                if end.index() >= node_count {
                    return Err(WorldError::UnknownNode { node: end });
                }
            }
            if edge.a == edge.b {
                return Err(WorldError::SelfLoop { node: edge.a });
            }
            if edge.length == 0 {
                return Err(WorldError::ZeroLength {
                    a: edge.a,
                    b: edge.b,
                });
            }
        }
        self.adjacency.rebuild(node_count, || {
            edges().flat_map(|e| [(e.a, (e.b, e.length)), (e.b, (e.a, e.length))])
        })?;
        self.edge_count = count;
        self.longest = longest;
        Ok(())
    }

    /// The lanes leaving `node`: `(neighbour, length)`; empty for a bad id.
    pub fn neighbours(&self, node: NodeId) -> &[(NodeId, u16)] {
        self.adjacency.of(node)
    }

    /// Length of the lane between `a` and `b`, if there is one.
    pub fn lane_length(&self, a: NodeId, b: NodeId) -> Option<u16> {
        self.neighbours(a)
            .iter()
            .find(|(n, _)| *n == b)
            .map(|(_, length)| *length)
    }

    /// Number of undirected lanes.
    pub fn edge_count(&self) -> usize {
        self.edge_count
    }

    /// The length of the longest lane, in cells (0 without lanes).
    pub fn longest_lane(&self) -> u16 {
        self.longest
    }
}

/// The spread graph G': directed edges with couplings.
#[derive(Clone, Debug)]
pub struct SpreadGraph {
    adjacency: Adjacency<Coupled, MAX_SPREAD_EDGES>,
}

/// One entry of the adjacency of G': a target and the coupling to it, packed to
/// 6 bytes (a `(NodeId, f32)` pair takes 8); read by value only.
#[derive(Clone, Copy, Debug)]
#[repr(C, packed(2))]
struct Coupled {
    to: NodeId,
    coupling: f32,
}

impl SpreadGraph {
    /// G' with no nodes and no edges.
    pub const EMPTY: Self = Self {
        adjacency: Adjacency::EMPTY,
    };

    /// Builds G' over `node_count` nodes from directed edges.
    pub fn new(node_count: usize, edges: &[SpreadEdge]) -> Result<Self, WorldError> {
        let mut graph = Self::EMPTY;
        graph.rebuild(node_count, || edges.iter().copied())?;
        Ok(graph)
    }

    /// Rebuilds G' in place from the edges `edges` yields (called more than
    /// once, the same edges each time); on an error G' is left empty.
    pub fn rebuild<I>(&mut self, node_count: usize, edges: impl Fn() -> I) -> Result<(), WorldError>
    where
        I: Iterator<Item = SpreadEdge>,
    {
        *self = Self::EMPTY;
        if node_count > MAX_NODES {
            return Err(WorldError::TooManyNodes { count: node_count });
        }
        let mut count = 0usize;
        for edge in edges() {
            count += 1;
            if count > MAX_SPREAD_EDGES {
                return Err(WorldError::TooManyEdges {
                    count,
                    capacity: MAX_SPREAD_EDGES,
                });
            }
            for end in [edge.from, edge.to] {
                if end.index() >= node_count {
                    return Err(WorldError::UnknownNode { node: end });
                }
            }
            if edge.from == edge.to {
                return Err(WorldError::SelfLoop { node: edge.from });
            }
            // Written so that NaN fails too.
            if !(edge.coupling > 0.0 && edge.coupling <= 1.0) {
                return Err(WorldError::BadCoupling {
                    from: edge.from,
                    to: edge.to,
                });
            }
        }
        self.adjacency.rebuild(node_count, || {
            edges().map(|e| {
                let entry = Coupled {
                    to: e.to,
                    coupling: e.coupling,
                };
                (e.from, entry)
            })
        })
    }

    /// Edges leaving `node`: `(target, coupling)`; none for a bad id.
    #[inline]
    pub fn out_edges(
        &self,
        node: NodeId,
    ) -> impl ExactSizeIterator<Item = (NodeId, f32)> + Clone + '_ {
        self.adjacency.of(node).iter().map(|e| (e.to, e.coupling))
    }

    /// Number of directed edges.
    pub fn edge_count(&self) -> usize {
        self.adjacency.entries.len()
    }
}

/// A whole site: grid size, nodes with their state, categories, G and G'.
#[derive(Clone, Debug)]
pub struct Site {
    /// Grid width in cells (columns).
    pub width: u16,
    /// Grid height in cells (rows).
    pub height: u16,
    /// The nodes, indexed by [`NodeId`].
    pub nodes: Vec<Node, MAX_NODES>,
    /// The asset categories f_c, indexed by [`Node::category`].
    pub categories: Vec<AssetCategory, MAX_CATEGORIES>,
    /// The operation graph G.
    pub operation: OperationGraph,
    /// The spread graph G'.
    pub spread: SpreadGraph,
}

impl Site {
    /// A site with no nodes, to be filled in place ([`Site::check`],
    /// [`OperationGraph::rebuild`], [`SpreadGraph::rebuild`]).
    pub const EMPTY: Self = Self {
        width: 0,
        height: 0,
        nodes: Vec::new(),
        categories: Vec::new(),
        operation: OperationGraph::EMPTY,
        spread: SpreadGraph::EMPTY,
    };

    /// Checks the parts against each other and assembles a site.
    pub fn new(
        width: u16,
        height: u16,
        nodes: &[Node],
        categories: &[AssetCategory],
        operation: &[OperationEdge],
        spread: &[SpreadEdge],
    ) -> Result<Self, WorldError> {
        let mut site = Self::EMPTY;
        site.width = width;
        site.height = height;
        site.nodes =
            Vec::from_slice(nodes).map_err(|_| WorldError::TooManyNodes { count: nodes.len() })?;
        site.categories =
            Vec::from_slice(categories).map_err(|_| WorldError::TooManyCategories {
                count: categories.len(),
            })?;
        site.check()?;
        site.operation = OperationGraph::new(nodes.len(), operation)?;
        site.spread = SpreadGraph::new(nodes.len(), spread)?;
        Ok(site)
    }

    /// Checks the nodes against the categories: flammabilities in [0, 1],
    /// every category known, no two nodes on one cell.
    pub fn check(&self) -> Result<(), WorldError> {
        for (index, category) in self.categories.iter().enumerate() {
            if !(0.0..=1.0).contains(&category.flammability) {
                return Err(WorldError::BadFlammability {
                    category: index as u8,
                });
            }
        }
        for (index, node) in self.nodes.iter().enumerate() {
            let id = NodeId(index as u16);
            if usize::from(node.category) >= self.categories.len() {
                return Err(WorldError::UnknownCategory {
                    node: id,
                    category: node.category,
                });
            }
            if let Some(first) = self
                .nodes
                .iter()
                .take(index)
                .position(|other| other.cell == node.cell)
            {
                return Err(WorldError::SharedCell {
                    first: NodeId(first as u16),
                    second: id,
                });
            }
        }
        Ok(())
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The node with this id, if it exists.
    pub fn node(&self, id: NodeId) -> Option<&Node> {
        self.nodes.get(id.index())
    }

    /// Flammability of the category of node `id` (0 for a bad id).
    pub fn flammability(&self, id: NodeId) -> f32 {
        self.node(id)
            .and_then(|n| self.categories.get(usize::from(n.category)))
            .map_or(0.0, |c| c.flammability)
    }

    /// Ids of all nodes, in order.
    pub fn node_ids(&self) -> impl Iterator<Item = NodeId> + '_ {
        (0..self.nodes.len() as u16).map(NodeId)
    }
}

/// A primary assignment o_k(v_k, et_k, w_k) (Def. 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Assignment {
    /// Node v_k where the work is done.
    pub node: NodeId,
    /// First step at which the work may be done (the task is released).
    pub release: u16,
    /// Deadline et_k: the last step at which the work may finish.
    pub deadline: u16,
    /// Value w_k (assets, or bags on the airport site).
    pub value: u32,
}

/// Progress of one primary assignment (the paper's omega(t)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum AssignmentStatus {
    /// Not done yet and still possible.
    #[default]
    Pending,
    /// Done in time by this vehicle.
    Completed {
        /// The vehicle that finished it.
        by: VehicleId,
        /// Step at which it finished.
        at: u16,
    },
    /// Missed its deadline, or its node was destroyed.
    Failed {
        /// Step at which it failed.
        at: u16,
    },
}

/// What a vehicle is told to do at its target node (the paper's action: direct
/// the agent to a valid node, U = {U_O, U_I}, Eq. action).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ActionKind {
    /// Do the pending primary assignment at the node (U_O).
    Serve,
    /// Fight the incident at the node until it is out (U_I, rescue).
    Rescue,
    /// Carry the node's assets to a safe node (U_I, salvage, Def. 5).
    Salvage,
    /// Go to a node that is predicted to catch fire (in T_{t+1}) and still
    /// normal, and stay there: an ignition at a guarded node is put out in
    /// the step it starts (the paper's pre-emptive action, Sec. V-B).
    Guard,
}

impl ActionKind {
    /// Whether the kind is incident work (U_I): rescue, salvage or guard.
    pub const fn is_incident_work(self) -> bool {
        !matches!(self, Self::Serve)
    }

    /// Whether an action of this kind may target `node` as the team sees it
    /// (the valid nodes of Sec. V-C, one rule for the simulator and the
    /// runtime): serve needs an open assignment there (`open`) and a node
    /// that is not scrapped; rescue a node on incident; salvage a node with
    /// assets that is not scrapped; guard a normal node.
    pub fn allows(self, node: &Node, open: bool) -> bool {
        match self {
            Self::Serve => node.state != NodeState::Scrapped && open,
            Self::Rescue => node.state == NodeState::Incident,
            Self::Salvage => node.state != NodeState::Scrapped && node.assets > 0,
            Self::Guard => node.state == NodeState::Normal,
        }
    }
}

/// A decision: which node to go to and what to do there.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Action {
    /// The target node g_i.
    pub target: NodeId,
    /// What to do there.
    pub kind: ActionKind,
}

/// A vehicle's physical state: where it is on G and what it is doing.
///
/// A vehicle is either at node `at` (`heading == None`) or on the lane from
/// `at` to `heading`, `travelled` cells along it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VehicleState {
    /// Last node reached (p_i).
    pub at: NodeId,
    /// Next node, when on a lane.
    pub heading: Option<NodeId>,
    /// Cells travelled from `at` towards `heading`.
    pub travelled: u16,
    /// The current decision (target g_i), if any.
    pub action: Option<Action>,
    /// Assets being carried for a salvage.
    pub load: u32,
    /// Steps of work done at the target for the current action.
    pub work_done: u16,
}

impl VehicleState {
    /// A vehicle parked at `node` with nothing to do.
    pub const fn parked(node: NodeId) -> Self {
        Self {
            at: node,
            heading: None,
            travelled: 0,
            action: None,
            load: 0,
            work_done: 0,
        }
    }

    /// The grid cell the vehicle is on. A lane from cell a to cell b runs first
    /// along the row of a, then along the column of b (an L-shaped lane of
    /// Manhattan length).
    pub fn cell(&self, site: &Site) -> Cell {
        let from = site.node(self.at).map(|n| n.cell).unwrap_or_default();
        let Some(to) = self.heading.and_then(|h| site.node(h)).map(|n| n.cell) else {
            return from;
        };
        lane_cell(from, to, self.travelled)
    }
}

/// The cell `travelled` cells along the L-shaped lane from `from` to `to`
/// (columns first, then rows), clamped at `to`.
pub fn lane_cell(from: Cell, to: Cell, travelled: u16) -> Cell {
    let dx = u16::from(from.x.abs_diff(to.x));
    let step_x = travelled.min(dx);
    let step_y = travelled
        .saturating_sub(dx)
        .min(u16::from(from.y.abs_diff(to.y)));
    let x = if to.x >= from.x {
        from.x.saturating_add(step_x as u8)
    } else {
        from.x.saturating_sub(step_x as u8)
    };
    let y = if to.y >= from.y {
        from.y.saturating_add(step_y as u8)
    } else {
        from.y.saturating_sub(step_y as u8)
    };
    Cell::new(x, y)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(x: u8, y: u8) -> Node {
        Node {
            cell: Cell::new(x, y),
            ..Node::default()
        }
    }

    fn small_site() -> Site {
        let nodes = [node(0, 0), node(3, 0), node(3, 2)];
        let lanes = [
            OperationEdge {
                a: NodeId(0),
                b: NodeId(1),
                length: 3,
            },
            OperationEdge {
                a: NodeId(1),
                b: NodeId(2),
                length: 2,
            },
        ];
        let spread = [
            SpreadEdge {
                from: NodeId(0),
                to: NodeId(2),
                coupling: 0.5,
            },
            SpreadEdge {
                from: NodeId(2),
                to: NodeId(0),
                coupling: 0.5,
            },
        ];
        Site::new(
            4,
            3,
            &nodes,
            &[AssetCategory { flammability: 1.0 }],
            &lanes,
            &spread,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn adjacency_lists_both_directions_of_a_lane() {
        let site = small_site();
        assert_eq!(
            site.operation.neighbours(NodeId(1)),
            &[(NodeId(0), 3), (NodeId(2), 2)]
        );
        assert_eq!(site.operation.lane_length(NodeId(2), NodeId(1)), Some(2));
        assert_eq!(site.operation.lane_length(NodeId(0), NodeId(2)), None);
        assert!(site.spread.out_edges(NodeId(2)).eq([(NodeId(0), 0.5)]));
        assert!(site.operation.neighbours(NodeId(200)).is_empty());
    }

    #[test]
    fn bad_parts_are_rejected_with_a_reason() {
        let nodes = [node(0, 0), node(1, 0)];
        let cat = [AssetCategory { flammability: 0.5 }];
        let lane = |a, b, length| OperationEdge {
            a: NodeId(a),
            b: NodeId(b),
            length,
        };
        assert_eq!(
            Site::new(2, 1, &nodes, &cat, &[lane(0, 5, 1)], &[]).err(),
            Some(WorldError::UnknownNode { node: NodeId(5) })
        );
        assert_eq!(
            Site::new(2, 1, &nodes, &cat, &[lane(0, 1, 0)], &[]).err(),
            Some(WorldError::ZeroLength {
                a: NodeId(0),
                b: NodeId(1)
            })
        );
        let spread = [SpreadEdge {
            from: NodeId(0),
            to: NodeId(1),
            coupling: f32::NAN,
        }];
        assert_eq!(
            Site::new(2, 1, &nodes, &cat, &[], &spread).err(),
            Some(WorldError::BadCoupling {
                from: NodeId(0),
                to: NodeId(1)
            })
        );
        let same = [node(1, 1), node(1, 1)];
        assert_eq!(
            Site::new(2, 2, &same, &cat, &[], &[]).err(),
            Some(WorldError::SharedCell {
                first: NodeId(0),
                second: NodeId(1)
            })
        );
    }

    #[test]
    fn a_vehicle_on_a_lane_walks_columns_then_rows() {
        let site = small_site();
        let mut v = VehicleState::parked(NodeId(0));
        v.heading = Some(NodeId(2));
        let cells: [Cell; 6] = core::array::from_fn(|t| {
            v.travelled = t as u16;
            v.cell(&site)
        });
        let expected =
            [(0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2)].map(|(x, y)| Cell::new(x, y));
        assert_eq!(cells, expected);
    }
}
