//! The static data a vehicle carries for a site: the map, the primary
//! assignment sequence, the rules of the episode and what it needs to keep
//! a belief about incidents it has not seen (its perception radius, how many
//! incidents the episode starts with and where they may be), and the mission
//! file that carries it to a vehicle.
//!
//! # Mission file
//!
//! A sequence of postcard values, then a CRC-32/AUTOSAR of everything before
//! it (little endian). Counts are written before their items, so a decoder
//! reads one item at a time and needs no buffer beyond the mission itself:
//!
//! ```text
//! magic u32 "EDMS", format u16 (MISSION_FORMAT_VERSION)
//! width u16, height u16, steps u16, service_steps u16, carry_capacity u32,
//! load_steps u16
//! incident: initial_severity, growth, tau, spread_rate, rescue_rate,
//!           extinguish_below (f32 each)
//! categories: count u8, then flammability f32 each
//! nodes: count u16, then (x u8, y u8, area u8, category u8, assets u32,
//!        severity f32, state NodeState) each
//! lanes of G: count u16, then (a u16, b u16, length u16) each
//! edges of G': count u16, then (from u16, to u16, coupling f32) each
//! assignments: count u16, then (node u16, release u16, deadline u16,
//!              value u32) each
//! perception_radius u16, initial_incidents u16
//! incident sites: count u16, then node u16 each, strictly ascending
//! CRC-32 of all the bytes above, 4 bytes little endian
//! ```
//!
//! The lanes are written in an order that rebuilds every node's neighbour
//! list in the same order, so routes (and decisions) are the same on both
//! ends. [`Mission::from_bytes`] checks the CRC, the magic and version, every
//! id and range, builds the site with the same checks as [`Site::new`], and
//! then the rules a scenario file is held to: grid sides of 1 to 255 cells
//! holding every node, `steps`, `service_steps` and `carry_capacity` at
//! least 1, at least one node, lanes as long as their ends are apart, a
//! connected G, incident sites on existing nodes listed once each in
//! ascending order, and no more initial incidents than incident sites (none
//! when there are no sites); each failure is a [`MissionError`].

use heapless::Vec;

use crate::message::{NodeSet, WIRE_NODES};
use crate::spread::IncidentParams;
use crate::world::{
    AssetCategory, Assignment, Cell, MAX_ASSIGNMENTS, MAX_CATEGORIES, MAX_GRID_SIDE, MAX_NODES,
    MAX_OPERATION_EDGES, MAX_SPREAD_EDGES, Node, NodeId, NodeState, OperationEdge, Site,
    SpreadEdge, WorldError,
};

/// First field of a mission file: "EDMS" read as a little-endian u32.
pub const MISSION_MAGIC: u32 = u32::from_le_bytes(*b"EDMS");
/// The mission file format this runtime reads and writes.
pub const MISSION_FORMAT_VERSION: u16 = 2;

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);

/// The longest mission file this runtime's capacities allow: every list at
/// its capacity ([`MAX_NODES`], [`MAX_OPERATION_EDGES`],
/// [`MAX_SPREAD_EDGES`], [`MAX_ASSIGNMENTS`], [`MAX_CATEGORIES`]) and every
/// integer at its longest postcard varint (3 bytes for a u16, 5 for a u32).
/// A buffer of this many bytes holds any mission file
/// [`Mission::to_bytes`] writes.
///
/// ```
/// use runtime::mission::MAX_FILE_LEN;
/// assert_eq!(MAX_FILE_LEN, 41_070);
/// ```
pub const MAX_FILE_LEN: usize = {
    use crate::message::widths::{F32, TAG as STATE, U8, U16, U32};
    let header = U32 + U16 + 4 * U16 + U32 + U16 + 6 * F32;
    let categories = U8 + MAX_CATEGORIES * F32;
    let nodes = U16 + MAX_NODES * (4 * U8 + U32 + F32 + STATE);
    let lanes = U16 + MAX_OPERATION_EDGES * 3 * U16;
    let spread = U16 + MAX_SPREAD_EDGES * (2 * U16 + F32);
    let assignments = U16 + MAX_ASSIGNMENTS * (3 * U16 + U32);
    let rules = 2 * U16;
    let sites = U16 + MAX_NODES * U16;
    let crc = 4;
    header + categories + nodes + lanes + spread + assignments + rules + sites + crc
};

/// Everything about a site and an episode that does not change while it
/// runs. The simulator builds it from a scenario; a vehicle holds it.
#[derive(Clone, Debug)]
pub struct Mission {
    /// The site in its initial state.
    pub site: Site,
    /// The primary assignment sequence O, ordered by deadline.
    pub assignments: Vec<Assignment, MAX_ASSIGNMENTS>,
    /// The incident model.
    pub incident: IncidentParams,
    /// Episode length t_max.
    pub steps: u16,
    /// Steps of work to finish an assignment (Delta t).
    pub service_steps: u16,
    /// Assets one vehicle carries per salvage trip.
    pub carry_capacity: u32,
    /// Steps to load or unload a salvage.
    pub load_steps: u16,
    /// A vehicle sees every node within this Manhattan distance of its cell
    /// (cells; the scenario's `perception_radius`). Incidents may be seen
    /// from further away by their smoke; this is the radius within which a
    /// node's state is always known.
    pub perception_radius: u16,
    /// K: how many incidents the episode starts with, drawn without
    /// replacement from [`Mission::incident_sites`]. At most the number of
    /// sites.
    pub initial_incidents: u16,
    /// The nodes where an initial incident may be drawn (the scenario's
    /// `incident_candidates`).
    pub incident_sites: NodeSet,
}

/// Why a mission file was rejected (or could not be written).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MissionError {
    /// Too short to hold a mission and its CRC.
    Truncated,
    /// The CRC does not match: the file is corrupt.
    BadChecksum,
    /// Not a mission file.
    BadMagic,
    /// A format version this runtime does not read.
    UnsupportedFormat {
        /// The version in the file.
        found: u16,
    },
    /// A field does not decode, or bytes are left over.
    Malformed,
    /// More items than this runtime holds.
    TooMany {
        /// Which list.
        what: &'static str,
        /// How many the file has.
        count: usize,
    },
    /// An incident parameter out of its range.
    BadIncident(&'static str),
    /// A node severity that is not a finite number at least 0.
    BadSeverity {
        /// The node.
        node: NodeId,
    },
    /// An assignment on a node that does not exist, or released after its
    /// deadline.
    BadAssignment {
        /// Its index in the sequence.
        index: usize,
    },
    /// An incident site on a node that does not exist, or not above the
    /// site before it (the sites are listed once each, ascending).
    BadIncidentSite {
        /// Its index in the list of sites.
        index: usize,
        /// The node id the file gives.
        node: u16,
    },
    /// The site does not hold together.
    World(WorldError),
    /// A rule of the episode or the site out of its range (the scenario
    /// file's checks): a grid side outside 1..=255, `steps`,
    /// `service_steps` or `carry_capacity` of 0, a site without nodes, an
    /// operation graph G that is not connected, or more initial incidents
    /// than incident sites.
    BadRule(&'static str),
    /// A node's cell outside the grid.
    OffGrid {
        /// The node.
        node: NodeId,
    },
    /// A lane whose length is not the Manhattan distance of its ends.
    BadLaneLength {
        /// One end.
        a: NodeId,
        /// The other end.
        b: NodeId,
    },
    /// The output buffer is too small.
    BufferTooSmall,
}

impl core::fmt::Display for MissionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Truncated => write!(f, "mission file truncated"),
            Self::BadChecksum => write!(f, "mission file corrupt (CRC mismatch)"),
            Self::BadMagic => write!(f, "not a mission file"),
            Self::UnsupportedFormat { found } => write!(
                f,
                "mission file format {found}, this runtime reads {MISSION_FORMAT_VERSION}"
            ),
            Self::Malformed => write!(f, "mission file does not decode"),
            Self::TooMany { what, count } => {
                write!(
                    f,
                    "mission file has {count} {what}, more than this runtime holds"
                )
            }
            Self::BadIncident(why) => write!(f, "mission incident parameters: {why}"),
            Self::BadSeverity { node } => write!(f, "node {} has a bad severity", node.0),
            Self::BadAssignment { index } => write!(
                f,
                "assignment {index} is on an unknown node or released after its deadline"
            ),
            Self::BadIncidentSite { index, node } => write!(
                f,
                "incident site {index} (node {node}) is an unknown node or not above the site before it"
            ),
            Self::World(e) => write!(f, "mission site: {e}"),
            Self::BadRule(why) => write!(f, "mission rules: {why}"),
            Self::OffGrid { node } => write!(f, "node {} lies outside the grid", node.0),
            Self::BadLaneLength { a, b } => write!(
                f,
                "the lane {}-{} is not as long as the cells of its ends are apart",
                a.0, b.0
            ),
            Self::BufferTooSmall => write!(f, "buffer too small for the mission file"),
        }
    }
}

impl core::error::Error for MissionError {}

impl From<WorldError> for MissionError {
    fn from(e: WorldError) -> Self {
        Self::World(e)
    }
}

/// Appends postcard values to a buffer.
struct Writer<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put<T: serde::Serialize>(&mut self, value: &T) -> Result<(), MissionError> {
        let room = self
            .out
            .get_mut(self.at..)
            .ok_or(MissionError::BufferTooSmall)?;
        let n = postcard::to_slice(value, room)
            .map_err(|_| MissionError::BufferTooSmall)?
            .len();
        self.at += n;
        Ok(())
    }
}

/// Why a mission file read from a source of bytes was not loaded
/// ([`Mission::decode_from`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadError<E> {
    /// The source failed (its own error).
    Source(E),
    /// The file is not a mission this build can hold.
    Mission(MissionError),
}

impl<E> From<MissionError> for ReadError<E> {
    fn from(e: MissionError) -> Self {
        Self::Mission(e)
    }
}

impl<E> From<WorldError> for ReadError<E> {
    fn from(e: WorldError) -> Self {
        Self::Mission(MissionError::World(e))
    }
}

impl From<ReadError<core::convert::Infallible>> for MissionError {
    fn from(e: ReadError<core::convert::Infallible>) -> Self {
        match e {
            ReadError::Mission(e) => e,
            ReadError::Source(never) => match never {},
        }
    }
}

/// A source of a mission file's bytes that failed (why is kept by
/// [`Mission::decode_from`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct SourceFailed;

/// The source the decoder reads: one byte a call.
type Pull<'a> = &'a mut dyn FnMut() -> Result<u8, SourceFailed>;

/// Bytes of the window a file's values are read through: more than the
/// widest value the decoder takes at once (six f32, 24 bytes).
const WINDOW: usize = 32;

/// A mission file's body as its bytes arrive: postcard values taken off a
/// small window that is topped up from the source before each value, so
/// no buffer holds the file; every byte pulled goes into the CRC.
struct Stream<'c, F> {
    next: F,
    /// Body bytes not pulled from the source yet.
    left: usize,
    window: [u8; WINDOW],
    start: usize,
    end: usize,
    digest: crc::Digest<'c, u32>,
}

impl<E, F: FnMut() -> Result<u8, E>> Stream<'_, F> {
    fn pull(&mut self) -> Result<u8, ReadError<E>> {
        let byte = (self.next)().map_err(ReadError::Source)?;
        self.digest.update(&[byte]);
        Ok(byte)
    }

    /// Tops the window up to as many bytes as it holds, or to the end of
    /// the body.
    fn fill(&mut self) -> Result<(), ReadError<E>> {
        self.window.copy_within(self.start..self.end, 0);
        self.end -= self.start;
        self.start = 0;
        while self.end < WINDOW && self.left > 0 {
            let byte = self.pull()?;
            if let Some(slot) = self.window.get_mut(self.end) {
                *slot = byte;
            }
            self.end += 1;
            self.left -= 1;
        }
        Ok(())
    }

    /// The next value. The window holds every byte postcard reads for one
    /// (at most [`WINDOW`]), so it decodes as it would off the whole body.
    fn take<T: serde::de::DeserializeOwned>(&mut self) -> Result<T, ReadError<E>> {
        self.fill()?;
        let bytes = self.window.get(self.start..self.end).unwrap_or(&[]);
        let (value, rest) =
            postcard::take_from_bytes::<T>(bytes).map_err(|_| MissionError::Malformed)?;
        self.start = self.end - rest.len();
        Ok(value)
    }

    fn count(&mut self, what: &'static str, capacity: usize) -> Result<usize, ReadError<E>> {
        let count = usize::from(self.take::<u16>()?);
        if count > capacity {
            return Err(MissionError::TooMany { what, count }.into());
        }
        Ok(count)
    }

    /// Whether every byte of the body has been taken.
    fn is_done(&self) -> bool {
        self.left == 0 && self.start == self.end
    }

    /// The rest of the body into the CRC, then the file's CRC: whether the
    /// two agree.
    fn check(mut self) -> Result<bool, ReadError<E>> {
        while self.left > 0 {
            self.pull()?;
            self.left -= 1;
        }
        let mut carried = [0u8; 4];
        for byte in &mut carried {
            *byte = (self.next)().map_err(ReadError::Source)?;
        }
        Ok(self.digest.finalize() == u32::from_le_bytes(carried))
    }
}

impl Mission {
    /// Writes the mission file into `out`; returns its length.
    pub fn to_bytes(&self, out: &mut [u8]) -> Result<usize, MissionError> {
        let site = &self.site;
        let mut w = Writer { out, at: 0 };
        w.put(&(MISSION_MAGIC, MISSION_FORMAT_VERSION))?;
        w.put(&(
            site.width,
            site.height,
            self.steps,
            self.service_steps,
            self.carry_capacity,
            self.load_steps,
        ))?;
        let i = &self.incident;
        w.put(&(
            i.initial_severity,
            i.growth,
            i.tau,
            i.spread_rate,
            i.rescue_rate,
            i.extinguish_below,
        ))?;
        w.put(&(site.categories.len() as u8))?;
        for c in &site.categories {
            w.put(&c.flammability)?;
        }
        w.put(&(site.nodes.len() as u16))?;
        for n in &site.nodes {
            w.put(&(
                n.cell.x, n.cell.y, n.area, n.category, n.assets, n.severity, n.state,
            ))?;
        }
        let lanes = site.operation.edge_count();
        w.put(&(lanes as u16))?;
        let written = lanes_in_order(site, |lane| w.put(&(lane.a.0, lane.b.0, lane.length)))?;
        if written != lanes {
            return Err(MissionError::Malformed);
        }
        w.put(&(site.spread.edge_count() as u16))?;
        for from in site.node_ids() {
            for (to, coupling) in site.spread.out_edges(from) {
                w.put(&(from.0, to.0, coupling))?;
            }
        }
        w.put(&(self.assignments.len() as u16))?;
        for a in &self.assignments {
            w.put(&(a.node.0, a.release, a.deadline, a.value))?;
        }
        w.put(&(self.perception_radius, self.initial_incidents))?;
        w.put(&(self.incident_sites.len() as u16))?;
        for id in 0..MAX_NODES as u16 {
            if self.incident_sites.contains(NodeId(id)) {
                w.put(&id)?;
            }
        }
        let end = w.at;
        let crc = CRC.checksum(w.out.get(..end).ok_or(MissionError::BufferTooSmall)?);
        w.out
            .get_mut(end..end + 4)
            .ok_or(MissionError::BufferTooSmall)?
            .copy_from_slice(&crc.to_le_bytes());
        Ok(end + 4)
    }

    /// A mission with no site and no assignments: the state to decode a
    /// mission file into, in place ([`Mission::decode_into`]).
    pub const EMPTY: Self = Self {
        site: Site::EMPTY,
        assignments: Vec::new(),
        incident: IncidentParams {
            initial_severity: 0.0,
            growth: 0.0,
            tau: 0.0,
            spread_rate: 0.0,
            rescue_rate: 0.0,
            extinguish_below: 0.0,
        },
        steps: 0,
        service_steps: 0,
        carry_capacity: 0,
        load_steps: 0,
        perception_radius: 0,
        initial_incidents: 0,
        incident_sites: NodeSet([0; WIRE_NODES / 32]),
    };

    /// Reads and checks a mission file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, MissionError> {
        let mut mission = Self::EMPTY;
        mission.decode_into(bytes)?;
        Ok(mission)
    }

    /// Reads and checks a mission file into `self`, in place: no copy of
    /// the site is made (only the edge list being read is held, on the
    /// stack, while its graph is built), so a controller can decode into
    /// static memory. On an error `self` is left [`Mission::EMPTY`]. The
    /// same decoder as [`Mission::decode_from`].
    pub fn decode_into(&mut self, bytes: &[u8]) -> Result<(), MissionError> {
        let mut bytes = bytes.iter().copied();
        self.decode_from(bytes.len(), || {
            Ok::<_, core::convert::Infallible>(bytes.next().unwrap_or(0))
        })
        .map_err(MissionError::from)
    }

    /// Reads and checks a mission file of `length` bytes into `self` as
    /// its bytes arrive, one from each call of `next`: what a controller
    /// does with a file on its link, so that no buffer holds the file
    /// (only a window of 32 bytes and, while the graphs are built, the
    /// edge list being read). Exactly `length` bytes are taken unless the
    /// source fails, and the checks are those of [`Mission::decode_into`]
    /// with the same errors: a file whose CRC does not match is refused as
    /// [`MissionError::BadChecksum`] whatever else is wrong with it (the
    /// rest of a file that fails a check is still read, into the CRC). On
    /// an error `self` is left [`Mission::EMPTY`].
    pub fn decode_from<E>(
        &mut self,
        length: usize,
        mut next: impl FnMut() -> Result<u8, E>,
    ) -> Result<(), ReadError<E>> {
        // The decoder is compiled once, over a source that says only that
        // it failed; why is kept here (one decoder in flash, not one per
        // kind of source).
        let mut failure = None;
        let mut pull = || {
            next().map_err(|e| {
                failure = Some(e);
                SourceFailed
            })
        };
        self.clear();
        let result = self.decode(length, &mut pull);
        if result.is_err() {
            self.clear();
        }
        result.map_err(|e| match (e, failure) {
            (ReadError::Source(SourceFailed), Some(e)) => ReadError::Source(e),
            (ReadError::Mission(e), _) => ReadError::Mission(e),
            // Not reached: the source's error is kept before it is reported.
            (ReadError::Source(SourceFailed), None) => ReadError::Mission(MissionError::Truncated),
        })
    }

    /// Back to [`Mission::EMPTY`], field by field (no 36 KB temporary).
    fn clear(&mut self) {
        let site = &mut self.site;
        site.width = 0;
        site.height = 0;
        site.nodes.clear();
        site.categories.clear();
        site.operation = crate::world::OperationGraph::EMPTY;
        site.spread = crate::world::SpreadGraph::EMPTY;
        self.assignments.clear();
        self.incident = Self::EMPTY.incident;
        self.steps = 0;
        self.service_steps = 0;
        self.carry_capacity = 0;
        self.load_steps = 0;
        self.perception_radius = 0;
        self.initial_incidents = 0;
        self.incident_sites = NodeSet::default();
    }

    fn decode(&mut self, length: usize, next: Pull<'_>) -> Result<(), ReadError<SourceFailed>> {
        let Some(body) = length.checked_sub(4).filter(|body| *body > 0) else {
            // Too short for a mission and its CRC; its bytes are still
            // taken, as every file's are.
            for _ in 0..length {
                next().map_err(ReadError::Source)?;
            }
            return Err(MissionError::Truncated.into());
        };
        let mut r = Stream {
            next,
            left: body,
            window: [0; WINDOW],
            start: 0,
            end: 0,
            digest: CRC.digest(),
        };
        let content = self.decode_body(&mut r);
        if let Err(ReadError::Source(e)) = content {
            return Err(ReadError::Source(e));
        }
        // The CRC first: a corrupt file is refused as corrupt.
        if !r.check()? {
            return Err(MissionError::BadChecksum.into());
        }
        content
    }

    fn decode_body<E, F: FnMut() -> Result<u8, E>>(
        &mut self,
        r: &mut Stream<'_, F>,
    ) -> Result<(), ReadError<E>> {
        let (magic, format) = r.take::<(u32, u16)>()?;
        if magic != MISSION_MAGIC {
            return Err(MissionError::BadMagic.into());
        }
        if format != MISSION_FORMAT_VERSION {
            return Err(MissionError::UnsupportedFormat { found: format }.into());
        }
        let (width, height, steps, service_steps, carry_capacity, load_steps) =
            r.take::<(u16, u16, u16, u16, u32, u16)>()?;
        let (initial_severity, growth, tau, spread_rate, rescue_rate, extinguish_below) =
            r.take::<(f32, f32, f32, f32, f32, f32)>()?;
        let incident = IncidentParams {
            initial_severity,
            growth,
            tau,
            spread_rate,
            rescue_rate,
            extinguish_below,
        };
        incident.validate().map_err(MissionError::BadIncident)?;
        let site = &mut self.site;
        site.width = width;
        site.height = height;
        let count = usize::from(r.take::<u8>()?);
        if count > MAX_CATEGORIES {
            return Err(MissionError::TooMany {
                what: "categories",
                count,
            }
            .into());
        }
        for _ in 0..count {
            let flammability = r.take::<f32>()?;
            let _ = site.categories.push(AssetCategory { flammability });
        }
        let count = r.count("nodes", MAX_NODES)?;
        for index in 0..count {
            let (x, y, area, category, assets, severity, state) =
                r.take::<(u8, u8, u8, u8, u32, f32, NodeState)>()?;
            if !(severity.is_finite() && severity >= 0.0) {
                return Err(MissionError::BadSeverity {
                    node: NodeId(index as u16),
                }
                .into());
            }
            let _ = site.nodes.push(Node {
                cell: Cell::new(x, y),
                area,
                category,
                assets,
                severity,
                state,
            });
        }
        site.check()?;
        let nodes = site.nodes.len();
        read_graph::<(u16, u16, u16), MAX_OPERATION_EDGES, _, _>(r, "lanes", |lanes| {
            site.operation.rebuild(nodes, || {
                lanes.iter().map(|&(a, b, length)| OperationEdge {
                    a: NodeId(a),
                    b: NodeId(b),
                    length,
                })
            })
        })?;
        read_graph::<(u16, u16, f32), MAX_SPREAD_EDGES, _, _>(r, "spread edges", |edges| {
            site.spread.rebuild(nodes, || {
                edges.iter().map(|&(from, to, coupling)| SpreadEdge {
                    from: NodeId(from),
                    to: NodeId(to),
                    coupling,
                })
            })
        })?;
        let count = r.count("assignments", MAX_ASSIGNMENTS)?;
        for index in 0..count {
            let (node, release, deadline, value) = r.take::<(u16, u16, u16, u32)>()?;
            if usize::from(node) >= nodes || release > deadline {
                return Err(MissionError::BadAssignment { index }.into());
            }
            let _ = self.assignments.push(Assignment {
                node: NodeId(node),
                release,
                deadline,
                value,
            });
        }
        let (perception_radius, initial_incidents) = r.take::<(u16, u16)>()?;
        let count = r.count("incident sites", MAX_NODES)?;
        let mut previous: Option<u16> = None;
        for index in 0..count {
            let node = r.take::<u16>()?;
            if usize::from(node) >= nodes || previous.is_some_and(|p| node <= p) {
                return Err(MissionError::BadIncidentSite { index, node }.into());
            }
            self.incident_sites.insert(NodeId(node));
            previous = Some(node);
        }
        if !r.is_done() {
            return Err(MissionError::Malformed.into());
        }
        self.incident = incident;
        self.steps = steps;
        self.service_steps = service_steps;
        self.carry_capacity = carry_capacity;
        self.load_steps = load_steps;
        self.perception_radius = perception_radius;
        self.initial_incidents = initial_incidents;
        Ok(self.check_rules()?)
    }

    /// The checks a scenario file gets that the site's own do not make:
    /// rules at least 1, a grid of 1..=255 cells a side holding every node,
    /// lanes as long as their ends are apart, a connected G, and no more
    /// initial incidents than incident sites.
    fn check_rules(&self) -> Result<(), MissionError> {
        let site = &self.site;
        let side = 1..=MAX_GRID_SIDE;
        if !side.contains(&site.width) || !side.contains(&site.height) {
            return Err(MissionError::BadRule("a grid side must be 1 to 255 cells"));
        }
        for (rule, value) in [
            ("steps must be at least 1", u32::from(self.steps)),
            (
                "service_steps must be at least 1",
                u32::from(self.service_steps),
            ),
            ("carry_capacity must be at least 1", self.carry_capacity),
        ] {
            if value == 0 {
                return Err(MissionError::BadRule(rule));
            }
        }
        if site.nodes.is_empty() {
            return Err(MissionError::BadRule("the site has no nodes"));
        }
        for (index, node) in site.nodes.iter().enumerate() {
            if u16::from(node.cell.x) >= site.width || u16::from(node.cell.y) >= site.height {
                return Err(MissionError::OffGrid {
                    node: NodeId(index as u16),
                });
            }
        }
        for a in site.node_ids() {
            let from = site.node(a).map(|n| n.cell).unwrap_or_default();
            for &(b, length) in site.operation.neighbours(a) {
                let to = site.node(b).map(|n| n.cell).unwrap_or_default();
                if from.manhattan(to) != length {
                    return Err(MissionError::BadLaneLength { a, b });
                }
            }
        }
        if !connected(site) {
            return Err(MissionError::BadRule(
                "the operation graph G is not connected",
            ));
        }
        if usize::from(self.initial_incidents) > self.incident_sites.len() {
            return Err(MissionError::BadRule(
                "initial_incidents must be at most the number of incident sites (0 without sites)",
            ));
        }
        Ok(())
    }
}

/// Whether every node of `site` is reachable from node 0 over G.
fn connected(site: &Site) -> bool {
    let n = site.node_count();
    let mut seen = [false; MAX_NODES];
    let mut stack: Vec<NodeId, MAX_NODES> = Vec::new();
    if let Some(first) = seen.first_mut() {
        *first = true;
    }
    let _ = stack.push(NodeId(0));
    let mut reached = 1;
    while let Some(node) = stack.pop() {
        for &(next, _) in site.operation.neighbours(node) {
            if let Some(slot) = seen.get_mut(next.index())
                && !*slot
            {
                *slot = true;
                reached += 1;
                let _ = stack.push(next);
            }
        }
    }
    reached == n
}

/// Reads an edge list (its count, at most `N`, then its edges) and builds
/// a graph from it with `build`. The list is held while the graph is built (a graph reads its
/// edges twice), on this function's stack: a function of its own, so that
/// the lanes and the spread edges are not on the stack at once.
#[inline(never)]
fn read_graph<T, const N: usize, E, F>(
    r: &mut Stream<'_, F>,
    what: &'static str,
    build: impl FnOnce(&[T]) -> Result<(), WorldError>,
) -> Result<(), ReadError<E>>
where
    T: serde::de::DeserializeOwned,
    F: FnMut() -> Result<u8, E>,
{
    let mut edges: Vec<T, N> = Vec::new();
    for _ in 0..r.count(what, N)? {
        let _ = edges.push(r.take()?);
    }
    build(&edges)?;
    Ok(())
}

/// Calls `emit` with every lane of G once, in an order from which
/// [`crate::world::OperationGraph::new`] rebuilds each node's neighbour list
/// in its present order: a lane goes out when it is next in the lists of
/// both its ends. Returns how many lanes went out.
fn lanes_in_order(
    site: &Site,
    mut emit: impl FnMut(OperationEdge) -> Result<(), MissionError>,
) -> Result<usize, MissionError> {
    let n = site.node_count();
    let mut cursor = [0u16; MAX_NODES];
    let mut written = 0usize;
    loop {
        let mut progress = false;
        for a in site.node_ids() {
            loop {
                let next = |node: NodeId, cursor: &[u16; MAX_NODES]| {
                    let at = usize::from(cursor.get(node.index()).copied().unwrap_or(0));
                    site.operation.neighbours(node).get(at).copied()
                };
                let Some((b, length)) = next(a, &cursor) else {
                    break;
                };
                // The same lane must be next at the other end too.
                if next(b, &cursor) != Some((a, length)) {
                    break;
                }
                emit(OperationEdge { a, b, length })?;
                written += 1;
                for end in [a, b] {
                    if let Some(c) = cursor.get_mut(end.index()) {
                        *c = c.saturating_add(1);
                    }
                }
                progress = true;
            }
        }
        let done = site.node_ids().all(|v| {
            usize::from(cursor.get(v.index()).copied().unwrap_or(0))
                >= site.operation.neighbours(v).len()
        });
        if done || !progress || n == 0 {
            return Ok(written);
        }
    }
}
