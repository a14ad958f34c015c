//! Synthetic ground truth for tests and examples: a known camera-to-table map and the
//! correspondences it produces, with seeded Gaussian pixel noise.
//!
//! `testdata/calibration/points_homography.csv` is [`write_csv`] of
//! [`grid_correspondences`]`(&`[`example_pixel_to_table`]`(), None, [1600, 1200], [9, 7], 0.2, 2026)`
//! (a test checks the file still matches).

use std::fmt::Write as _;

use nalgebra::Matrix3;

use super::distortion::PlumbBob;
use super::fit::Correspondence;
use super::plane;
use super::rng::SplitMix64;

/// A realistic map for the reference camera at about 0.9x zoom: 4.8 µm/px, rotated 2°, image
/// y down while table y is up (a mirror), the image centre at table (1 mm, 2 mm), and a slight
/// tilt (the scale changes by about 0.5 % across the image).
pub fn example_pixel_to_table() -> Matrix3<f64> {
    let (s, angle) = (4.8e-6, 2.0_f64.to_radians());
    let (c, n) = (angle.cos(), angle.sin());
    // Rotation times a y-mirror, scaled.
    let linear = Matrix3::new(s * c, s * n, 0.0, s * n, -s * c, 0.0, 0.0, 0.0, 1.0);
    let tilt = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 2.0e-6, -1.5e-6, 1.0);
    let map = linear * tilt;
    // Put the image centre (800, 600) at table (1 mm, 2 mm).
    let centre = plane::apply(&map, [800.0, 600.0]).unwrap_or([0.0, 0.0]);
    let shift = Matrix3::new(
        1.0,
        0.0,
        1.0e-3 - centre[0],
        0.0,
        1.0,
        2.0e-3 - centre[1],
        0.0,
        0.0,
        1.0,
    );
    shift * map
}

/// A moderate lens for the reference camera (barrel distortion of about 1.5 px at the corners).
pub fn example_lens() -> PlumbBob {
    PlumbBob {
        fx: 9000.0,
        fy: 9000.0,
        cx: 805.0,
        cy: 596.0,
        coefficients: [-0.12, 0.8, 2e-4, -1e-4, 0.0],
    }
}

/// Correspondences on a `grid[0]` x `grid[1]` lattice of ideal pixel positions spanning the
/// image with a 5 % margin: the table point is the exact image of the ideal pixel under
/// `pixel_to_table`; the returned pixel is where `lens` shows it, plus independent Gaussian
/// noise of standard deviation `noise_px` on each axis (seeded, reproducible).
pub fn grid_correspondences(
    pixel_to_table: &Matrix3<f64>,
    lens: Option<&PlumbBob>,
    image_size: [u32; 2],
    grid: [usize; 2],
    noise_px: f64,
    seed: u64,
) -> Vec<Correspondence> {
    let mut rng = SplitMix64::new(seed);
    let (w, h) = (f64::from(image_size[0]), f64::from(image_size[1]));
    let mut out = Vec::with_capacity(grid[0] * grid[1]);
    for j in 0..grid[1] {
        for i in 0..grid[0] {
            let fx = if grid[0] > 1 {
                i as f64 / (grid[0] - 1) as f64
            } else {
                0.5
            };
            let fy = if grid[1] > 1 {
                j as f64 / (grid[1] - 1) as f64
            } else {
                0.5
            };
            let ideal = [w * (0.05 + 0.9 * fx), h * (0.05 + 0.9 * fy)];
            let Some(table) = plane::apply(pixel_to_table, ideal) else {
                continue;
            };
            let seen = lens.map_or(ideal, |l| l.distort(ideal));
            let noisy = [
                seen[0] + noise_px * rng.gaussian(),
                seen[1] + noise_px * rng.gaussian(),
            ];
            out.push((noisy, table));
        }
    }
    out
}

/// The CSV format `fiber-ends calibrate` reads: a header, then `px,py,tx,ty` per line
/// (pixels with 4 decimals, meters with 10, i.e. 0.1 nm).
pub fn write_csv(correspondences: &[Correspondence]) -> String {
    let mut text = String::from("px,py,tx,ty\n");
    for (px, table) in correspondences {
        let _ = writeln!(
            text,
            "{:.4},{:.4},{:.10},{:.10}",
            px[0], px[1], table[0], table[1]
        );
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn example_map_has_the_documented_scale_and_centre() {
        let map = example_pixel_to_table();
        let centre = plane::apply(&map, [800.0, 600.0]).unwrap();
        assert!((centre[0] - 1e-3).abs() < 1e-15 && (centre[1] - 2e-3).abs() < 1e-15);
        let right = plane::apply(&map, [801.0, 600.0]).unwrap();
        let step = (right[0] - centre[0]).hypot(right[1] - centre[1]);
        assert!((step / 4.8e-6 - 1.0).abs() < 0.01, "{step}");
        let lens = example_lens();
        lens.check_invertible(1600, 1200).unwrap();
        let corner = lens.distort([0.0, 0.0]);
        let shift = corner[0].hypot(corner[1]);
        assert!((1.0..2.0).contains(&shift), "{shift}");
    }

    #[test]
    fn noise_free_points_lie_on_the_map() {
        let map = example_pixel_to_table();
        let points = grid_correspondences(&map, None, [1600, 1200], [3, 2], 0.0, 1);
        assert_eq!(points.len(), 6);
        assert_eq!(points[0].0, [80.0, 60.0]);
        assert_eq!(points[5].0, [1520.0, 1140.0]);
        for (px, table) in points {
            assert_eq!(plane::apply(&map, px).unwrap(), table);
        }
    }
}
