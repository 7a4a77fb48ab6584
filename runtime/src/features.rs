//! Prediction features of Sec. V-B that a vehicle computes from its own view.

use crate::world::{Node, NodeState};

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
