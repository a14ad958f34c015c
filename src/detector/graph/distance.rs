//! Exact Euclidean distance transform of a mask (Felzenszwalb & Huttenlocher, linear time), the
//! local fiber width measure of the skeleton-graph method; beyond the paper (issue 6, "Ends": spur
//! pruning tied to the local fiber width, and "Measurements": the width profile).

use crate::detector::Mask;

/// Distance of every pixel to the nearest background pixel (pixel centres, Euclidean), as
/// `scipy.ndimage.distance_transform_edt` computes it: background pixels are `0`, a foreground
/// pixel next to background is `1`. Outside the mask is not background; a mask without any
/// background pixel is infinitely far from one everywhere.
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceMap {
    pub width: usize,
    pub height: usize,
    /// Row-major distances in pixels.
    pub values: Vec<f64>,
}

impl DistanceMap {
    /// Distance at pixel `(x, y)`.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> f64 {
        self.values[y * self.width + x]
    }

    /// Local fiber width at a centreline pixel: `2 d - 1`.
    ///
    /// A fiber of `w` pixels across has `d = (w + 1) / 2` at its middle pixel, because distances run
    /// between pixel centres and the nearest background centre lies half a pixel beyond the edge;
    /// `2 d` would overstate every width by one pixel. Never less than one pixel.
    ///
    /// ```
    /// use fiber_ends::detector::Mask;
    /// use fiber_ends::detector::graph::distance::euclidean_distance;
    /// // A bar five pixels wide.
    /// let rows = [".......", ".#####.", ".#####.", ".#####.", ".#####.", ".#####.", "......."];
    /// let d = euclidean_distance(&Mask::from_ascii(&rows));
    /// assert_eq!(d.width_at(3, 3), 5.0);
    /// ```
    #[inline]
    pub fn width_at(&self, x: usize, y: usize) -> f64 {
        (2.0 * self.at(x, y) - 1.0).max(1.0)
    }
}

/// Exact Euclidean distance transform of `mask` (distance of each pixel to the nearest background
/// pixel), in `O(width * height)`.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::distance::euclidean_distance;
/// let d = euclidean_distance(&Mask::from_ascii(&["#####", "#####", "####."]));
/// assert_eq!(d.at(4, 2), 0.0);
/// assert_eq!(d.at(3, 2), 1.0);
/// assert!((d.at(3, 1) - 2f64.sqrt()).abs() < 1e-12);
/// assert!((d.at(0, 0) - 20f64.sqrt()).abs() < 1e-12); // 4 across and 2 down from (4, 2)
/// ```
pub fn euclidean_distance(mask: &Mask) -> DistanceMap {
    let squared = squared_euclidean_distance(mask);
    DistanceMap {
        width: mask.width,
        height: mask.height,
        values: squared.into_iter().map(f64::sqrt).collect(),
    }
}

/// Squared distances (exact integers stored as `f64`, infinity where no background exists).
pub fn squared_euclidean_distance(mask: &Mask) -> Vec<f64> {
    let (width, height) = (mask.width, mask.height);
    // Along the columns the input is 0 or infinite, where the lower envelope reduces to the
    // squared distance to the nearest background pixel in the column: two sweeps over whole
    // rows (in memory order) find it, with the same exact integers in `f64`.
    let mut grid: Vec<f64> = vec![0.0; width * height];
    let mut previous_row: Option<usize> = None;
    for y in 0..height {
        let row = y * width;
        for x in 0..width {
            grid[row + x] = if !mask.data[row + x] {
                0.0
            } else {
                previous_row.map_or(f64::INFINITY, |p| grid[p + x] + 1.0)
            };
        }
        previous_row = Some(row);
    }
    let mut below = vec![f64::INFINITY; width];
    for y in (0..height).rev() {
        let row = &mut grid[y * width..(y + 1) * width];
        for ((g, b), &fg) in row
            .iter_mut()
            .zip(below.iter_mut())
            .zip(&mask.data[y * width..(y + 1) * width])
        {
            *b = if fg { *b + 1.0 } else { 0.0 };
            *g = g.min(*b);
        }
    }
    for g in grid.iter_mut() {
        *g *= *g;
    }
    let mut envelope = LowerEnvelope::with_capacity(width.max(height));
    let mut out = vec![0.0; width.max(height)];
    for y in 0..height {
        let row = &mut grid[y * width..(y + 1) * width];
        // Zeros stay zero, and the minimum for a pixel between the row's first and last
        // nonzero samples is reached no farther out than the zero just beyond them: in a
        // slanted fiber's bounding box that span is a short part of the row.
        let Some(first) = row.iter().position(|&v| v != 0.0) else {
            continue;
        };
        let last = row.iter().rposition(|&v| v != 0.0).unwrap_or(first);
        let span = first.saturating_sub(1)..(last + 2).min(width);
        let (row, out) = (&mut row[span.clone()], &mut out[..span.len()]);
        if !near_background_transform(row, out) {
            envelope.transform(row, out);
        }
        row.copy_from_slice(out);
    }
    grid
}

/// The row pass where every foreground pixel lies close to a background pixel of its row, as
/// across a fiber: `out[q] = min_p (q - p)^2 + f[p]` needs only the `p` nearer to `q` than the
/// nearest zero of `f`, whose parabola already gives `d0^2`. The minimum of the same exact
/// integers the lower envelope yields (its intersections are correctly rounded quotients, so
/// it is exact too), without a division per sample. Returns `false`, doing nothing, when a
/// row has no zero or the search would cost more than the envelope.
fn near_background_transform(f: &[f64], out: &mut [f64]) -> bool {
    let n = f.len();
    // Distance to the nearest zero on the left, then on both sides, in `out` for now.
    let mut last_zero: Option<usize> = None;
    for (q, o) in out.iter_mut().enumerate() {
        if f[q] == 0.0 {
            last_zero = Some(q);
        }
        *o = last_zero.map_or(f64::INFINITY, |z| (q - z) as f64);
    }
    if last_zero.is_none() {
        return false;
    }
    let mut next_zero: Option<usize> = None;
    let mut work = 0.0;
    for q in (0..n).rev() {
        if f[q] == 0.0 {
            next_zero = Some(q);
        }
        if let Some(z) = next_zero {
            out[q] = out[q].min((z - q) as f64);
        }
        work += out[q];
    }
    if work > 8.0 * n as f64 {
        return false;
    }
    for (q, o) in out.iter_mut().enumerate() {
        let d0 = *o;
        if d0 == 0.0 {
            continue;
        }
        let reach = d0 as usize;
        let mut best = d0 * d0;
        let first = q.saturating_sub(reach - 1);
        for (p, &fp) in f.iter().enumerate().take((q + reach).min(n)).skip(first) {
            let dp = q as f64 - p as f64;
            best = best.min(dp * dp + fp);
        }
        *o = best;
    }
    true
}

/// The lower envelope of the parabolas `(q - p)^2 + f(p)`, reused across rows and columns.
struct LowerEnvelope {
    /// Abscissae of the parabolas in the envelope.
    vertices: Vec<usize>,
    /// Left boundary of each parabola's interval in the envelope.
    starts: Vec<f64>,
}

impl LowerEnvelope {
    fn with_capacity(n: usize) -> Self {
        LowerEnvelope {
            vertices: Vec::with_capacity(n),
            starts: Vec::with_capacity(n),
        }
    }

    /// `out[q] = min_p (q - p)^2 + f[p]`; infinite samples take no part (they would only make
    /// `inf - inf` intersections).
    fn transform(&mut self, f: &[f64], out: &mut [f64]) {
        self.vertices.clear();
        self.starts.clear();
        for (q, &fq) in f.iter().enumerate() {
            if !fq.is_finite() {
                continue;
            }
            let qf = q as f64;
            loop {
                match self.vertices.last() {
                    None => {
                        self.vertices.push(q);
                        self.starts.push(f64::NEG_INFINITY);
                        break;
                    }
                    Some(&p) => {
                        let pf = p as f64;
                        let s = ((fq + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf));
                        if s <= *self.starts.last().unwrap_or(&f64::NEG_INFINITY) {
                            self.vertices.pop();
                            self.starts.pop();
                        } else {
                            self.vertices.push(q);
                            self.starts.push(s);
                            break;
                        }
                    }
                }
            }
        }
        if self.vertices.is_empty() {
            out.fill(f64::INFINITY);
            return;
        }
        let mut k = 0;
        for (q, o) in out.iter_mut().enumerate() {
            let qf = q as f64;
            while k + 1 < self.vertices.len() && self.starts[k + 1] < qf {
                k += 1;
            }
            let p = self.vertices[k];
            let dp = qf - p as f64;
            *o = dp * dp + f[p];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, in `O(n^2)`: the nearest background pixel by exhaustive search.
    fn brute_force(mask: &Mask) -> Vec<f64> {
        let background: Vec<(usize, usize)> = (0..mask.height)
            .flat_map(|y| (0..mask.width).map(move |x| (x, y)))
            .filter(|&(x, y)| !mask.get(x, y))
            .collect();
        (0..mask.height)
            .flat_map(|y| (0..mask.width).map(move |x| (x, y)))
            .map(|(x, y)| {
                background
                    .iter()
                    .map(|&(bx, by)| {
                        let dx = bx as f64 - x as f64;
                        let dy = by as f64 - y as f64;
                        dx * dx + dy * dy
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    /// A small deterministic pseudo-random generator, so the test masks need no dependency.
    fn xorshift(state: &mut u64) -> u64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        *state
    }

    #[test]
    fn matches_brute_force_on_random_masks() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for trial in 0..60 {
            let width = 1 + (xorshift(&mut state) % 23) as usize;
            let height = 1 + (xorshift(&mut state) % 19) as usize;
            // Density from sparse to nearly full, so both long and short distances occur.
            let keep = 1 + trial % 10;
            let mut mask = Mask::new(width, height);
            for v in mask.data.iter_mut() {
                *v = (xorshift(&mut state) % 11) < keep as u64;
            }
            assert_eq!(
                squared_euclidean_distance(&mask),
                brute_force(&mask),
                "trial {trial}: {width}x{height}"
            );
        }
    }

    #[test]
    fn single_background_pixel_gives_exact_euclidean_distances() {
        let mut mask = Mask::new(9, 7);
        mask.data.fill(true);
        mask.set(2, 5, false);
        let d = euclidean_distance(&mask);
        for y in 0..7 {
            for x in 0..9 {
                let expected = ((x as f64 - 2.0).powi(2) + (y as f64 - 5.0).powi(2)).sqrt();
                assert_eq!(d.at(x, y), expected, "({x}, {y})");
            }
        }
    }

    #[test]
    fn no_background_is_infinitely_far() {
        let mut mask = Mask::new(4, 3);
        mask.data.fill(true);
        assert!(euclidean_distance(&mask)
            .values
            .iter()
            .all(|v| v.is_infinite()));
        let empty = euclidean_distance(&Mask::new(4, 3));
        assert!(empty.values.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn width_of_bars_is_their_pixel_count_across() {
        for w in [1usize, 3, 5, 9] {
            let mut mask = Mask::new(30, w + 2);
            for y in 1..=w {
                for x in 1..29 {
                    mask.set(x, y, true);
                }
            }
            let d = euclidean_distance(&mask);
            assert_eq!(d.width_at(15, 1 + w / 2), w as f64, "bar {w} wide");
        }
    }

    #[test]
    fn matches_scipy_distance_transform_edt() {
        let fixtures: serde_json::Value = serde_json::from_str(include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/oracle/fixtures/graph_edt.json"
        )))
        .expect("fixture file is JSON");
        let cases = fixtures["cases"].as_array().expect("cases");
        assert!(cases.len() >= 5);
        for case in cases {
            let rows: Vec<&str> = case["rows"]
                .as_array()
                .expect("rows")
                .iter()
                .map(|r| r.as_str().expect("row"))
                .collect();
            let mask = Mask::from_ascii(&rows);
            let expected: Vec<f64> = case["distance"]
                .as_array()
                .expect("distance")
                .iter()
                .map(|v| v.as_f64().expect("number"))
                .collect();
            let got = euclidean_distance(&mask).values;
            assert_eq!(got.len(), expected.len());
            for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
                assert!(
                    (g - e).abs() < 1e-12,
                    "{}: pixel {i}: {g} vs {e}",
                    case["name"]
                );
            }
        }
    }
}
