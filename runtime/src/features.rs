//! Prediction features of Sec. V-B that a vehicle computes from its own view.
//!
//! Each node gets the row (F_f, f_c, w_i, F_xi) of the GRU's n x 4 input,
//! normalized to about [0, 1] so one set of weights serves every site:
//!
//! | feature | value |
//! |---|---|
//! | F_f | f_i / tau for a node on incident, 1 for a scrapped node, else 0 |
//! | f_c | the flammability phi of its asset category |
//! | w_i | min(1, w_i / assets_scale) |
//! | F_xi | min(1, ln(1 + 1000 F_xi / (assets_scale tau)) / 8) |
//!
//! F_xi's logarithm is stretched (the factor 1000) so that the typical,
//! small exposures span the int8 range of the GRU's input (at 1/127 a step):
//! under version 1 (ln(1 + F_xi / (assets_scale tau)) / 4) nine in ten
//! normal nodes quantized to 0, and a fitted GRU lost 0.05 of AUC in int8.
//!
//! A change to this table must change [`FEATURE_SCHEMA`], whose hash every
//! weight file carries.

use crate::float::min;
use crate::world::{Cell, MAX_NODES, Node, NodeState, Site};

mod exposure;
pub use exposure::{Exposures, XiLevels};

/// The feature schema, in words; its hash is checked against weight files.
pub const FEATURE_SCHEMA: &str = "edei-features-v2: F_f=f/tau (scrapped 1); f_c=phi; \
w=min(1,w/assets_scale); F_xi=min(1,ln(1+1000*F_xi/(assets_scale*tau))/8) with d=manhattan";

/// FNV-1a hash of [`FEATURE_SCHEMA`].
pub const FEATURE_SCHEMA_HASH: u32 = fnv1a(FEATURE_SCHEMA.as_bytes());

const fn fnv1a(bytes: &[u8]) -> u32 {
    let mut hash = 0x811c_9dc5u32;
    let mut rest = bytes;
    while let [first, tail @ ..] = rest {
        hash ^= *first as u32;
        hash = hash.wrapping_mul(0x0100_0193);
        rest = tail;
    }
    hash
}

/// Features per node.
pub const FEATURES: usize = 4;

/// The normalized feature row of every node of `nodes` (a view over
/// `site`), written to `out` (as many rows as both hold).
///
/// Cost: |nodes| x |V^f| for F_xi, plus one `log1pf` per node.
pub fn node_features(
    site: &Site,
    nodes: &[Node],
    tau: f32,
    assets_scale: f32,
    out: &mut [[f32; FEATURES]],
) {
    node_features_with(site, nodes, tau, assets_scale, |i, row| {
        if let Some(slot) = out.get_mut(i) {
            *slot = row;
        }
    });
}

/// [`node_features`], handing each node's row to `put` (with the node's
/// index, in node order) instead of writing it to an array: for a caller
/// that keeps the rows in another form (the runtime quantizes them for the
/// GRU as they come, so no f32 rows are kept).
pub fn node_features_with(
    site: &Site,
    nodes: &[Node],
    tau: f32,
    assets_scale: f32,
    mut put: impl FnMut(usize, [f32; FEATURES]),
) {
    let scale = nonzero_scale(assets_scale);
    // The sources' arrays are the caller's locals, filled where they lie
    // (a `Sources` returned by value was built beside its copy: 1.8 KB
    // more stack), and each node's F_xi is made as its row is, not kept.
    let mut cells = [0u16; MAX_NODES];
    let mut severities = [0.0f32; MAX_NODES];
    let sources = Sources::collect(nodes, &mut cells, &mut severities);
    for (i, node) in nodes.iter().take(MAX_NODES).enumerate() {
        let [f_f, phi, w] = plain_features(site, node, tau, scale);
        put(
            i,
            [
                f_f,
                phi,
                w,
                xi_feature(sources.vulnerability(node), scale, tau),
            ],
        );
    }
}

/// The assets' scale a feature row divides by: `assets_scale`, or 1 when
/// it is not positive.
#[inline]
fn nonzero_scale(assets_scale: f32) -> f32 {
    if assets_scale > 0.0 {
        assets_scale
    } else {
        1.0
    }
}

/// F_f, f_c and w_i of `node` (the row but F_xi), with `scale` from
/// [`nonzero_scale`].
#[inline(always)]
fn plain_features(site: &Site, node: &Node, tau: f32, scale: f32) -> [f32; 3] {
    [
        incident_feature(node, tau),
        category_feature(site, node.category),
        assets_feature(node.assets, scale),
    ]
}

/// F_f of `node`.
#[inline(always)]
fn incident_feature(node: &Node, tau: f32) -> f32 {
    match node.state {
        NodeState::Normal => 0.0,
        NodeState::Incident => (node.severity / tau).clamp(0.0, 1.0),
        NodeState::Scrapped => 1.0,
    }
}

/// f_c of a node of `category` (0 for a category the site lacks).
#[inline(always)]
fn category_feature(site: &Site, category: u8) -> f32 {
    site.categories
        .get(usize::from(category))
        .map_or(0.0, |c| c.flammability)
}

/// w_i of a node with `assets`, with `scale` from [`nonzero_scale`].
#[inline(always)]
fn assets_feature(assets: u32, scale: f32) -> f32 {
    min(assets as f32 / scale, 1.0)
}

/// The F_xi feature of a vulnerability `xi` (the table above), with
/// `scale` from [`nonzero_scale`].
#[inline(always)]
fn xi_feature(xi: f32, scale: f32, tau: f32) -> f32 {
    (libm::log1pf(1000.0 * xi / (scale * tau)) / 8.0).clamp(0.0, 1.0)
}

/// Entries of the table of reciprocal distances: a power of two above the
/// largest Manhattan distance on a grid (2 x 255), so that a masked index is
/// always in range.
const RECIPROCALS: usize = 512;

/// The nodes on incident, in id order: their cells (packed as
/// [`runtime_dsp::pack_cell`] packs them, the form its distance takes) and
/// severities, in two arrays of the same length (6 bytes a source, where a
/// struct of both took 8).
struct Sources<'a> {
    cells: &'a [u16],
    severities: &'a [f32],
}

impl<'a> Sources<'a> {
    /// The sources among `nodes`, written to the front of `cells` and
    /// `severities`.
    fn collect(
        nodes: &[Node],
        cells: &'a mut [u16; MAX_NODES],
        severities: &'a mut [f32; MAX_NODES],
    ) -> Self {
        let mut len = 0;
        let incidents = nodes.iter().filter(|n| n.state == NodeState::Incident);
        for ((cell, severity), node) in cells.iter_mut().zip(severities.iter_mut()).zip(incidents) {
            *cell = node.cell.packed();
            *severity = node.severity;
            len += 1;
        }
        Self {
            cells: cells.get(..len).unwrap_or(&[]),
            severities: severities.get(..len).unwrap_or(&[]),
        }
    }

    /// F_xi of `node`: w times its exposure, 0 without assets.
    #[inline(always)]
    fn vulnerability(&self, node: &Node) -> f32 {
        if node.assets == 0 {
            0.0
        } else {
            node.assets as f32 * self.exposure(node.cell)
        }
    }

    /// sum_j f_j / d(cell, j) over the sources on other cells than `cell`
    /// (`reciprocal[0]` is 0), in a fixed order: four partial sums by source
    /// index mod 4, added pairwise.
    ///
    /// A node's own incident is the only source on its cell, since no two
    /// nodes of a site share one ([`crate::world::WorldError::SharedCell`]):
    /// its term is `f * 0.0`, exactly 0 for the finite severities at least
    /// 0 a view holds, and adding it leaves a sum unchanged. So no source
    /// is compared with the node (a test checks this against leaving the
    /// node's own source out).
    ///
    /// The distance is one `USAD8` on the Cortex-M4 ([`runtime_dsp::sad_u8x2`]).
    #[inline(always)]
    fn exposure(&self, cell: Cell) -> f32 {
        let sources = self
            .cells
            .iter()
            .copied()
            .zip(self.severities.iter().copied());
        exposure_over(sources, cell)
    }
}

/// The exposure of `cell` to `sources` (packed cells and severities, in
/// id order): the k-th source in partial sum k mod 4, the four added
/// pairwise (the order [`Sources::exposure`] documents).
#[inline(always)]
fn exposure_over(sources: impl Iterator<Item = (u16, f32)>, cell: Cell) -> f32 {
    let cell = cell.packed();
    let mut acc = [0.0f32; 4];
    for (k, (source, severity)) in sources.enumerate() {
        let d = runtime_dsp::sad_u8x2(cell, source) as usize;
        let r = RECIPROCAL
            .get(d & (RECIPROCALS - 1))
            .copied()
            .unwrap_or(0.0);
        if let Some(a) = acc.get_mut(k % 4) {
            *a += severity * r;
        }
    }
    let [a, b, c, d] = acc;
    (a + b) + (c + d)
}

/// 1 / d for every distance d >= 1; entry 0 is 0, so that a node's own
/// incident does not expose it (see [`Sources::exposure`]). Made at
/// compile time (the same correctly rounded quotients as at run time), so
/// a step does not divide 511 times.
// Evaluated by the compiler: an index out of range fails the build, it
// cannot panic on a vehicle.
#[allow(clippy::indexing_slicing)]
const RECIPROCAL: [f32; RECIPROCALS] = {
    let mut r = [0.0f32; RECIPROCALS];
    let mut d = 1;
    while d < RECIPROCALS {
        r[d] = 1.0 / d as f32;
        d += 1;
    }
    r
};

/// Node vulnerability F_xi_i = w_i * sum_j f_j(t) / d_ij (Eq. 5-1), the sum
/// running over the nodes j != i that are on incident, with d_ij the Manhattan
/// distance between the two nodes' cells (nodes never share a cell, so
/// d_ij >= 1; two nodes put on one cell would not count each other).
/// `nodes` is the vehicle's view of the site; an out-of-range `i` gives 0.
/// Same numbers as [`vulnerabilities`].
pub fn vulnerability(nodes: &[Node], i: usize) -> f32 {
    let Some(node) = nodes.get(i) else {
        return 0.0;
    };
    let mut cells = [0u16; MAX_NODES];
    let mut severities = [0.0f32; MAX_NODES];
    Sources::collect(nodes, &mut cells, &mut severities).vulnerability(node)
}

/// F_xi for every node of `nodes`, written to `out` (as many as both hold).
///
/// Cost: |nodes| x |V^f| multiply-adds (distances from a table of
/// reciprocals), skipping nodes without assets.
pub fn vulnerabilities(nodes: &[Node], out: &mut [f32]) {
    let mut cells = [0u16; MAX_NODES];
    let mut severities = [0.0f32; MAX_NODES];
    let sources = Sources::collect(nodes, &mut cells, &mut severities);
    for (slot, node) in out.iter_mut().zip(nodes.iter()) {
        *slot = sources.vulnerability(node);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vulnerability_follows_eq_5_1() {
        let mut nodes = [Node::default(); 3];
        nodes[0] = Node {
            cell: Cell::new(0, 0),
            assets: 100,
            ..Node::default()
        };
        nodes[1] = Node {
            cell: Cell::new(2, 0),
            severity: 10.0,
            state: NodeState::Incident,
            ..Node::default()
        };
        nodes[2] = Node {
            cell: Cell::new(0, 4),
            severity: 8.0,
            state: NodeState::Incident,
            ..Node::default()
        };
        // 100 * (10 / 2 + 8 / 4) = 700
        assert_eq!(vulnerability(&nodes, 0), 700.0);
        // A burning node's own severity does not count; it has no assets here.
        assert_eq!(vulnerability(&nodes, 1), 0.0);
        assert_eq!(vulnerability(&nodes, 7), 0.0);
        let mut out = [0.0; 3];
        vulnerabilities(&nodes, &mut out);
        assert_eq!(out, [700.0, 0.0, 0.0]);
    }

    /// The exposure as it was written first: each node's own source left
    /// out by its id, every other at 1 / d, in the same order of sums.
    fn exposure_leaving_out_own(nodes: &[Node], i: usize) -> f32 {
        let Some(node) = nodes.get(i) else {
            return 0.0;
        };
        let mut acc = [0.0f32; 4];
        let sources = nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.state == NodeState::Incident);
        for (k, (j, source)) in sources.enumerate() {
            let d = u32::from(node.cell.x.abs_diff(source.cell.x))
                + u32::from(node.cell.y.abs_diff(source.cell.y));
            acc[k % 4] += if j == i {
                0.0
            } else {
                source.severity * (1.0 / d as f32)
            };
        }
        let [a, b, c, d] = acc;
        node.assets as f32 * ((a + b) + (c + d))
    }

    #[test]
    fn a_nodes_own_incident_adds_exactly_nothing() {
        // A pseudo-random site: distinct cells on a 256 x 256 grid, about
        // half the nodes on incident, severities and assets of every size.
        let mut next = crate::testing::xorshift_from(0x2545_f491_u32);
        for _ in 0..20 {
            let mut nodes = [Node::default(); MAX_NODES];
            for (i, node) in nodes.iter_mut().enumerate() {
                let r = next();
                *node = Node {
                    cell: Cell::new(
                        (i * 37 % 256) as u8,
                        ((i * 11 + (r as usize & 7) * 31) % 256) as u8,
                    ),
                    severity: (r >> 8) as f32 / 1024.0,
                    assets: r % 5 * 60,
                    state: if r & 1 == 0 {
                        NodeState::Incident
                    } else {
                        NodeState::Normal
                    },
                    ..Node::default()
                };
            }
            let mut out = [0.0; MAX_NODES];
            vulnerabilities(&nodes, &mut out);
            for (i, got) in out.iter().enumerate() {
                let want = exposure_leaving_out_own(&nodes, i);
                assert_eq!(got.to_bits(), want.to_bits(), "node {i}");
            }
        }
    }
}
