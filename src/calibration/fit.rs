//! Fitting a calibration to pixel ↔ table correspondences: Hartley-normalised linear least
//! squares, optionally inside a seeded RANSAC loop, then the same [`validate`] as at load.
//!
//! * homography (≥ 4 points): the direct linear transform on normalised coordinates, solved by
//!   SVD (minimises the algebraic error, which after Hartley normalisation is close to the
//!   geometric one for the mild perspective of a microscope);
//! * affine (≥ 3) and similarity (≥ 2): ordinary least squares of the table-side error.
//!   A similarity is either a scaled rotation or a scaled mirror (a camera whose image y runs
//!   down while the table's y runs up is a mirror); [`Handedness::Auto`] fits both and keeps
//!   the better one, which needs at least 3 non-collinear points.
//!
//! Pixels are undistorted first when the setup has a lens model. Residuals are reported both
//! ways (see [`Residual`]): image side in pixels (the known table point drawn into the image,
//! distortion included, against the measured pixel) and table side in micrometres (the
//! measured pixel mapped to the table against the known table point). RANSAC classifies on
//! the image-side residual, and the residual limit applies to it.

use nalgebra::{DMatrix, DVector, Matrix3};

use super::distortion::PlumbBob;
use super::error::{CalibrationError, PointSide};
use super::mapping::{Calibration, FitRecord, Residual, Setup};
use super::plane::{self, Model};
use super::rng::SplitMix64;
use super::validate::{summarise, validate, ValidationLimits};

/// One pixel ↔ table pair: the measured pixel `[x, y]` and the known table point `[x, y]`
/// in meters.
pub type Correspondence = ([f64; 2], [f64; 2]);

/// More correspondences than this are refused (the duplicate check is quadratic, and no
/// calibration target has that many points).
pub const MAX_POINTS: usize = 10_000;

/// Points closer than this in the image count as the same point.
pub const DUPLICATE_PIXEL_TOLERANCE: f64 = 1e-6;
/// Table points closer than this (meters) count as the same point.
pub const DUPLICATE_TABLE_TOLERANCE: f64 = 1e-12;
/// Points are refused as collinear when their spread across the best-fitting line is less
/// than this fraction of their spread along it (standard deviations).
pub const MIN_SPREAD_RATIO: f64 = 0.01;

/// Whether a similarity may mirror the image.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Handedness {
    /// Fit a rotation and a mirror, keep the better (needs 3 non-collinear points).
    #[default]
    Auto,
    /// A scaled rotation only.
    Proper,
    /// A scaled mirror only.
    Mirrored,
}

/// Robust fitting settings.
#[derive(Clone, Debug, PartialEq)]
pub struct RansacOptions {
    /// A correspondence is an inlier when its image-side residual is at most this, pixels.
    pub threshold_px: f64,
    /// Upper bound on the number of random minimal samples.
    pub max_iterations: usize,
    /// Stop early once a sample with only inliers has been drawn with this probability.
    pub confidence: f64,
    /// Seed of the sample generator: the same seed and points give the same result.
    pub seed: u64,
    /// Refuse the fit when fewer than this fraction of the points are inliers.
    pub min_inlier_fraction: f64,
}

impl Default for RansacOptions {
    fn default() -> Self {
        RansacOptions {
            threshold_px: 1.0,
            max_iterations: 2000,
            confidence: 0.999,
            seed: 0x5eed_f1be,
            min_inlier_fraction: 0.5,
        }
    }
}

/// Everything a fit needs besides the correspondences and the model.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FitOptions {
    /// Frames, lens, image size, table height and reference position of the result.
    pub setup: Setup,
    /// The limits the result is validated against.
    pub limits: ValidationLimits,
    /// `None`: least squares over all points.
    pub ransac: Option<RansacOptions>,
    /// Only used by the similarity model.
    pub handedness: Handedness,
}

/// A validated calibration and how well it fits.
#[derive(Clone, Debug)]
pub struct FitReport {
    pub calibration: Calibration,
    /// One per correspondence, in input order (outliers included).
    pub residuals: Vec<Residual>,
    /// Indices of the correspondences RANSAC rejected (empty without RANSAC).
    pub outliers: Vec<usize>,
    /// Over the inliers: image-side RMS and maximum, pixels.
    pub rms_px: f64,
    pub max_px: f64,
    /// Over the inliers: table-side RMS and maximum, micrometres.
    pub rms_um: f64,
    pub max_um: f64,
    /// Whether the image is a mirror image of the table (negative Jacobian determinant).
    pub mirrored: bool,
    /// Samples RANSAC drew, if it ran.
    pub ransac_iterations: Option<usize>,
}

impl FitReport {
    /// Number of correspondences the result was fitted to.
    pub fn inliers(&self) -> usize {
        self.residuals.len() - self.outliers.len()
    }
}

/// Fits `model` to `(pixel, table)` correspondences (pixels as measured; table points in
/// meters at the setup's reference table position) and validates the result.
///
/// ```
/// use fiber_ends::calibration::{fit, synthetic, FitOptions, Model};
/// let truth = synthetic::example_pixel_to_table();
/// let points = synthetic::grid_correspondences(&truth, None, [1600, 1200], [6, 5], 0.1, 7);
/// let report = fit(&points, Model::Homography, &FitOptions::default()).unwrap();
/// assert!(report.rms_px < 0.2 && report.max_px < 0.5);
/// let table = report.calibration.pixel_to_frame([800.0, 600.0], "xy_table", None).unwrap();
/// assert!((table[0] - 1e-3).abs() < 1e-6 && (table[1] - 2e-3).abs() < 1e-6);
/// ```
pub fn fit(
    correspondences: &[Correspondence],
    model: Model,
    options: &FitOptions,
) -> Result<FitReport, CalibrationError> {
    options.limits.check()?;
    check_correspondences(correspondences, model, options.handedness)?;
    let lens = options.setup.lens()?;
    if let Some(lens) = &lens {
        let [w, h] = options.setup.image_size;
        lens.check_invertible(w, h)?;
    }
    let measured: Vec<[f64; 2]> = correspondences.iter().map(|c| c.0).collect();
    let tables: Vec<[f64; 2]> = correspondences.iter().map(|c| c.1).collect();
    let ideal = measured
        .iter()
        .map(|&px| lens.as_ref().map_or(Ok(px), |l| l.undistort(px)))
        .collect::<Result<Vec<_>, _>>()?;

    let all: Vec<usize> = (0..correspondences.len()).collect();
    let (matrix, inliers, iterations, threshold) = match &options.ransac {
        None => (
            solve(model, options.handedness, &ideal, &tables, &all)?,
            all,
            None,
            None,
        ),
        Some(ransac) => {
            let data = Data {
                model,
                handedness: options.handedness,
                ideal: &ideal,
                tables: &tables,
                measured: &measured,
                lens: lens.as_ref(),
            };
            let (matrix, inliers, iterations) = run_ransac(&data, ransac)?;
            // The consensus set must stand on its own (e.g. not be collinear).
            let consensus: Vec<_> = inliers.iter().map(|&i| correspondences[i]).collect();
            check_correspondences(&consensus, model, options.handedness)?;
            (matrix, inliers, Some(iterations), Some(ransac.threshold_px))
        }
    };
    let mut is_inlier = vec![false; correspondences.len()];
    for &i in &inliers {
        is_inlier[i] = true;
    }
    let outliers: Vec<usize> = (0..correspondences.len())
        .filter(|&i| !is_inlier[i])
        .collect();

    let rows = plane::to_rows(&scaled(&matrix));
    // First without the record, to measure the residuals the record must hold...
    let provisional = validate(
        &options.setup.with_mapping(model, rows, None),
        &options.limits,
    )?;
    let residuals = correspondences
        .iter()
        .map(|&(px, table)| provisional.residual(px, table))
        .collect::<Result<Vec<_>, _>>()?;
    let [rms_px, max_px, rms_um, max_um] = summarise(&residuals, inliers.iter().copied());
    let record = FitRecord {
        points: correspondences
            .iter()
            .map(|(p, t)| [p[0], p[1], t[0], t[1]])
            .collect(),
        outliers: outliers.clone(),
        ransac_threshold_px: threshold,
        rms_px,
        max_px,
        rms_um,
        max_um,
    };
    // ...then through the same gate as a file at start-up, residual limit included.
    let calibration = validate(
        &options.setup.with_mapping(model, rows, Some(record)),
        &options.limits,
    )?;
    let [w, h] = options.setup.image_size;
    let centre = [f64::from(w) / 2.0, f64::from(h) / 2.0];
    let mirrored = mirrored_at(&calibration, centre);
    Ok(FitReport {
        calibration,
        residuals,
        outliers,
        rms_px,
        max_px,
        rms_um,
        max_um,
        mirrored,
        ransac_iterations: iterations,
    })
}

fn mirrored_at(calibration: &Calibration, px: [f64; 2]) -> bool {
    let m = calibration.pixel_to_table_matrix();
    let ideal = calibration.undistort(px).unwrap_or(px);
    let w = plane::divisor(m, ideal);
    // The Jacobian's determinant has the sign of det(M) / w³.
    m.determinant() / (w * w * w) < 0.0
}

/// Scales the matrix so its last element is 1 when that is well defined (always for affine
/// and similarity maps), else to unit Frobenius norm.
fn scaled(matrix: &Matrix3<f64>) -> Matrix3<f64> {
    let last = matrix[(2, 2)];
    if last.abs() > 1e-12 * matrix.norm() {
        matrix / last
    } else {
        matrix / matrix.norm()
    }
}

/// The refusals that depend only on the correspondences: how many, finite values,
/// duplicates, enough of them, collinearity.
pub fn check_correspondences(
    correspondences: &[Correspondence],
    model: Model,
    handedness: Handedness,
) -> Result<(), CalibrationError> {
    if correspondences.len() > MAX_POINTS {
        return Err(CalibrationError::invalid(
            "correspondences",
            format!(
                "at most {MAX_POINTS} are accepted, got {}",
                correspondences.len()
            ),
        ));
    }
    for (i, (px, table)) in correspondences.iter().enumerate() {
        if !(px[0].is_finite() && px[1].is_finite()) {
            return Err(CalibrationError::non_finite(format!(
                "the pixel of point {i}"
            )));
        }
        if !(table[0].is_finite() && table[1].is_finite()) {
            return Err(CalibrationError::non_finite(format!(
                "the table position of point {i}"
            )));
        }
    }
    for (i, a) in correspondences.iter().enumerate() {
        for (j, b) in correspondences.iter().enumerate().skip(i + 1) {
            for (side, tolerance, p, q) in [
                (PointSide::Pixel, DUPLICATE_PIXEL_TOLERANCE, a.0, b.0),
                (PointSide::Table, DUPLICATE_TABLE_TOLERANCE, a.1, b.1),
            ] {
                if (p[0] - q[0]).hypot(p[1] - q[1]) <= tolerance {
                    return Err(CalibrationError::DuplicatePoint {
                        first: i,
                        second: j,
                        side,
                    });
                }
            }
        }
    }
    if correspondences.len() < model.min_points() {
        return Err(CalibrationError::TooFewPoints {
            model,
            needed: model.min_points(),
            got: correspondences.len(),
        });
    }
    if model == Model::Homography && correspondences.len() == 4 {
        // With exactly four points each must be off the line through the other three, or the
        // homography is undetermined (or, with noise, wildly unstable).
        for skip in 0..4 {
            for side in [PointSide::Pixel, PointSide::Table] {
                let triple: Vec<[f64; 2]> = (0..4)
                    .filter(|&i| i != skip)
                    .map(|i| {
                        if side == PointSide::Pixel {
                            correspondences[i].0
                        } else {
                            correspondences[i].1
                        }
                    })
                    .collect();
                if spread_ratio(&triple) < MIN_SPREAD_RATIO {
                    let others: Vec<String> = (0..4)
                        .filter(|&i| i != skip)
                        .map(|i| i.to_string())
                        .collect();
                    return Err(CalibrationError::DegeneratePoints {
                        model,
                        reason: format!(
                            "the {side} points {} are (nearly) on one line; a homography from \
                             four points needs no three collinear",
                            others.join(", ")
                        ),
                    });
                }
            }
        }
    }
    let needs_spread = match model {
        Model::Homography | Model::Affine => true,
        Model::Similarity => handedness == Handedness::Auto,
    };
    if needs_spread {
        for side in [PointSide::Pixel, PointSide::Table] {
            let points: Vec<[f64; 2]> = correspondences
                .iter()
                .map(|c| if side == PointSide::Pixel { c.0 } else { c.1 })
                .collect();
            let ratio = spread_ratio(&points);
            if ratio < MIN_SPREAD_RATIO {
                if model == Model::Similarity {
                    return Err(CalibrationError::AmbiguousHandedness);
                }
                return Err(CalibrationError::CollinearPoints {
                    side,
                    detail: format!(
                        "their spread across the best-fitting line is {:.3} % of the spread along \
                         it (at least {} % needed)",
                        100.0 * ratio,
                        100.0 * MIN_SPREAD_RATIO
                    ),
                });
            }
        }
    }
    Ok(())
}

/// Standard deviation across the best-fitting line over that along it (0 for collinear).
fn spread_ratio(points: &[[f64; 2]]) -> f64 {
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    // Eigenvalues of the 2x2 scatter matrix.
    let mean = (sxx + syy) / 2.0;
    let spread = ((sxx - syy) / 2.0).hypot(sxy);
    let (large, small) = (mean + spread, (mean - spread).max(0.0));
    if large <= 0.0 {
        0.0
    } else {
        (small / large).sqrt()
    }
}

/// Least squares through an SVD with a bounded iteration count (never loops on bad input).
fn least_squares(a: DMatrix<f64>, b: DVector<f64>) -> Option<DVector<f64>> {
    let svd = nalgebra::SVD::try_new(a, true, true, 1e-15, 10_000)?;
    let largest = svd.singular_values.max();
    let x = svd.solve(&b, largest * 1e-12).ok()?;
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The model through the points `subset`, in ideal pixel → table coordinates.
fn solve(
    model: Model,
    handedness: Handedness,
    ideal: &[[f64; 2]],
    tables: &[[f64; 2]],
    subset: &[usize],
) -> Result<Matrix3<f64>, CalibrationError> {
    let degenerate = |reason: &str| CalibrationError::DegeneratePoints {
        model,
        reason: reason.to_string(),
    };
    let pixels: Vec<[f64; 2]> = subset.iter().map(|&i| ideal[i]).collect();
    let targets: Vec<[f64; 2]> = subset.iter().map(|&i| tables[i]).collect();
    let (Some(t_pixel), Some(t_table)) = (
        plane::normalising_transform(&pixels),
        plane::normalising_transform(&targets),
    ) else {
        return Err(degenerate("all points coincide"));
    };
    let p: Vec<[f64; 2]> = pixels
        .iter()
        .filter_map(|&x| plane::apply(&t_pixel, x))
        .collect();
    let t: Vec<[f64; 2]> = targets
        .iter()
        .filter_map(|&x| plane::apply(&t_table, x))
        .collect();
    let n = p.len();

    let normalised = match model {
        Model::Homography => {
            // Two rows per point; padded with zero rows to at least 9 so the SVD yields the
            // full right singular basis (the null vector is the last one).
            let rows = (2 * n).max(9);
            let mut a = DMatrix::<f64>::zeros(rows, 9);
            for (k, (pk, tk)) in p.iter().zip(&t).enumerate() {
                let ([u, v], [x, y]) = (*pk, *tk);
                let r = 2 * k;
                a.row_mut(r)
                    .copy_from_slice(&[0.0, 0.0, 0.0, -u, -v, -1.0, y * u, y * v, y]);
                a.row_mut(r + 1)
                    .copy_from_slice(&[u, v, 1.0, 0.0, 0.0, 0.0, -x * u, -x * v, -x]);
            }
            let svd = nalgebra::SVD::try_new(a, false, true, 1e-15, 10_000)
                .ok_or_else(|| degenerate("the SVD did not converge"))?;
            let v_t = svd
                .v_t
                .ok_or_else(|| degenerate("the SVD did not converge"))?;
            let s = &svd.singular_values;
            // Sorted descending: s[8] is the (near-)null direction; a second tiny one means
            // the solution is not unique (e.g. three of four points on a line).
            if s[7] <= 1e-10 * s[0] {
                return Err(degenerate(
                    "too many points lie on one line (e.g. three of four); add points off it",
                ));
            }
            let h = v_t.row(8);
            Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8])
        }
        Model::Affine => {
            let mut a = DMatrix::<f64>::zeros(2 * n, 6);
            let mut b = DVector::<f64>::zeros(2 * n);
            for (k, (pk, tk)) in p.iter().zip(&t).enumerate() {
                let [u, v] = *pk;
                a.row_mut(2 * k)
                    .copy_from_slice(&[u, v, 1.0, 0.0, 0.0, 0.0]);
                a.row_mut(2 * k + 1)
                    .copy_from_slice(&[0.0, 0.0, 0.0, u, v, 1.0]);
                b[2 * k] = tk[0];
                b[2 * k + 1] = tk[1];
            }
            let x = least_squares(a, b)
                .ok_or_else(|| degenerate("the least-squares system is singular"))?;
            Matrix3::new(x[0], x[1], x[2], x[3], x[4], x[5], 0.0, 0.0, 1.0)
        }
        Model::Similarity => {
            let candidates: &[bool] = match handedness {
                Handedness::Auto => &[false, true],
                Handedness::Proper => &[false],
                Handedness::Mirrored => &[true],
            };
            let mut best: Option<(f64, Matrix3<f64>)> = None;
            for &mirror in candidates {
                // Proper:   x = a u - b v + c,  y = b u + a v + f
                // Mirrored: x = a u + b v + c,  y = b u - a v + f
                let sign = if mirror { -1.0 } else { 1.0 };
                let mut a = DMatrix::<f64>::zeros(2 * n, 4);
                let mut b = DVector::<f64>::zeros(2 * n);
                for (k, (pk, tk)) in p.iter().zip(&t).enumerate() {
                    let [u, v] = *pk;
                    a.row_mut(2 * k).copy_from_slice(&[u, -sign * v, 1.0, 0.0]);
                    a.row_mut(2 * k + 1)
                        .copy_from_slice(&[sign * v, u, 0.0, 1.0]);
                    b[2 * k] = tk[0];
                    b[2 * k + 1] = tk[1];
                }
                let Some(x) = least_squares(a.clone(), b.clone()) else {
                    continue;
                };
                let error = (a * &x - b).norm_squared();
                let m = Matrix3::new(
                    x[0],
                    -sign * x[1],
                    x[2],
                    x[1],
                    sign * x[0],
                    x[3],
                    0.0,
                    0.0,
                    1.0,
                );
                if best.as_ref().is_none_or(|(e, _)| error < *e) {
                    best = Some((error, m));
                }
            }
            best.ok_or_else(|| degenerate("the least-squares system is singular"))?
                .1
        }
    };
    let inverse_table = t_table
        .try_inverse()
        .ok_or_else(|| degenerate("the table points coincide"))?;
    Ok(inverse_table * normalised * t_pixel)
}

struct Data<'a> {
    model: Model,
    handedness: Handedness,
    ideal: &'a [[f64; 2]],
    tables: &'a [[f64; 2]],
    measured: &'a [[f64; 2]],
    lens: Option<&'a PlumbBob>,
}

impl Data<'_> {
    /// Image-side residual of every point under `matrix` (infinite where it cannot be drawn).
    fn image_residuals(&self, matrix: &Matrix3<f64>) -> Vec<f64> {
        let Some(inverse) = matrix.try_inverse() else {
            return vec![f64::INFINITY; self.tables.len()];
        };
        self.tables
            .iter()
            .zip(self.measured)
            .map(|(&table, &px)| match plane::apply(&inverse, table) {
                Some(ideal) => {
                    let drawn = self.lens.map_or(ideal, |l| l.distort(ideal));
                    let r = (drawn[0] - px[0]).hypot(drawn[1] - px[1]);
                    if r.is_finite() {
                        r
                    } else {
                        f64::INFINITY
                    }
                }
                None => f64::INFINITY,
            })
            .collect()
    }

    fn sample_is_degenerate(&self, sample: &[usize]) -> bool {
        let spread_needed = self.model != Model::Similarity;
        let triples_ok = |points: &dyn Fn(usize) -> [f64; 2]| {
            for a in 0..sample.len() {
                for b in a + 1..sample.len() {
                    for c in b + 1..sample.len() {
                        let tri = [points(sample[a]), points(sample[b]), points(sample[c])];
                        if spread_ratio(&tri) < MIN_SPREAD_RATIO {
                            return false;
                        }
                    }
                }
            }
            true
        };
        spread_needed && !(triples_ok(&|i| self.ideal[i]) && triples_ok(&|i| self.tables[i]))
    }
}

/// Inlier indices and the sum of their squared residuals.
fn score(residuals: &[f64], threshold: f64) -> (Vec<usize>, f64) {
    let inliers: Vec<usize> = (0..residuals.len())
        .filter(|&i| residuals[i] <= threshold)
        .collect();
    let sse = inliers.iter().map(|&i| residuals[i] * residuals[i]).sum();
    (inliers, sse)
}

fn run_ransac(
    data: &Data<'_>,
    options: &RansacOptions,
) -> Result<(Matrix3<f64>, Vec<usize>, usize), CalibrationError> {
    let failed = |reason: String| CalibrationError::RansacFailed { reason };
    let valid = options.threshold_px.is_finite()
        && options.threshold_px > 0.0
        && options.max_iterations > 0
        && (0.0..1.0).contains(&options.confidence)
        && (0.0..=1.0).contains(&options.min_inlier_fraction);
    if !valid {
        return Err(failed(format!(
            "invalid settings (threshold {} px must be positive, confidence {} in [0, 1), \
             min_inlier_fraction {} in [0, 1], at least one iteration)",
            options.threshold_px, options.confidence, options.min_inlier_fraction
        )));
    }
    let n = data.ideal.len();
    let k = data.model.min_points();
    if n <= k {
        return Err(failed(format!(
            "needs more than the {k} points a {} is determined by, got {n}",
            data.model
        )));
    }
    // With two points a similarity's handedness is open; try both for every sample.
    let handedness_options: &[Handedness] = match (data.model, data.handedness) {
        (Model::Similarity, Handedness::Auto) => &[Handedness::Proper, Handedness::Mirrored],
        (_, h) => match h {
            Handedness::Auto => &[Handedness::Auto],
            Handedness::Proper => &[Handedness::Proper],
            Handedness::Mirrored => &[Handedness::Mirrored],
        },
    };

    let mut rng = SplitMix64::new(options.seed);
    let mut best: Option<(Vec<usize>, f64, Handedness)> = None;
    let mut needed = options.max_iterations;
    let mut iterations = 0;
    let mut sample = Vec::with_capacity(k);
    while iterations < needed {
        iterations += 1;
        sample.clear();
        while sample.len() < k {
            let i = rng.below(n);
            if !sample.contains(&i) {
                sample.push(i);
            }
        }
        if data.sample_is_degenerate(&sample) {
            continue;
        }
        for &handedness in handedness_options {
            let Ok(matrix) = solve(data.model, handedness, data.ideal, data.tables, &sample) else {
                continue;
            };
            let (inliers, sse) = score(&data.image_residuals(&matrix), options.threshold_px);
            let better = match &best {
                None => true,
                Some((b, b_sse, _)) => {
                    inliers.len() > b.len() || (inliers.len() == b.len() && sse < *b_sse)
                }
            };
            if better {
                let w = inliers.len() as f64 / n as f64;
                let all_good = w.powi(k as i32);
                if all_good >= 1.0 {
                    needed = iterations;
                } else if all_good > 0.0 {
                    let estimate = ((1.0 - options.confidence).ln() / (1.0 - all_good).ln()).ceil();
                    if estimate.is_finite() && estimate >= 0.0 {
                        needed = needed.min((estimate as usize).max(iterations));
                    }
                }
                best = Some((inliers, sse, handedness));
            }
        }
    }
    let Some((mut inliers, _, handedness)) = best else {
        return Err(failed(format!(
            "no non-degenerate sample in {iterations} draws"
        )));
    };
    // Refit on the consensus set until it stops changing.
    let mut matrix = solve(data.model, handedness, data.ideal, data.tables, &inliers)?;
    for _ in 0..10 {
        let (next, _) = score(&data.image_residuals(&matrix), options.threshold_px);
        if next == inliers || next.len() < k {
            break;
        }
        inliers = next;
        matrix = solve(data.model, handedness, data.ideal, data.tables, &inliers)?;
    }
    let required = ((options.min_inlier_fraction * n as f64).ceil() as usize).max(k + 1);
    if inliers.len() < required {
        return Err(failed(format!(
            "only {} of {n} points agree within {} px (at least {required} needed)",
            inliers.len(),
            options.threshold_px
        )));
    }
    Ok((matrix, inliers, iterations))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::synthetic::{
        example_lens, example_pixel_to_table, grid_correspondences,
    };
    use crate::calibration::CameraSpec;

    const SIZE: [u32; 2] = [1600, 1200];

    /// Largest distance between where `report` and `truth` put a 17 x 13 grid of pixels over
    /// the whole image (corners included), meters.
    fn max_map_error(report: &FitReport, truth: &Matrix3<f64>) -> f64 {
        let mut worst: f64 = 0.0;
        for gx in 0..17 {
            for gy in 0..13 {
                let px = [100.0 * f64::from(gx), 100.0 * f64::from(gy)];
                let ideal = report.calibration.undistort(px).unwrap();
                let expected = plane::apply(truth, ideal).unwrap();
                let got = report.calibration.pixel_to_table(px).unwrap();
                worst = worst.max((got[0] - expected[0]).hypot(got[1] - expected[1]));
            }
        }
        worst
    }

    /// The example without its tilt.
    fn affine_truth() -> Matrix3<f64> {
        let mut m = example_pixel_to_table();
        m[(2, 0)] = 0.0;
        m[(2, 1)] = 0.0;
        m
    }

    /// A scaled mirror close to the example.
    fn similarity_truth() -> Matrix3<f64> {
        let m = affine_truth();
        let (a, b) = (m[(0, 0)], m[(1, 0)]);
        Matrix3::new(a, b, m[(0, 2)], b, -a, m[(1, 2)], 0.0, 0.0, 1.0)
    }

    #[test]
    fn noise_free_points_give_the_exact_map_for_every_model() {
        let homography = example_pixel_to_table();
        let affine = affine_truth();
        let similarity = similarity_truth();
        for (model, truth) in [
            (Model::Homography, homography),
            (Model::Affine, affine),
            (Model::Similarity, similarity),
        ] {
            let points = grid_correspondences(&truth, None, SIZE, [5, 4], 0.0, 1);
            let report = fit(&points, model, &FitOptions::default()).unwrap();
            let error = max_map_error(&report, &truth);
            // 1e-12 m is 2e-7 px at 4.8 µm/px: rounding only.
            assert!(error < 1e-12, "{model}: {error}");
            assert!(report.max_px < 1e-6, "{model}: {}", report.max_px);
            assert!(report.mirrored, "{model}: the example image is mirrored");
        }
    }

    #[test]
    fn noisy_homography_is_recovered_within_tolerance() {
        // 63 points on a 9 x 7 grid spanning 90 % of the image, 0.2 px noise per axis. The
        // fitted map is then off by a few hundredths of a pixel in the middle of the field and
        // most at the corners, outside the grid (over 60 seeds: median 0.18 px, maximum
        // 0.33 px there). Stated tolerance: 0.4 px (1.9 µm) everywhere in the image, corners
        // included, and 0.1 px at the centre.
        let truth = example_pixel_to_table();
        for seed in 1..=10 {
            let points = grid_correspondences(&truth, None, SIZE, [9, 7], 0.2, seed);
            let report = fit(&points, Model::Homography, &FitOptions::default()).unwrap();
            let error = max_map_error(&report, &truth);
            assert!(error < 0.4 * 4.8e-6, "seed {seed}: {:.3} µm", error * 1e6);
            let centre = report.calibration.pixel_to_table([800.0, 600.0]).unwrap();
            let expected = plane::apply(&truth, [800.0, 600.0]).unwrap();
            let centre_error = (centre[0] - expected[0]).hypot(centre[1] - expected[1]);
            assert!(
                centre_error < 0.1 * 4.8e-6,
                "seed {seed}: {:.3} µm",
                centre_error * 1e6
            );
            // The residuals measure the noise: RMS of a 2D Gaussian with 0.2 px per axis is
            // 0.28 px, a little less after fitting 8 parameters to 126 coordinates.
            assert!(
                (0.2..0.36).contains(&report.rms_px),
                "seed {seed}: {}",
                report.rms_px
            );
        }
    }

    #[test]
    fn residuals_are_reported_as_independently_computed() {
        let truth = example_pixel_to_table();
        let points = grid_correspondences(&truth, None, SIZE, [6, 5], 0.5, 3);
        let report = fit(&points, Model::Homography, &FitOptions::default()).unwrap();
        let rows = report.calibration.spec().pixel_to_table;
        let map = |p: [f64; 2]| {
            let w = rows[2][0] * p[0] + rows[2][1] * p[1] + rows[2][2];
            [
                (rows[0][0] * p[0] + rows[0][1] * p[1] + rows[0][2]) / w,
                (rows[1][0] * p[0] + rows[1][1] * p[1] + rows[1][2]) / w,
            ]
        };
        let inverse = plane::from_rows(&rows).try_inverse().unwrap();
        let (mut sum_px, mut max_px, mut sum_m, mut max_m) = (0.0, 0.0_f64, 0.0, 0.0_f64);
        for (i, (px, table)) in points.iter().enumerate() {
            let mapped = map(*px);
            let table_error = (mapped[0] - table[0]).hypot(mapped[1] - table[1]);
            let t = inverse * nalgebra::Vector3::new(table[0], table[1], 1.0);
            let image_error = (t.x / t.z - px[0]).hypot(t.y / t.z - px[1]);
            assert!((report.residuals[i].table_m - table_error).abs() < 1e-15);
            assert!((report.residuals[i].image_px - image_error).abs() < 1e-9);
            sum_px += image_error * image_error;
            sum_m += table_error * table_error;
            max_px = max_px.max(image_error);
            max_m = max_m.max(table_error);
        }
        let n = points.len() as f64;
        assert!((report.rms_px - (sum_px / n).sqrt()).abs() < 1e-9);
        assert!((report.max_px - max_px).abs() < 1e-9);
        assert!((report.rms_um - (sum_m / n).sqrt() * 1e6).abs() < 1e-9);
        assert!((report.max_um - max_m * 1e6).abs() < 1e-9);
        // Both directions agree up to the local scale (4.8 µm/px).
        assert!((report.rms_um / report.rms_px - 4.8).abs() < 0.1);
        let record = report.calibration.spec().fit.as_ref().unwrap();
        assert_eq!(record.points.len(), points.len());
        assert_eq!(record.max_px, report.max_px);
    }

    #[test]
    fn the_lens_model_is_used_when_fitting() {
        let truth = example_pixel_to_table();
        let lens = example_lens();
        let points = grid_correspondences(&truth, Some(&lens), SIZE, [9, 7], 0.05, 5);
        let with_lens = FitOptions {
            setup: Setup {
                camera: Some(CameraSpec::from_lens(&lens, SIZE)),
                ..Setup::default()
            },
            ..FitOptions::default()
        };
        let report = fit(&points, Model::Homography, &with_lens).unwrap();
        assert!(report.max_px < 0.25, "{}", report.max_px);
        assert!(max_map_error(&report, &truth) < 0.1 * 4.8e-6);
        // Ignoring the 1.5 px barrel distortion leaves it in the residuals.
        let without = fit(&points, Model::Homography, &FitOptions::default()).unwrap();
        assert!(
            without.max_px > 2.0 * report.max_px,
            "{} vs {}",
            without.max_px,
            report.max_px
        );
    }

    fn with_outliers(seed: u64) -> (Vec<Correspondence>, Vec<usize>) {
        let truth = example_pixel_to_table();
        let mut points = grid_correspondences(&truth, None, SIZE, [8, 6], 0.2, seed);
        let injected = vec![2, 9, 17, 23, 30, 41, 46];
        let mut rng = SplitMix64::new(seed ^ 0xbad);
        for &i in &injected {
            // A mis-click or a wrong grid index: 15 to 200 px off.
            let angle = std::f64::consts::TAU * rng.unit();
            let distance = 15.0 + 185.0 * rng.unit();
            points[i].0[0] += distance * angle.cos();
            points[i].0[1] += distance * angle.sin();
        }
        (points, injected)
    }

    #[test]
    fn ransac_finds_the_injected_outliers_deterministically() {
        for model in [Model::Homography, Model::Affine] {
            for seed in [1, 2, 3] {
                let (points, injected) = with_outliers(seed);
                let options = FitOptions {
                    ransac: Some(RansacOptions {
                        threshold_px: 1.5,
                        ..RansacOptions::default()
                    }),
                    ..FitOptions::default()
                };
                // The affine model cannot follow the tilt: allow its systematic error.
                let options = if model == Model::Affine {
                    FitOptions {
                        ransac: Some(RansacOptions {
                            threshold_px: 4.0,
                            ..RansacOptions::default()
                        }),
                        limits: ValidationLimits {
                            max_residual_px: Some(4.0),
                            ..ValidationLimits::default()
                        },
                        ..options
                    }
                } else {
                    options
                };
                let report = fit(&points, model, &options).unwrap();
                assert_eq!(report.outliers, injected, "{model} seed {seed}");
                assert_eq!(report.inliers(), points.len() - injected.len());
                let again = fit(&points, model, &options).unwrap();
                assert_eq!(again.ransac_iterations, report.ransac_iterations);
                assert_eq!(again.calibration.spec(), report.calibration.spec());
                let record = report.calibration.spec().fit.as_ref().unwrap();
                assert_eq!(record.outliers, injected);
                for &i in &injected {
                    assert!(report.residuals[i].image_px > 1.5);
                }
            }
        }
        // Least squares over everything is dragged off and refused by the residual limit.
        let (points, _) = with_outliers(1);
        let err = fit(&points, Model::Homography, &FitOptions::default()).unwrap_err();
        assert!(
            matches!(err, CalibrationError::ResidualTooLarge { .. }),
            "{err}"
        );
    }

    #[test]
    fn ransac_handles_mirrored_similarities_from_two_point_samples() {
        let truth = similarity_truth();
        let mut points = grid_correspondences(&truth, None, SIZE, [5, 4], 0.1, 9);
        points[7].0[0] += 40.0;
        let options = FitOptions {
            ransac: Some(RansacOptions::default()),
            ..FitOptions::default()
        };
        let report = fit(&points, Model::Similarity, &options).unwrap();
        assert_eq!(report.outliers, vec![7]);
        assert!(report.mirrored);
    }

    fn refusal(points: &[Correspondence], model: Model, options: &FitOptions) -> CalibrationError {
        match fit(points, model, options) {
            Ok(report) => panic!("{model} accepted with max residual {} px", report.max_px),
            Err(e) => e,
        }
    }

    #[test]
    fn every_refusal_case_is_refused() {
        let truth = example_pixel_to_table();
        let good = grid_correspondences(&truth, None, SIZE, [5, 4], 0.1, 11);
        let defaults = FitOptions::default();

        // Too few points for each model.
        for model in [Model::Homography, Model::Affine, Model::Similarity] {
            let err = refusal(&good[..model.min_points() - 1], model, &defaults);
            assert!(
                matches!(err, CalibrationError::TooFewPoints { needed, .. } if needed == model.min_points()),
                "{err}"
            );
        }
        assert!(matches!(
            refusal(&[], Model::Affine, &defaults),
            CalibrationError::TooFewPoints { got: 0, .. }
        ));
        let too_many = vec![good[0]; MAX_POINTS + 1];
        assert!(matches!(
            refusal(&too_many, Model::Affine, &defaults),
            CalibrationError::InvalidValue { .. }
        ));

        // Collinear points: one image row, on either side.
        let row: Vec<_> = good.iter().take(5).copied().collect();
        for model in [Model::Homography, Model::Affine] {
            let err = refusal(&row, model, &defaults);
            assert!(
                matches!(
                    err,
                    CalibrationError::CollinearPoints {
                        side: PointSide::Pixel,
                        ..
                    }
                ),
                "{model}: {err}"
            );
        }
        let mut table_line = good.clone();
        for (i, c) in table_line.iter_mut().enumerate() {
            c.1 = [1e-3 + 1e-4 * i as f64, 2e-3 + 2e-4 * i as f64];
        }
        assert!(matches!(
            refusal(&table_line, Model::Affine, &defaults),
            CalibrationError::CollinearPoints {
                side: PointSide::Table,
                ..
            }
        ));
        // Three of four on a line: no unique homography.
        let three_on_a_line = vec![good[0], good[1], good[2], good[6]];
        assert!(matches!(
            refusal(&three_on_a_line, Model::Homography, &defaults),
            CalibrationError::DegeneratePoints { .. }
        ));
        // Two points cannot tell a rotation from a mirror...
        assert!(matches!(
            refusal(&good[..2], Model::Similarity, &defaults),
            CalibrationError::AmbiguousHandedness
        ));
        // ...unless told.
        let told = FitOptions {
            handedness: Handedness::Mirrored,
            ..FitOptions::default()
        };
        assert!(fit(&good[..2], Model::Similarity, &told).is_ok());

        // Duplicates on either side.
        let mut duplicate = good.clone();
        duplicate[5].0 = duplicate[2].0;
        assert!(matches!(
            refusal(&duplicate, Model::Homography, &defaults),
            CalibrationError::DuplicatePoint {
                first: 2,
                second: 5,
                side: PointSide::Pixel
            }
        ));
        let mut duplicate = good.clone();
        duplicate[7].1 = duplicate[3].1;
        assert!(matches!(
            refusal(&duplicate, Model::Homography, &defaults),
            CalibrationError::DuplicatePoint {
                first: 3,
                second: 7,
                side: PointSide::Table
            }
        ));

        // NaN and infinity anywhere.
        for (i, side, axis, value) in [
            (0, 0, 0, f64::NAN),
            (4, 1, 1, f64::INFINITY),
            (9, 1, 0, f64::NEG_INFINITY),
        ] {
            let mut bad = good.clone();
            if side == 0 {
                bad[i].0[axis] = value;
            } else {
                bad[i].1[axis] = value;
            }
            let err = refusal(&bad, Model::Homography, &defaults);
            assert!(matches!(err, CalibrationError::NonFinite { .. }), "{err}");
            assert!(err.to_string().contains(&format!("point {i}")), "{err}");
        }

        // Table coordinates typed in millimetres: 1000x the scale the zoom allows.
        let millimetres: Vec<_> = good
            .iter()
            .map(|&(p, t)| (p, [t[0] * 1e3, t[1] * 1e3]))
            .collect();
        assert!(matches!(
            refusal(&millimetres, Model::Homography, &defaults),
            CalibrationError::ScaleOutOfBounds { .. }
        ));
        // Configurable bounds: the same good points refused by a tighter window.
        let tight = FitOptions {
            limits: ValidationLimits {
                min_meters_per_pixel: 1e-6,
                max_meters_per_pixel: 4e-6,
                ..ValidationLimits::default()
            },
            ..FitOptions::default()
        };
        assert!(matches!(
            refusal(&good, Model::Homography, &tight),
            CalibrationError::ScaleOutOfBounds { .. }
        ));

        // A map that collapses one direction (table y squeezed 30x): near-singular.
        let squeezed: Vec<_> = good
            .iter()
            .map(|&(p, t)| (p, [t[0], 2e-3 + (t[1] - 2e-3) / 30.0]))
            .collect();
        assert!(matches!(
            refusal(&squeezed, Model::Affine, &defaults),
            CalibrationError::NearSingular { .. }
        ));

        // Residuals above the limit: strong noise.
        let noisy = grid_correspondences(&truth, None, SIZE, [5, 4], 3.0, 12);
        assert!(matches!(
            refusal(&noisy, Model::Homography, &defaults),
            CalibrationError::ResidualTooLarge { .. }
        ));

        // RANSAC that cannot find a consensus.
        let strict = FitOptions {
            ransac: Some(RansacOptions {
                threshold_px: 0.01,
                ..RansacOptions::default()
            }),
            ..FitOptions::default()
        };
        assert!(matches!(
            refusal(&noisy, Model::Homography, &strict),
            CalibrationError::RansacFailed { .. }
        ));
        let no_redundancy = FitOptions {
            ransac: Some(RansacOptions::default()),
            ..FitOptions::default()
        };
        assert!(matches!(
            refusal(
                &[good[0], good[4], good[15], good[19]],
                Model::Homography,
                &no_redundancy
            ),
            CalibrationError::RansacFailed { .. }
        ));
    }

    #[test]
    fn spread_ratio_measures_collinearity() {
        assert_eq!(spread_ratio(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), 0.0);
        let square = spread_ratio(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
        assert!((square - 1.0).abs() < 1e-12);
        let thin = spread_ratio(&[[0.0, 0.0], [100.0, 0.0], [100.0, 0.5], [0.0, 0.5]]);
        assert!((thin - 0.005).abs() < 1e-9, "{thin}");
    }
}
