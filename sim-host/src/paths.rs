//! All-pairs shortest paths over the operation graph G, for routing vehicles.

use pathfinding::directed::dijkstra::dijkstra_all;
use runtime::world::{NodeId, Site};

/// Distances (in cells) and next hops between every two nodes of G.
///
/// Built with `pathfinding`'s Dijkstra, once from every node; G is undirected,
/// so the predecessor of `s` on the tree grown from `t` is the next hop from
/// `s` towards `t`.
#[derive(Clone, Debug)]
pub struct Paths {
    n: usize,
    distance: Vec<u16>,
    next: Vec<u16>,
}

/// Marks "no path" in the tables.
const NONE: u16 = u16::MAX;

impl Paths {
    /// Shortest paths of `site`'s operation graph.
    pub fn new(site: &Site) -> Self {
        let n = site.node_count();
        let mut distance = vec![NONE; n * n];
        let mut next = vec![NONE; n * n];
        for target in site.node_ids() {
            let t = target.index();
            distance[t * n + t] = 0;
            next[t * n + t] = target.0;
            let tree = dijkstra_all(&target, |node: &NodeId| {
                site.operation
                    .neighbours(*node)
                    .iter()
                    .map(|&(m, len)| (m, u32::from(len)))
            });
            for (source, (parent, cost)) in tree {
                let s = source.index();
                distance[s * n + t] = u16::try_from(cost).unwrap_or(NONE - 1);
                next[s * n + t] = parent.0;
            }
        }
        Self { n, distance, next }
    }

    /// Length in cells of a shortest route from `a` to `b`, if any.
    pub fn distance(&self, a: NodeId, b: NodeId) -> Option<u16> {
        let d = *self.distance.get(self.slot(a, b)?)?;
        (d != NONE).then_some(d)
    }

    /// The node after `a` on a shortest route to `b` (`b` itself when adjacent;
    /// `a` when `a == b`).
    pub fn next_hop(&self, a: NodeId, b: NodeId) -> Option<NodeId> {
        let h = *self.next.get(self.slot(a, b)?)?;
        (h != NONE).then_some(NodeId(h))
    }

    fn slot(&self, a: NodeId, b: NodeId) -> Option<usize> {
        (a.index() < self.n && b.index() < self.n).then(|| a.index() * self.n + b.index())
    }

    /// Number of nodes covered.
    pub fn node_count(&self) -> usize {
        self.n
    }
}
