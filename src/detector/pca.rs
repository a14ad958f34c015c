//! The paper's end rule: the extreme endpoint candidates along the skeleton's first principal axis (paper sections 3.3 and 3.4).
//!
//! The paper runs MATLAB `princomp` on the skeleton pixel coordinates,
//! plots the endpoint candidates in the plane of the eigenvectors and keeps
//! the leftmost and the rightmost one, then inverts the PCA to get image
//! coordinates back. Inverting the PCA of a candidate gives the candidate
//! pixel itself, so the chosen ends are returned as those pixels; the
//! inversion is still available ([`PrincipalAxes::to_image`]) and tested.
//!
//! Deterministic choices where `princomp` leaves room:
//! - Axes follow `princomp`'s sign convention: the component of largest
//!   magnitude is positive; at exactly 45 degrees the x component is.
//! - When the two variances are exactly equal (a single pixel, a symmetric
//!   cross, a 2x2 square) every direction is principal; the x axis is taken.
//!   The test is exact: the covariance is accumulated in integers.
//! - Candidates whose projections differ by at most [`TIE_TOLERANCE_PX`]
//!   are tied. At the low end the tie goes to the candidate first in raster
//!   order (y, then x), at the high end to the one last in raster order, so
//!   two distinct candidates always give two distinct ends.

/// Projections closer than this (pixels) count as equal, so that rounding
/// in the eigenvector never decides between two candidates.
pub const TIE_TOLERANCE_PX: f64 = 1e-9;

/// The principal axes of a set of pixel coordinates, as MATLAB `princomp`
/// computes them (covariance normalised by n - 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrincipalAxes {
    /// Mean of the points, `[x, y]`.
    pub mean: [f64; 2],
    /// Unit eigenvectors `[x, y]`, the first along the largest variance.
    pub axes: [[f64; 2]; 2],
    /// The variances along `axes` (eigenvalues of the covariance), largest first.
    pub variances: [f64; 2],
}

impl PrincipalAxes {
    /// PCA of pixel coordinates `[x, y]`; `None` for no points.
    ///
    /// ```
    /// use fiber_ends::detector::pca::PrincipalAxes;
    /// let diagonal = [[0, 0], [1, 1], [2, 2], [3, 3]];
    /// let pca = PrincipalAxes::of_pixels(&diagonal).unwrap();
    /// let half = 0.5f64.sqrt();
    /// assert!((pca.axes[0][0] - half).abs() < 1e-12 && (pca.axes[0][1] - half).abs() < 1e-12);
    /// assert!(pca.variances[1].abs() < 1e-12);
    /// ```
    pub fn of_pixels(points: &[[usize; 2]]) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        let n = points.len() as i128;
        let (mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0i128, 0i128, 0i128, 0i128, 0i128);
        for &[x, y] in points {
            let (x, y) = (x as i128, y as i128);
            sx += x;
            sy += y;
            sxx += x * x;
            syy += y * y;
            sxy += x * y;
        }
        // n^2 (n - 1) times the covariance, exact.
        let a = n * sxx - sx * sx;
        let c = n * syy - sy * sy;
        let b = n * sxy - sx * sy;
        let scale = if n > 1 { (n * (n - 1)) as f64 } else { 1.0 };
        let mean = [sx as f64 / n as f64, sy as f64 / n as f64];

        let (first, second) = if b == 0 {
            // Axis-aligned (or isotropic, where the x axis is taken).
            if a >= c {
                ([1.0, 0.0], [0.0, 1.0])
            } else {
                ([0.0, 1.0], [1.0, 0.0])
            }
        } else {
            // The major eigenvector of [[a, b], [b, c]] is at angle
            // atan2(2b, a - c) / 2; which component dominates is decided
            // exactly from the integers.
            let theta = 0.5 * (2.0 * b as f64).atan2((a - c) as f64);
            let (sin, cos) = theta.sin_cos();
            let first = princomp_sign([cos, sin], a < c);
            let second = princomp_sign([-sin, cos], a > c);
            (first, second)
        };
        let trace = (a + c) as f64;
        let root = (((a - c) as f64).powi(2) + 4.0 * (b as f64).powi(2)).sqrt();
        let variances = [
            0.5 * (trace + root) / scale,
            (0.5 * (trace - root) / scale).max(0.0),
        ];
        Some(PrincipalAxes {
            mean,
            axes: [first, second],
            variances,
        })
    }

    /// Coordinates of image point `p` (`[x, y]`) in the eigenvector plane:
    /// `princomp`'s scores.
    pub fn project(&self, p: [f64; 2]) -> [f64; 2] {
        let d = [p[0] - self.mean[0], p[1] - self.mean[1]];
        [
            d[0] * self.axes[0][0] + d[1] * self.axes[0][1],
            d[0] * self.axes[1][0] + d[1] * self.axes[1][1],
        ]
    }

    /// The inverse of [`PrincipalAxes::project`]: image coordinates of a
    /// point of the eigenvector plane (the paper's section 3.4 step).
    pub fn to_image(&self, scores: [f64; 2]) -> [f64; 2] {
        [
            self.mean[0] + scores[0] * self.axes[0][0] + scores[1] * self.axes[1][0],
            self.mean[1] + scores[0] * self.axes[0][1] + scores[1] * self.axes[1][1],
        ]
    }
}

/// `princomp`'s sign convention: the component of largest magnitude is
/// positive. `y_dominates` says (exactly) which one that is; on a tie the
/// x component is made positive.
fn princomp_sign(v: [f64; 2], y_dominates: bool) -> [f64; 2] {
    let lead = if y_dominates { v[1] } else { v[0] };
    if lead < 0.0 {
        [-v[0], -v[1]]
    } else {
        v
    }
}

/// How [`fiber_ends_paper`] arrived at its ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndRule {
    /// More than two candidates: the extremes along the first principal axis.
    PrincipalAxisExtremes,
    /// Exactly two candidates: both kept.
    BothCandidates,
    /// Fewer than two candidates (a closed loop, a lone pixel): the caller
    /// flags the fiber `single_endpoint`.
    TooFewCandidates,
}

/// The chosen ends of one fiber.
#[derive(Clone, Debug, PartialEq)]
pub struct EndChoice {
    /// The ends `[x, y]`: two, or fewer with [`EndRule::TooFewCandidates`].
    /// With the principal-axis rule the end of smallest projection comes
    /// first; otherwise raster order.
    pub ends: Vec<[usize; 2]>,
    pub rule: EndRule,
    /// The skeleton's principal axes when they were used.
    pub axes: Option<PrincipalAxes>,
}

/// The paper's end selection for one fiber.
///
/// `skeleton_pixels` are the fiber's skeleton pixels and `candidates` its
/// skeleton endpoints (any order, duplicates ignored), all `[x, y]`. With
/// more than two candidates, the skeleton's principal axes are computed
/// (from the candidates themselves if `skeleton_pixels` is empty) and the
/// candidates with the smallest and the largest projection on the first
/// axis are kept; ties are broken as the [module documentation](self) says.
///
/// ```
/// use fiber_ends::detector::pca::{fiber_ends_paper, EndRule};
/// // A horizontal stroke with a short fibril tail near its middle.
/// let skeleton: Vec<[usize; 2]> = (0..20).map(|x| [x, 5]).chain([[9, 6], [9, 7]]).collect();
/// let candidates = [[0, 5], [19, 5], [9, 7]];
/// let choice = fiber_ends_paper(&skeleton, &candidates);
/// assert_eq!(choice.rule, EndRule::PrincipalAxisExtremes);
/// assert_eq!(choice.ends, vec![[0, 5], [19, 5]]);
/// ```
pub fn fiber_ends_paper(skeleton_pixels: &[[usize; 2]], candidates: &[[usize; 2]]) -> EndChoice {
    let mut candidates = candidates.to_vec();
    candidates.sort_unstable_by_key(|&[x, y]| (y, x));
    candidates.dedup();
    if candidates.len() <= 2 {
        let rule = if candidates.len() == 2 {
            EndRule::BothCandidates
        } else {
            EndRule::TooFewCandidates
        };
        return EndChoice {
            ends: candidates,
            rule,
            axes: None,
        };
    }
    let cloud = if skeleton_pixels.is_empty() {
        &candidates[..]
    } else {
        skeleton_pixels
    };
    let Some(axes) = PrincipalAxes::of_pixels(cloud) else {
        unreachable!("the point cloud holds at least the three candidates")
    };
    let projection = |p: &[usize; 2]| axes.project([p[0] as f64, p[1] as f64])[0];
    let (mut low, mut high) = (0, 0);
    let (mut low_value, mut high_value) = (projection(&candidates[0]), projection(&candidates[0]));
    for (i, candidate) in candidates.iter().enumerate().skip(1) {
        let value = projection(candidate);
        // Raster order: a later candidate takes the low end only if clearly
        // lower, the high end if not clearly lower.
        if value < low_value - TIE_TOLERANCE_PX {
            low = i;
            low_value = value;
        }
        if value >= high_value - TIE_TOLERANCE_PX {
            high = i;
            high_value = high_value.max(value);
        }
    }
    EndChoice {
        ends: vec![candidates[low], candidates[high]],
        rule: EndRule::PrincipalAxisExtremes,
        axes: Some(axes),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9
    }

    #[test]
    fn axes_of_an_oblique_line() {
        // Direction (2, 1): eigenvector (2, 1)/sqrt(5), second eigenvalue 0.
        let points: Vec<[usize; 2]> = (0..10).map(|t| [2 * t, t + 3]).collect();
        let pca = PrincipalAxes::of_pixels(&points).unwrap();
        let norm = 5f64.sqrt();
        assert!(close(pca.axes[0], [2.0 / norm, 1.0 / norm]));
        assert!(close(pca.axes[1], [-1.0 / norm, 2.0 / norm]));
        assert!(close(pca.mean, [9.0, 7.5]));
        // Variance along the line: var(t) * 5 with var(0..10) = 55/6.
        assert!((pca.variances[0] - 55.0 / 6.0 * 5.0).abs() < 1e-9);
        assert!(pca.variances[1].abs() < 1e-9);
    }

    #[test]
    fn sign_convention_makes_the_largest_component_positive() {
        // Falling line (x up, y down): the first axis is (1, -1)/sqrt(2) or
        // its negative; at 45 degrees the x component is positive.
        let falling: Vec<[usize; 2]> = (0..5).map(|t| [t, 10 - t]).collect();
        let pca = PrincipalAxes::of_pixels(&falling).unwrap();
        let half = 0.5f64.sqrt();
        assert!(close(pca.axes[0], [half, -half]));
        // Steep line: y dominates and is positive.
        let steep: Vec<[usize; 2]> = (0..8).map(|t| [20 - t / 2, t]).collect();
        let pca = PrincipalAxes::of_pixels(&steep).unwrap();
        assert!(pca.axes[0][1] > 0.0 && pca.axes[0][1].abs() > pca.axes[0][0].abs());
        assert!(pca.axes[1][0] > 0.0);
    }

    #[test]
    fn degenerate_clouds() {
        let single = PrincipalAxes::of_pixels(&[[4, 7]]).unwrap();
        assert_eq!(single.axes, [[1.0, 0.0], [0.0, 1.0]]);
        assert_eq!(single.mean, [4.0, 7.0]);
        assert_eq!(single.variances, [0.0, 0.0]);
        let square = PrincipalAxes::of_pixels(&[[0, 0], [1, 0], [0, 1], [1, 1]]).unwrap();
        assert_eq!(square.axes, [[1.0, 0.0], [0.0, 1.0]]);
        assert!((square.variances[0] - square.variances[1]).abs() < 1e-12);
        let vertical = PrincipalAxes::of_pixels(&[[3, 1], [3, 2], [3, 9]]).unwrap();
        assert!(close(vertical.axes[0], [0.0, 1.0]));
        assert!(close(vertical.axes[1], [1.0, 0.0]));
        assert!(PrincipalAxes::of_pixels(&[]).is_none());
    }

    #[test]
    fn inversion_reproduces_the_candidates() {
        let skeleton: Vec<[usize; 2]> = (0..40).map(|t| [t, (t * t) / 30 + 2]).collect();
        let pca = PrincipalAxes::of_pixels(&skeleton).unwrap();
        for &[x, y] in &skeleton {
            let p = [x as f64, y as f64];
            let back = pca.to_image(pca.project(p));
            assert!(close(back, p), "{p:?} -> {back:?}");
            assert_eq!([back[0].round() as usize, back[1].round() as usize], [x, y]);
        }
    }

    #[test]
    fn two_or_fewer_candidates_are_kept() {
        let skeleton = [[0, 0], [1, 0], [2, 0]];
        let two = fiber_ends_paper(&skeleton, &[[2, 0], [0, 0]]);
        assert_eq!(two.rule, EndRule::BothCandidates);
        assert_eq!(two.ends, vec![[0, 0], [2, 0]]);
        let one = fiber_ends_paper(&[[5, 5]], &[[5, 5], [5, 5]]);
        assert_eq!(one.rule, EndRule::TooFewCandidates);
        assert_eq!(one.ends, vec![[5, 5]]);
        let none = fiber_ends_paper(&skeleton, &[]);
        assert_eq!(none.rule, EndRule::TooFewCandidates);
        assert!(none.ends.is_empty() && none.axes.is_none());
    }

    #[test]
    fn extremes_along_a_curved_fiber_with_tails() {
        // An arc from (0, 20) over (50, 0) to (100, 20) with a tail at the top.
        let mut skeleton = Vec::new();
        for x in 0..=100usize {
            let dx = x as f64 - 50.0;
            skeleton.push([x, (dx * dx / 125.0).round() as usize]);
        }
        skeleton.extend((1..6).map(|t| [50, t]));
        let candidates = [[50, 5], [100, 20], [0, 20], [30, 3]];
        let choice = fiber_ends_paper(&skeleton, &candidates);
        assert_eq!(choice.ends, vec![[0, 20], [100, 20]]);
        assert_eq!(choice.rule, EndRule::PrincipalAxisExtremes);
    }

    #[test]
    fn ties_go_to_raster_first_low_and_raster_last_high() {
        // A 2x2 square: equal variances, so the x axis; projections tie
        // pairwise by column.
        let skeleton = [[0, 0], [1, 0], [0, 1], [1, 1]];
        let choice = fiber_ends_paper(&skeleton, &skeleton);
        assert_eq!(choice.ends, vec![[0, 0], [1, 1]]);
        // Every candidate on one line across the axis: still two ends.
        let bar: Vec<[usize; 2]> = (0..30).map(|x| [x, 10]).collect();
        let across = [[15, 10], [15, 11], [15, 9]];
        let choice = fiber_ends_paper(&bar, &across);
        assert_eq!(choice.ends, vec![[15, 9], [15, 11]]);
    }

    #[test]
    fn candidate_order_does_not_matter() {
        let skeleton: Vec<[usize; 2]> = (0..50).map(|t| [t, t / 3]).collect();
        let mut candidates = vec![[0, 0], [49, 16], [20, 6], [33, 11]];
        let forward = fiber_ends_paper(&skeleton, &candidates);
        candidates.reverse();
        assert_eq!(fiber_ends_paper(&skeleton, &candidates), forward);
        assert_eq!(forward.ends, vec![[0, 0], [49, 16]]);
    }

    #[test]
    fn empty_skeleton_falls_back_to_the_candidates() {
        let choice = fiber_ends_paper(&[], &[[0, 0], [10, 1], [5, 0]]);
        assert_eq!(choice.ends, vec![[0, 0], [10, 1]]);
    }
}
