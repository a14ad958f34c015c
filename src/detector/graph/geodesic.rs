//! The two ends of a skeleton's longest geodesic path and the path itself (the fiber's
//! centreline), by Dijkstra over the skeleton graph with sqrt(2) diagonals; beyond the paper
//! (issue 6, "Ends": ends of the fiber), right for U-shaped, hooked and S-shaped fibers where
//! the PCA rule fails.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::skeleton_graph::{NodeKind, SkeletonGraph};

/// A path through the skeleton graph between two nodes.
#[derive(Clone, Debug, PartialEq)]
pub struct GeodesicPath {
    pub start_node: usize,
    pub end_node: usize,
    /// Branches in walking order, each with `true` when walked from its `end` to its `start`.
    pub branches: Vec<(usize, bool)>,
    /// Ordered pixels `[x, y]` from the start node to the end node. Consecutive pixels are
    /// neighbours, except across a junction cluster, where the path jumps between two of the
    /// cluster's pixels.
    pub pixels: Vec<[usize; 2]>,
    /// Sum of the branch lengths.
    pub length: f64,
    /// The path is a closed ring (a skeleton without end points); its two ends are the same pixel.
    pub closed: bool,
}

#[derive(Clone, Copy, PartialEq)]
struct Queued {
    distance: f64,
    node: usize,
}

impl Eq for Queued {}

impl Ord for Queued {
    // Smallest distance first, then smallest node: a deterministic min-heap.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .distance
            .total_cmp(&self.distance)
            .then_with(|| other.node.cmp(&self.node))
    }
}

impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Shortest distances from `source` to every node, and the branch each node was reached by.
pub fn shortest_paths(graph: &SkeletonGraph, source: usize) -> (Vec<f64>, Vec<Option<usize>>) {
    let n = graph.nodes.len();
    let mut distance = vec![f64::INFINITY; n];
    let mut via: Vec<Option<usize>> = vec![None; n];
    let mut heap = BinaryHeap::new();
    distance[source] = 0.0;
    heap.push(Queued {
        distance: 0.0,
        node: source,
    });
    while let Some(Queued { distance: d, node }) = heap.pop() {
        if d > distance[node] {
            continue;
        }
        for &b in &graph.nodes[node].branches {
            let other = graph.branches[b].other(node);
            let candidate = d + graph.branches[b].length;
            if candidate < distance[other] {
                distance[other] = candidate;
                via[other] = Some(b);
                heap.push(Queued {
                    distance: candidate,
                    node: other,
                });
            }
        }
    }
    (distance, via)
}

/// The node among `targets` farthest from the source (first one on ties), with its distance.
fn farthest(distance: &[f64], targets: &[usize]) -> Option<(usize, f64)> {
    targets.iter().filter(|&&t| distance[t].is_finite()).fold(
        None,
        |best: Option<(usize, f64)>, &t| match best {
            Some((_, d)) if d >= distance[t] => best,
            _ => Some((t, distance[t])),
        },
    )
}

/// The longest of the shortest paths between two end points of the skeleton.
///
/// On a tree, two Dijkstra passes suffice (from any end point to the farthest end point `a`,
/// then from `a` to the farthest `b`). With cycles, every end point is a source and the longest
/// shortest path between two end points wins. With one end point, the path runs from it to the
/// farthest node; a ring without end points gives the ring itself, `closed`; a lone pixel gives a
/// one-pixel path. `None` only for an empty graph.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::{geodesic::longest_geodesic, skeleton_graph::SkeletonGraph};
/// // A U: the ends are the two arm tips, not the tips of the PCA axis.
/// let g = SkeletonGraph::build(&Mask::from_ascii(&["#...#", "#...#", "#...#", ".###."]));
/// let path = longest_geodesic(&g).unwrap();
/// assert_eq!(path.pixels.first(), Some(&[0, 0]));
/// assert_eq!(path.pixels.last(), Some(&[4, 0]));
/// ```
pub fn longest_geodesic(graph: &SkeletonGraph) -> Option<GeodesicPath> {
    if graph.nodes.is_empty() {
        return None;
    }
    let ends: Vec<usize> = (0..graph.nodes.len())
        .filter(|&n| graph.nodes[n].kind == NodeKind::End)
        .collect();
    let (a, b, via) = match ends.len() {
        0 => return Some(ring_or_point(graph)),
        1 => {
            let everything: Vec<usize> = (0..graph.nodes.len()).collect();
            let (distance, via) = shortest_paths(graph, ends[0]);
            let (b, _) = farthest(&distance, &everything)?;
            (ends[0], b, via)
        }
        _ if graph.cycle_count() == 0 => {
            let (distance, _) = shortest_paths(graph, ends[0]);
            let (a, _) = farthest(&distance, &ends)?;
            let (distance, via) = shortest_paths(graph, a);
            let (b, _) = farthest(&distance, &ends)?;
            (a, b, via)
        }
        _ => {
            let mut best: Option<(f64, usize, usize, Vec<Option<usize>>)> = None;
            for &a in &ends {
                let (distance, via) = shortest_paths(graph, a);
                if let Some((b, d)) = farthest(&distance, &ends) {
                    if best.as_ref().is_none_or(|(bd, ..)| d > *bd) {
                        best = Some((d, a, b, via));
                    }
                }
            }
            let (_, a, b, via) = best?;
            (a, b, via)
        }
    };
    Some(raster_ordered(assemble(graph, a, b, &via)))
}

/// The same path, started from whichever end comes first in raster order, so that the result
/// does not depend on which end the search happened to start from.
fn raster_ordered(mut path: GeodesicPath) -> GeodesicPath {
    let key = |p: &[usize; 2]| (p[1], p[0]);
    if let (Some(first), Some(last)) = (path.pixels.first(), path.pixels.last()) {
        if key(last) < key(first) {
            path.pixels.reverse();
            path.branches.reverse();
            for step in path.branches.iter_mut() {
                step.1 = !step.1;
            }
            std::mem::swap(&mut path.start_node, &mut path.end_node);
        }
    }
    path
}

/// The path from `a` to `b` along the `via` tree of a Dijkstra run from `a`.
fn assemble(graph: &SkeletonGraph, a: usize, b: usize, via: &[Option<usize>]) -> GeodesicPath {
    let mut walk: Vec<(usize, bool)> = Vec::new();
    let mut node = b;
    while node != a {
        let Some(branch) = via[node] else { break };
        let from = graph.branches[branch].other(node);
        // Walked from `from` to `node`; reversed when `node` is the branch's start.
        walk.push((branch, graph.branches[branch].start == node && from != node));
        node = from;
    }
    walk.reverse();
    from_branches(graph, a, b, walk, false)
}

/// Concatenates the pixel paths of `walk`.
pub fn from_branches(
    graph: &SkeletonGraph,
    start_node: usize,
    end_node: usize,
    walk: Vec<(usize, bool)>,
    closed: bool,
) -> GeodesicPath {
    let mut pixels: Vec<[usize; 2]> = Vec::new();
    let mut length = 0.0;
    for &(b, reversed) in &walk {
        let branch = &graph.branches[b];
        length += branch.length;
        let mut path = branch.path.clone();
        if reversed {
            path.reverse();
        }
        let skip = usize::from(pixels.last() == path.first());
        pixels.extend_from_slice(&path[skip..]);
    }
    if pixels.is_empty() {
        pixels = graph.nodes[start_node].pixels[..1].to_vec();
    }
    GeodesicPath {
        start_node,
        end_node,
        branches: walk,
        pixels,
        length,
        closed,
    }
}

/// A skeleton without end points: the longest ring, or a lone pixel / junction blob.
fn ring_or_point(graph: &SkeletonGraph) -> GeodesicPath {
    let ring = (0..graph.branches.len())
        .filter(|&b| graph.branches[b].start == graph.branches[b].end)
        .fold(None, |best: Option<usize>, b| match best {
            Some(k) if graph.branches[k].length >= graph.branches[b].length => best,
            _ => Some(b),
        });
    match ring {
        Some(b) => {
            let node = graph.branches[b].start;
            from_branches(graph, node, node, vec![(b, false)], true)
        }
        None => from_branches(graph, 0, 0, Vec::new(), false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::Mask;
    use std::f64::consts::SQRT_2;

    #[test]
    fn u_shape_ends_are_the_arm_tips() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            "#.....#", "#.....#", "#.....#", "#.....#", ".#...#.", "..###..",
        ]));
        let p = longest_geodesic(&g).unwrap();
        assert_eq!(p.pixels.first(), Some(&[0, 0]));
        assert_eq!(p.pixels.last(), Some(&[6, 0]));
        // 3 + 3 axial arm steps, 2 diagonals down each side, 2 along the bottom.
        assert!((p.length - (8.0 + 4.0 * SQRT_2)).abs() < 1e-12);
        assert_eq!(p.pixels.len(), 13);
    }

    #[test]
    fn tree_with_side_branch_takes_the_longest_end_to_end_path() {
        // A long line with a branch of 3 px at x = 3 and one of 5 px at x = 9.
        let mut m = Mask::new(16, 8);
        for x in 0..16 {
            m.set(x, 0, true);
        }
        for y in 1..4 {
            m.set(3, y, true);
        }
        for y in 1..6 {
            m.set(9, y, true);
        }
        let g = SkeletonGraph::build(&m);
        let p = longest_geodesic(&g).unwrap();
        let ends = (*p.pixels.first().unwrap(), *p.pixels.last().unwrap());
        // The 5-px branch tip is 5 + 9 = 14 from the left end: the line's 15 wins.
        assert_eq!(ends, ([0, 0], [15, 0]));
        assert_eq!(p.length, 15.0);
        m.set(9, 6, true);
        m.set(9, 7, true);
        let g = SkeletonGraph::build(&m);
        let p = longest_geodesic(&g).unwrap();
        // Now the branch is 7 long: 7 + 9 = 16 to the left end beats the line's 15.
        assert_eq!((p.pixels[0], *p.pixels.last().unwrap()), ([0, 0], [9, 7]));
        assert_eq!(p.length, 16.0);
    }

    #[test]
    fn s_shape_runs_along_the_whole_curve() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            ".####", "#....", ".###.", "....#", "####.",
        ]));
        let p = longest_geodesic(&g).unwrap();
        assert_eq!(p.pixels.first(), Some(&[4, 0]));
        assert_eq!(p.pixels.last(), Some(&[0, 4]));
        assert_eq!(p.pixels.len(), 13);
    }

    #[test]
    fn with_a_cycle_the_longest_shortest_path_between_ends_wins() {
        // A ring of 8 steps with two tails on opposite sides.
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            "....#....",
            "....#....",
            "...###...",
            "...#.#...",
            "...###...",
            "....#....",
            "....#....",
            "....#....",
        ]));
        assert_eq!(g.cycle_count(), 1);
        let p = longest_geodesic(&g).unwrap();
        assert_eq!(p.pixels.first(), Some(&[4, 0]));
        assert_eq!(p.pixels.last(), Some(&[4, 7]));
        // Tails of 2 and 3 steps to the junctions (4,2) and (4,4), and 4 steps round the ring.
        assert_eq!(p.length, 9.0);
        assert!(!p.closed);
    }

    #[test]
    fn ring_without_ends_is_closed() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&[".###.", "#...#", ".###."]));
        let p = longest_geodesic(&g).unwrap();
        assert!(p.closed);
        assert_eq!(p.pixels.first(), p.pixels.last());
        assert!((p.length - (4.0 + 4.0 * SQRT_2)).abs() < 1e-12);
    }

    #[test]
    fn single_pixel_and_single_end() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&["...", ".#.", "..."]));
        let p = longest_geodesic(&g).unwrap();
        assert_eq!(p.pixels, vec![[1, 1]]);
        assert_eq!(p.length, 0.0);
        // A "P": one end point; the path goes to the farthest node, the junction.
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            ".###.", ".#.#.", ".###.", ".#...", ".#...",
        ]));
        let p = longest_geodesic(&g).unwrap();
        assert_eq!(p.pixels.last(), Some(&[1, 4]));
        assert_eq!(g.nodes[p.start_node].kind, NodeKind::Junction);
        assert!(longest_geodesic(&SkeletonGraph::build(&Mask::new(3, 3))).is_none());
    }
}
