//! The calibrated [`PixelMapper`]: pixels to the table frame or a gripper frame
//! through a [`Calibration`], with the table position the node was given.

use std::sync::Arc;

use crate::calibration::{Calibration, CalibrationSet};
use crate::interfaces::endpoints::{MapError, PixelMapper};
use crate::interfaces::Point;

use super::params::NodeSettings;

/// The calibration the node uses, as loaded from the file.
#[derive(Clone, Debug)]
pub struct ActiveCalibration {
    pub calibration: Arc<Calibration>,
    pub name: String,
    /// Every calibration name in the file.
    pub available: Vec<String>,
}

/// Loads the calibration the settings name; `Ok(None)` when no file is set.
/// The output frame must be one of the calibration's frames.
pub fn load_calibration(settings: &NodeSettings) -> Result<Option<ActiveCalibration>, String> {
    if settings.calibration_file.is_empty() {
        return Ok(None);
    }
    let set = CalibrationSet::load(&settings.calibration_file).map_err(|e| e.to_string())?;
    let wanted =
        (!settings.calibration_name.is_empty()).then_some(settings.calibration_name.as_str());
    let calibration = set.get(wanted).map_err(|e| e.to_string())?.clone();
    let name = wanted
        .map(str::to_string)
        .or_else(|| set.active_name().map(str::to_string))
        .unwrap_or_default();
    let frames = calibration.frames();
    if !frames.contains(&settings.output_frame) {
        return Err(format!(
            "output_frame `{}` is not a frame of calibration `{name}` (frames: {})",
            settings.output_frame,
            frames.join(", ")
        ));
    }
    Ok(Some(ActiveCalibration {
        calibration: Arc::new(calibration),
        name,
        available: set.names(),
    }))
}

/// Maps with a calibration at a given table position.
pub struct CalibratedMapper {
    active: ActiveCalibration,
    output_frame: String,
    /// `None`: the table stands at the calibration's reference position.
    table_position: Option<[f64; 3]>,
}

impl CalibratedMapper {
    pub fn new(active: ActiveCalibration, settings: &NodeSettings) -> CalibratedMapper {
        CalibratedMapper {
            active,
            output_frame: settings.output_frame.clone(),
            table_position: settings.table_position_xyz(),
        }
    }
}

impl PixelMapper for CalibratedMapper {
    fn output_frame(&self) -> &str {
        &self.output_frame
    }

    fn frames(&self) -> Vec<String> {
        self.active.calibration.frames()
    }

    fn map(&self, px: [f64; 2], target_frame: &str) -> Result<Point, MapError> {
        let frame = if target_frame.is_empty() {
            self.output_frame.as_str()
        } else {
            target_frame
        };
        let known = self.frames();
        if !known.iter().any(|f| f == frame) {
            return Err(MapError::UnknownFrame {
                frame: frame.to_string(),
                known,
            });
        }
        if !(px[0].is_finite() && px[1].is_finite()) {
            return Err(MapError::NotFinite { x: px[0], y: px[1] });
        }
        self.active
            .calibration
            .pixel_to_frame(px, frame, self.table_position)
            .map(|p| Point::new(p[0], p[1], p[2]))
            .map_err(|e| MapError::Failed(e.to_string()))
    }

    fn meters_per_pixel_at(&self, px: [f64; 2]) -> Option<f64> {
        // The geometric mean of the two principal scales keeps areas right.
        let [a, b] = self.active.calibration.meters_per_pixel_at(px).ok()?;
        Some((a * b).sqrt())
    }

    fn calibration_name(&self) -> &str {
        &self.active.name
    }

    fn table_position(&self) -> Point {
        let p = self
            .table_position
            .unwrap_or(self.active.calibration.spec().reference_table_position);
        Point::new(p[0], p[1], p[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::ParameterValue;

    fn settings(extra: &[(&str, ParameterValue)]) -> NodeSettings {
        let example = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/launch-config/calibration.example.yaml"
        );
        let mut s = NodeSettings::default()
            .with_param("calibration_file", &ParameterValue::String(example.into()))
            .unwrap();
        for (name, value) in extra {
            s = s.with_param(name, value).unwrap();
        }
        s
    }

    #[test]
    fn example_calibration_maps_to_the_table_and_gripper_frames() {
        let s = settings(&[]);
        let active = load_calibration(&s).unwrap().unwrap();
        assert_eq!(active.name, "zoom_1x");
        let direct = active
            .calibration
            .pixel_to_frame([800.0, 600.0], "gripper_1", None)
            .unwrap();
        let m = CalibratedMapper::new(active.clone(), &s);
        assert_eq!(m.output_frame(), "xy_table");
        let p = m.map([800.0, 600.0], "gripper_1").unwrap();
        assert_eq!([p.x, p.y, p.z], direct);
        let reference = active.calibration.spec().reference_table_position;
        assert_eq!(
            m.table_position(),
            Point::new(reference[0], reference[1], reference[2])
        );
        assert!(matches!(
            m.map([1.0, 1.0], "gripper_9"),
            Err(MapError::UnknownFrame { .. })
        ));
        assert!(matches!(
            m.map([f64::NAN, 1.0], ""),
            Err(MapError::NotFinite { .. })
        ));
        let scale = m.meters_per_pixel_at([800.0, 600.0]).unwrap();
        assert!(scale > 1e-7 && scale < 1e-4, "{scale}");
    }

    #[test]
    fn table_position_moves_the_table_coordinates_by_the_displacement() {
        let at_reference = settings(&[]);
        let active = load_calibration(&at_reference).unwrap().unwrap();
        let r = active.calibration.spec().reference_table_position;
        let moved = settings(&[(
            "table_position",
            ParameterValue::DoubleArray(vec![r[0] + 0.002, r[1] - 0.001, r[2]]),
        )]);
        let a = CalibratedMapper::new(active.clone(), &at_reference)
            .map([700.0, 500.0], "")
            .unwrap();
        let b = CalibratedMapper::new(active, &moved)
            .map([700.0, 500.0], "")
            .unwrap();
        assert!((a.x - b.x - 0.002).abs() < 1e-12 && (a.y - b.y + 0.001).abs() < 1e-12);
    }

    #[test]
    fn bad_files_names_and_frames_are_refused() {
        let missing = NodeSettings::default()
            .with_param(
                "calibration_file",
                &ParameterValue::String("/nonexistent/c.yaml".into()),
            )
            .unwrap();
        assert!(load_calibration(&missing)
            .unwrap_err()
            .contains("/nonexistent/c.yaml"));
        let unknown = settings(&[(
            "calibration_name",
            ParameterValue::String("zoom_99x".into()),
        )]);
        assert!(load_calibration(&unknown).unwrap_err().contains("zoom_99x"));
        let frame = settings(&[("output_frame", ParameterValue::String("base_link".into()))]);
        assert!(load_calibration(&frame).unwrap_err().contains("base_link"));
        assert!(load_calibration(&NodeSettings::default())
            .unwrap()
            .is_none());
    }
}
