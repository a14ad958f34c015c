//! Scores detected fiber ends against ground truth: recall, precision and
//! localisation error, per image and summed over a scenario.
//!
//! A detected end matches a true end when it lies within `max(10 px, width of
//! that fiber)` of it. Matching is one-to-one and greedy by distance: all
//! admissible (true, detected) pairs are taken shortest first, ties broken by
//! true-end index, then detected-end index, so the result is deterministic.
//! Ends are matched across the whole image, not fiber by fiber, so the scorer
//! needs nothing from a detector but the list of ends it reports per fiber.
//!
//! ```
//! use fiber_ends::synth::score::ScenarioScore;
//! use fiber_ends::synth::score::score_ends;
//! // One true fiber from (10, 10) to (100, 10), 8 px wide; a detection 3 px off at one end.
//! let truth = [([10.0, 10.0], 10.0), ([100.0, 10.0], 10.0)];
//! let image = score_ends(&truth, &[vec![[13.0, 10.0], [100.0, 10.0]]]);
//! let total = ScenarioScore::from_images("example", &[image]);
//! assert_eq!(total.recall, Some(1.0));
//! assert_eq!(total.precision, Some(1.0));
//! assert_eq!(total.p95_error_px.map(|e| e <= 3.0), Some(true));
//! ```

use crate::detector::{Fiber, FiberFlag};
use serde::{Deserialize, Serialize};

use super::truth::ImageTruth;

/// The outcome for one image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageScore {
    pub true_ends: usize,
    pub detected_ends: usize,
    /// Matched pairs: (true end index, detected end index, distance in px).
    pub matches: Vec<(usize, usize, f64)>,
    /// Width of the fiber of each true end, px, when known (empty from [`score_ends`]).
    #[serde(default)]
    pub true_widths: Vec<f64>,
}

impl ImageScore {
    pub fn matched(&self) -> usize {
        self.matches.len()
    }
}

/// Scores the ends of `detected` fibers against an image's ground truth.
pub fn score_image(truth: &ImageTruth, detected: &[Vec<[f64; 2]>]) -> ImageScore {
    ImageScore {
        true_widths: truth
            .fibers
            .iter()
            .flat_map(|f| [f.width_px, f.width_px])
            .collect(),
        ..score_ends(&truth.ends_with_tolerance(), detected)
    }
}

/// Scores detected fibers' ends against true ends given with their tolerance (px).
pub fn score_ends(truth: &[([f64; 2], f64)], detected: &[Vec<[f64; 2]>]) -> ImageScore {
    let ends: Vec<[f64; 2]> = detected.iter().flatten().copied().collect();
    let mut pairs = Vec::new();
    for (t, &(p, tolerance)) in truth.iter().enumerate() {
        for (d, q) in ends.iter().enumerate() {
            let dist = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            // NaN distances fail this test and never match.
            if dist <= tolerance {
                pairs.push((t, d, dist));
            }
        }
    }
    pairs.sort_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)).then(a.1.cmp(&b.1)));
    let mut true_used = vec![false; truth.len()];
    let mut det_used = vec![false; ends.len()];
    let mut matches = Vec::new();
    for (t, d, dist) in pairs {
        if !true_used[t] && !det_used[d] {
            true_used[t] = true;
            det_used[d] = true;
            matches.push((t, d, dist));
        }
    }
    matches.sort_by_key(|m| m.0);
    ImageScore {
        true_ends: truth.len(),
        detected_ends: ends.len(),
        matches,
        true_widths: Vec::new(),
    }
}

/// Totals over the images of one scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioScore {
    pub scenario: String,
    pub images: usize,
    pub true_ends: usize,
    pub detected_ends: usize,
    pub matched: usize,
    /// Matched true ends / true ends; `None` without true ends.
    pub recall: Option<f64>,
    /// Matched detected ends / detected ends; `None` without detections.
    pub precision: Option<f64>,
    /// Median distance of matched ends, px; `None` without matches.
    pub median_error_px: Option<f64>,
    /// 95th percentile (linear interpolation between ranks) of matched distances, px.
    pub p95_error_px: Option<f64>,
    /// 95th percentile of matched distances in widths of the end's fiber (the issue's criterion
    /// is half a width); `None` without matches of known width.
    pub p95_error_widths: Option<f64>,
}

impl ScenarioScore {
    pub fn from_images(scenario: &str, images: &[ImageScore]) -> ScenarioScore {
        let true_ends: usize = images.iter().map(|i| i.true_ends).sum();
        let detected_ends: usize = images.iter().map(|i| i.detected_ends).sum();
        let mut errors: Vec<f64> = images
            .iter()
            .flat_map(|i| i.matches.iter().map(|m| m.2))
            .collect();
        errors.sort_by(f64::total_cmp);
        let mut relative: Vec<f64> = images
            .iter()
            .flat_map(|i| {
                i.matches.iter().filter_map(|&(t, _, d)| {
                    i.true_widths.get(t).filter(|w| **w > 0.0).map(|w| d / w)
                })
            })
            .collect();
        relative.sort_by(f64::total_cmp);
        let matched = errors.len();
        let ratio = |num: usize, den: usize| (den > 0).then(|| num as f64 / den as f64);
        ScenarioScore {
            scenario: scenario.to_string(),
            images: images.len(),
            true_ends,
            detected_ends,
            matched,
            recall: ratio(matched, true_ends),
            precision: ratio(matched, detected_ends),
            median_error_px: percentile(&errors, 0.5),
            p95_error_px: percentile(&errors, 0.95),
            p95_error_widths: percentile(&relative, 0.95),
        }
    }
}

/// Groups image scores by their scenario name: the seven scenarios in their
/// usual order first, then any other names alphabetically.
pub fn by_scenario<'a>(
    images: impl IntoIterator<Item = (&'a str, ImageScore)>,
) -> Vec<ScenarioScore> {
    let mut groups: std::collections::BTreeMap<(usize, String), Vec<ImageScore>> =
        std::collections::BTreeMap::new();
    for (name, score) in images {
        let order = super::Scenario::ALL
            .iter()
            .position(|s| s.name() == name)
            .unwrap_or(usize::MAX);
        groups
            .entry((order, name.to_string()))
            .or_default()
            .push(score);
    }
    groups
        .into_iter()
        .map(|((_, name), scores)| ScenarioScore::from_images(&name, &scores))
        .collect()
}

/// Percentile `q` in [0, 1] of sorted values, interpolating linearly between
/// ranks (NumPy's default method).
pub fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

/// A markdown table, one row per scenario.
pub fn markdown_table(scores: &[ScenarioScore]) -> String {
    let pct = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.1} %", 100.0 * v));
    let px = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
    let mut out = String::from(
        "| scenario | recall | precision | median error (px) | p95 error (px) | p95 error (widths) | images | true ends | detected ends |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for s in scores {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            s.scenario,
            pct(s.recall),
            pct(s.precision),
            px(s.median_error_px),
            px(s.p95_error_px),
            px(s.p95_error_widths),
            s.images,
            s.true_ends,
            s.detected_ends
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::truth::FiberTruth;

    fn fiber(id: u32, a: [f64; 2], b: [f64; 2], width: f64) -> FiberTruth {
        FiberTruth {
            id,
            ends_px: [a, b],
            end_at_border: [false, false],
            width_px: width,
            length_px: ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt(),
            touches_border: false,
            crosses_other: Vec::new(),
            centreline_px: vec![a, b],
        }
    }

    pub(super) fn truth(fibers: Vec<FiberTruth>) -> ImageTruth {
        ImageTruth {
            scenario: "test".into(),
            seed: 0,
            index: 0,
            width: 400,
            height: 300,
            bit_depth: 8,
            um_per_px: 3.0,
            fibers_dark: true,
            illumination_depth: 0.0,
            fibers,
            debris: Vec::new(),
        }
    }

    fn two_fibers() -> ImageTruth {
        truth(vec![
            fiber(0, [20.0, 20.0], [200.0, 40.0], 8.0),
            fiber(1, [50.0, 250.0], [350.0, 200.0], 20.0),
        ])
    }

    #[test]
    fn errors_in_widths_divide_by_each_ends_own_fiber() {
        // 4 px off on the 8 px fiber (half a width), 4 px off on the 20 px one (a fifth).
        let t = two_fibers();
        let det = vec![
            vec![[24.0, 20.0], [200.0, 40.0]],
            vec![[50.0, 254.0], [350.0, 200.0]],
        ];
        let s = ScenarioScore::from_images("test", &[score_image(&t, &det)]);
        let widths = s.p95_error_widths.unwrap();
        // Sorted relative errors 0, 0, 0.2, 0.5: the 95th percentile is 0.2 + 0.85 * 0.3.
        assert!((widths - 0.455).abs() < 1e-9, "{widths}");
        // Without widths (score_ends alone) there is no relative figure.
        let bare = score_ends(&t.ends_with_tolerance(), &det);
        assert_eq!(
            ScenarioScore::from_images("t", &[bare]).p95_error_widths,
            None
        );
    }

    #[test]
    fn perfect_detections_score_one_and_zero_error() {
        let t = two_fibers();
        let det: Vec<Vec<[f64; 2]>> = t.fibers.iter().map(|f| f.ends_px.to_vec()).collect();
        let s = ScenarioScore::from_images("test", &[score_image(&t, &det)]);
        assert_eq!((s.recall, s.precision), (Some(1.0), Some(1.0)));
        assert_eq!((s.median_error_px, s.p95_error_px), (Some(0.0), Some(0.0)));
        assert_eq!((s.true_ends, s.detected_ends, s.matched), (4, 4, 4));
    }

    #[test]
    fn a_missed_end_lowers_recall_only() {
        let t = two_fibers();
        let det = vec![vec![[20.0, 20.0], [200.0, 40.0]], vec![[50.0, 250.0]]];
        let s = ScenarioScore::from_images("test", &[score_image(&t, &det)]);
        assert_eq!(s.recall, Some(0.75));
        assert_eq!(s.precision, Some(1.0));
    }

    #[test]
    fn a_false_end_lowers_precision_only() {
        let t = two_fibers();
        let mut det: Vec<Vec<[f64; 2]>> = t.fibers.iter().map(|f| f.ends_px.to_vec()).collect();
        det.push(vec![[300.0, 30.0]]);
        let s = ScenarioScore::from_images("test", &[score_image(&t, &det)]);
        assert_eq!(s.recall, Some(1.0));
        assert_eq!(s.precision, Some(0.8));
    }

    #[test]
    fn tolerance_is_ten_px_or_the_fiber_width_whichever_is_larger() {
        let t = two_fibers();
        // Fiber 0 is 8 px wide: tolerance 10 px. Exactly 10 px off matches, 10.01 does not.
        let at_edge = score_image(&t, &[vec![[30.0, 20.0]]]);
        assert_eq!(at_edge.matched(), 1);
        assert!((at_edge.matches[0].2 - 10.0).abs() < 1e-12);
        let beyond = score_image(&t, &[vec![[30.01, 20.0]]]);
        assert_eq!(beyond.matched(), 0);
        // Fiber 1 is 20 px wide: 19 px off still matches.
        let wide = score_image(&t, &[vec![[50.0, 231.0]]]);
        assert_eq!(wide.matched(), 1);
        let too_far = score_image(&t, &[vec![[50.0, 229.0]]]);
        assert_eq!(too_far.matched(), 0);
    }

    #[test]
    fn matching_is_one_to_one_and_prefers_the_closest_pair() {
        // Two detections near one true end: only the closer one matches.
        let t = truth(vec![fiber(0, [100.0, 100.0], [300.0, 100.0], 10.0)]);
        let s = score_image(&t, &[vec![[104.0, 100.0], [101.0, 100.0]]]);
        assert_eq!(s.matched(), 1);
        assert_eq!(s.matches[0], (0, 1, 1.0));
        // Greedy by distance: a detection between two close true ends goes to the nearer.
        let t = truth(vec![
            fiber(0, [100.0, 100.0], [300.0, 100.0], 10.0),
            fiber(1, [108.0, 100.0], [108.0, 280.0], 10.0),
        ]);
        let s = score_image(&t, &[vec![[105.0, 100.0], [99.0, 100.0]]]);
        assert_eq!(s.matched(), 2);
        assert_eq!(s.matches, vec![(0, 1, 1.0), (2, 0, 3.0)]);
    }

    #[test]
    fn nan_detections_never_match() {
        let t = two_fibers();
        let s = score_image(&t, &[vec![[f64::NAN, 20.0]]]);
        assert_eq!((s.matched(), s.detected_ends), (0, 1));
    }

    #[test]
    fn scenario_totals_pool_images_and_handle_empty_sets() {
        let t = two_fibers();
        let perfect: Vec<Vec<[f64; 2]>> = t.fibers.iter().map(|f| f.ends_px.to_vec()).collect();
        let a = score_image(&t, &perfect);
        let b = score_image(&t, &[]);
        let s = ScenarioScore::from_images("test", &[a, b]);
        assert_eq!(
            (s.images, s.true_ends, s.detected_ends, s.matched),
            (2, 8, 4, 4)
        );
        assert_eq!((s.recall, s.precision), (Some(0.5), Some(1.0)));
        let none = ScenarioScore::from_images("test", &[]);
        assert_eq!(
            (none.recall, none.precision, none.median_error_px),
            (None, None, None)
        );
    }

    #[test]
    fn scores_group_by_scenario_in_the_usual_order() {
        let t = two_fibers();
        let s = |n| score_image(&t, &vec![Vec::new(); n]);
        let groups = by_scenario([
            ("wet", s(0)),
            ("zzz", s(0)),
            ("dry_straight", s(0)),
            ("wet", s(0)),
        ]);
        let names: Vec<&str> = groups.iter().map(|g| g.scenario.as_str()).collect();
        assert_eq!(names, ["dry_straight", "wet", "zzz"]);
        assert_eq!(groups[1].images, 2);
    }

    #[test]
    fn percentile_interpolates_between_ranks() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 0.5), Some(3.0));
        assert_eq!(percentile(&v, 0.95), Some(4.8));
        assert_eq!(percentile(&[7.0], 0.95), Some(7.0));
        assert_eq!(percentile(&[], 0.5), None);
    }

    #[test]
    fn markdown_table_has_a_row_per_scenario() {
        let t = two_fibers();
        let s = ScenarioScore::from_images("wet", &[score_image(&t, &[])]);
        let table = markdown_table(&[s]);
        assert!(
            table.contains("| wet | 0.0 % | - | - | - | - | 1 | 4 | 0 |"),
            "{table}"
        );
    }
}

/// How well a detection's flags agree with the ground truth: entanglement and border ends.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FlagCounts {
    /// Images with at least one crossing or touching pair of fibers.
    pub images_with_crossings: usize,
    /// Of those, images where at least one detected fiber is flagged `entangled`.
    pub images_flagged_entangled: usize,
    /// True fibers crossing no other whose first end was found.
    pub isolated_fibers: usize,
    /// Of those, the ones whose detected fiber is flagged `entangled`.
    pub isolated_flagged_entangled: usize,
    /// Found true ends where the fiber is cut by the image border.
    pub border_ends: usize,
    /// Of those, the ones the detection marks as border ends.
    pub border_ends_marked: usize,
    /// Found true ends that are real fiber ends.
    pub fiber_ends: usize,
    /// Of those, the ones wrongly marked as border ends.
    pub fiber_ends_marked_border: usize,
}

impl FlagCounts {
    /// Counts for one image: `fibers` is the detection, `score` its end matching
    /// ([`score_image`] of the same fibers' ends, in the same order).
    pub fn of_image(truth: &ImageTruth, fibers: &[Fiber], score: &ImageScore) -> FlagCounts {
        let owner: Vec<(usize, usize)> = fibers
            .iter()
            .enumerate()
            .flat_map(|(f, fiber)| (0..fiber.endpoints_px.len()).map(move |k| (f, k)))
            .collect();
        let entangled = |f: &Fiber| f.flags.contains(&FiberFlag::Entangled);
        let mut counts = FlagCounts::default();
        if truth.fibers.iter().any(|f| !f.crosses_other.is_empty()) {
            counts.images_with_crossings = 1;
            counts.images_flagged_entangled = usize::from(fibers.iter().any(entangled));
        }
        for &(t, d, _) in &score.matches {
            let (Some(true_fiber), Some(&(f, k))) = (truth.fibers.get(t / 2), owner.get(d)) else {
                continue;
            };
            let fiber = &fibers[f];
            if t % 2 == 0 && true_fiber.crosses_other.is_empty() {
                counts.isolated_fibers += 1;
                counts.isolated_flagged_entangled += usize::from(entangled(fiber));
            }
            let marked = fiber.border_ends.is_some_and(|b| b.get(k) == Some(&true));
            if true_fiber.end_at_border[t % 2] {
                counts.border_ends += 1;
                counts.border_ends_marked += usize::from(marked);
            } else {
                counts.fiber_ends += 1;
                counts.fiber_ends_marked_border += usize::from(marked);
            }
        }
        counts
    }

    pub fn add(&mut self, other: &FlagCounts) {
        self.images_with_crossings += other.images_with_crossings;
        self.images_flagged_entangled += other.images_flagged_entangled;
        self.isolated_fibers += other.isolated_fibers;
        self.isolated_flagged_entangled += other.isolated_flagged_entangled;
        self.border_ends += other.border_ends;
        self.border_ends_marked += other.border_ends_marked;
        self.fiber_ends += other.fiber_ends;
        self.fiber_ends_marked_border += other.fiber_ends_marked_border;
    }

    /// A markdown table of the counts with their rates.
    pub fn markdown(&self) -> String {
        let rate = |n: usize, of: usize| {
            if of == 0 {
                "-".to_string()
            } else {
                format!("{:.1} %", 100.0 * n as f64 / of as f64)
            }
        };
        format!(
            "| flag check | count | rate |\n|---|---:|---:|\n\
             | images with crossings flagged entangled | {} of {} | {} |\n\
             | isolated fibers flagged entangled | {} of {} | {} |\n\
             | border ends marked | {} of {} | {} |\n\
             | real ends marked as border ends | {} of {} | {} |\n",
            self.images_flagged_entangled,
            self.images_with_crossings,
            rate(self.images_flagged_entangled, self.images_with_crossings),
            self.isolated_flagged_entangled,
            self.isolated_fibers,
            rate(self.isolated_flagged_entangled, self.isolated_fibers),
            self.border_ends_marked,
            self.border_ends,
            rate(self.border_ends_marked, self.border_ends),
            self.fiber_ends_marked_border,
            self.fiber_ends,
            rate(self.fiber_ends_marked_border, self.fiber_ends),
        )
    }
}

#[cfg(test)]
mod flag_tests {
    use super::*;
    use crate::synth::truth::FiberTruth;

    fn truth_fiber(ends: [[f64; 2]; 2], end_at_border: [bool; 2], crosses: Vec<u32>) -> FiberTruth {
        FiberTruth {
            id: 0,
            ends_px: ends,
            end_at_border,
            width_px: 8.0,
            length_px: 100.0,
            touches_border: end_at_border.contains(&true),
            crosses_other: crosses,
            centreline_px: ends.to_vec(),
        }
    }

    fn detected(ends: [[f64; 2]; 2], border_ends: [bool; 2], flags: Vec<FiberFlag>) -> Fiber {
        Fiber {
            endpoints_px: ends.to_vec(),
            border_ends: Some(border_ends),
            flags,
            ..Fiber::default()
        }
    }

    #[test]
    fn counts_entanglement_and_border_end_agreement() {
        let truth = super::tests::truth(vec![
            // Isolated, cut by the left border.
            truth_fiber([[0.0, 50.0], [150.0, 50.0]], [true, false], vec![]),
            // A crossing pair.
            truth_fiber([[200.0, 100.0], [380.0, 280.0]], [false, false], vec![2]),
            truth_fiber([[200.0, 280.0], [380.0, 100.0]], [false, false], vec![1]),
        ]);
        let fibers = vec![
            // Both ends found; the cut end marked, but the real end wrongly too; flagged entangled.
            detected(
                [[1.0, 50.0], [149.0, 51.0]],
                [true, true],
                vec![FiberFlag::Entangled],
            ),
            detected([[201.0, 101.0], [379.0, 279.0]], [false, false], vec![]),
        ];
        let ends: Vec<Vec<[f64; 2]>> = fibers.iter().map(|f| f.endpoints_px.clone()).collect();
        let score = score_image(&truth, &ends);
        let counts = FlagCounts::of_image(&truth, &fibers, &score);
        assert_eq!(counts.images_with_crossings, 1);
        assert_eq!(counts.images_flagged_entangled, 1);
        assert_eq!(
            (counts.isolated_fibers, counts.isolated_flagged_entangled),
            (1, 1)
        );
        assert_eq!((counts.border_ends, counts.border_ends_marked), (1, 1));
        assert_eq!((counts.fiber_ends, counts.fiber_ends_marked_border), (3, 1));
        let mut total = FlagCounts::default();
        total.add(&counts);
        total.add(&counts);
        assert_eq!(total.fiber_ends, 6);
        assert!(total
            .markdown()
            .contains("| border ends marked | 2 of 2 | 100.0 % |"));
    }
}
