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
//! | F_xi | min(1, ln(1 + F_xi / (assets_scale tau)) / 4) |
//!
//! A change to this table must change [`FEATURE_SCHEMA`], whose hash every
//! weight file carries.

use crate::world::{Node, NodeState, Site};

/// The feature schema, in words; its hash is checked against weight files.
pub const FEATURE_SCHEMA: &str = "edei-features-v1: F_f=f/tau (scrapped 1); f_c=phi; \
w=min(1,w/assets_scale); F_xi=min(1,ln(1+F_xi/(assets_scale*tau))/4) with d=manhattan";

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
    let scale = if assets_scale > 0.0 {
        assets_scale
    } else {
        1.0
    };
    for (i, (row, node)) in out.iter_mut().zip(nodes.iter()).enumerate() {
        let f_f = match node.state {
            NodeState::Normal => 0.0,
            NodeState::Incident => (node.severity / tau).clamp(0.0, 1.0),
            NodeState::Scrapped => 1.0,
        };
        let phi = site
            .categories
            .get(usize::from(node.category))
            .map_or(0.0, |c| c.flammability);
        let w = (node.assets as f32 / scale).min(1.0);
        let xi = (libm::log1pf(vulnerability(nodes, i) / (scale * tau)) / 4.0).clamp(0.0, 1.0);
        *row = [f_f, phi, w, xi];
    }
}

/// Node vulnerability F_xi_i = w_i * sum_j f_j(t) / d_ij (Eq. 5-1), the sum
/// running over the nodes j != i that are on incident, with d_ij the Manhattan
/// distance between the two nodes' cells (nodes never share a cell, so
/// d_ij >= 1). `nodes` is the vehicle's view of the site; an out-of-range
/// `i` gives 0.
///
/// Cost: one pass over `nodes`.
pub fn vulnerability(nodes: &[Node], i: usize) -> f32 {
    let Some(node) = nodes.get(i) else {
        return 0.0;
    };
    let exposure: f32 = nodes
        .iter()
        .enumerate()
        .filter(|(j, other)| *j != i && other.state == NodeState::Incident)
        .map(|(_, other)| other.severity / f32::from(node.cell.manhattan(other.cell).max(1)))
        .sum();
    node.assets as f32 * exposure
}

/// F_xi for every node of `nodes`, written to `out` (as many as both hold).
///
/// Cost: |nodes| x |V^f| divisions.
pub fn vulnerabilities(nodes: &[Node], out: &mut [f32]) {
    for (i, slot) in out.iter_mut().enumerate().take(nodes.len()) {
        *slot = vulnerability(nodes, i);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Cell;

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
}
