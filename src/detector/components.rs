//! 8-connected components, their ellipse major axes as MATLAB `regionprops`
//! measures them, and the paper's rule that drops every object much shorter
//! than the longest one (paper section 3.1).

use super::runs::{connected_runs, Connectivity};
use super::{BoundingBox, Mask};

/// What is known about one connected component.
#[derive(Clone, Debug, PartialEq)]
pub struct ComponentInfo {
    /// Foreground pixels in the component.
    pub pixel_count: usize,
    pub bbox: BoundingBox,
    /// Major axis of the ellipse with the component's normalized second
    /// central moments, as MATLAB `regionprops` `MajorAxisLength` (pixels).
    pub major_axis_length: f64,
    /// The component has a pixel in the first or last row or column.
    pub touches_border: bool,
}

/// A label image and the components it holds.
///
/// `labels[y * width + x]` is 0 for background and `k` (1-based) for the
/// pixels of `info[k - 1]`. Labels follow the raster order (row by row, left
/// to right) of each component's first pixel, so they are deterministic.
#[derive(Clone, Debug, PartialEq)]
pub struct Components {
    pub width: usize,
    pub height: usize,
    pub labels: Vec<u32>,
    pub info: Vec<ComponentInfo>,
}

/// Running sums over a component's pixels; integers, so exact.
#[derive(Clone, Copy, Default)]
pub(crate) struct Moments {
    count: u64,
    sum_x: u64,
    sum_y: u64,
    sum_xx: u64,
    sum_yy: u64,
    sum_xy: u64,
    min_x: usize,
    min_y: usize,
    max_x: usize,
    max_y: usize,
}

impl Moments {
    pub(crate) fn starting_at(x: usize, y: usize) -> Self {
        Moments {
            min_x: x,
            min_y: y,
            max_x: x,
            max_y: y,
            ..Moments::default()
        }
    }

    /// Adds the pixels `start..end` of row `y`, with the closed forms of
    /// the sums of `x` and `x^2` over a range.
    pub(crate) fn add_run(&mut self, y: usize, start: usize, end: usize) {
        // Sum of k^2 for k in 0..n.
        let squares_below = |n: u64| {
            if n == 0 {
                0
            } else {
                (n - 1) * n * (2 * n - 1) / 6
            }
        };
        let (y64, a, b) = (y as u64, start as u64, end as u64);
        let n = b - a;
        let sum_x = (a + b - 1) * n / 2;
        self.count += n;
        self.sum_x += sum_x;
        self.sum_y += y64 * n;
        self.sum_xx += squares_below(b) - squares_below(a);
        self.sum_yy += y64 * y64 * n;
        self.sum_xy += y64 * sum_x;
        self.min_x = self.min_x.min(start);
        self.min_y = self.min_y.min(y);
        self.max_x = self.max_x.max(end - 1);
        self.max_y = self.max_y.max(y);
    }

    /// `sum((a - mean(a)) * (b - mean(b))) / n`, from exact integer sums:
    /// `(n * sum_ab - sum_a * sum_b) / n^2`.
    fn central(&self, sum_ab: u64, sum_a: u64, sum_b: u64) -> f64 {
        let n = u128::from(self.count);
        let numerator =
            (n * u128::from(sum_ab)) as i128 - (u128::from(sum_a) * u128::from(sum_b)) as i128;
        numerator as f64 / (n * n) as f64
    }

    /// The ellipse `regionprops` fits: the second central moments `uxx`, `uyy`, `uxy` of the
    /// pixel coordinates, with 1/12 (the variance of a unit square pixel) added on the
    /// diagonal, and `sqrt((uxx - uyy)^2 + 4 uxy^2)`, the spread of its eigenvalues.
    fn ellipse(&self) -> (f64, f64, f64, f64) {
        let uxx = self.central(self.sum_xx, self.sum_x, self.sum_x) + 1.0 / 12.0;
        let uyy = self.central(self.sum_yy, self.sum_y, self.sum_y) + 1.0 / 12.0;
        let uxy = self.central(self.sum_xy, self.sum_x, self.sum_y);
        let common = ((uxx - uyy).powi(2) + 4.0 * uxy * uxy).sqrt();
        (uxx, uyy, uxy, common)
    }

    /// MATLAB `regionprops` `MajorAxisLength`: the major axis `2 * sqrt(2) * sqrt(uxx + uyy +
    /// sqrt((uxx - uyy)^2 + 4 uxy^2))` of the [`Self::ellipse`].
    /// (MATLAB flips y, which only changes the sign of `uxy`.)
    fn major_axis_length(&self) -> f64 {
        let (uxx, uyy, _, common) = self.ellipse();
        2.0 * std::f64::consts::SQRT_2 * (uxx + uyy + common).sqrt()
    }

    pub(crate) fn pixel_count(&self) -> u64 {
        self.count
    }

    /// Mean pixel position `[x, y]`; `None` for no pixels.
    pub(crate) fn centroid(&self) -> Option<[f64; 2]> {
        (self.count > 0).then(|| {
            let n = self.count as f64;
            [self.sum_x as f64 / n, self.sum_y as f64 / n]
        })
    }

    /// Unit direction of the major axis of the [`Self::ellipse`], and the ratio of its moments
    /// along and across that axis (1 for a disk, large for a line); `None` with fewer than
    /// three pixels.
    pub(crate) fn principal_axis(&self) -> Option<([f64; 2], f64)> {
        if self.count < 3 {
            return None;
        }
        let (uxx, uyy, uxy, common) = self.ellipse();
        let (along, across) = (uxx + uyy + common, uxx + uyy - common);
        let angle = 0.5 * (2.0 * uxy).atan2(uxx - uyy);
        Some(([angle.cos(), angle.sin()], along / across.max(1e-12)))
    }

    pub(crate) fn info(&self, width: usize, height: usize) -> ComponentInfo {
        ComponentInfo {
            pixel_count: self.count as usize,
            bbox: BoundingBox {
                x: self.min_x,
                y: self.min_y,
                width: self.max_x - self.min_x + 1,
                height: self.max_y - self.min_y + 1,
            },
            major_axis_length: self.major_axis_length(),
            touches_border: self.min_x == 0
                || self.min_y == 0
                || self.max_x + 1 == width
                || self.max_y + 1 == height,
        }
    }
}

impl Components {
    /// Labels the 8-connected foreground components of `mask` (like MATLAB
    /// `bwconncomp(bw, 8)` or `skimage.measure.label(connectivity=2)`) and
    /// measures each.
    ///
    /// ```
    /// use fiber_ends::detector::Mask;
    /// use fiber_ends::detector::components::Components;
    /// let mask = Mask::from_ascii(&[
    ///     "#..##",
    ///     ".#...",
    ///     "....#",
    /// ]);
    /// let c = Components::label(&mask);
    /// assert_eq!(c.info.len(), 3); // the diagonal pair is one component
    /// assert_eq!(c.labels, vec![1, 0, 0, 2, 2, 0, 1, 0, 0, 0, 0, 0, 0, 0, 3]);
    /// assert_eq!(c.info[1].pixel_count, 2);
    /// ```
    pub fn label(mask: &Mask) -> Components {
        let (width, height) = (mask.width, mask.height);
        let (runs, roots) = connected_runs(mask, true, Connectivity::Eight);
        // Roots are first runs, visited in raster order: labels follow first pixels.
        let mut label_of_root = vec![0u32; runs.len()];
        let mut moments: Vec<Moments> = Vec::new();
        let mut labels = vec![0u32; mask.data.len()];
        for (run, &root) in runs.iter().zip(&roots) {
            if label_of_root[root] == 0 {
                moments.push(Moments::starting_at(run.start, run.y));
                label_of_root[root] = moments.len() as u32;
            }
            let label = label_of_root[root];
            moments[label as usize - 1].add_run(run.y, run.start, run.end);
            labels[run.y * width + run.start..run.y * width + run.end].fill(label);
        }
        Components {
            width,
            height,
            labels,
            info: moments.iter().map(|m| m.info(width, height)).collect(),
        }
    }

    /// The paper's object filter: components with fewer than
    /// `min_object_pixels` pixels go first, then every component whose major
    /// axis is less than `min_major_axis_ratio` times the longest remaining
    /// one. The kept components are relabelled `1..` in their previous order.
    ///
    /// ```
    /// use fiber_ends::detector::Mask;
    /// use fiber_ends::detector::components::Components;
    /// let mask = Mask::from_ascii(&[
    ///     "##########...",
    ///     "............#",
    ///     "##..........#",
    /// ]);
    /// let all = Components::label(&mask);
    /// assert_eq!(all.info.len(), 3);
    /// // The 2-pixel bits are under 0.3 x the 10-pixel line's axis.
    /// let kept = all.filter(0, 0.3);
    /// assert_eq!(kept.info.len(), 1);
    /// assert_eq!(kept.info[0].pixel_count, 10);
    /// ```
    pub fn filter(&self, min_object_pixels: usize, min_major_axis_ratio: f64) -> Components {
        self.clone()
            .into_filtered(min_object_pixels, min_major_axis_ratio)
    }

    /// [`Components::filter`], relabelling this label image in place instead of copying it.
    pub fn into_filtered(mut self, min_object_pixels: usize, min_major_axis_ratio: f64) -> Self {
        let big_enough = |c: &ComponentInfo| c.pixel_count >= min_object_pixels;
        let longest = self
            .info
            .iter()
            .filter(|c| big_enough(c))
            .map(|c| c.major_axis_length)
            .fold(0.0f64, f64::max);
        let cut = min_major_axis_ratio * longest;
        let mut new_label = vec![0u32; self.info.len() + 1];
        let mut info = Vec::new();
        for (old, c) in self.info.iter().enumerate() {
            if big_enough(c) && c.major_axis_length >= cut {
                info.push(c.clone());
                new_label[old + 1] = info.len() as u32;
            }
        }
        if info.len() < self.info.len() {
            for l in self.labels.iter_mut().filter(|l| **l != 0) {
                *l = new_label[*l as usize];
            }
        }
        self.info = info;
        self
    }

    /// The foreground of all components.
    pub fn mask(&self) -> Mask {
        Mask {
            width: self.width,
            height: self.height,
            data: self.labels.iter().map(|&l| l != 0).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// MATLAB's formula evaluated the direct way, from centred f64 coordinates.
    fn major_axis_direct(pixels: &[(f64, f64)]) -> f64 {
        let n = pixels.len() as f64;
        let mx = pixels.iter().map(|p| p.0).sum::<f64>() / n;
        let my = pixels.iter().map(|p| p.1).sum::<f64>() / n;
        let uxx = pixels.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>() / n + 1.0 / 12.0;
        let uyy = pixels.iter().map(|p| (p.1 - my).powi(2)).sum::<f64>() / n + 1.0 / 12.0;
        let uxy = pixels.iter().map(|p| (p.0 - mx) * -(p.1 - my)).sum::<f64>() / n;
        let common = ((uxx - uyy).powi(2) + 4.0 * uxy * uxy).sqrt();
        2.0 * 2f64.sqrt() * (uxx + uyy + common).sqrt()
    }

    #[test]
    fn single_pixel_and_straight_line_axes() {
        // A single pixel is a unit square: uxx = uyy = 1/12, major = 2*sqrt(2)*sqrt(1/6).
        let one = Components::label(&Mask::from_ascii(&["#"]));
        let want = 2.0 * 2f64.sqrt() * (1.0f64 / 6.0).sqrt();
        assert!((one.info[0].major_axis_length - want).abs() < 1e-15);
        // A run of n pixels: uxx = (n^2 - 1)/12 + 1/12 = n^2/12, uyy = 1/12,
        // so major = 2*sqrt(2)*sqrt(2 * n^2/12) = 2n/sqrt(3).
        let line = Components::label(&Mask::from_ascii(&["##########"]));
        let want = 20.0 / 3f64.sqrt();
        assert!((line.info[0].major_axis_length - want).abs() < 1e-12);
    }

    #[test]
    fn major_axis_matches_the_direct_formula_on_a_tilted_blob() {
        let mut mask = Mask::new(40, 30);
        let mut pixels = Vec::new();
        for y in 0..30 {
            for x in 0..40 {
                let (u, v) = (x as f64 - 20.0, y as f64 - 14.0);
                let (a, b) = (0.8 * u + 0.6 * v, -0.6 * u + 0.8 * v);
                if (a / 17.0).powi(2) + (b / 5.0).powi(2) <= 1.0 {
                    mask.set(x, y, true);
                    pixels.push((x as f64 + 1.0, y as f64 + 1.0));
                }
            }
        }
        let c = Components::label(&mask);
        assert_eq!(c.info.len(), 1);
        let got = c.info[0].major_axis_length;
        let want = major_axis_direct(&pixels);
        assert!((got - want).abs() <= 1e-12 * want, "{got} vs {want}");
        assert!(
            (got - 34.0).abs() < 1.0,
            "an ellipse of semi-axis 17 measures {got}"
        );
    }

    #[test]
    fn labels_follow_raster_order_of_first_pixels() {
        let mask = Mask::from_ascii(&["...#", "#..#", "#..#", "##.."]);
        let c = Components::label(&mask);
        // The right-hand component starts at (3, 0), before the left one at (0, 1).
        assert_eq!(
            c.labels,
            vec![0, 0, 0, 1, 2, 0, 0, 1, 2, 0, 0, 1, 2, 2, 0, 0]
        );
        assert_eq!(
            c.info[1].bbox,
            BoundingBox {
                x: 0,
                y: 1,
                width: 2,
                height: 3
            }
        );
        assert!(c.info.iter().all(|i| i.touches_border));
    }

    #[test]
    fn touches_border_only_for_edge_components() {
        let c = Components::label(&Mask::from_ascii(&[".....", ".##..", ".....", "....#"]));
        assert_eq!(
            c.info.iter().map(|i| i.touches_border).collect::<Vec<_>>(),
            vec![false, true]
        );
    }

    #[test]
    fn filter_drops_small_objects_before_the_ratio_rule() {
        // A 12-pixel line (axis 13.9), a 4-pixel line (4.6, just over 0.3x)
        // and a 1-pixel speck (1.6).
        let mask = Mask::from_ascii(&["############", "............", "####.......#"]);
        let all = Components::label(&mask);
        assert_eq!(all.filter(0, 0.3).info.len(), 2);
        assert_eq!(all.filter(0, 0.0).info.len(), 3);
        // Dropping everything under 13 pixels leaves nothing, and no panic.
        let none = all.filter(13, 0.3);
        assert!(none.info.is_empty() && none.labels.iter().all(|&l| l == 0));
        // With the long line removed by size the 4-pixel one sets the scale.
        let filtered = Components::label(&Mask::from_ascii(&["####....#"])).filter(2, 0.3);
        assert_eq!(filtered.info.len(), 1);
        assert_eq!(filtered.labels, vec![1, 1, 1, 1, 0, 0, 0, 0, 0]);
        assert_eq!(filtered.mask().count(), 4);
    }

    #[test]
    fn empty_mask_has_no_components() {
        let c = Components::label(&Mask::new(3, 2));
        assert!(c.info.is_empty());
        assert_eq!(c.filter(0, 0.3).info.len(), 0);
    }
}
