//! Iterative spur pruning: end branches shorter than a multiple of the local fiber width are
//! fibril tails and thinning artefacts, not fiber ends; beyond the paper (issue 6, "Ends": spur
//! pruning).

use super::distance::DistanceMap;
use super::entangle::{port_direction, port_node, Port};
use super::skeleton_graph::{NodeKind, SkeletonGraph};
use crate::detector::GraphParams;
use crate::detector::Mask;

/// The pruned skeleton and its graph.
#[derive(Clone, Debug, PartialEq)]
pub struct Pruned {
    pub skeleton: Mask,
    pub graph: SkeletonGraph,
    /// Number of spurs removed over all rounds.
    pub removed_spurs: usize,
}

/// Local fiber width at a junction: the widest of its pixels (a crossing's centre is wider than
/// either fiber, which makes the rule prune a little more there, never less).
pub fn junction_width(graph: &SkeletonGraph, node: usize, distance: &DistanceMap) -> f64 {
    graph.nodes[node]
        .pixels
        .iter()
        .map(|p| distance.width_at(p[0], p[1]))
        .fold(1.0, f64::max)
}

/// Removes, round after round until nothing changes, every branch that runs from an end point
/// to a junction and is shorter than `spur_factor` times the fiber width at that junction.
///
/// All spurs of a round go at once (a blunt tip thins into a fork of two short prongs; both go,
/// and the junction becomes the end that tip extension then carries to the edge). The junction's
/// own pixels stay. When every branch left is a spur, pruning stops: the skeleton never loses its
/// last branch. `distance` is the distance map of the component the skeleton belongs to, same size.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::{distance::euclidean_distance, prune::prune_spurs};
/// let fiber = Mask::from_ascii(&[
///     "...............",
///     ".#############.",
///     ".#############.",
///     ".#############.",
///     "...............",
/// ]);
/// // A centreline with a one-pixel spur; the fiber is 3 px wide, so the limit is 4.5 px.
/// let skeleton = Mask::from_ascii(&[
///     "...............",
///     "...............",
///     ".#############.",
///     ".......#.......",
///     "...............",
/// ]);
/// let pruned = prune_spurs(&skeleton, &euclidean_distance(&fiber), 1.5);
/// assert_eq!(pruned.removed_spurs, 1);
/// assert_eq!(pruned.graph.branches.len(), 1);
/// ```
pub fn prune_spurs(skeleton: &Mask, distance: &DistanceMap, spur_factor: f64) -> Pruned {
    let mut skeleton = skeleton.clone();
    let mut removed_spurs = 0;
    loop {
        let graph = SkeletonGraph::build(&skeleton);
        let spurs: Vec<usize> = (0..graph.branches.len())
            .filter(|&b| is_spur(&graph, b, distance, spur_factor))
            .collect();
        if spurs.is_empty() || spurs.len() == graph.branches.len() {
            return Pruned {
                skeleton,
                graph,
                removed_spurs,
            };
        }
        remove_branches(&mut skeleton, &graph, &spurs);
        removed_spurs += spurs.len();
    }
}

/// Spur pruning preceded, round by round, by the tip-fork rule.
///
/// A junction where one fiber body meets only end branches, all shorter than
/// `tip_fork_max_widths` widths, is a tip with fibril tails growing out of it (paper Figure 4):
/// the end branch that continues the body straightest is the fiber's own end, every other one
/// is a tail and goes, however long it is. Length alone would get this wrong: a tail leaving
/// near the tip is often longer than the stub of body beyond its junction. Then the spur rule
/// of [`prune_spurs`] runs as there. Each round applies one of the two rules, forks first.
/// Neither rule takes the stretch of a fiber lying across another that sticks out beyond it
/// (`crosses_on`): it is that fiber's end.
pub fn prune(skeleton: &Mask, distance: &DistanceMap, params: &GraphParams) -> Pruned {
    let mut skeleton = skeleton.clone();
    let mut removed_spurs = 0;
    loop {
        let graph = SkeletonGraph::build(&skeleton);
        let fibrils = fibril_tails(&graph, distance, params);
        let mut doomed = tip_fork_tails(&graph, distance, params, &fibrils);
        doomed.extend(fibrils);
        doomed.sort_unstable();
        doomed.dedup();
        doomed.retain(|&b| !crosses_on(&graph, b, distance, params));
        if doomed.is_empty() {
            doomed = (0..graph.branches.len())
                .filter(|&b| {
                    is_spur(&graph, b, distance, params.spur_factor)
                        && !crosses_on(&graph, b, distance, params)
                })
                .collect();
        }
        if doomed.is_empty() || doomed.len() == graph.branches.len() {
            return Pruned {
                skeleton,
                graph,
                removed_spurs,
            };
        }
        remove_branches(&mut skeleton, &graph, &doomed);
        removed_spurs += doomed.len();
    }
}

/// The tails of every tip fork (see [`prune`]).
/// `fibrils` are the end branches [`fibril_tails`] found too thin to be the fiber: the fiber's
/// own end is chosen among the other prongs of a fork when there are any.
fn tip_fork_tails(
    graph: &SkeletonGraph,
    distance: &DistanceMap,
    params: &GraphParams,
    fibrils: &[usize],
) -> Vec<usize> {
    let mut tails = Vec::new();
    for (n, node) in graph.nodes.iter().enumerate() {
        if node.kind != NodeKind::Junction || node.degree() < 3 {
            continue;
        }
        let jw = junction_width(graph, n, distance);
        let limit = params.tip_fork_max_widths * jw;
        let is_end_branch = |b: usize| {
            let br = &graph.branches[b];
            br.start != br.end && graph.nodes[br.other(n)].kind == NodeKind::End
        };
        let (ends, bodies): (Vec<usize>, Vec<usize>) =
            node.branches.iter().partition(|&&b| is_end_branch(b));
        let body = match bodies.as_slice() {
            [body] => *body,
            // Only end branches: the longest is the body.
            [] => match ends.iter().copied().max_by(|&a, &b| {
                graph.branches[a]
                    .length
                    .total_cmp(&graph.branches[b].length)
            }) {
                Some(b) => b,
                None => continue,
            },
            _ => continue,
        };
        let forks: Vec<usize> = ends.iter().copied().filter(|&b| b != body).collect();
        if forks.len() < 2 || forks.iter().any(|&b| graph.branches[b].length >= limit) {
            continue;
        }
        let leaving = |b: usize| {
            let at_start = graph.branches[b].start == n;
            super::entangle::port_direction(graph, (b, at_start), jw, distance).0
        };
        let body_direction = leaving(body);
        let thick: Vec<usize> = forks
            .iter()
            .copied()
            .filter(|b| !fibrils.contains(b))
            .collect();
        let contenders = if thick.is_empty() { &forks } else { &thick };
        // Straightness of the continuation from the body into each fork branch.
        let straightest = contenders
            .iter()
            .copied()
            .map(|b| {
                let d = leaving(b);
                (-(d[0] * body_direction[0] + d[1] * body_direction[1]), b)
            })
            .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)))
            .map(|(_, b)| b);
        tails.extend(forks.into_iter().filter(|&b| Some(b) != straightest));
    }
    tails.sort_unstable();
    tails.dedup();
    tails
}

/// End branches that are fibril bundles: far thinner than the fiber they grow out of.
///
/// Thinning gives a blunt tip with a fibril tail next to it two short end branches: the tip's
/// stub and the tail. The spur rule would take the stub (it is shorter than a width) and keep the
/// tail, which then passes for the fiber's end. A tail is recognised by its width instead: past
/// the junction's own radius, its median width is under `fibril_width_ratio` of the component's
/// median width. Only branches shorter than `fibril_max_widths` fiber widths and than the shortest
/// fiber (`min_fiber_length_px`) are judged, so a long thin fiber crossing a thick one keeps its
/// arms.
fn fibril_tails(graph: &SkeletonGraph, distance: &DistanceMap, params: &GraphParams) -> Vec<usize> {
    let mut all_widths: Vec<f64> = graph
        .branches
        .iter()
        .flat_map(|b| b.path.iter().map(|p| distance.width_at(p[0], p[1])))
        .collect();
    if all_widths.is_empty() {
        return Vec::new();
    }
    all_widths.sort_by(f64::total_cmp);
    let component_width = all_widths[all_widths.len() / 2];
    let mut tails = Vec::new();
    for (b, branch) in graph.branches.iter().enumerate() {
        let Some((junction, at_start)) = graph.end_branch_junction(b) else {
            continue;
        };
        let from_junction: Vec<[usize; 2]> = if at_start {
            branch.path.clone()
        } else {
            branch.path.iter().rev().copied().collect()
        };
        // Tips taper, so the junction next to one is narrower than the fiber: the length limit
        // is in widths of the fiber.
        if outgrows_fibrils(branch.length, component_width, params) {
            continue;
        }
        let jw = junction_width(graph, junction, distance);
        // Skip the part of the branch still inside the body around the junction.
        let skip = (0.5 * jw).ceil() as usize + 1;
        let mut widths: Vec<f64> = from_junction
            .iter()
            .skip(skip)
            .map(|p| distance.width_at(p[0], p[1]))
            .collect();
        if widths.len() < 3 {
            continue;
        }
        widths.sort_by(f64::total_cmp);
        if widths[widths.len() / 2] < params.fibril_width_ratio * component_width {
            tails.push(b);
        }
    }
    tails
}

/// Whether a thin end branch `length` px long is too long to be a fibril of a fiber
/// `fiber_width` px wide, and is a thin fiber's arm: longer than `fibril_max_widths` of the
/// fiber's widths, or as long as the shortest fiber (ISO 16065-2's 0.2 mm at the scale; a thin
/// fiber touching a wide one can be shorter than eight of the wide one's widths).
pub(super) fn outgrows_fibrils(length: f64, fiber_width: f64, params: &GraphParams) -> bool {
    length >= params.fibril_max_widths * fiber_width
        || (params.min_fiber_length_px > 0.0 && length >= params.min_fiber_length_px)
}

/// Clears the pixels of `branches`, except junction pixels.
fn remove_branches(skeleton: &mut Mask, graph: &SkeletonGraph, branches: &[usize]) {
    // One sorted list of every junction's pixels, searched once per path pixel: a large
    // component has thousands of junctions, too many to ask each in turn.
    let mut junction_pixels: Vec<(usize, usize)> = graph
        .nodes
        .iter()
        .filter(|n| n.kind == NodeKind::Junction)
        .flat_map(|n| n.pixels.iter().map(|p| (p[1], p[0])))
        .collect();
    junction_pixels.sort_unstable();
    for &b in branches {
        for &p in &graph.branches[b].path {
            let keep = junction_pixels.binary_search(&(p[1], p[0])).is_ok();
            if !keep {
                skeleton.set(p[0], p[1], false);
            }
        }
    }
}

/// Whether end branch `b` is the rest of a fiber that crosses another one at its junction: the
/// stretch of a fiber lying across a second one that sticks out beyond it, short as it is. It
/// gets past the crossing (it is longer than the junction's width), it carries on, within
/// `crossing_max_turn_deg`, a branch on the other side of the crossing whose width it matches
/// (each at least `fibril_width_ratio` of the other's), and two more branches meet there, the
/// fiber crossed; all three are long (`strand_min_widths` of the junction's width, or run on to
/// another junction). A fibril leaves its fiber at an angle and far thinner; a blunt tip's two
/// prongs meet only the body. The junction is taken with the junctions a short branch joins it
/// to (`junction_merge_widths`): thinning splits a crossing in two.
pub(super) fn crosses_on(
    graph: &SkeletonGraph,
    b: usize,
    distance: &DistanceMap,
    params: &GraphParams,
) -> bool {
    let Some((junction, at_start)) = graph.end_branch_junction(b) else {
        return false;
    };
    let branch = &graph.branches[b];
    let jw = junction_width(graph, junction, distance);
    // Shorter, the branch does not get past the fiber it would cross: a prong of a blunt tip
    // resting on it, or of the crossing's own outline.
    if branch.length < jw {
        return false;
    }
    // The junctions of the crossing, and the branches that join them.
    let mut crossing = vec![junction];
    let mut bridges = Vec::new();
    for &c in &graph.nodes[junction].branches {
        let other = graph.branches[c].other(junction);
        if c != b
            && other != junction
            && graph.nodes[other].kind == NodeKind::Junction
            && graph.branches[c].length
                < params.junction_merge_widths * jw.max(junction_width(graph, other, distance))
        {
            crossing.push(other);
            bridges.push(c);
        }
    }
    // Every other branch end at the crossing that belongs to a fiber through it, not to a spur
    // or a fibril of its own, as a port leaving the crossing.
    let long_ports: Vec<Port> = crossing
        .iter()
        .flat_map(|&n| {
            let bridges = &bridges;
            graph.nodes[n].branches.iter().filter_map(move |&c| {
                let other = &graph.branches[c];
                let long = (graph.nodes[other.start].kind == NodeKind::Junction
                    && graph.nodes[other.end].kind == NodeKind::Junction)
                    || other.length >= params.strand_min_widths * jw;
                (c != b && !bridges.contains(&c) && other.start != other.end && long)
                    .then_some((c, other.start == n))
            })
        })
        .collect();
    if long_ports.len() < 3 {
        return false;
    }
    let (arm, arm_width) = port_direction(graph, (b, at_start), jw, distance);
    let max_turn_cos = params.crossing_max_turn_deg.to_radians().cos();
    let ratio = params.fibril_width_ratio;
    long_ports.iter().any(|&port| {
        let width = junction_width(graph, port_node(graph, port), distance);
        let (direction, continued_width) = port_direction(graph, port, width, distance);
        -(arm[0] * direction[0] + arm[1] * direction[1]) >= max_turn_cos
            && arm_width >= ratio * continued_width
            && continued_width >= ratio * arm_width
    })
}

/// Whether branch `b` runs from an end point to a junction and is shorter than the rule allows.
fn is_spur(graph: &SkeletonGraph, b: usize, distance: &DistanceMap, spur_factor: f64) -> bool {
    graph.end_branch_junction(b).is_some_and(|(junction, _)| {
        graph.branches[b].length < spur_factor * junction_width(graph, junction, distance)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::graph::distance::euclidean_distance;

    /// A horizontal bar `width` pixels across along `x0..x1` at `y` centre, and its centreline.
    fn bar(w: usize, h: usize, y: usize, half: usize, x0: usize, x1: usize) -> (Mask, Mask) {
        let mut fiber = Mask::new(w, h);
        let mut skeleton = Mask::new(w, h);
        for x in x0..x1 {
            for yy in y - half..=y + half {
                fiber.set(x, yy, true);
            }
            skeleton.set(x, y, true);
        }
        (fiber, skeleton)
    }

    #[test]
    fn short_spur_goes_long_branch_stays() {
        // Fiber 7 px wide (d = 4 on the centreline, width 7), spur factor 1.5: limit 10.5 px.
        let (mut fiber, mut skeleton) = bar(60, 40, 10, 3, 5, 55);
        // A fibril tail of 8 px going down from x = 20, and a side fiber of 20 px from x = 40.
        for y in 11..19 {
            skeleton.set(20, y, true);
            fiber.set(20, y, true);
        }
        for y in 11..31 {
            skeleton.set(40, y, true);
            for x in 38..=42 {
                fiber.set(x, y, true);
            }
        }
        let d = euclidean_distance(&fiber);
        let pruned = prune_spurs(&skeleton, &d, 1.5);
        assert_eq!(pruned.removed_spurs, 1);
        assert!(!pruned.skeleton.get(20, 15) && pruned.skeleton.get(20, 10));
        assert!(pruned.skeleton.get(40, 30));
        assert_eq!(pruned.graph.branches.len(), 3);
        // With a larger factor the side branch of 20 px (limit 1.5 * 7 = 10.5 before) goes too.
        let pruned = prune_spurs(&skeleton, &d, 3.5);
        assert_eq!(pruned.graph.branches.len(), 1);
        assert_eq!(pruned.graph.end_count(), 2);
    }

    #[test]
    fn pruning_iterates_through_nested_spurs() {
        // A tail that forks: the two prongs go first, then the stem that became a spur.
        let (fiber, mut skeleton) = bar(60, 40, 10, 4, 5, 55);
        let mut fiber = fiber;
        for y in 11..15 {
            skeleton.set(30, y, true);
        }
        for k in 1..4 {
            skeleton.set(30 - k, 14 + k, true);
            skeleton.set(30 + k, 14 + k, true);
        }
        for y in 5..20 {
            for x in 26..35 {
                fiber.set(x, y, true);
            }
        }
        let d = euclidean_distance(&fiber);
        let pruned = prune_spurs(&skeleton, &d, 1.5);
        assert_eq!(pruned.removed_spurs, 3);
        assert_eq!(pruned.graph.branches.len(), 1);
        let mut expected = Mask::new(60, 40);
        for x in 5..55 {
            expected.set(x, 10, true);
        }
        assert_eq!(pruned.skeleton, expected);
    }

    #[test]
    fn never_prunes_the_last_branch() {
        // A small plus whose four arms are all spurs of a wide blob: nothing goes.
        let skeleton = Mask::from_ascii(&[
            ".......", "...#...", "...#...", ".#####.", "...#...", "...#...", ".......",
        ]);
        let mut fiber = Mask::new(7, 7);
        for y in 1..6 {
            for x in 1..6 {
                fiber.set(x, y, true);
            }
        }
        let pruned = prune_spurs(&skeleton, &euclidean_distance(&fiber), 1.5);
        assert_eq!(pruned.removed_spurs, 0);
        assert_eq!(pruned.skeleton, skeleton);
    }

    #[test]
    fn forked_blunt_tip_loses_both_prongs() {
        // Thinning a square-ended bar gives a fork at the tip: both prongs are spurs.
        let (fiber, mut skeleton) = bar(40, 21, 10, 4, 2, 38);
        for x in 33..38 {
            skeleton.set(x, 10, false);
        }
        for k in 1..5 {
            skeleton.set(32 + k, 10 - k, true);
            skeleton.set(32 + k, 10 + k, true);
        }
        let pruned = prune_spurs(&skeleton, &euclidean_distance(&fiber), 1.5);
        assert_eq!(pruned.removed_spurs, 2);
        assert_eq!(pruned.graph.branches.len(), 1);
        assert_eq!(pruned.graph.branches[0].path.last(), Some(&[32, 10]));
    }

    /// A body 9 px wide along y = 20 from x = 5 to `body_to`, and a tail 2 px wide leaving it
    /// at `tail_from` at 45 degrees downwards for 18 px; the mask and its centreline.
    fn body_with_tail(body_to: usize, tail_from: usize) -> (Mask, Mask) {
        let mut fiber = Mask::new(100, 60);
        let mut skeleton = Mask::new(100, 60);
        for x in 5..=body_to {
            skeleton.set(x, 20, true);
            for y in 16..=24 {
                fiber.set(x, y, true);
            }
        }
        for k in 1..=18 {
            skeleton.set(tail_from + k, 20 + k, true);
            for dy in 0..2 {
                fiber.set(tail_from + k, 20 + k + dy, true);
            }
        }
        (fiber, skeleton)
    }

    #[test]
    fn tail_longer_than_the_stub_at_a_tip_is_the_one_that_goes() {
        // Body along y = 20 to x = 60, its stub on to x = 66 (6 px), and a tail of 18 px
        // leaving the junction at 45 degrees: the spur rule alone would keep the tail.
        let (fiber, skeleton) = body_with_tail(66, 60);
        let d = euclidean_distance(&fiber);
        let spurs_only = prune_spurs(&skeleton, &d, 1.5);
        assert!(spurs_only.skeleton.get(78, 38) && !spurs_only.skeleton.get(66, 20));
        let pruned = prune(&skeleton, &d, &GraphParams::default());
        assert!(!pruned.skeleton.get(78, 38), "the tail is gone");
        assert!(pruned.skeleton.get(66, 20), "the stub stays");
        assert_eq!(pruned.graph.branches.len(), 1);
    }

    #[test]
    fn a_thin_branch_as_long_as_the_shortest_fiber_is_not_a_fibril() {
        // A tail 2 px wide and 25 px long leaving the side of a body 9 px wide. Shorter than
        // the shortest fiber (40 px by default) it is a fibril; when fibers as short as 20 px
        // count, it is a thin fiber touching the body, and stays.
        let (fiber, skeleton) = body_with_tail(95, 50);
        let d = euclidean_distance(&fiber);
        let params = GraphParams {
            min_fiber_length_px: 20.0,
            ..GraphParams::default()
        };
        assert!(prune(&skeleton, &d, &params).skeleton.get(68, 38));
        assert!(!prune(&skeleton, &d, &GraphParams::default())
            .skeleton
            .get(68, 38));
    }

    #[test]
    fn a_straight_fibril_does_not_take_the_place_of_a_bent_tip() {
        // Body 9 px wide along y = 20 to x = 60; its tip bends 35 degrees down for 8 px, and a
        // fibril one pixel wide runs straight on for 20 px. The fibril continues the body more
        // straightly, but it is the tail: the bent stub is the fiber's end.
        let mut fiber = Mask::new(100, 60);
        let mut skeleton = Mask::new(100, 60);
        for x in 5..=60 {
            skeleton.set(x, 20, true);
            for y in 16..=24 {
                fiber.set(x, y, true);
            }
        }
        for k in 1..=8usize {
            let (x, y) = (60 + k, 20 + (k as f64 * 0.7).round() as usize);
            skeleton.set(x, y, true);
            for dy in 0..=8 {
                for dx in 0..=8 {
                    if (dx as f64 - 4.0).hypot(dy as f64 - 4.0) <= 4.0 {
                        fiber.set(x + dx - 4, y + dy - 4, true);
                    }
                }
            }
        }
        for x in 61..=80 {
            skeleton.set(x, 20, x > 62);
            fiber.set(x, 20, true);
        }
        let d = euclidean_distance(&fiber);
        let pruned = prune(&skeleton, &d, &GraphParams::default());
        assert!(!pruned.skeleton.get(80, 20), "the fibril is gone");
        assert!(pruned.skeleton.get(68, 26), "the stub stays");
        assert_eq!(pruned.graph.branches.len(), 1);
    }

    /// A fiber 11 px wide along y = 30 (x 10..110) crossed at x = 60 by one `half * 2 + 1` px
    /// wide that runs down to y = 100 and up to `arm_top`, with their centrelines.
    fn crossing(half: usize, arm_top: usize) -> (Mask, Mask) {
        let (mut fiber, mut skeleton) = bar(120, 110, 30, 5, 10, 110);
        for y in arm_top..=100 {
            skeleton.set(60, y, true);
            for x in 60 - half..=60 + half {
                fiber.set(x, y, true);
            }
        }
        (fiber, skeleton)
    }

    #[test]
    fn the_end_of_a_fiber_lying_across_another_is_no_spur() {
        // It sticks out 14 px past the crossing: under the spur limit (1.5 of the crossing's
        // 11 px) and thinner than a fibril of the component, yet as wide as the fiber it ends.
        let (fiber, skeleton) = crossing(2, 16);
        let pruned = prune(
            &skeleton,
            &euclidean_distance(&fiber),
            &GraphParams::default(),
        );
        assert!(pruned.skeleton.get(60, 16), "the end stays");
        assert_eq!(pruned.graph.end_count(), 4);
    }

    #[test]
    fn a_fibril_or_a_stub_past_a_crossing_goes() {
        let params = GraphParams::default();
        // The same 14 px, one pixel wide: a fibril, far thinner than the fiber it would carry on.
        let (mut fiber, skeleton) = crossing(2, 16);
        for y in 16..25 {
            for x in [58, 59, 61, 62] {
                fiber.set(x, y, false);
            }
        }
        let pruned = prune(&skeleton, &euclidean_distance(&fiber), &params);
        assert!(!pruned.skeleton.get(60, 16), "the fibril goes");
        // As wide as the fiber but only 8 px out of the crossing's centre: it does not get past
        // the fiber it would cross.
        let (fiber, skeleton) = crossing(2, 22);
        let pruned = prune(&skeleton, &euclidean_distance(&fiber), &params);
        assert!(!pruned.skeleton.get(60, 22), "the stub goes");
        assert_eq!(pruned.graph.end_count(), 3);
    }
}
