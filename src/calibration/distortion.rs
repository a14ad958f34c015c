//! Lens distortion: the `plumb_bob` radial-tangential model of `sensor_msgs/CameraInfo`.
//!
//! Coefficients `D = [k1, k2, t1, t2, k3]` and camera matrix `fx fy cx cy`, exactly as the ROS
//! `camera_calibration` tool (and OpenCV) writes them. A point at normalised coordinates
//! `(x, y) = ((u - cx) / fx, (v - cy) / fy)` in the ideal (undistorted) image is seen at
//!
//! ```text
//! r² = x² + y²,   R = 1 + k1 r² + k2 r⁴ + k3 r⁶
//! x_d = x R + 2 t1 x y + t2 (r² + 2 x²)
//! y_d = y R + t1 (r² + 2 y²) + 2 t2 x y
//! ```
//!
//! and back in pixels at `(fx x_d + cx, fy y_d + cy)`. Distorting is closed-form; undistorting is
//! solved by Newton's method (see [`PlumbBob::undistort`]).

use nalgebra::{Matrix2, Vector2};

use super::error::{ensure_finite, CalibrationError};

/// Newton stops once re-distorting the estimate reproduces the measured pixel this closely.
pub const UNDISTORT_TOLERANCE_PX: f64 = 1e-9;
/// Newton gives up (and the pixel is refused) after this many steps.
pub const UNDISTORT_MAX_ITERATIONS: usize = 50;

/// A calibrated lens: the pinhole camera matrix and the plumb_bob coefficients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlumbBob {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// `[k1, k2, t1, t2, k3]` (`t1`, `t2` are OpenCV's `p1`, `p2`).
    pub coefficients: [f64; 5],
}

impl PlumbBob {
    /// Checks the numbers themselves; whether the model can be inverted over a given image is
    /// [`PlumbBob::check_invertible`].
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        coefficients: [f64; 5],
    ) -> Result<Self, CalibrationError> {
        ensure_finite("camera matrix", &[fx, fy, cx, cy])?;
        ensure_finite("distortion coefficients", &coefficients)?;
        if fx <= 0.0 || fy <= 0.0 {
            return Err(CalibrationError::Distortion {
                reason: format!("focal lengths must be positive, got fx = {fx}, fy = {fy}"),
            });
        }
        Ok(PlumbBob {
            fx,
            fy,
            cx,
            cy,
            coefficients,
        })
    }

    fn normalised(&self, px: [f64; 2]) -> Vector2<f64> {
        Vector2::new((px[0] - self.cx) / self.fx, (px[1] - self.cy) / self.fy)
    }

    fn pixel_of(&self, n: Vector2<f64>) -> [f64; 2] {
        [self.fx * n.x + self.cx, self.fy * n.y + self.cy]
    }

    /// The distortion map in normalised coordinates and its Jacobian.
    fn distort_normalised(&self, p: Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let [k1, k2, t1, t2, k3] = self.coefficients;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/dx = radial_slope * x, likewise for y.
        let radial_slope = 2.0 * k1 + r2 * (4.0 * k2 + 6.0 * k3 * r2);
        let xd = x * radial + 2.0 * t1 * x * y + t2 * (r2 + 2.0 * x * x);
        let yd = y * radial + t1 * (r2 + 2.0 * y * y) + 2.0 * t2 * x * y;
        let cross = radial_slope * x * y + 2.0 * t1 * x + 2.0 * t2 * y;
        let jacobian = Matrix2::new(
            radial + radial_slope * x * x + 2.0 * t1 * y + 6.0 * t2 * x,
            cross,
            cross,
            radial + radial_slope * y * y + 6.0 * t1 * y + 2.0 * t2 * x,
        );
        (Vector2::new(xd, yd), jacobian)
    }

    /// Where the lens shows a point whose ideal (pinhole) pixel position is `px`.
    pub fn distort(&self, px: [f64; 2]) -> [f64; 2] {
        self.pixel_of(self.distort_normalised(self.normalised(px)).0)
    }

    /// The ideal (pinhole) pixel position of a point the lens shows at `px`.
    ///
    /// Newton's method on the distortion map, started at the measured point. Where the map is
    /// one-to-one (checked over the whole image by [`PlumbBob::check_invertible`] when a
    /// calibration is loaded) it converges quadratically, typically in 3 to 5 steps. It stops
    /// when re-distorting the estimate reproduces `px` to [`UNDISTORT_TOLERANCE_PX`] pixels and
    /// fails with [`CalibrationError::UndistortionDiverged`] after
    /// [`UNDISTORT_MAX_ITERATIONS`] steps or on a singular Jacobian, rather than return a point
    /// that does not satisfy the model.
    ///
    /// ```
    /// use fiber_ends::calibration::PlumbBob;
    /// let lens = PlumbBob::new(3000.0, 3000.0, 800.0, 600.0, [-0.2, 0.05, 1e-3, -5e-4, 0.0]).unwrap();
    /// let seen = lens.distort([1500.0, 1100.0]);
    /// let ideal = lens.undistort(seen).unwrap();
    /// assert!((ideal[0] - 1500.0).abs() < 1e-6 && (ideal[1] - 1100.0).abs() < 1e-6);
    /// ```
    pub fn undistort(&self, px: [f64; 2]) -> Result<[f64; 2], CalibrationError> {
        let target = self.normalised(px);
        let diverged = || CalibrationError::UndistortionDiverged { px };
        if !(target.x.is_finite() && target.y.is_finite()) {
            return Err(diverged());
        }
        let mut estimate = target;
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            let (seen, jacobian) = self.distort_normalised(estimate);
            let error = seen - target;
            if (error.x * self.fx).abs() <= UNDISTORT_TOLERANCE_PX
                && (error.y * self.fy).abs() <= UNDISTORT_TOLERANCE_PX
            {
                return Ok(self.pixel_of(estimate));
            }
            let step = jacobian.try_inverse().ok_or_else(diverged)? * error;
            estimate -= step;
            if !(estimate.x.is_finite() && estimate.y.is_finite()) {
                break;
            }
        }
        Err(diverged())
    }

    /// Refuses coefficients that fold the image over itself, where undistortion would have two
    /// answers (strong barrel distortion does this beyond some radius).
    ///
    /// Checks, for the image `width` x `height`, that the radial part
    /// `r (1 + k1 r² + k2 r⁴ + k3 r⁶)` keeps increasing out to 1.25 times the largest
    /// undistorted corner radius, that the Jacobian of the full map stays positive definite in
    /// determinant there, and that every point of a 17 x 13 grid over the image (corners
    /// included) undistorts and re-distorts to within 1e-6 px.
    pub fn check_invertible(&self, width: u32, height: u32) -> Result<(), CalibrationError> {
        let refuse = |reason: String| Err(CalibrationError::Distortion { reason });
        let (w, h) = (f64::from(width), f64::from(height));
        let mut max_radius: f64 = 0.0;
        for gx in 0..17 {
            for gy in 0..13 {
                let px = [w * f64::from(gx) / 16.0, h * f64::from(gy) / 12.0];
                let ideal = match self.undistort(px) {
                    Ok(ideal) => ideal,
                    Err(_) => {
                        return refuse(format!(
                            "undistortion does not converge at pixel ({}, {}) inside the image",
                            px[0], px[1]
                        ))
                    }
                };
                let back = self.distort(ideal);
                let error = (back[0] - px[0]).hypot(back[1] - px[1]);
                if error > 1e-6 {
                    return refuse(format!(
                        "round trip error {error:.3e} px at pixel ({}, {})",
                        px[0], px[1]
                    ));
                }
                max_radius = max_radius.max(self.normalised(ideal).norm());
            }
        }
        let [k1, k2, _, _, k3] = self.coefficients;
        let limit = 1.25 * max_radius;
        for i in 0..=400 {
            let r = limit * f64::from(i) / 400.0;
            let r2 = r * r;
            let slope = 1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + 7.0 * k3 * r2));
            if slope <= 0.0 {
                return refuse(format!(
                    "the radial distortion folds over at normalised radius {r:.4} (inside \
                     1.25 x the image's radius {max_radius:.4})"
                ));
            }
            // The full map (with tangential terms) must not fold either: probe along both axes
            // and both diagonals.
            for (dx, dy) in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)] {
                for diagonal in [false, true] {
                    let (ux, uy) = if diagonal {
                        (
                            (dx - dy) * std::f64::consts::FRAC_1_SQRT_2,
                            (dx + dy) * std::f64::consts::FRAC_1_SQRT_2,
                        )
                    } else {
                        (dx, dy)
                    };
                    let (_, jacobian) = self.distort_normalised(Vector2::new(r * ux, r * uy));
                    if jacobian.determinant() <= 0.0 {
                        return refuse(format!(
                            "the distortion folds over at normalised radius {r:.4}"
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strong_lens() -> PlumbBob {
        PlumbBob::new(
            2500.0,
            2520.0,
            790.0,
            610.0,
            [-0.25, 0.12, 8e-4, -6e-4, -0.02],
        )
        .unwrap()
    }

    #[test]
    fn distortion_round_trip_over_the_image_and_beyond() {
        let lens = strong_lens();
        lens.check_invertible(1600, 1200).unwrap();
        for gx in -2..=18 {
            for gy in -2..=14 {
                let ideal = [f64::from(gx) * 100.0, f64::from(gy) * 100.0];
                let seen = lens.distort(ideal);
                let back = lens.undistort(seen).unwrap();
                assert!(
                    (back[0] - ideal[0]).abs() < 1e-7 && (back[1] - ideal[1]).abs() < 1e-7,
                    "{ideal:?} -> {seen:?} -> {back:?}"
                );
            }
        }
    }

    #[test]
    fn distortion_matches_the_formula_written_out() {
        let lens = strong_lens();
        let [k1, k2, t1, t2, k3] = lens.coefficients;
        let (u, v) = (1400.0, 200.0);
        let (x, y) = ((u - lens.cx) / lens.fx, (v - lens.cy) / lens.fy);
        let r2 = x * x + y * y;
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        let xd = x * radial + 2.0 * t1 * x * y + t2 * (r2 + 2.0 * x * x);
        let yd = y * radial + t1 * (r2 + 2.0 * y * y) + 2.0 * t2 * x * y;
        let seen = lens.distort([u, v]);
        assert!((seen[0] - (lens.fx * xd + lens.cx)).abs() < 1e-9);
        assert!((seen[1] - (lens.fy * yd + lens.cy)).abs() < 1e-9);
    }

    #[test]
    fn zero_coefficients_are_the_identity() {
        let lens = PlumbBob::new(1000.0, 1000.0, 800.0, 600.0, [0.0; 5]).unwrap();
        assert_eq!(lens.undistort([12.5, 1100.25]).unwrap(), [12.5, 1100.25]);
        assert_eq!(lens.distort([12.5, 1100.25]), [12.5, 1100.25]);
    }

    #[test]
    fn folding_distortion_is_refused() {
        // Strong barrel distortion: r (1 + k1 r²) stops increasing at r = 1/sqrt(3 |k1|) ≈ 0.58,
        // inside this short-focal-length image (corner radius 1.0).
        let lens = PlumbBob::new(1000.0, 1000.0, 800.0, 600.0, [-1.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(matches!(
            lens.check_invertible(1600, 1200),
            Err(CalibrationError::Distortion { .. })
        ));
    }

    #[test]
    fn bad_numbers_are_refused() {
        assert!(PlumbBob::new(f64::NAN, 1.0, 0.0, 0.0, [0.0; 5]).is_err());
        assert!(PlumbBob::new(1.0, 1.0, 0.0, 0.0, [0.0, f64::INFINITY, 0.0, 0.0, 0.0]).is_err());
        assert!(PlumbBob::new(-1.0, 1.0, 0.0, 0.0, [0.0; 5]).is_err());
        let lens = strong_lens();
        assert!(lens.undistort([f64::NAN, 0.0]).is_err());
    }
}
