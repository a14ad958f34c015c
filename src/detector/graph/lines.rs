//! Line cutting: long structures narrower than any fiber (meniscus lines of water films, droplet
//! rims, scratches) are taken out of the mask, so that they neither join fibers into tangles nor
//! count as fibers; beyond the paper (issue 6, "Segmentation that holds up", after the paper's
//! hole filling of section 3.1).
//!
//! A wet sample is crossed by the edges of water films and droplets: dark lines a few
//! micrometres wide and as long as the frame, as dark as a fiber. Otsu's level keeps them, and
//! wherever one touches a fiber the two become one object. What no fiber has is a long stretch
//! narrower than the narrowest fiber: the mask is opened with a disk that the narrowest fiber
//! holds, and of what the opening takes away, the short pieces (a fiber's tapered tip, a
//! twisted ribbon's narrow stretch, the stub where a line meets a fiber) are given back and the
//! long ones are removed. Lines as wide as the thinnest fibers' masks are told from them by
//! where they go: such a line leaves a fiber at an angle and runs on to another or to the
//! border, while a thin fiber has a free end or goes on in the direction of the thicker mask.

use crate::detector::components::Moments;
use crate::detector::runs::{connected_runs, runs_in_row, set_runs, Connectivity, Run};
use crate::detector::Mask;

/// Length, in widths of the narrowest fiber, of the longest thin piece that is given back: a
/// tapered tip narrows below that width over a few widths of its fiber, and the faint tip of a
/// thin fiber, whose mask is narrower still, over a few more.
pub const LONGEST_THIN_PIECE_WIDTHS: f64 = 8.0;

/// Removes from `mask` every piece of it narrower than `min_width` pixels whose ellipse major
/// axis exceeds [`LONGEST_THIN_PIECE_WIDTHS`] times `min_width`. The pieces are what an opening
/// with a disk a pixel wider than `min_width` takes away, in 8-connected sets; a piece's width
/// is `4 m - 2` for the mean `m` of its pixels' distances to the background. Returns the number
/// of pixels removed; nothing is removed when `min_width` is under 2 pixels.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::lines::cut_thin_lines;
/// // A bar 7 px wide, crossed by a line 2 px wide that runs on far beyond it on both sides.
/// let mut mask = Mask::new(140, 60);
/// for y in 0..60 {
///     for x in 0..140 {
///         let bar = (60..67).contains(&x) && (5..55).contains(&y);
///         mask.set(x, y, bar || y == 30 || y == 31);
///     }
/// }
/// cut_thin_lines(&mut mask, 5.0);
/// assert!(mask.get(63, 20) && mask.get(63, 30)); // the bar stays, through the crossing
/// assert!(!mask.get(100, 30) && !mask.get(10, 31)); // the line is gone on both sides
/// ```
pub fn cut_thin_lines(mask: &mut Mask, min_width: f64) -> usize {
    cut_pieces(mask, min_width, Rule::Thin)
}

/// Removes from `mask` every piece of it narrower than `max_width` pixels, longer than
/// [`LONGEST_THIN_PIECE_WIDTHS`] times that, that leaves a fiber at an angle and runs on to
/// another fiber or to the border: the meniscus lines and droplet rims as wide as the thinnest
/// fibers' masks, which [`cut_thin_lines`] must leave. The pieces are found as there; the
/// thicker mask a piece joins is a knob where it is less than twice the opening's disk (the
/// blunt tip of a thin fiber, which ends there), and is crossed where its principal axis, within
/// [`JOIN_REACH_WIDTHS`] widths of the join, turns off the piece's by more than
/// [`MAX_JOIN_TURN_DEG`]. A piece is cut when it joins two places that are no knobs, or one and
/// the border, and is crossed at one of them: a fiber that narrows over a stretch goes on in its
/// own direction at both ends, and a thin fiber resting on another with its tip in the open, or
/// leaving the frame alone, has a free end. Returns the number of pixels removed.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::lines::{cut_joining_lines, cut_thin_lines};
/// // A bar 12 px wide, crossed square by a line 4 px wide that runs on to the border.
/// let mut mask = Mask::new(140, 60);
/// for y in 0..60 {
///     for x in 0..140 {
///         let bar = (60..72).contains(&x) && (5..55).contains(&y);
///         mask.set(x, y, bar || (28..32).contains(&y));
///     }
/// }
/// // As wide as a thin fiber's mask at a 3 px line width, so not a thin line.
/// assert_eq!(cut_thin_lines(&mut mask, 3.0), 0);
/// cut_joining_lines(&mut mask, 6.0);
/// assert!(mask.get(65, 20) && mask.get(65, 30)); // the bar stays, through the crossing
/// assert!(!mask.get(100, 30) && !mask.get(10, 29)); // the line is gone on both sides
/// ```
pub fn cut_joining_lines(mask: &mut Mask, max_width: f64) -> usize {
    cut_pieces(mask, max_width, Rule::Joining)
}

/// Which pieces [`cut_pieces`] removes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Rule {
    /// All but dead ends ([`cut_thin_lines`]).
    Thin,
    /// Those that join fibers at an angle ([`cut_joining_lines`]).
    Joining,
}

fn cut_pieces(mask: &mut Mask, min_width: f64, rule: Rule) -> usize {
    // NaN, like anything under 2 px, cuts nothing.
    if min_width.is_nan() || min_width < 2.0 {
        return 0;
    }
    let (w, h) = (mask.width, mask.height);
    // A run of w pixels has its middle (w + 1) / 2 from the nearest background centre. The
    // opening's disk reaches one pixel further, so that every run under `min_width` is taken
    // away whole, and the mean width below decides at finer than whole pixels.
    let radius = 0.5 * (min_width + 2.0);
    let mask_rows: Vec<Vec<(usize, usize)>> = (0..h).map(|y| row_runs(mask, y)).collect();
    let opened_rows = opened_runs(&mask_rows, w, radius);
    let mut thin = Mask::new(w, h);
    for (y, (mask_row, opened_row)) in mask_rows.iter().zip(&opened_rows).enumerate() {
        for (s, e) in subtract_runs(mask_row, opened_row) {
            thin.data[y * w + s..y * w + e].fill(true);
        }
    }
    let (runs, roots) = connected_runs(&thin, true, Connectivity::Eight);
    // Across a run w pixels wide the distances to the background climb from 1 to about w / 2
    // and back: their mean is w / 4 + 1/2 in any direction, a width finer than whole pixels.
    // A thin pixel has background nearer than `radius` (else the disk would fit about it), so
    // the nearest is found among the few offsets shorter than that.
    let offsets = disk_offsets(radius);
    let mut moments: Vec<Option<Moments>> = vec![None; runs.len()];
    let mut distance_sums = vec![0.0f64; runs.len()];
    for (run, &root) in runs.iter().zip(&roots) {
        moments[root]
            .get_or_insert_with(|| Moments::starting_at(run.start, run.y))
            .add_run(run.y, run.start, run.end);
        for x in run.start..run.end {
            let nearest = offsets.iter().find(|&&(dx, dy, _)| {
                let (nx, ny) = (x as isize + dx, run.y as isize + dy);
                nx >= 0
                    && ny >= 0
                    && (nx as usize) < w
                    && (ny as usize) < h
                    && !mask.data[ny as usize * w + nx as usize]
            });
            distance_sums[root] += nearest.map_or(radius, |&(_, _, d)| d);
        }
    }
    let joins = places_joined(mask, &thin, &runs, &roots);
    // The runs of each piece, for measuring its direction at its joins; only that rule reads
    // them.
    let mut piece_runs: Vec<Vec<Run>> = Vec::new();
    if rule == Rule::Joining {
        piece_runs = vec![Vec::new(); runs.len()];
        for (run, &root) in runs.iter().zip(&roots) {
            piece_runs[root].push(*run);
        }
    }
    let longest = LONGEST_THIN_PIECE_WIDTHS * min_width;
    let is_line: Vec<bool> = (0..runs.len())
        .map(|root| {
            let Some(info) = moments[root].map(|m| m.info(w, h)) else {
                return false;
            };
            let mean_width = 4.0 * distance_sums[root] / info.pixel_count as f64 - 2.0;
            // A line runs from the border to the border, or around a droplet, and where it
            // crosses a fiber each side joins the fiber and runs on; the faint tip of a thin
            // fiber, whose mask narrows under the line width, ends in the open.
            if info.major_axis_length <= longest || mean_width >= min_width {
                return false;
            }
            match rule {
                Rule::Thin => {
                    let dead_end = joins[root].len() == 1 && !info.touches_border;
                    !dead_end
                }
                Rule::Joining => {
                    let kinds: Vec<Join> = joins[root]
                        .iter()
                        .map(|&at| join_kind(mask, &thin, &piece_runs[root], at, min_width))
                        .filter(|&kind| kind != Join::Knob)
                        .collect();
                    (kinds.len() >= 2 || (kinds.len() == 1 && info.touches_border))
                        && kinds.contains(&Join::Crossed)
                }
            }
        })
        .collect();
    set_runs(mask, &runs, &roots, &is_line, false)
}

/// What a piece meets where it joins the thicker mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Join {
    /// A knob, too small to be a fiber: the blunt tip of a thin fiber.
    Knob,
    /// Thicker mask that goes on in the piece's direction: the same fiber, wider again.
    Continued,
    /// A fiber the piece meets at an angle, or mask with no direction.
    Crossed,
}

/// What the piece of `thin` made of `piece` meets where it joins the thicker mask at `at`.
fn join_kind(mask: &Mask, thin: &Mask, piece: &[Run], at: [f64; 2], min_width: f64) -> Join {
    let reach = JOIN_REACH_WIDTHS * min_width;
    let near = |x: usize, y: usize| (x as f64 - at[0]).hypot(y as f64 - at[1]) <= reach;
    let mut along = Moments::default();
    for run in piece {
        if (run.y as f64 - at[1]).abs() > reach {
            continue;
        }
        for x in (run.start..run.end).filter(|&x| near(x, run.y)) {
            along.add_run(run.y, x, x + 1);
        }
    }
    let mut body = Moments::default();
    let (x0, x1) = window(at[0], reach, mask.width);
    let (y0, y1) = window(at[1], reach, mask.height);
    for y in y0..y1 {
        for x in x0..x1 {
            let i = y * mask.width + x;
            if mask.data[i] && !thin.data[i] && near(x, y) {
                body.add_run(y, x, x + 1);
            }
        }
    }
    let knob = 2.0 * std::f64::consts::PI * (0.5 * (min_width + 2.0)).powi(2);
    if (body.pixel_count() as f64) < knob {
        return Join::Knob;
    }
    let continued = match (along.principal_axis(), body.principal_axis()) {
        (Some((a, _)), Some((b, elongation))) => {
            elongation >= MIN_BODY_ELONGATION
                && (a[0] * b[0] + a[1] * b[1]).abs() >= MAX_JOIN_TURN_DEG.to_radians().cos()
        }
        _ => false,
    };
    if continued {
        Join::Continued
    } else {
        Join::Crossed
    }
}

/// Distance from a join, in line widths, over which the piece's and the body's directions
/// there are measured.
pub const JOIN_REACH_WIDTHS: f64 = 3.0;
/// Ratio of the body's principal second moments above which it has a direction.
pub const MIN_BODY_ELONGATION: f64 = 2.0;
/// Largest angle between a piece and the body it joins for the two to be one fiber.
pub const MAX_JOIN_TURN_DEG: f64 = 30.0;

/// The pixel range `[c - reach, c + reach]` clamped to `0..len`.
fn window(c: f64, reach: f64, len: usize) -> (usize, usize) {
    let lo = (c - reach).floor().max(0.0) as usize;
    let hi = ((c + reach).ceil() + 1.0).clamp(0.0, len as f64) as usize;
    (lo.min(hi), hi)
}

/// For each piece of `thin` (by the root run `roots` gives its runs), the places where it joins
/// the rest of `mask` (8-connected sets of its pixels next to a mask pixel that is not thin), as
/// their centroids.
fn places_joined(mask: &Mask, thin: &Mask, runs: &[Run], roots: &[usize]) -> Vec<Vec<[f64; 2]>> {
    let (w, h) = (mask.width, mask.height);
    let mut contact = Mask::new(w, h);
    for run in runs {
        let y = run.y;
        for x in run.start..run.end {
            contact.data[y * w + x] = (y.saturating_sub(1)..(y + 2).min(h)).any(|ny| {
                (x.saturating_sub(1)..(x + 2).min(w)).any(|nx| {
                    let j = ny * w + nx;
                    mask.data[j] && !thin.data[j]
                })
            });
        }
    }
    let (places, place_roots) = connected_runs(&contact, true, Connectivity::Eight);
    // Index of the first thin run of each row: the thin run that holds a place's first run.
    let mut row_start = vec![runs.len(); h + 1];
    for (i, run) in runs.iter().enumerate().rev() {
        row_start[run.y] = i;
    }
    let mut place_moments = vec![Moments::default(); places.len()];
    for (place, &root) in places.iter().zip(&place_roots) {
        place_moments[root].add_run(place.y, place.start, place.end);
    }
    let mut joins = vec![Vec::new(); runs.len()];
    for (k, (place, &root)) in places.iter().zip(&place_roots).enumerate() {
        if root != k {
            continue;
        }
        let first = row_start[place.y];
        let holding = runs[first..]
            .iter()
            .take_while(|r| r.y == place.y)
            .position(|r| r.start <= place.start && place.start < r.end);
        if let (Some(i), Some(centroid)) = (holding, place_moments[k].centroid()) {
            joins[roots[first + i]].push(centroid);
        }
    }
    joins
}

/// The opening of `mask` by the disk of the pixel offsets shorter than `radius`: the union of
/// the disks that fit in it (pixels outside the image count as mask, as for a fiber that leaves
/// the frame). Erosion and dilation each take a row's runs of mask pixels, shrunk or grown by
/// the disk's half width at each row offset, so the cost follows the runs, not the pixels.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::lines::open_with_disk;
/// // A bar 5 px wide with a 2 px spur: the disk of radius 2.5 fits the bar, not the spur.
/// let mask = Mask::from_ascii(&[
///     "..........",
///     ".#####....",
///     ".#####....",
///     ".#######..",
///     ".#######..",
///     ".#####....",
///     "..........",
/// ]);
/// let thick = open_with_disk(&mask, 2.5);
/// assert!(thick.get(3, 3) && !thick.get(7, 3));
/// ```
pub fn open_with_disk(mask: &Mask, radius: f64) -> Mask {
    let rows: Vec<Vec<(usize, usize)>> = (0..mask.height).map(|y| row_runs(mask, y)).collect();
    let mut opened = Mask::new(mask.width, mask.height);
    for (y, row) in opened_runs(&rows, mask.width, radius).iter().enumerate() {
        for &(s, e) in row {
            opened.data[y * mask.width + s..y * mask.width + e].fill(true);
        }
    }
    opened
}

/// [`open_with_disk`] on the runs of each row of a mask `width` pixels wide: the opened runs of
/// each row, sorted and disjoint.
fn opened_runs(
    rows: &[Vec<(usize, usize)>],
    width: usize,
    radius: f64,
) -> Vec<Vec<(usize, usize)>> {
    let (w, h) = (width, rows.len());
    // Half width of the disk at each row offset 0..=reach.
    let reach = (radius.ceil() as usize).saturating_sub(1);
    let half_widths: Vec<usize> = (0..=reach)
        .map(|dy| {
            let rest = radius * radius - (dy * dy) as f64;
            // The largest dx with dx² < rest.
            let mut dx = rest.max(0.0).sqrt().ceil() as usize;
            while dx > 0 && (dx * dx) as f64 >= rest {
                dx -= 1;
            }
            dx
        })
        .collect();
    // The rows y - dy and y + dy that lie in the image (one row for dy = 0).
    let rows_at = move |y: usize, dy: usize| {
        let below = (dy > 0 && y + dy < h).then_some(y + dy);
        y.checked_sub(dy).into_iter().chain(below)
    };
    // Erosion: a pixel is core when every row of the disk about it lies in a run; beyond the
    // image edges there is no constraint.
    let core: Vec<Vec<(usize, usize)>> = (0..h)
        .map(|y| {
            let mut core = vec![(0, w)];
            for (dy, &half) in half_widths.iter().enumerate() {
                for ny in rows_at(y, dy) {
                    let shrunk: Vec<(usize, usize)> = rows[ny]
                        .iter()
                        .map(|&(s, e)| {
                            let s = if s == 0 { 0 } else { s + half };
                            let e = if e == w { w } else { e.saturating_sub(half) };
                            (s, e)
                        })
                        .filter(|&(s, e)| s < e)
                        .collect();
                    core = intersect_runs(&core, &shrunk);
                    if core.is_empty() {
                        return core;
                    }
                }
            }
            core
        })
        .collect();
    // Dilation of the core by the same disk.
    (0..h)
        .map(|y| {
            let mut grown: Vec<(usize, usize)> = half_widths
                .iter()
                .enumerate()
                .flat_map(|(dy, &half)| rows_at(y, dy).map(move |ny| (ny, half)))
                .flat_map(|(ny, half)| {
                    core[ny]
                        .iter()
                        .map(move |&(s, e)| (s.saturating_sub(half), (e + half).min(w)))
                })
                .collect();
            grown.sort_unstable();
            let mut merged: Vec<(usize, usize)> = Vec::with_capacity(grown.len());
            for (s, e) in grown {
                match merged.last_mut() {
                    Some(last) if s <= last.1 => last.1 = last.1.max(e),
                    _ => merged.push((s, e)),
                }
            }
            merged
        })
        .collect()
}

/// The columns of the runs `a` outside the runs `b`, both sorted and disjoint.
fn subtract_runs(a: &[(usize, usize)], b: &[(usize, usize)]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut j = 0;
    for &(s, e) in a {
        while j < b.len() && b[j].1 <= s {
            j += 1;
        }
        let mut from = s;
        let mut k = j;
        while k < b.len() && b[k].0 < e {
            if b[k].0 > from {
                out.push((from, b[k].0));
            }
            from = from.max(b[k].1);
            k += 1;
        }
        if from < e {
            out.push((from, e));
        }
    }
    out
}

/// The runs of mask pixels in row `y`, as `(start, end)` column ranges.
fn row_runs(mask: &Mask, y: usize) -> Vec<(usize, usize)> {
    runs_in_row(&mask.data[y * mask.width..(y + 1) * mask.width], true).collect()
}

/// The columns two sorted lists of disjoint runs share.
fn intersect_runs(a: &[(usize, usize)], b: &[(usize, usize)]) -> Vec<(usize, usize)> {
    let (mut i, mut j) = (0, 0);
    let mut out = Vec::new();
    while i < a.len() && j < b.len() {
        let (s, e) = (a[i].0.max(b[j].0), a[i].1.min(b[j].1));
        if s < e {
            out.push((s, e));
        }
        if a[i].1 < b[j].1 {
            i += 1;
        } else {
            j += 1;
        }
    }
    out
}

/// The pixel offsets `(dx, dy)` shorter than `radius`, with their lengths, nearest first.
fn disk_offsets(radius: f64) -> Vec<(isize, isize, f64)> {
    let reach = radius.ceil() as isize;
    let mut offsets: Vec<(isize, isize, f64)> = (-reach..=reach)
        .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
        .map(|(dx, dy)| (dx, dy, ((dx * dx + dy * dy) as f64).sqrt()))
        .filter(|&(_, _, d)| d > 0.0 && d < radius)
        .collect();
    offsets.sort_by(|a, b| a.2.total_cmp(&b.2));
    offsets
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The cases of `tests/oracle/fixtures/graph_lines.json` under `key`, with their masks.
    pub(crate) fn oracle_cases(key: &str) -> Vec<(serde_json::Value, Mask)> {
        let fixtures: serde_json::Value = serde_json::from_str(include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/oracle/fixtures/graph_lines.json"
        )))
        .expect("fixture file is JSON");
        fixtures[key]
            .as_array()
            .expect("cases")
            .iter()
            .map(|case| {
                let mask = ascii_mask(&case["rows"]);
                (case.clone(), mask)
            })
            .collect()
    }

    pub(crate) fn ascii_mask(rows: &serde_json::Value) -> Mask {
        let rows: Vec<&str> = rows
            .as_array()
            .expect("rows")
            .iter()
            .map(|r| r.as_str().expect("row"))
            .collect();
        Mask::from_ascii(&rows)
    }

    #[test]
    fn opening_matches_scipy_erosion_and_dilation_with_a_disk() {
        let cases = oracle_cases("openings");
        assert!(cases.len() >= 16);
        for (case, mask) in cases {
            let radius = case["radius"].as_f64().expect("radius");
            let opened = open_with_disk(&mask, radius);
            assert_eq!(
                opened,
                ascii_mask(&case["opened"]),
                "{} at radius {radius}",
                case["name"]
            );
        }
    }

    /// A mask 120 px wide: a bar 9 px wide and 60 long at x = 5, with, from its right edge, a
    /// line `line_width` wide and `line_length` long, and a second bar like the first where the
    /// line ends if `second_bar`.
    fn bar_with_line(line_width: usize, line_length: usize, second_bar: bool) -> Mask {
        let mut mask = Mask::new(120, 70);
        let line_end = (14 + line_length).min(120);
        for y in 5..65 {
            for x in (5..14).chain(if second_bar {
                line_end..line_end + 9
            } else {
                0..0
            }) {
                mask.set(x, y, true);
            }
        }
        for y in 30..30 + line_width {
            for x in 14..line_end {
                mask.set(x, y, true);
            }
        }
        mask
    }

    #[test]
    fn cuts_a_thin_line_that_runs_to_the_border() {
        let mut mask = bar_with_line(3, 106, false);
        let bar = bar_with_line(3, 0, false);
        assert!(cut_thin_lines(&mut mask, 5.0) >= 3 * 105);
        // The bar stays whole; of the line only the column next to it, where the bar's disks
        // reach, is left.
        let lost = (0..mask.data.len()).filter(|&i| bar.data[i] && !mask.data[i]);
        assert_eq!(lost.count(), 0);
        let left: Vec<usize> = (0..mask.data.len())
            .filter(|&i| mask.data[i] && !bar.data[i])
            .map(|i| i % mask.width)
            .collect();
        assert!(left.iter().all(|&x| x == 14), "{left:?}");
        // Without a usable width nothing is cut.
        let mut unscaled = bar_with_line(3, 106, false);
        assert_eq!(cut_thin_lines(&mut unscaled, 0.0), 0);
    }

    #[test]
    fn cuts_a_long_thin_bridge_and_keeps_a_short_one() {
        // Between two bars: 60 px is over 8 widths of 5 px, 15 px is not.
        let mut long = bar_with_line(3, 60, true);
        assert!(cut_thin_lines(&mut long, 5.0) >= 3 * 58);
        assert!(!long.get(44, 31));
        let mut short = bar_with_line(3, 15, true);
        assert_eq!(cut_thin_lines(&mut short, 5.0), 0);
    }

    #[test]
    fn keeps_a_thin_end_in_the_open_and_a_wide_arm() {
        // A faint tip: the mask of a thin fiber narrows under the line width and ends in the
        // open, where no line ends.
        let mut tip = bar_with_line(3, 80, false);
        assert_eq!(cut_thin_lines(&mut tip, 5.0), 0);
        // An arm 6 px wide is as wide as a fiber at that limit, though it runs to the border.
        let mut arm = bar_with_line(6, 106, false);
        assert_eq!(cut_thin_lines(&mut arm, 5.0), 0);
    }

    #[test]
    fn keeps_a_stretch_one_pixel_narrower_than_the_limit_takes() {
        // A fiber whose mask is 4 px wide for most of its length and 5 px elsewhere measures
        // at least 4 px by the mean distance: at a 4 px limit it stays, though the opening's
        // disk fits only the 5 px stretches.
        let mut mask = Mask::new(120, 20);
        for x in 5..115 {
            let rows = if x % 10 < 3 { 7..12 } else { 7..11 };
            for y in rows {
                mask.set(x, y, true);
            }
        }
        let before = mask.clone();
        assert_eq!(cut_thin_lines(&mut mask, 4.0), 0);
        assert_eq!(mask, before);
    }
    #[test]
    fn cuts_a_line_as_wide_as_a_thin_fiber_that_joins_fibers_at_an_angle() {
        // A line 4 px wide: at a 3 px line width no thin line, but at a 6 px joining width it
        // leaves the bar square and runs to the border, or on to a second bar.
        for second_bar in [false, true] {
            let length = if second_bar { 60 } else { 106 };
            let mut mask = bar_with_line(4, length, second_bar);
            assert_eq!(cut_thin_lines(&mut mask, 3.0), 0);
            assert!(cut_joining_lines(&mut mask, 6.0) >= 4 * (length - 2));
            assert!(
                !mask.get(44, 31) && mask.get(9, 31),
                "second bar {second_bar}"
            );
        }
        let mut unscaled = bar_with_line(4, 106, false);
        assert_eq!(cut_joining_lines(&mut unscaled, 0.0), 0);
    }

    #[test]
    fn keeps_a_joining_stretch_with_a_free_end_or_a_knob() {
        // A thin fiber resting on the bar with its tip in the open.
        let mut tip = bar_with_line(4, 80, false);
        assert_eq!(cut_joining_lines(&mut tip, 6.0), 0);
        // The same with a blunt tip a little wider than itself.
        let mut knob = bar_with_line(4, 80, false);
        for y in 29..36 {
            for x in 94..101 {
                knob.set(x, y, true);
            }
        }
        let before = knob.clone();
        assert_eq!(cut_joining_lines(&mut knob, 6.0), 0);
        assert_eq!(knob, before);
        // A thin fiber alone, leaving the frame.
        let mut alone = Mask::new(120, 20);
        for x in 30..120 {
            for y in 8..12 {
                alone.set(x, y, true);
            }
        }
        assert_eq!(cut_joining_lines(&mut alone, 6.0), 0);
    }

    #[test]
    fn keeps_a_fiber_that_narrows_over_a_stretch_and_widens_again() {
        // 10 px wide, 4 px over 60 px, 10 px again: the thick parts go on in the stretch's
        // direction at both ends.
        let mut mask = Mask::new(140, 30);
        for x in 5..135 {
            let rows = if (40..100).contains(&x) {
                13..17
            } else {
                10..20
            };
            for y in rows {
                mask.set(x, y, true);
            }
        }
        let before = mask.clone();
        assert_eq!(cut_joining_lines(&mut mask, 6.0), 0);
        assert_eq!(mask, before);
    }
}
