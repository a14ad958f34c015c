//! The image-plane to table-plane map: a homography, or its affine and similarity special cases.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::error::CalibrationError;

/// Which family of plane maps a calibration uses, from most to least general.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// 8 degrees of freedom: also covers a camera slightly tilted against the table.
    Homography,
    /// 6 degrees of freedom: rotation, scale per axis, shear and translation.
    Affine,
    /// 4 degrees of freedom: rotation (or a mirror), one scale and translation.
    Similarity,
}

impl Model {
    /// Fewest distinct correspondences that determine the model.
    pub fn min_points(self) -> usize {
        match self {
            Model::Homography => 4,
            Model::Affine => 3,
            Model::Similarity => 2,
        }
    }
}

impl std::str::FromStr for Model {
    type Err = super::CalibrationError;

    /// `homography`, `affine` or `similarity` (what the file and the services use).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "homography" => Ok(Model::Homography),
            "affine" => Ok(Model::Affine),
            "similarity" => Ok(Model::Similarity),
            other => Err(super::CalibrationError::invalid(
                "model",
                format!("`{other}` is not one of homography, affine, similarity"),
            )),
        }
    }
}

impl std::fmt::Display for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Model::Homography => "homography",
            Model::Affine => "affine",
            Model::Similarity => "similarity",
        })
    }
}

/// The row-major nested arrays of the calibration file (`Matrix3::into` would give columns).
pub fn to_rows(matrix: &Matrix3<f64>) -> [[f64; 3]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| matrix[(r, c)]))
}

/// The matrix of row-major nested arrays.
pub fn from_rows(rows: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| rows[r][c])
}

/// Applies a 3x3 projective map to a 2D point; `None` at (or numerically at) infinity.
pub fn apply(matrix: &Matrix3<f64>, p: [f64; 2]) -> Option<[f64; 2]> {
    let q = matrix * Vector3::new(p[0], p[1], 1.0);
    let scale = q.x.abs().max(q.y.abs());
    if q.z == 0.0 || !(q.z.is_finite()) || scale / q.z.abs() > 1e15 {
        return None;
    }
    let out = [q.x / q.z, q.y / q.z];
    (out[0].is_finite() && out[1].is_finite()).then_some(out)
}

/// The homogeneous divisor `w` of the mapped point: its sign says on which side of the
/// horizon `p` lies.
pub(crate) fn divisor(matrix: &Matrix3<f64>, p: [f64; 2]) -> f64 {
    matrix[(2, 0)] * p[0] + matrix[(2, 1)] * p[1] + matrix[(2, 2)]
}

/// Hartley's normalisation: the similarity that moves the centroid of `points` to the origin
/// and makes their mean distance from it √2.
pub(crate) fn normalising_transform(points: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let cx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let cy = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let mean_distance = points
        .iter()
        .map(|p| (p[0] - cx).hypot(p[1] - cy))
        .sum::<f64>()
        / n;
    if !(mean_distance > 0.0 && mean_distance.is_finite()) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean_distance;
    Some(Matrix3::new(
        s,
        0.0,
        -s * cx,
        0.0,
        s,
        -s * cy,
        0.0,
        0.0,
        1.0,
    ))
}

/// Checks that `matrix` has the form its model promises (an affine map keeps the last row
/// `0 0 1`; a similarity's 2x2 block is a scaled rotation or a scaled mirror).
pub(crate) fn check_form(model: Model, matrix: &Matrix3<f64>) -> Result<(), CalibrationError> {
    let wrong = |reason: String| Err(CalibrationError::WrongModelForm { model, reason });
    if model == Model::Homography {
        return Ok(());
    }
    let h33 = matrix[(2, 2)];
    if h33 == 0.0 {
        return wrong("the last element must not be 0".into());
    }
    let m = matrix / h33;
    let block_scale = m.fixed_view::<2, 2>(0, 0).abs().max();
    if block_scale == 0.0 {
        return wrong("the linear part is zero".into());
    }
    // Relative to the linear part, measured in the same units the matrix maps pixels with.
    let tolerance = 1e-9 * block_scale;
    if m[(2, 0)].abs() > tolerance || m[(2, 1)].abs() > tolerance {
        return wrong(format!(
            "the last row must be [0, 0, 1] (up to scale), got [{}, {}, {}]",
            matrix[(2, 0)],
            matrix[(2, 1)],
            h33
        ));
    }
    if model == Model::Similarity {
        let (a, b, c, d) = (m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
        let rotation = (a - d).abs() <= tolerance && (b + c).abs() <= tolerance;
        let mirror = (a + d).abs() <= tolerance && (b - c).abs() <= tolerance;
        if !(rotation || mirror) {
            return wrong(format!(
                "the 2x2 part [[{a}, {b}], [{c}, {d}]] is neither a scaled rotation nor a scaled mirror"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalisation_centres_and_scales() {
        let points = [[10.0, 20.0], [30.0, 20.0], [30.0, 60.0], [10.0, 60.0]];
        let t = normalising_transform(&points).unwrap();
        let mapped: Vec<[f64; 2]> = points.iter().map(|&p| apply(&t, p).unwrap()).collect();
        let cx: f64 = mapped.iter().map(|p| p[0]).sum::<f64>() / 4.0;
        let cy: f64 = mapped.iter().map(|p| p[1]).sum::<f64>() / 4.0;
        let mean: f64 = mapped.iter().map(|p| p[0].hypot(p[1])).sum::<f64>() / 4.0;
        assert!(cx.abs() < 1e-12 && cy.abs() < 1e-12);
        assert!((mean - std::f64::consts::SQRT_2).abs() < 1e-12);
        assert!(normalising_transform(&[[1.0, 1.0], [1.0, 1.0]]).is_none());
    }

    #[test]
    fn model_names_round_trip() {
        for model in [Model::Homography, Model::Affine, Model::Similarity] {
            assert_eq!(model.to_string().parse::<Model>().unwrap(), model);
        }
        assert!("Homography".parse::<Model>().is_err());
        assert!("".parse::<Model>().is_err());
    }

    #[test]
    fn model_forms_are_checked() {
        let rotation = Matrix3::new(0.0, -2.0, 5.0, 2.0, 0.0, 1.0, 0.0, 0.0, 1.0);
        let mirror = Matrix3::new(2.0, 0.0, 5.0, 0.0, -2.0, 1.0, 0.0, 0.0, 1.0);
        let shear = Matrix3::new(2.0, 0.5, 5.0, 0.0, 2.0, 1.0, 0.0, 0.0, 1.0);
        let projective = Matrix3::new(2.0, 0.0, 5.0, 0.0, 2.0, 1.0, 0.1, 0.0, 1.0);
        assert!(check_form(Model::Similarity, &rotation).is_ok());
        assert!(check_form(Model::Similarity, &mirror).is_ok());
        assert!(check_form(Model::Similarity, &shear).is_err());
        assert!(check_form(Model::Affine, &shear).is_ok());
        assert!(check_form(Model::Affine, &projective).is_err());
        assert!(check_form(Model::Homography, &projective).is_ok());
    }
}
