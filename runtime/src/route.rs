//! Shortest routes over the operation graph G from where a vehicle is, on
//! board: one Dijkstra when the route's source changes
//! ([`Routes::follow`]), its queue a fixed-capacity binary heap; on
//! x86-64, on a site whose lanes are all shorter than 64 cells, a ring
//! of node sets by distance (Dial's). Both take the nodes in the same
//! order (by distance, then id), so they give the same distances and the
//! same tree.
//!
//! Cost of a search: with the heap, at most 2|E| + 1 pushes and pops,
//! each O(log |E|); with buckets, per node a few word reads to find it
//! and one pass over its lanes. A step that keeps its source costs none.

use heapless::BinaryHeap;
use heapless::binary_heap::Min;

use crate::message::NodeSet;
use crate::world::{MAX_NODES, MAX_OPERATION_EDGES, NodeId, Site};

const UNREACHED: u16 = u16::MAX;
/// Distances the bucket search keeps at once (one bit each of a word):
/// a site whose lanes are all shorter is searched by buckets. Every node
/// waiting in the queue is within a lane of the node being taken, so the
/// distances waiting span fewer than this, and a bucket holds one
/// distance.
const BUCKETS: usize = 64;
// Node ids fit the parents' bytes.
const _: () = assert!(MAX_NODES <= 256);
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
///
/// The tree is searched from the route's source (the vehicle's node, or
/// the end of its lane) and the rest of the lane is added to every
/// distance as it is read: Dijkstra's search from a source that starts at
/// a distance s gives every node s plus what it gives from 0, and the same
/// tree (the entries keep their order), so a vehicle whose source has not
/// changed since the last step keeps its tree ([`Routes::follow`]).
#[derive(Clone, Debug)]
pub struct Routes {
    source: NodeId,
    /// Added to every distance as it is read: the rest of the lane.
    start: u16,
    /// From the source (the start not included).
    distance: [u16; MAX_NODES],
    /// Each reached node's predecessor, as a byte: node ids are below
    /// [`MAX_NODES`], at most 256 (the wire format's node sets).
    parent: [u8; MAX_NODES],
    /// Whether `distance` and `parent` hold a search from `source`.
    searched: bool,
}

impl Routes {
    /// Routes that reach nothing (from node 0): a place to compute routes
    /// into. A function, not a constant, so that it is written, not copied
    /// from flash.
    pub fn none() -> Self {
        Self {
            source: NodeId(0),
            start: 0,
            distance: [UNREACHED; MAX_NODES],
            parent: [0; MAX_NODES],
            searched: false,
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

    /// Where routes from a position start, and the distance they start at.
    fn start_of(site: &Site, at: NodeId, heading: Option<NodeId>, travelled: u16) -> (NodeId, u16) {
        match heading {
            Some(next) => {
                let lane = site.operation.lane_length(at, next).unwrap_or(0);
                (next, lane.saturating_sub(travelled))
            }
            None => (at, 0),
        }
    }

    /// [`Routes::search`] for a caller that searches the same `site` each
    /// time (a vehicle's runtime): the tree is searched again only when
    /// the source differs from the last search's, else only the start is
    /// updated. The same routes as `search`; a step that keeps its source
    /// (on a lane, or staying at a node) costs no search.
    pub fn follow(&mut self, site: &Site, at: NodeId, heading: Option<NodeId>, travelled: u16) {
        let (source, start) = Self::start_of(site, at, heading, travelled);
        if !(self.searched && self.source == source) {
            self.search_from(site, source);
        }
        self.start = start;
    }

    /// [`Routes::from_position`], into `self` (all of it is rewritten):
    /// the step's routes are searched where they are kept, not returned
    /// and copied there.
    pub fn search(&mut self, site: &Site, at: NodeId, heading: Option<NodeId>, travelled: u16) {
        let (source, start) = Self::start_of(site, at, heading, travelled);
        self.search_from(site, source);
        self.start = start;
    }

    /// The tree and the distances from `source` (the start not included).
    fn search_from(&mut self, site: &Site, source: NodeId) {
        self.source = source;
        self.searched = true;
        self.distance = [UNREACHED; MAX_NODES];
        self.parent = [0; MAX_NODES];
        if let Some(d) = self.distance.get_mut(source.index()) {
            *d = 0;
            #[cfg(target_arch = "x86_64")]
            if usize::from(site.operation.longest_lane()) < BUCKETS {
                return self.search_by_buckets(site, source);
            }
            self.search_by_heap(site, source);
        }
    }

    /// Dijkstra's search with its queue a ring of node sets, one per
    /// distance modulo [`BUCKETS`] (every lane shorter than that), and a
    /// word of the sets that are not empty. Each step takes the least id
    /// of the nearest set: the heap's order of (distance, node).
    ///
    /// The search of x86-64, where the heap's comparisons mispredict (the
    /// episode's mean decision 22.0 to 21.4 us with the sets); on the
    /// Cortex-M4 the heap takes fewer instructions (the word scans cost
    /// more than its comparisons), so it searches there.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    fn search_by_buckets(&mut self, site: &Site, source: NodeId) {
        let mut buckets = [NodeSet::default(); BUCKETS];
        let slot = |d: u16| usize::from(d) % BUCKETS;
        let mut waiting = 1u64;
        buckets[0].insert(source);
        let mut d = 0u16;
        while waiting != 0 {
            // The nearest distance waiting, at most a lane from d.
            d = d.saturating_add(waiting.rotate_right(slot(d) as u32).trailing_zeros() as u16);
            let Some(bucket) = buckets.get_mut(slot(d)) else {
                break;
            };
            let Some(node) = bucket.take_first() else {
                break;
            };
            if bucket.is_empty() {
                waiting &= !(1 << slot(d));
            }
            for &(next, length) in site.operation.neighbours(node) {
                let candidate = d.saturating_add(length);
                let Some(best) = self.distance.get_mut(next.index()) else {
                    continue;
                };
                if candidate < *best {
                    if *best != UNREACHED
                        && let Some(old) = buckets.get_mut(slot(*best))
                    {
                        old.remove(next);
                        if old.is_empty() {
                            waiting &= !(1 << slot(*best));
                        }
                    }
                    *best = candidate;
                    self.set_parent(next, node.0);
                    if let Some(new) = buckets.get_mut(slot(candidate)) {
                        new.insert(next);
                        waiting |= 1 << slot(candidate);
                    }
                }
            }
        }
    }

    /// Dijkstra's search with a binary heap of (distance, node) entries,
    /// for any lane lengths.
    fn search_by_heap(&mut self, site: &Site, source: NodeId) {
        // Entries are (distance, node) packed into one u32, distance high:
        // the same order as the pair's, in one comparison.
        let mut heap: BinaryHeap<u32, Min, HEAP> = BinaryHeap::new();
        let _ = heap.push(entry(0, source.0));
        while let Some(packed) = heap.pop() {
            let (d, node) = unpack(packed);
            if self
                .distance
                .get(usize::from(node))
                .is_some_and(|best| d > *best)
            {
                continue;
            }
            for &(next, length) in site.operation.neighbours(NodeId(node)) {
                let candidate = d.saturating_add(length);
                let Some(best) = self.distance.get_mut(next.index()) else {
                    continue;
                };
                if candidate < *best {
                    *best = candidate;
                    self.set_parent(next, node);
                    // The heap holds at most one entry per lane direction, so
                    // it cannot overflow; a full heap would only drop work.
                    let _ = heap.push(entry(candidate, next.0));
                }
            }
        }
    }

    /// `node` is `next`'s predecessor. `node` is below MAX_NODES (its
    /// distance was read), so it fits a byte.
    fn set_parent(&mut self, next: NodeId, node: u16) {
        if let (Some(p), Ok(node)) = (self.parent.get_mut(next.index()), u8::try_from(node)) {
            *p = node;
        }
    }

    /// Route length in cells to `node`, if reachable (within `u16::MAX - 1`
    /// cells: a longer one is unreached, as the search from the start would
    /// have found it).
    pub fn distance(&self, node: NodeId) -> Option<u16> {
        // An unreached node (UNREACHED) stays unreached: with a start it
        // overflows, without one it is UNREACHED.
        self.distance
            .get(node.index())
            .and_then(|d| d.checked_add(self.start))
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
            let parent = NodeId(u16::from(*self.parent.get(node.index())?));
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
    use crate::testing::xorshift;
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

    /// 0 - 1 - 2 in a row, and a long way 0 - 3 - 2.
    fn square() -> Site {
        let nodes = [(0, 0), (2, 0), (4, 0), (2, 3)].map(|(x, y)| Node {
            cell: Cell::new(x, y),
            ..Node::default()
        });
        let lane = |a, b, length| OperationEdge {
            a: NodeId(a),
            b: NodeId(b),
            length,
        };
        Site::new(
            5,
            4,
            &nodes,
            &[AssetCategory { flammability: 1.0 }],
            &[lane(0, 1, 2), lane(1, 2, 2), lane(0, 3, 5), lane(3, 2, 5)],
            &[],
        )
        .unwrap()
    }

    /// The search as it was written before the start moved out of it:
    /// Dijkstra from the source at the start's distance, saturating.
    fn started_search(site: &Site, at: NodeId, heading: Option<NodeId>, travelled: u16) -> Routes {
        let (source, start) = Routes::start_of(site, at, heading, travelled);
        let mut routes = Routes::none();
        routes.source = source;
        let mut heap: BinaryHeap<u32, Min, HEAP> = BinaryHeap::new();
        if let Some(d) = routes.distance.get_mut(source.index()) {
            *d = start;
            let _ = heap.push(entry(start, source.0));
        }
        while let Some(packed) = heap.pop() {
            let (d, node) = unpack(packed);
            if routes.distance[usize::from(node)] < d {
                continue;
            }
            for &(next, length) in site.operation.neighbours(NodeId(node)) {
                let candidate = d.saturating_add(length);
                if candidate < routes.distance[next.index()] {
                    routes.distance[next.index()] = candidate;
                    routes.parent[next.index()] = node as u8;
                    let _ = heap.push(entry(candidate, next.0));
                }
            }
        }
        routes.searched = true;
        routes
    }

    /// A grid of `side` x `side` nodes, lanes to the right and down of
    /// lengths drawn from `seed` (some very long, so that sums saturate).
    fn grid(side: u8, seed: &mut u32) -> Site {
        let mut draw = || xorshift(seed);
        let nodes: heapless::Vec<Node, 256> = (0..side * side)
            .map(|i| Node {
                cell: Cell::new(i % side, i / side),
                ..Node::default()
            })
            .collect();
        let mut lanes: heapless::Vec<OperationEdge, 512> = heapless::Vec::new();
        for i in 0..u16::from(side) * u16::from(side) {
            let length = |r: u32| {
                if !r.is_multiple_of(3) {
                    16_383
                } else {
                    1 + (r % 4) as u16
                }
            };
            if (i + 1) % u16::from(side) != 0 {
                let _ = lanes.push(OperationEdge {
                    a: NodeId(i),
                    b: NodeId(i + 1),
                    length: length(draw()),
                });
            }
            if i + u16::from(side) < u16::from(side) * u16::from(side) {
                let b = NodeId(i + u16::from(side));
                let _ = lanes.push(OperationEdge {
                    a: NodeId(i),
                    b,
                    length: length(draw()),
                });
            }
        }
        let category = [AssetCategory { flammability: 1.0 }];
        let side = u16::from(side);
        Site::new(side, side, &nodes, &category, &lanes, &[]).unwrap()
    }

    #[test]
    fn the_start_added_on_reading_gives_the_started_search() {
        let mut seed = 0x9e37_79b9u32;
        for _ in 0..20 {
            let site = grid(9, &mut seed);
            let n = site.nodes.len() as u32;
            let mut followed = Routes::none();
            for _ in 0..40 {
                let seed = xorshift(&mut seed);
                let at = NodeId((seed % n) as u16);
                let heading = site.operation.neighbours(at).first().map(|(next, _)| *next);
                let heading = heading.filter(|_| !seed.is_multiple_of(3));
                let travelled = (seed >> 8) as u16 % 5;
                let reference = started_search(&site, at, heading, travelled);
                followed.follow(&site, at, heading, travelled);
                for node in site.node_ids() {
                    let at = (at, heading, travelled);
                    assert_eq!(
                        followed.distance(node),
                        reference.distance(node),
                        "{at:?} {node:?}"
                    );
                    assert_eq!(
                        followed.first_hop(node),
                        reference.first_hop(node),
                        "{at:?} {node:?}"
                    );
                }
            }
        }
    }

    /// A grid of `side` x `side` nodes, lanes to the right and down of
    /// lengths 1 to `longest` drawn from `seed` (many ties of distance).
    fn short_grid(side: u8, longest: u16, seed: &mut u32) -> Site {
        let nodes: heapless::Vec<Node, 256> = (0..u16::from(side) * u16::from(side))
            .map(|i| Node {
                cell: Cell::new((i % u16::from(side)) as u8, (i / u16::from(side)) as u8),
                ..Node::default()
            })
            .collect();
        let side = u16::from(side);
        let mut lanes: heapless::Vec<OperationEdge, 512> = heapless::Vec::new();
        for i in 0..side * side {
            let right = ((i + 1) % side != 0).then_some(i + 1);
            let down = (i + side < side * side).then_some(i + side);
            for b in [right, down].into_iter().flatten() {
                // A few lanes left out, so that some nodes are unreached.
                if xorshift(seed).is_multiple_of(17) {
                    continue;
                }
                let length = 1 + (xorshift(seed) % u32::from(longest)) as u16;
                let _ = lanes.push(OperationEdge {
                    a: NodeId(i),
                    b: NodeId(b),
                    length,
                });
            }
        }
        let category = [AssetCategory { flammability: 1.0 }];
        Site::new(side, side, &nodes, &category, &lanes, &[]).unwrap()
    }

    /// The bucket search gives the heap's distances and tree, on sites
    /// of lanes up to the longest it takes (and one-cell lanes, where
    /// every distance ties), from every source.
    #[test]
    fn the_bucket_search_is_the_heap_search() {
        let mut seed = 0x2545_f491u32;
        for (side, longest) in [(16, 1), (16, 2), (15, 7), (9, 63), (12, 40)] {
            let site = short_grid(side, longest, &mut seed);
            assert!(usize::from(site.operation.longest_lane()) < BUCKETS);
            for source in site.node_ids() {
                let (mut buckets, mut heap) = (Routes::none(), Routes::none());
                for routes in [&mut buckets, &mut heap] {
                    routes.distance = [UNREACHED; MAX_NODES];
                    routes.distance[source.index()] = 0;
                }
                buckets.search_by_buckets(&site, source);
                heap.search_by_heap(&site, source);
                assert_eq!(
                    buckets.distance, heap.distance,
                    "{side} {longest} {source:?}"
                );
                assert_eq!(buckets.parent, heap.parent, "{side} {longest} {source:?}");
            }
        }
    }

    /// A site with a lane of [`BUCKETS`] cells or more is searched by the
    /// heap (the grid's long lanes), one with shorter lanes by buckets:
    /// both the same routes as the search written plainly.
    #[test]
    fn each_site_is_searched_as_written() {
        let mut seed = 0x0bad_cafe_u32;
        for site in [short_grid(10, 63, &mut seed), grid(10, &mut seed)] {
            for source in site.node_ids() {
                let searched = Routes::from_position(&site, source, None, 0);
                let reference = started_search(&site, source, None, 0);
                assert_eq!(searched.distance, reference.distance);
                assert_eq!(searched.parent, reference.parent);
            }
        }
    }

    #[test]
    fn followed_routes_are_the_searched_ones() {
        let site = square();
        // Along lanes, staying, turning back, and positions that do not
        // exist (a lane that is not there, an unknown node).
        let moves = [
            (0, None, 0),
            (0, Some(3), 1),
            (0, Some(3), 4),
            (3, None, 0),
            (3, None, 0),
            (3, Some(2), 2),
            (2, Some(1), 0),
            (2, Some(1), 1),
            (1, Some(0), 9),
            (1, Some(2), u16::MAX),
            (9, None, 0),
            (0, Some(2), 1),
            (0, None, 0),
        ];
        let mut followed = Routes::none();
        for (at, heading, travelled) in moves {
            let (at, heading) = (NodeId(at), heading.map(NodeId));
            followed.follow(&site, at, heading, travelled);
            let searched = Routes::from_position(&site, at, heading, travelled);
            assert_eq!(followed.source(), searched.source());
            for node in (0..6).map(NodeId) {
                let at = (at, heading, travelled);
                assert_eq!(
                    followed.distance(node),
                    searched.distance(node),
                    "{at:?} {node:?}"
                );
                assert_eq!(
                    followed.first_hop(node),
                    searched.first_hop(node),
                    "{at:?} {node:?}"
                );
            }
        }
    }

    #[test]
    fn routes_follow_the_lanes() {
        let site = square();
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
