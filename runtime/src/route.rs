//! Shortest routes over the operation graph G from where a vehicle is, on
//! board: one Dijkstra per decision over a fixed-capacity heap.
//!
//! Cost: at most 2|E| + 1 heap pushes and pops, each O(log |E|).

use heapless::BinaryHeap;
use heapless::binary_heap::Min;

use crate::world::{MAX_NODES, MAX_OPERATION_EDGES, NodeId, Site};

const UNREACHED: u16 = u16::MAX;
const HEAP: usize = 2 * MAX_OPERATION_EDGES + 1;

/// A heap entry: `distance` in the high half, `node` in the low, so that
/// entries order as (distance, node) pairs do.
fn entry(distance: u16, node: u16) -> u32 {
    (u32::from(distance) << 16) | u32::from(node)
}

/// The (distance, node) of a heap entry.
fn unpack(entry: u32) -> (u16, u16) {
    ((entry >> 16) as u16, entry as u16)
}

/// Distances and a shortest-path tree from a vehicle's position.
#[derive(Clone, Debug)]
pub struct Routes {
    source: NodeId,
    distance: [u16; MAX_NODES],
    parent: [u16; MAX_NODES],
}

impl Routes {
    /// Routes that reach nothing (from node 0): a place to compute routes
    /// into. A function, not a constant, so that it is written, not copied
    /// from flash.
    pub fn none() -> Self {
        Self {
            source: NodeId(0),
            distance: [UNREACHED; MAX_NODES],
            parent: [UNREACHED; MAX_NODES],
        }
    }

    /// Routes from a vehicle at `at`, or on the lane from `at` to `heading`
    /// after `travelled` cells (it finishes the lane first, so routes start
    /// at `heading` with the rest of the lane already counted).
    pub fn from_position(site: &Site, at: NodeId, heading: Option<NodeId>, travelled: u16) -> Self {
        let mut routes = Self::none();
        routes.search(site, at, heading, travelled);
        routes
    }

    /// [`Routes::from_position`], into `self` (all of it is rewritten):
    /// the step's routes are searched where they are kept, not returned
    /// and copied there.
    pub fn search(&mut self, site: &Site, at: NodeId, heading: Option<NodeId>, travelled: u16) {
        let (source, start) = match heading {
            Some(next) => {
                let lane = site.operation.lane_length(at, next).unwrap_or(0);
                (next, lane.saturating_sub(travelled))
            }
            None => (at, 0),
        };
        let routes = self;
        routes.source = source;
        routes.distance = [UNREACHED; MAX_NODES];
        routes.parent = [UNREACHED; MAX_NODES];
        // Entries are (distance, node) packed into one u32, distance high:
        // the same order as the pair's, in one comparison.
        let mut heap: BinaryHeap<u32, Min, HEAP> = BinaryHeap::new();
        if let Some(d) = routes.distance.get_mut(source.index()) {
            *d = start;
            let _ = heap.push(entry(start, source.0));
        }
        while let Some(packed) = heap.pop() {
            let (d, node) = unpack(packed);
            if routes
                .distance
                .get(usize::from(node))
                .is_some_and(|best| d > *best)
            {
                continue;
            }
            for &(next, length) in site.operation.neighbours(NodeId(node)) {
                let candidate = d.saturating_add(length);
                let Some(best) = routes.distance.get_mut(next.index()) else {
                    continue;
                };
                if candidate < *best {
                    *best = candidate;
                    if let Some(p) = routes.parent.get_mut(next.index()) {
                        *p = node;
                    }
                    // The heap holds at most one entry per lane direction, so
                    // it cannot overflow; a full heap would only drop work.
                    let _ = heap.push(entry(candidate, next.0));
                }
            }
        }
    }

    /// Route length in cells to `node`, if reachable.
    pub fn distance(&self, node: NodeId) -> Option<u16> {
        self.distance
            .get(node.index())
            .copied()
            .filter(|d| *d != UNREACHED)
    }

    /// The node to drive to next on the way to `target`: the lane's end when
    /// on a lane, else the first node of the route (`None` at the target or
    /// when it cannot be reached).
    pub fn first_hop(&self, target: NodeId) -> Option<NodeId> {
        self.distance(target)?;
        if target == self.source {
            return None;
        }
        let mut node = target;
        for _ in 0..MAX_NODES {
            let parent = NodeId(*self.parent.get(node.index())?);
            if parent == self.source {
                return Some(node);
            }
            node = parent;
        }
        None
    }

    /// Where routes start: the vehicle's node, or the end of its lane.
    pub fn source(&self) -> NodeId {
        self.source
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{AssetCategory, Cell, Node, OperationEdge};

    #[test]
    fn heap_entries_order_as_their_pairs_and_unpack_to_them() {
        let values = [0u16, 1, 2, 255, 256, 4095, 32_767, 32_768, 65_534, u16::MAX];
        for a in values.iter().flat_map(|&d| values.map(|n| (d, n))) {
            assert_eq!(unpack(entry(a.0, a.1)), a);
            for b in values.iter().flat_map(|&d| values.map(|n| (d, n))) {
                assert_eq!(
                    entry(a.0, a.1).cmp(&entry(b.0, b.1)),
                    a.cmp(&b),
                    "{a:?} {b:?}"
                );
            }
        }
    }

    #[test]
    fn routes_follow_the_lanes() {
        // 0 - 1 - 2 in a row, and a long way 0 - 3 - 2.
        let nodes = [(0, 0), (2, 0), (4, 0), (2, 3)].map(|(x, y)| Node {
            cell: Cell::new(x, y),
            ..Node::default()
        });
        let lane = |a, b, length| OperationEdge {
            a: NodeId(a),
            b: NodeId(b),
            length,
        };
        let site = Site::new(
            5,
            4,
            &nodes,
            &[AssetCategory { flammability: 1.0 }],
            &[lane(0, 1, 2), lane(1, 2, 2), lane(0, 3, 5), lane(3, 2, 5)],
            &[],
        )
        .unwrap();
        let r = Routes::from_position(&site, NodeId(0), None, 0);
        assert_eq!(r.distance(NodeId(2)), Some(4));
        assert_eq!(r.first_hop(NodeId(2)), Some(NodeId(1)));
        assert_eq!(r.first_hop(NodeId(0)), None);
        // On the lane 0 -> 3 after 2 cells: 3 more to node 3, then 5 to node 2.
        let r = Routes::from_position(&site, NodeId(0), Some(NodeId(3)), 2);
        assert_eq!(r.source(), NodeId(3));
        assert_eq!(r.distance(NodeId(2)), Some(8));
        assert_eq!(r.distance(NodeId(9)), None);
    }
}
