//! The graph of an 8-connected one-pixel skeleton: end points, merged junction clusters and the
//! branches between them with their pixel paths and lengths, as Fiji's AnalyzeSkeleton and skan
//! build it; beyond the paper (issue 6, "Ends": skeleton graph).
//!
//! Two skeleton pixels are neighbours when they are 8-adjacent, except that a diagonal step is
//! ignored when the two pixels also share a 4-adjacent skeleton pixel: the path through that
//! pixel already connects them, and counting the shortcut too would turn every staircase corner
//! a thinning leaves into a false junction.

use crate::detector::Mask;

/// What a node of the skeleton graph is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeKind {
    /// A pixel with exactly one neighbour.
    End,
    /// One or more adjacent pixels with three or more neighbours each.
    Junction,
    /// A pixel without neighbours (a one-pixel skeleton).
    Isolated,
    /// An arbitrary pixel (the first in raster order) of a closed ring without end points or
    /// junctions, so the ring can be stored as one branch from this node back to itself.
    LoopAnchor,
}

/// A node: an end point, a junction cluster, an isolated pixel or a ring's anchor.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    pub kind: NodeKind,
    /// Pixels `[x, y]` of the node, raster order.
    pub pixels: Vec<[usize; 2]>,
    /// Incident branches, in order of discovery; a branch from the node back to itself appears twice.
    pub branches: Vec<usize>,
}

impl Node {
    /// Number of branch ends at this node (a self-loop counts twice).
    pub fn degree(&self) -> usize {
        self.branches.len()
    }

    /// Mean position of the node's pixels.
    pub fn centroid(&self) -> [f64; 2] {
        let n = self.pixels.len().max(1) as f64;
        let (sx, sy) = self.pixels.iter().fold((0.0, 0.0), |(sx, sy), p| {
            (sx + p[0] as f64, sy + p[1] as f64)
        });
        [sx / n, sy / n]
    }
}

/// A branch: the pixel path between two nodes (or from a node back to itself).
#[derive(Clone, Debug, PartialEq)]
pub struct Branch {
    pub start: usize,
    pub end: usize,
    /// Ordered pixels `[x, y]`, from the start node's pixel it leaves to the end node's pixel it
    /// reaches, both included.
    pub path: Vec<[usize; 2]>,
    /// Length of the path: 1 per axial step, sqrt(2) per diagonal one.
    pub length: f64,
}

impl Branch {
    /// The node at the other end of the branch from `node`.
    pub fn other(&self, node: usize) -> usize {
        if self.start == node {
            self.end
        } else {
            self.start
        }
    }
}

/// The graph of a skeleton. Nodes are numbered in raster order of their first pixel (ring
/// anchors last), branches in order of discovery from the nodes in that order: the same skeleton
/// always gives the same graph.
#[derive(Clone, Debug, PartialEq)]
pub struct SkeletonGraph {
    pub width: usize,
    pub height: usize,
    pub nodes: Vec<Node>,
    pub branches: Vec<Branch>,
}

const NO_NODE: usize = usize::MAX;

/// The eight neighbour offsets in raster order.
const OFFSETS: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Skeleton neighbours of `(x, y)` in raster order, diagonal shortcuts left out (see module docs).
pub fn skeleton_neighbours(skeleton: &Mask, x: usize, y: usize) -> Vec<[usize; 2]> {
    let (xi, yi) = (x as isize, y as isize);
    OFFSETS
        .iter()
        .filter(|&&(dx, dy)| {
            skeleton.get_padded(xi + dx, yi + dy)
                && (dx == 0
                    || dy == 0
                    || !(skeleton.get_padded(xi + dx, yi) || skeleton.get_padded(xi, yi + dy)))
        })
        .map(|&(dx, dy)| [(xi + dx) as usize, (yi + dy) as usize])
        .collect()
}

/// Length of one step between neighbouring pixels.
#[inline]
pub fn step_length(a: [usize; 2], b: [usize; 2]) -> f64 {
    if a[0] != b[0] && a[1] != b[1] {
        std::f64::consts::SQRT_2
    } else {
        1.0
    }
}

/// Length of a pixel path: Euclidean distance between consecutive pixels (1 or sqrt(2) for
/// neighbours; a jump across a junction cluster counts its straight distance).
pub fn path_length(path: &[[usize; 2]]) -> f64 {
    path.windows(2)
        .map(|w| {
            let dx = w[1][0] as f64 - w[0][0] as f64;
            let dy = w[1][1] as f64 - w[0][1] as f64;
            (dx * dx + dy * dy).sqrt()
        })
        .sum()
}

impl SkeletonGraph {
    /// Builds the graph of every skeleton pixel in `skeleton`.
    ///
    /// ```
    /// use fiber_ends::detector::Mask;
    /// use fiber_ends::detector::graph::skeleton_graph::{NodeKind, SkeletonGraph};
    /// // A T: three end points meeting at one junction pixel.
    /// let g = SkeletonGraph::build(&Mask::from_ascii(&["#####", "..#..", "..#.."]));
    /// assert_eq!(g.nodes.iter().filter(|n| n.kind == NodeKind::End).count(), 3);
    /// assert_eq!(g.nodes.iter().filter(|n| n.kind == NodeKind::Junction).count(), 1);
    /// assert_eq!(g.branches.len(), 3);
    /// ```
    pub fn build(skeleton: &Mask) -> SkeletonGraph {
        let (width, height) = (skeleton.width, skeleton.height);
        // Everything below is indexed by skeleton pixel (raster order), never by pixel of the
        // box: a component as large as the image has a sparse skeleton, and per-pixel tables of
        // its box cost more to allocate and fault in than the whole graph takes to build.
        let pixels = SkeletonPixels::of(skeleton);
        let count = pixels.flat.len();
        let neighbours: Vec<u8> = (0..count)
            .map(|i| {
                let [x, y] = pixels.coords(i);
                neighbour_bits(skeleton, x, y)
            })
            .collect();
        let degree = |i: usize| neighbours[i].count_ones() as usize;

        let mut node_of = vec![NO_NODE; count];
        let mut nodes: Vec<Node> = Vec::new();
        let mut node_members: Vec<Vec<usize>> = Vec::new();
        for i in 0..count {
            if node_of[i] != NO_NODE {
                continue;
            }
            let id = nodes.len();
            let kind = match degree(i) {
                0 => NodeKind::Isolated,
                1 => NodeKind::End,
                2 => continue,
                _ => NodeKind::Junction,
            };
            let mut members = vec![i];
            node_of[i] = id;
            if kind == NodeKind::Junction {
                // Flood the cluster of adjacent junction pixels.
                let mut k = 0;
                while k < members.len() {
                    let p = members[k];
                    for q in pixels.neighbours_of(p, neighbours[p]) {
                        if node_of[q] == NO_NODE && degree(q) >= 3 {
                            node_of[q] = id;
                            members.push(q);
                        }
                    }
                    k += 1;
                }
                // Compact indices follow raster order.
                members.sort_unstable();
            }
            nodes.push(Node {
                kind,
                pixels: members.iter().map(|&m| pixels.coords(m)).collect(),
                branches: Vec::new(),
            });
            node_members.push(members);
        }

        let mut graph = SkeletonGraph {
            width,
            height,
            nodes,
            branches: Vec::new(),
        };
        let mut walker = Walker {
            pixels: &pixels,
            neighbours: &neighbours,
            node_of,
            walked: vec![0u8; count],
            on_branch: vec![false; count],
        };
        for (id, members) in node_members.iter().enumerate() {
            for &p in members {
                for (direction, q) in pixels.directed_neighbours(p, neighbours[p]) {
                    if walker.node_of[q] == id || walker.walked[p] & (1 << direction) != 0 {
                        continue;
                    }
                    let path = walker.trace(p, q);
                    walker.add_branch(&mut graph, id, path);
                }
            }
        }

        // What is left is closed rings of two-neighbour pixels.
        for (i, &bits) in neighbours.iter().enumerate() {
            if walker.node_of[i] != NO_NODE || walker.on_branch[i] {
                continue;
            }
            let id = graph.nodes.len();
            walker.node_of[i] = id;
            graph.nodes.push(Node {
                kind: NodeKind::LoopAnchor,
                pixels: vec![pixels.coords(i)],
                branches: Vec::new(),
            });
            let first = pixels.neighbours_of(i, bits).next();
            if let Some(first) = first {
                let path = walker.trace(i, first);
                walker.add_branch(&mut graph, id, path);
            }
        }
        graph
    }

    /// The junction of branch `b` when it is an end branch, from an end point to a junction,
    /// and whether the junction is the branch's start; `None` for any other branch.
    pub fn end_branch_junction(&self, b: usize) -> Option<(usize, bool)> {
        let branch = &self.branches[b];
        match (self.nodes[branch.start].kind, self.nodes[branch.end].kind) {
            (NodeKind::End, NodeKind::Junction) => Some((branch.end, false)),
            (NodeKind::Junction, NodeKind::End) => Some((branch.start, true)),
            _ => None,
        }
    }

    /// Number of end-point nodes.
    pub fn end_count(&self) -> usize {
        self.nodes
            .iter()
            .filter(|n| n.kind == NodeKind::End)
            .count()
    }

    /// Number of junction clusters.
    pub fn junction_count(&self) -> usize {
        self.nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Junction)
            .count()
    }

    /// Independent cycles (branches − nodes + connected parts); `0` for a tree.
    pub fn cycle_count(&self) -> usize {
        let parts = self.connected_parts();
        (self.branches.len() + parts).saturating_sub(self.nodes.len())
    }

    /// Number of connected parts of the graph.
    pub fn connected_parts(&self) -> usize {
        let mut seen = vec![false; self.nodes.len()];
        let mut parts = 0;
        for s in 0..self.nodes.len() {
            if seen[s] {
                continue;
            }
            parts += 1;
            seen[s] = true;
            let mut stack = vec![s];
            while let Some(n) = stack.pop() {
                for &b in &self.nodes[n].branches {
                    let o = self.branches[b].other(n);
                    if !seen[o] {
                        seen[o] = true;
                        stack.push(o);
                    }
                }
            }
        }
        parts
    }

    /// Total length of all branches.
    pub fn total_length(&self) -> f64 {
        self.branches.iter().map(|b| b.length).sum()
    }
}

/// The skeleton pixels of a mask in raster order, found again from their coordinates by a
/// binary search within their row.
struct SkeletonPixels {
    width: usize,
    height: usize,
    /// Flat indices `y * width + x`, ascending.
    flat: Vec<usize>,
    /// `row_start[y]..row_start[y + 1]`: the pixels of row `y`.
    row_start: Vec<usize>,
}

impl SkeletonPixels {
    fn of(mask: &Mask) -> Self {
        let (width, height) = (mask.width, mask.height);
        let mut flat = Vec::new();
        let mut row_start = Vec::with_capacity(height + 1);
        // Skeletons are sparse: test 64 pixels at once (a branch-free OR) and skip empty runs.
        const RUN: usize = 64;
        for (y, row) in mask
            .data
            .chunks_exact(width.max(1))
            .take(height)
            .enumerate()
        {
            row_start.push(flat.len());
            for (r, run) in row.chunks(RUN).enumerate() {
                if !run.iter().fold(false, |any, &set| any | set) {
                    continue;
                }
                for (k, &set) in run.iter().enumerate() {
                    if set {
                        flat.push(y * width + r * RUN + k);
                    }
                }
            }
        }
        while row_start.len() <= height {
            row_start.push(flat.len());
        }
        SkeletonPixels {
            width,
            height,
            flat,
            row_start,
        }
    }

    #[inline]
    fn coords(&self, i: usize) -> [usize; 2] {
        let f = self.flat[i];
        [f % self.width, f / self.width]
    }

    /// Index of the skeleton pixel `(x, y)`, if it is one.
    #[inline]
    fn index_of(&self, x: usize, y: usize) -> Option<usize> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let (lo, hi) = (self.row_start[y], self.row_start[y + 1]);
        let target = y * self.width + x;
        self.flat[lo..hi]
            .binary_search(&target)
            .ok()
            .map(|k| lo + k)
    }

    /// The neighbours of pixel `i` named by `bits` (see [`neighbour_bits`]), with the bit
    /// number of each, in raster order.
    #[inline]
    fn directed_neighbours(&self, i: usize, bits: u8) -> impl Iterator<Item = (usize, usize)> + '_ {
        let [x, y] = self.coords(i);
        (0..8)
            .filter(move |d| bits & (1 << d) != 0)
            .filter_map(move |d| {
                let (dx, dy) = OFFSETS[d];
                let (nx, ny) = ((x as isize + dx) as usize, (y as isize + dy) as usize);
                let q = if dy == 0 {
                    // Same row: the neighbour is next in raster order.
                    if dx < 0 {
                        i - 1
                    } else {
                        i + 1
                    }
                } else {
                    self.index_of(nx, ny)?
                };
                Some((d, q))
            })
    }

    #[inline]
    fn neighbours_of(&self, i: usize, bits: u8) -> impl Iterator<Item = usize> + '_ {
        self.directed_neighbours(i, bits).map(|(_, q)| q)
    }
}

/// The skeleton neighbours of `(x, y)` as bits in [`OFFSETS`] order (see
/// [`skeleton_neighbours`]).
#[inline]
fn neighbour_bits(skeleton: &Mask, x: usize, y: usize) -> u8 {
    let (xi, yi) = (x as isize, y as isize);
    let mut bits = 0u8;
    for (d, &(dx, dy)) in OFFSETS.iter().enumerate() {
        if skeleton.get_padded(xi + dx, yi + dy)
            && (dx == 0
                || dy == 0
                || !(skeleton.get_padded(xi + dx, yi) || skeleton.get_padded(xi, yi + dy)))
        {
            bits |= 1 << d;
        }
    }
    bits
}

/// Branch tracing state of [`SkeletonGraph::build`], per skeleton pixel.
struct Walker<'a> {
    pixels: &'a SkeletonPixels,
    neighbours: &'a [u8],
    node_of: Vec<usize>,
    /// Bit `d` of pixel `p`: a branch has left (or reached) `p` through its neighbour `d`.
    walked: Vec<u8>,
    on_branch: Vec<bool>,
}

impl Walker<'_> {
    /// Walks from node pixel `from` through its neighbour `first` along two-neighbour pixels
    /// until a node pixel is reached (or `from` again, on a ring); skeleton pixel indices.
    fn trace(&self, from: usize, first: usize) -> Vec<usize> {
        let mut path = vec![from, first];
        let (mut previous, mut current) = (from, first);
        while self.node_of[current] == NO_NODE {
            let next = self
                .pixels
                .neighbours_of(current, self.neighbours[current])
                .find(|&q| q != previous);
            match next {
                Some(q) => {
                    path.push(q);
                    previous = current;
                    current = q;
                }
                // Unreachable for a two-neighbour pixel; stop rather than loop.
                None => break,
            }
        }
        path
    }

    /// The bit of `to` among the neighbours of `from`.
    fn direction(&self, from: usize, to: usize) -> u8 {
        self.pixels
            .directed_neighbours(from, self.neighbours[from])
            .find(|&(_, q)| q == to)
            .map_or(0, |(d, _)| 1 << d)
    }

    fn add_branch(&mut self, graph: &mut SkeletonGraph, start: usize, path: Vec<usize>) {
        let n = path.len();
        self.walked[path[0]] |= self.direction(path[0], path[1]);
        self.walked[path[n - 1]] |= self.direction(path[n - 1], path[n - 2]);
        for &p in &path {
            self.on_branch[p] = true;
        }
        let end = self.node_of[path[n - 1]];
        let id = graph.branches.len();
        graph.nodes[start].branches.push(id);
        graph.nodes[end].branches.push(id);
        let path: Vec<[usize; 2]> = path.iter().map(|&p| self.pixels.coords(p)).collect();
        let length = path.windows(2).map(|w| step_length(w[0], w[1])).sum();
        graph.branches.push(Branch {
            start,
            end,
            path,
            length,
        });
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::f64::consts::SQRT_2;

    /// The straightforward per-pixel construction the fast one replaced: the oracle that
    /// [`SkeletonGraph::build`] must match exactly.
    mod reference {
        use super::super::*;
        use std::collections::HashSet;

        fn reference_build(skeleton: &Mask) -> SkeletonGraph {
            let (width, height) = (skeleton.width, skeleton.height);
            let index = |p: [usize; 2]| p[1] * width + p[0];
            let mut neighbours: Vec<Vec<[usize; 2]>> = vec![Vec::new(); width * height];
            for y in 0..height {
                for x in 0..width {
                    if skeleton.get(x, y) {
                        neighbours[y * width + x] = skeleton_neighbours(skeleton, x, y);
                    }
                }
            }

            let mut node_of = vec![NO_NODE; width * height];
            let mut nodes: Vec<Node> = Vec::new();
            for y in 0..height {
                for x in 0..width {
                    let i = y * width + x;
                    if !skeleton.get(x, y) || node_of[i] != NO_NODE {
                        continue;
                    }
                    let degree = neighbours[i].len();
                    let id = nodes.len();
                    let kind = match degree {
                        0 => NodeKind::Isolated,
                        1 => NodeKind::End,
                        2 => continue,
                        _ => NodeKind::Junction,
                    };
                    let mut pixels = vec![[x, y]];
                    node_of[i] = id;
                    if kind == NodeKind::Junction {
                        // Flood the cluster of adjacent junction pixels.
                        let mut k = 0;
                        while k < pixels.len() {
                            let p = pixels[k];
                            for &q in &neighbours[index(p)] {
                                let qi = index(q);
                                if node_of[qi] == NO_NODE && neighbours[qi].len() >= 3 {
                                    node_of[qi] = id;
                                    pixels.push(q);
                                }
                            }
                            k += 1;
                        }
                        pixels.sort_by_key(|p| (p[1], p[0]));
                    }
                    nodes.push(Node {
                        kind,
                        pixels,
                        branches: Vec::new(),
                    });
                }
            }

            let mut graph = SkeletonGraph {
                width,
                height,
                nodes,
                branches: Vec::new(),
            };
            let mut walked: HashSet<(usize, usize)> = HashSet::new();
            let mut on_branch = vec![false; width * height];
            for id in 0..graph.nodes.len() {
                for p in graph.nodes[id].pixels.clone() {
                    for &q in &neighbours[index(p)] {
                        if node_of[index(q)] == id || walked.contains(&(index(p), index(q))) {
                            continue;
                        }
                        let path = reference_trace(p, q, &neighbours, &node_of, width);
                        reference_add_branch(
                            &mut graph,
                            id,
                            path,
                            &node_of,
                            &mut walked,
                            &mut on_branch,
                            width,
                        );
                    }
                }
            }

            // What is left is closed rings of two-neighbour pixels.
            for y in 0..height {
                for x in 0..width {
                    let i = y * width + x;
                    if !skeleton.get(x, y) || node_of[i] != NO_NODE || on_branch[i] {
                        continue;
                    }
                    let id = graph.nodes.len();
                    node_of[i] = id;
                    graph.nodes.push(Node {
                        kind: NodeKind::LoopAnchor,
                        pixels: vec![[x, y]],
                        branches: Vec::new(),
                    });
                    let first = neighbours[i][0];
                    let path = reference_trace([x, y], first, &neighbours, &node_of, width);
                    reference_add_branch(
                        &mut graph,
                        id,
                        path,
                        &node_of,
                        &mut walked,
                        &mut on_branch,
                        width,
                    );
                }
            }
            graph
        }

        fn reference_add_branch(
            graph: &mut SkeletonGraph,
            start: usize,
            path: Vec<[usize; 2]>,
            node_of: &[usize],
            walked: &mut HashSet<(usize, usize)>,
            on_branch: &mut [bool],
            width: usize,
        ) {
            let index = |p: [usize; 2]| p[1] * width + p[0];
            let n = path.len();
            walked.insert((index(path[0]), index(path[1])));
            walked.insert((index(path[n - 1]), index(path[n - 2])));
            for &p in &path {
                on_branch[index(p)] = true;
            }
            let end = node_of[index(path[n - 1])];
            let id = graph.branches.len();
            graph.nodes[start].branches.push(id);
            graph.nodes[end].branches.push(id);
            let length = path.windows(2).map(|w| step_length(w[0], w[1])).sum();
            graph.branches.push(Branch {
                start,
                end,
                path,
                length,
            });
        }

        /// Walks from node pixel `from` through its neighbour `first` along two-neighbour pixels until a
        /// node pixel is reached (or `from` again, on a ring).
        fn reference_trace(
            from: [usize; 2],
            first: [usize; 2],
            neighbours: &[Vec<[usize; 2]>],
            node_of: &[usize],
            width: usize,
        ) -> Vec<[usize; 2]> {
            let index = |p: [usize; 2]| p[1] * width + p[0];
            let mut path = vec![from, first];
            let (mut previous, mut current) = (from, first);
            while node_of[index(current)] == NO_NODE {
                let next = neighbours[index(current)]
                    .iter()
                    .copied()
                    .find(|&q| q != previous);
                match next {
                    Some(q) => {
                        path.push(q);
                        previous = current;
                        current = q;
                    }
                    // Unreachable for a two-neighbour pixel; stop rather than loop.
                    None => break,
                }
            }
            path
        }

        pub(super) fn build(skeleton: &Mask) -> SkeletonGraph {
            reference_build(skeleton)
        }
    }

    fn kinds(g: &SkeletonGraph) -> (usize, usize, usize) {
        let count = |k| g.nodes.iter().filter(|n| n.kind == k).count();
        (
            count(NodeKind::End),
            count(NodeKind::Junction),
            count(NodeKind::LoopAnchor),
        )
    }

    /// Random masks of every density, and thinned random blobs (real skeletons with junction
    /// clusters, rings and spurs): the fast build gives exactly the reference graph.
    #[test]
    fn build_matches_the_per_pixel_reference() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for case in 0..300 {
            let (w, h) = (1 + (next() % 40) as usize, 1 + (next() % 30) as usize);
            let density = next() % 100;
            let mut mask = Mask::new(w, h);
            for v in mask.data.iter_mut() {
                *v = next() % 100 < density;
            }
            let skeleton = if case % 2 == 0 {
                mask
            } else {
                crate::detector::thinning::thin(&mask)
            };
            assert_eq!(
                SkeletonGraph::build(&skeleton),
                reference::build(&skeleton),
                "case {case}"
            );
        }
    }

    #[test]
    fn straight_line_is_one_branch() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&["......", ".####.", "......"]));
        assert_eq!(kinds(&g), (2, 0, 0));
        assert_eq!(g.branches.len(), 1);
        assert_eq!(g.branches[0].length, 3.0);
        assert_eq!(g.branches[0].path, vec![[1, 1], [2, 1], [3, 1], [4, 1]]);
        assert_eq!(g.cycle_count(), 0);
    }

    #[test]
    fn staircase_corners_are_not_junctions() {
        // Axial staircase: every pixel sees a diagonal shortcut that the path already covers.
        let g = SkeletonGraph::build(&Mask::from_ascii(&["##...", ".##..", "..##.", "...##"]));
        assert_eq!(kinds(&g), (2, 0, 0));
        assert_eq!(g.branches.len(), 1);
        assert_eq!(g.branches[0].length, 7.0);
    }

    #[test]
    fn diagonal_line_has_sqrt2_steps() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&["#...", ".#..", "..#.", "...#"]));
        assert_eq!(g.branches.len(), 1);
        assert!((g.branches[0].length - 3.0 * SQRT_2).abs() < 1e-12);
    }

    #[test]
    fn crossing_x_has_one_junction_of_degree_four() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            "#...#", ".#.#.", "..#..", ".#.#.", "#...#",
        ]));
        assert_eq!(kinds(&g), (4, 1, 0));
        let j = g
            .nodes
            .iter()
            .find(|n| n.kind == NodeKind::Junction)
            .unwrap();
        assert_eq!(j.pixels, vec![[2, 2]]);
        assert_eq!(j.degree(), 4);
        for b in &g.branches {
            assert!((b.length - 2.0 * SQRT_2).abs() < 1e-12);
        }
    }

    #[test]
    fn plus_crossing_has_one_junction() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            "..#..", "..#..", "#####", "..#..", "..#..",
        ]));
        assert_eq!(kinds(&g), (4, 1, 0));
        assert!(g.branches.iter().all(|b| b.length == 2.0));
    }

    #[test]
    fn adjacent_junction_pixels_merge_into_one_cluster() {
        // Two branches leave a two-pixel junction run on either side.
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            "#.....#", ".#...#.", "..###..", ".#...#.", "#.....#",
        ]));
        let (ends, junctions, _) = kinds(&g);
        assert_eq!(ends, 4);
        assert_eq!(junctions, 2);
        // Each junction (2,2) and (4,2) has two diagonal arms and the bridge through (3,2).
        assert_eq!(g.branches.len(), 5);
        let merged = SkeletonGraph::build(&Mask::from_ascii(&[
            "#....#", ".#..#.", "..##..", ".#..#.", "#....#",
        ]));
        let j: Vec<&Node> = merged
            .nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Junction)
            .collect();
        assert_eq!(j.len(), 1);
        assert_eq!(j[0].pixels, vec![[2, 2], [3, 2]]);
        assert_eq!(j[0].degree(), 4);
        assert_eq!(merged.branches.len(), 4);
    }

    #[test]
    fn ring_is_one_anchored_loop() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            ".....", ".###.", ".#.#.", ".###.", ".....",
        ]));
        assert_eq!(kinds(&g), (0, 0, 1));
        assert_eq!(g.branches.len(), 1);
        let b = &g.branches[0];
        assert_eq!((b.start, b.end), (0, 0));
        assert_eq!(b.path.len(), 9);
        assert_eq!(b.path.first(), b.path.last());
        assert_eq!(b.length, 8.0);
        assert_eq!(g.cycle_count(), 1);
    }

    #[test]
    fn loop_with_tail_has_a_self_loop_branch() {
        // A "P": a ring with a tail leaving it.
        let g = SkeletonGraph::build(&Mask::from_ascii(&[
            ".###.", ".#.#.", ".###.", ".#...", ".#...",
        ]));
        assert_eq!(kinds(&g), (1, 1, 0));
        let j = g
            .nodes
            .iter()
            .position(|n| n.kind == NodeKind::Junction)
            .unwrap();
        assert_eq!(g.nodes[j].degree(), 3);
        assert!(g.branches.iter().any(|b| b.start == j && b.end == j));
        assert_eq!(g.cycle_count(), 1);
    }

    #[test]
    fn isolated_pixel_and_pair() {
        let g = SkeletonGraph::build(&Mask::from_ascii(&["#...", "....", "..##"]));
        assert_eq!(g.nodes.len(), 3);
        assert_eq!(g.nodes[0].kind, NodeKind::Isolated);
        assert_eq!(g.branches.len(), 1);
        assert_eq!(g.branches[0].path, vec![[2, 2], [3, 2]]);
        assert_eq!(g.connected_parts(), 2);
    }

    #[test]
    fn every_skeleton_pixel_is_on_a_branch_or_node_and_ordering_is_stable() {
        let rows = [
            "..........#",
            "#........#.",
            ".#......#..",
            "..######...",
            "..#....#...",
            ".#......##.",
            "#.........#",
        ];
        let mask = Mask::from_ascii(&rows);
        let g = SkeletonGraph::build(&mask);
        let mut covered = Mask::new(mask.width, mask.height);
        for b in &g.branches {
            for p in &b.path {
                covered.set(p[0], p[1], true);
            }
        }
        for n in &g.nodes {
            for p in &n.pixels {
                covered.set(p[0], p[1], true);
            }
        }
        assert_eq!(covered, mask);
        assert_eq!(g, SkeletonGraph::build(&mask));
        // Branch lengths add up to the skeleton's total step length: no step counted twice.
        let total: f64 = g.total_length();
        let steps: f64 = {
            let mut s = 0.0;
            for y in 0..mask.height {
                for x in 0..mask.width {
                    if mask.get(x, y) {
                        for q in skeleton_neighbours(&mask, x, y) {
                            s += step_length([x, y], q);
                        }
                    }
                }
            }
            s / 2.0
        };
        // Steps inside junction clusters belong to no branch.
        let inside: f64 = g
            .nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Junction)
            .map(|n| {
                let mut s = 0.0;
                for &p in &n.pixels {
                    for q in skeleton_neighbours(&mask, p[0], p[1]) {
                        if n.pixels.contains(&q) {
                            s += step_length(p, q);
                        }
                    }
                }
                s / 2.0
            })
            .sum();
        assert!(
            (total + inside - steps).abs() < 1e-9,
            "{total} + {inside} vs {steps}"
        );
    }
}
