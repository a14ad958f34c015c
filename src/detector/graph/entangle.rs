//! Entanglement: whether one component holds several fibers (crossing, touching, entangled),
//! and, where continuity of direction and width through the junctions explains the skeleton,
//! the individual fibers; beyond the paper (issue 6, "Fibers that must not be grasped blindly").
//!
//! The count of fibers comes from the skeleton's topology: one fiber, however curled, however
//! often it touches or crosses itself, is one trail through its skeleton graph from end to end,
//! and a connected graph covered by one trail has at most two nodes of odd degree (Euler). Each
//! further pair of odd nodes needs one more fiber. End branches too short or too thin to be a
//! fiber strand (fibril tails, edge bumps that survived pruning) are left out of the count.

use super::distance::DistanceMap;
use super::skeleton_graph::{NodeKind, SkeletonGraph};
use crate::detector::GraphParams;

/// Why a component was judged to hold several fibers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EntangledReason {
    /// More than two odd-degree nodes among the fiber strands: more than one trail is needed.
    SeveralTrails,
    /// More area than one fiber of the measured width and length can cover.
    Area,
}

/// One fiber traced through a resolved crossing.
#[derive(Clone, Debug, PartialEq)]
pub struct Strand {
    pub start_node: usize,
    pub end_node: usize,
    /// Branches in walking order, `true` when walked from the branch's `end` to its `start`.
    pub walk: Vec<(usize, bool)>,
    /// Whether the strand's start and end stop at a junction (its end lies on another fiber)
    /// rather than at an end point.
    pub ends_at_junction: [bool; 2],
    /// Whether the strand is closed: paired through every junction it meets, it comes back to
    /// where it started and has no end.
    pub closed: bool,
}

/// The verdict on one component.
#[derive(Clone, Debug, PartialEq)]
pub struct Entanglement {
    pub reasons: Vec<EntangledReason>,
    /// Lower bound on the number of fibers: half the odd-degree nodes, at least one.
    pub fiber_estimate: usize,
    /// The fibers (and the closed strands lying on them), when the component holds several
    /// trails and the pairing through the junctions gives more than one strand; `None`
    /// otherwise.
    pub strands: Option<Vec<Strand>>,
}

impl Entanglement {
    pub fn entangled(&self) -> bool {
        !self.reasons.is_empty()
    }
}

/// Median of the fiber width over every skeleton pixel of the graph.
pub fn median_width(graph: &SkeletonGraph, distance: &DistanceMap) -> f64 {
    let mut widths: Vec<f64> = graph
        .branches
        .iter()
        .flat_map(|b| b.path.iter())
        .chain(graph.nodes.iter().flat_map(|n| n.pixels.iter()))
        .map(|p| distance.width_at(p[0], p[1]))
        .collect();
    if widths.is_empty() {
        return 1.0;
    }
    widths.sort_by(f64::total_cmp);
    widths[widths.len() / 2]
}

/// Judges the (pruned) skeleton graph of one component of `area` pixels.
pub fn assess(
    graph: &SkeletonGraph,
    distance: &DistanceMap,
    area: usize,
    params: &GraphParams,
) -> Entanglement {
    let width = median_width(graph, distance);
    let strand: Vec<bool> = (0..graph.branches.len())
        .map(|b| is_strand(graph, b, distance, width, params))
        .collect();
    let clusters = Clusters::new(graph, distance, &strand, params);
    // Degree of each cluster: the strand ends at its nodes, bridges inside it not counted.
    let mut degree = vec![0usize; graph.nodes.len()];
    for (b, branch) in graph.branches.iter().enumerate() {
        if strand[b] && !clusters.bridge[b] {
            degree[clusters.of[branch.start]] += 1;
            degree[clusters.of[branch.end]] += 1;
        }
    }
    let odd = degree.iter().filter(|&&d| d % 2 == 1).count();
    let fiber_estimate = (odd / 2).max(1);
    let mut reasons = Vec::new();
    if fiber_estimate >= 2 {
        reasons.push(EntangledReason::SeveralTrails);
    }
    let length: f64 = (0..graph.branches.len())
        .filter(|&b| strand[b])
        .map(|b| graph.branches[b].length)
        .sum();
    if area as f64 > params.max_area_ratio * width * (length + width) {
        reasons.push(EntangledReason::Area);
    }
    let strands = if fiber_estimate >= 2 {
        resolve(graph, distance, &strand, &clusters, params)
    } else {
        None
    };
    Entanglement {
        reasons,
        fiber_estimate,
        strands,
    }
}

/// Junctions joined by a short branch act as one: thinning splits a crossing of two fibers into
/// two junctions of three branches each, a bridge apart, and the fibers continue across the
/// bridge, not at either junction alone.
struct Clusters {
    /// Representative node of each node's cluster (itself when alone).
    of: Vec<usize>,
    /// Branches inside a cluster.
    bridge: Vec<bool>,
}

impl Clusters {
    fn new(
        graph: &SkeletonGraph,
        distance: &DistanceMap,
        strand: &[bool],
        params: &GraphParams,
    ) -> Clusters {
        let mut of: Vec<usize> = (0..graph.nodes.len()).collect();
        fn root(of: &mut [usize], mut n: usize) -> usize {
            while of[n] != n {
                of[n] = of[of[n]];
                n = of[n];
            }
            n
        }
        let mut bridge = vec![false; graph.branches.len()];
        for (b, branch) in graph.branches.iter().enumerate() {
            let (s, e) = (branch.start, branch.end);
            if !strand[b]
                || s == e
                || graph.nodes[s].kind != NodeKind::Junction
                || graph.nodes[e].kind != NodeKind::Junction
            {
                continue;
            }
            let width = super::prune::junction_width(graph, s, distance)
                .max(super::prune::junction_width(graph, e, distance));
            if branch.length < params.junction_merge_widths * width {
                let (rs, re) = (root(&mut of, s), root(&mut of, e));
                if rs == re {
                    // Already joined: a second short path between them is a small loop, which
                    // is a fiber's own outline at the crossing, not a strand.
                    bridge[b] = true;
                    continue;
                }
                of[rs.max(re)] = rs.min(re);
                bridge[b] = true;
            }
        }
        for n in 0..of.len() {
            of[n] = root(&mut of, n);
        }
        Clusters { of, bridge }
    }
}

/// Whether branch `b` can be part of a fiber: anything but an end branch shorter than
/// `strand_min_widths` widths at its junction, or thinner than `fibril_width_ratio` of the
/// component's median width and shorter both than `fibril_max_widths` of it and than the shortest
/// fiber (a fibril). An end branch that is the rest of a fiber lying across another
/// ([`crosses_on`](super::prune::crosses_on)) is one, however short.
fn is_strand(
    graph: &SkeletonGraph,
    b: usize,
    distance: &DistanceMap,
    median_width: f64,
    params: &GraphParams,
) -> bool {
    let Some((junction, _)) = graph.end_branch_junction(b) else {
        return true;
    };
    let branch = &graph.branches[b];
    let junction_width = super::prune::junction_width(graph, junction, distance);
    let mean_width = branch
        .path
        .iter()
        .map(|p| distance.width_at(p[0], p[1]))
        .sum::<f64>()
        / branch.path.len() as f64;
    // A thin end branch too long for a fibril is a thin fiber's arm, as the pruning judges it.
    let thin = mean_width < params.fibril_width_ratio * median_width;
    // The crossing-arm test reads the branches around the junction: only for an end branch
    // the rules above would leave out.
    (branch.length >= params.strand_min_widths * junction_width
        && (!thin || super::prune::outgrows_fibrils(branch.length, median_width, params)))
        || super::prune::crosses_on(graph, b, distance, params)
}

/// One end of a branch at a junction: the branch, and whether it is the branch's start.
pub(super) type Port = (usize, bool);

/// The node a port is at.
pub(super) fn port_node(graph: &SkeletonGraph, (b, at_start): Port) -> usize {
    if at_start {
        graph.branches[b].start
    } else {
        graph.branches[b].end
    }
}

/// Direction leaving the junction along a branch, and the fiber width there: the chord over the
/// stretch from half a junction width to two more widths along the branch, where the junction's
/// own distortion of the skeleton has faded.
pub(super) fn port_direction(
    graph: &SkeletonGraph,
    (b, at_start): Port,
    junction_width: f64,
    distance: &DistanceMap,
) -> ([f64; 2], f64) {
    let mut path = graph.branches[b].path.clone();
    if !at_start {
        path.reverse();
    }
    let skip = 0.5 * junction_width;
    let reach = skip + 2.0 * junction_width;
    let mut arc = 0.0;
    let mut first = None;
    let mut last = path[0];
    let (mut width_sum, mut width_n) = (0.0, 0usize);
    for w in path.windows(2) {
        arc += super::skeleton_graph::step_length(w[0], w[1]);
        if arc < skip {
            continue;
        }
        if arc > reach {
            break;
        }
        first.get_or_insert(w[1]);
        last = w[1];
        width_sum += distance.width_at(w[1][0], w[1][1]);
        width_n += 1;
    }
    let from = match first {
        Some(f) if f != last => f,
        _ => path[0],
    };
    if first.is_none() {
        last = *path.last().unwrap_or(&path[0]);
    }
    let (dx, dy) = (
        last[0] as f64 - from[0] as f64,
        last[1] as f64 - from[1] as f64,
    );
    let len = (dx * dx + dy * dy).sqrt();
    let direction = if len > 0.0 {
        [dx / len, dy / len]
    } else {
        [0.0, 0.0]
    };
    let width = if width_n > 0 {
        width_sum / width_n as f64
    } else {
        junction_width
    };
    (direction, width)
}

/// Pairs the strand ports at every junction by continuity and traces the fibers, open ones from
/// their ends and then closed ones, so that every strand branch is walked once; `None` when the
/// pairing explains the component as one fiber.
fn resolve(
    graph: &SkeletonGraph,
    distance: &DistanceMap,
    strand: &[bool],
    clusters: &Clusters,
    params: &GraphParams,
) -> Option<Vec<Strand>> {
    let max_turn_cos = params.crossing_max_turn_deg.to_radians().cos();
    // Every strand end at a junction, grouped by cluster.
    let mut ports_of: std::collections::BTreeMap<usize, Vec<Port>> =
        std::collections::BTreeMap::new();
    for (b, branch) in graph.branches.iter().enumerate() {
        if !strand[b] || clusters.bridge[b] {
            continue;
        }
        for (node, at_start) in [(branch.start, true), (branch.end, false)] {
            if graph.nodes[node].kind == NodeKind::Junction {
                ports_of
                    .entry(clusters.of[node])
                    .or_default()
                    .push((b, at_start));
            }
        }
    }
    // partner[port] = the port the fiber continues through.
    let mut partner: std::collections::HashMap<Port, Port> = std::collections::HashMap::new();
    for ports in ports_of.values() {
        let dirs: Vec<([f64; 2], f64)> = ports
            .iter()
            .map(|&p| {
                let jw = super::prune::junction_width(graph, port_node(graph, p), distance);
                port_direction(graph, p, jw, distance)
            })
            .collect();
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for i in 0..ports.len() {
            for j in i + 1..ports.len() {
                let (di, wi) = dirs[i];
                let (dj, wj) = dirs[j];
                // Straight through: the two directions leaving the junction are opposite.
                let straightness = -(di[0] * dj[0] + di[1] * dj[1]);
                if straightness < max_turn_cos {
                    continue;
                }
                let width_mismatch = (wi - wj).abs() / wi.max(wj).max(1.0);
                let cost = (1.0 - straightness) + 0.5 * width_mismatch;
                pairs.push((cost, i, j));
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut taken = vec![false; ports.len()];
        for (_, i, j) in pairs {
            if !taken[i] && !taken[j] {
                taken[i] = true;
                taken[j] = true;
                partner.insert(ports[i], ports[j]);
                partner.insert(ports[j], ports[i]);
            }
        }
    }

    let mut used: Vec<bool> = clusters.bridge.clone();
    let mut strands = Vec::new();
    // Fibers start at end points, then at junction ports nothing continues through.
    let mut starts: Vec<(bool, usize, usize, Port)> = Vec::new();
    for (b, branch) in graph.branches.iter().enumerate() {
        if !strand[b] || clusters.bridge[b] {
            continue;
        }
        for port in [(b, true), (b, false)] {
            let node = port_node(graph, port);
            let kind = graph.nodes[node].kind;
            if kind == NodeKind::End || (kind == NodeKind::Junction && !partner.contains_key(&port))
            {
                starts.push((kind != NodeKind::End, node, b, port));
            }
        }
        let _ = branch;
    }
    starts.sort_unstable();
    // Walks from `start` through the pairings until a port pairs with nothing left to walk.
    let walk_from = |(b0, at_start): Port, used: &mut [bool]| {
        let start_node = port_node(graph, (b0, at_start));
        let mut walk = Vec::new();
        let (mut b, mut forward) = (b0, at_start);
        let end_node = loop {
            used[b] = true;
            walk.push((b, !forward));
            let arrival: Port = (b, !forward);
            match partner.get(&arrival) {
                Some(&(next, next_at_start)) if !used[next] => {
                    b = next;
                    forward = next_at_start;
                }
                _ => break port_node(graph, arrival),
            }
        };
        let at_junction = |node: usize| graph.nodes[node].kind == NodeKind::Junction;
        Strand {
            start_node,
            end_node,
            walk,
            ends_at_junction: [at_junction(start_node), at_junction(end_node)],
            // Leaving a junction and coming back to it is a ring lying on the others.
            closed: at_junction(start_node) && clusters.of[start_node] == clusters.of[end_node],
        }
    };
    for (_, _, _, port) in starts {
        if !used[port.0] {
            strands.push(walk_from(port, &mut used));
        }
    }
    // What is left is closed: strands paired through every junction they meet, with no end to
    // start from (a meniscus line's loop, a fiber curled into a ring on the others).
    for b in 0..graph.branches.len() {
        if strand[b] && !used[b] {
            strands.push(walk_from((b, true), &mut used));
        }
    }
    (strands.len() >= 2).then_some(strands)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::graph::distance::euclidean_distance;
    use crate::detector::graph::prune::prune_spurs;
    use crate::detector::Mask;

    /// Draws a thick segment (disc brush of radius `r`) into `fiber` and its centreline
    /// (rounded points) into `skeleton`.
    fn segment(fiber: &mut Mask, skeleton: &mut Mask, a: [f64; 2], b: [f64; 2], r: f64) {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let steps = (len * 2.0).ceil() as usize;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let (cx, cy) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
            skeleton.set(cx.round() as usize, cy.round() as usize, true);
            let ri = r.ceil() as isize;
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    let (x, y) = (cx.round() as isize + dx, cy.round() as isize + dy);
                    if ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt() <= r {
                        fiber.set(x as usize, y as usize, true);
                    }
                }
            }
        }
    }

    /// Thins a rasterised centreline drawn with rounding down to a proper 8-connected line by
    /// dropping the staircase corners the graph would otherwise see (the graph ignores them
    /// anyway), and returns the assessment of the pruned graph.
    fn judge(fiber: &Mask, skeleton: &Mask) -> (Entanglement, SkeletonGraph) {
        judge_with(fiber, skeleton, &GraphParams::default())
    }

    fn judge_with(
        fiber: &Mask,
        skeleton: &Mask,
        params: &GraphParams,
    ) -> (Entanglement, SkeletonGraph) {
        let d = euclidean_distance(fiber);
        let pruned = prune_spurs(skeleton, &d, params.spur_factor);
        (
            assess(&pruned.graph, &d, fiber.count(), params),
            pruned.graph,
        )
    }

    #[test]
    fn crossing_x_is_entangled_and_resolved_into_two_straight_fibers() {
        let (mut f, mut s) = (Mask::new(100, 100), Mask::new(100, 100));
        segment(&mut f, &mut s, [10.0, 20.0], [90.0, 80.0], 3.0);
        segment(&mut f, &mut s, [10.0, 80.0], [90.0, 20.0], 3.0);
        let (e, g) = judge(&f, &s);
        assert!(e.entangled(), "{e:?}");
        assert_eq!(e.fiber_estimate, 2);
        let strands = e.strands.expect("resolved");
        assert_eq!(strands.len(), 2);
        for st in &strands {
            let a = g.nodes[st.start_node].pixels[0];
            let b = g.nodes[st.end_node].pixels[0];
            // Each fiber runs from one side to the other, not round the corner.
            assert!((a[0] as isize - b[0] as isize).abs() > 70, "{a:?} -> {b:?}");
            assert_eq!(st.ends_at_junction, [false, false]);
        }
    }

    #[test]
    fn t_touch_is_entangled_and_the_touching_fiber_ends_at_the_junction() {
        let (mut f, mut s) = (Mask::new(100, 80), Mask::new(100, 80));
        segment(&mut f, &mut s, [10.0, 20.0], [90.0, 20.0], 3.0);
        segment(&mut f, &mut s, [50.0, 20.0], [50.0, 70.0], 3.0);
        let (e, g) = judge(&f, &s);
        assert_eq!(e.reasons, vec![EntangledReason::SeveralTrails]);
        let strands = e.strands.expect("resolved");
        assert_eq!(strands.len(), 2);
        let through = strands
            .iter()
            .find(|st| st.ends_at_junction == [false, false])
            .expect("the straight fiber");
        let xs = (
            g.nodes[through.start_node].pixels[0][0],
            g.nodes[through.end_node].pixels[0][0],
        );
        assert!(xs.0.min(xs.1) <= 12 && xs.0.max(xs.1) >= 88, "{xs:?}");
        assert!(strands.iter().any(|st| st.ends_at_junction.contains(&true)));
    }

    #[test]
    fn isolated_curled_fibers_are_not_entangled() {
        // A U, an S and a fiber with a short fibril tail at the side.
        let (mut f, mut s) = (Mask::new(120, 120), Mask::new(120, 120));
        segment(&mut f, &mut s, [10.0, 10.0], [10.0, 60.0], 3.0);
        segment(&mut f, &mut s, [10.0, 60.0], [40.0, 60.0], 3.0);
        segment(&mut f, &mut s, [40.0, 60.0], [40.0, 10.0], 3.0);
        let (e, _) = judge(&f, &s);
        assert!(!e.entangled(), "U: {e:?}");

        let (mut f, mut s) = (Mask::new(120, 120), Mask::new(120, 120));
        segment(&mut f, &mut s, [10.0, 100.0], [100.0, 100.0], 4.0);
        // A tail 2 px thin and 10 px long: a fibril, whatever its length relative to the rule.
        segment(&mut f, &mut s, [50.0, 100.0], [50.0, 86.0], 1.0);
        let (e, _) = judge(&f, &s);
        assert!(!e.entangled(), "fibril: {e:?}");
    }

    #[test]
    fn a_thin_fiber_crossing_a_thick_one_is_two_fibers() {
        // A fiber 11 px wide and 300 px long, crossed by one 5 px wide (under 0.6 of it) whose
        // arms are each longer than fibrils grow (8 widths of the thick fiber).
        let (mut f, mut s) = (Mask::new(320, 240), Mask::new(320, 240));
        segment(&mut f, &mut s, [10.0, 120.0], [310.0, 120.0], 5.0);
        segment(&mut f, &mut s, [160.0, 10.0], [170.0, 230.0], 2.0);
        let (e, g) = judge(&f, &s);
        assert!(e.entangled(), "{e:?}");
        let strands = e.strands.expect("resolved");
        assert_eq!(strands.len(), 2, "{strands:?}");
        let spans: Vec<[usize; 2]> = strands
            .iter()
            .map(|st| {
                let (a, b) = (
                    g.nodes[st.start_node].pixels[0],
                    g.nodes[st.end_node].pixels[0],
                );
                [a[0].abs_diff(b[0]), a[1].abs_diff(b[1])]
            })
            .collect();
        assert!(spans.iter().any(|d| d[0] > 280), "{spans:?}");
        assert!(spans.iter().any(|d| d[1] > 200), "{spans:?}");

        // Under fibril_max_widths of 20 (220 px) the arms, about 110 px, are still strands: each
        // carries the other on through the crossing at its width, the rest of a fiber lying
        // across the thick one.
        let fibrils_to_20_widths = |min_fiber_length_px| GraphParams {
            fibril_max_widths: 20.0,
            min_fiber_length_px,
            ..GraphParams::default()
        };
        let (e, _) = judge_with(&f, &s, &fibrils_to_20_widths(0.0));
        assert_eq!(e.strands.map(|st| st.len()), Some(2));
        // Two such arms that leave the thick fiber apart carry nothing on: they are strands
        // only because they are as long as the shortest fiber.
        let (mut f, mut s) = (Mask::new(320, 240), Mask::new(320, 240));
        segment(&mut f, &mut s, [10.0, 120.0], [310.0, 120.0], 5.0);
        segment(&mut f, &mut s, [120.0, 10.0], [120.0, 120.0], 2.0);
        segment(&mut f, &mut s, [200.0, 120.0], [200.0, 230.0], 2.0);
        let (e, _) = judge_with(&f, &s, &fibrils_to_20_widths(40.0));
        assert!(e.entangled(), "{e:?}");
        let (e, _) = judge_with(&f, &s, &fibrils_to_20_widths(0.0));
        assert!(!e.entangled(), "{e:?}");
    }

    #[test]
    fn self_crossing_loop_is_one_fiber() {
        // An alpha: the fiber comes in, loops round and crosses its own path.
        let (mut f, mut s) = (Mask::new(120, 120), Mask::new(120, 120));
        segment(&mut f, &mut s, [10.0, 100.0], [80.0, 30.0], 3.0);
        segment(&mut f, &mut s, [80.0, 30.0], [80.0, 90.0], 3.0);
        segment(&mut f, &mut s, [80.0, 90.0], [10.0, 20.0], 3.0);
        let (e, g) = judge(&f, &s);
        assert!(g.cycle_count() >= 1);
        assert!(!e.entangled(), "{e:?}");
        assert_eq!(e.fiber_estimate, 1);
    }

    #[test]
    fn area_rule_compares_the_area_with_what_the_centreline_covers() {
        // A 40 x 40 blob with a 35 px centreline of width 39 (median over the line): one fiber
        // of that size covers 39 * (35 + 39) px, so 1600 px is within any ratio >= 0.6.
        let mut f = Mask::new(60, 60);
        for y in 10..50 {
            for x in 10..50 {
                f.set(x, y, true);
            }
        }
        let mut s = Mask::new(60, 60);
        for x in 12..48 {
            s.set(x, 30, true);
        }
        let d = euclidean_distance(&f);
        let mut params = GraphParams::default();
        let g = SkeletonGraph::build(&s);
        assert!(!assess(&g, &d, f.count(), &params).entangled());
        params.max_area_ratio = 0.5;
        assert_eq!(
            assess(&g, &d, f.count(), &params).reasons,
            vec![EntangledReason::Area]
        );
    }
}
