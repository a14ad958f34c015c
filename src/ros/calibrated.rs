//! The calibrated [`PixelMapper`]: pixels to the table frame or a gripper frame
//! through a [`Calibration`], with the table position the node was given.

use std::sync::Arc;

use crate::calibration::{fit, Calibration, CalibrationSet, FitOptions, Model, Setup};
use crate::interfaces::endpoints::{MapError, PixelMapper};
use crate::interfaces::{
    GetCalibrationRequest, GetCalibrationResponse, Point, SetCalibrationRequest,
    SetCalibrationResponse,
};

use super::params::NodeSettings;

/// The calibration the node uses, as loaded from the file.
#[derive(Clone, Debug)]
pub struct ActiveCalibration {
    pub calibration: Arc<Calibration>,
    pub name: String,
    /// The whole file (all named calibrations), for switching and updates.
    pub set: Arc<CalibrationSet>,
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
        set: Arc::new(set),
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

/// Answers GetCalibration: the active calibration, or a named one of the file.
pub fn get_calibration(
    active: Option<&ActiveCalibration>,
    request: &GetCalibrationRequest,
) -> GetCalibrationResponse {
    let refuse = |message: String| GetCalibrationResponse {
        success: false,
        message,
        rms_residual_px: f64::NAN,
        rms_residual_um: f64::NAN,
        ..Default::default()
    };
    let Some(active) = active else {
        return refuse(
            "no calibration is loaded (calibration_file is empty or did not load)".into(),
        );
    };
    let (name, calibration) = if request.name.is_empty() {
        (active.name.clone(), active.calibration.as_ref())
    } else {
        match active.set.get(Some(&request.name)) {
            Ok(c) => (request.name.clone(), c),
            Err(e) => return refuse(e.to_string()),
        }
    };
    let m = calibration.pixel_to_table_matrix();
    let spec = calibration.spec();
    GetCalibrationResponse {
        success: true,
        message: if name == active.name {
            format!("`{name}` is the active calibration")
        } else {
            format!("`{name}` is in the file; `{}` is active", active.name)
        },
        name,
        model: calibration.model().to_string(),
        pixel_to_table: std::array::from_fn(|i| m[(i / 3, i % 3)]),
        table_z: spec.table_height,
        gripper_frames: calibration
            .gripper_frames()
            .iter()
            .map(|g| g.name.clone())
            .collect(),
        available: active.set.names(),
        rms_residual_px: spec.fit.as_ref().map_or(f64::NAN, |f| f.rms_px),
        rms_residual_um: spec.fit.as_ref().map_or(f64::NAN, |f| f.rms_um),
    }
}

/// Fits the request's correspondences and, when that passes every check, returns
/// the calibration to activate (written to `file` first when `persist`). Any
/// failure leaves the active calibration as it is.
pub fn set_calibration(
    current: Option<&ActiveCalibration>,
    settings: &NodeSettings,
    request: &SetCalibrationRequest,
) -> (SetCalibrationResponse, Option<ActiveCalibration>) {
    let refuse = |message: String| {
        (
            SetCalibrationResponse {
                success: false,
                message,
                rms_residual_px: f64::NAN,
                max_residual_px: f64::NAN,
                rms_residual_um: f64::NAN,
                max_residual_um: f64::NAN,
                outliers: vec![],
            },
            None,
        )
    };
    if !settings.allow_calibration_updates {
        return refuse(
            "calibration updates are disabled (parameter allow_calibration_updates)".into(),
        );
    }
    if request.pixels.len() != request.table_points.len() {
        return refuse(format!(
            "{} pixels but {} table points: they must pair up",
            request.pixels.len(),
            request.table_points.len()
        ));
    }
    let model: Model = match request.model.parse() {
        Ok(m) => m,
        Err(e) => return refuse(e.to_string()),
    };
    if request.name.is_empty() {
        return refuse("the calibration needs a name".into());
    }
    if request.persist && settings.calibration_file.is_empty() {
        return refuse("persist requested but no calibration_file is set".into());
    }
    let empty = CalibrationSet::default();
    let set = current.map_or(&empty, |a| a.set.as_ref());
    // The new fit keeps the setup (frames, lens, table height) of the calibration it
    // replaces, or of the active one.
    let mut setup: Setup = match (set.get(Some(&request.name)), set.get(None)) {
        (Ok(same), _) => same.spec().setup(),
        (Err(_), Ok(active)) => active.spec().setup(),
        _ => Setup::default(),
    };
    let heights: Vec<f64> = request.table_points.iter().map(|p| p.z).collect();
    if let Some(&z) = heights.first() {
        if heights.iter().any(|&h| h != z) || !z.is_finite() {
            return refuse(
                "all table points must have the same, finite z (the table height)".into(),
            );
        }
        setup.table_height = z;
    }
    let correspondences: Vec<([f64; 2], [f64; 2])> = request
        .pixels
        .iter()
        .zip(&request.table_points)
        .map(|(p, t)| ([p.x, p.y], [t.x, t.y]))
        .collect();
    let options = FitOptions {
        setup,
        limits: set.limits().clone(),
        ransac: None,
        handedness: Default::default(),
    };
    let report = match fit(&correspondences, model, &options) {
        Ok(r) => r,
        Err(e) => return refuse(e.to_string()),
    };
    if !report.calibration.frames().contains(&settings.output_frame) {
        return refuse(format!(
            "output_frame `{}` is not a frame of the new calibration",
            settings.output_frame
        ));
    }
    let next = match set.updated(&request.name, &report.calibration, true) {
        Ok(n) => n,
        Err(e) => return refuse(e.to_string()),
    };
    if request.persist {
        if let Err(e) = next.save_atomic(&settings.calibration_file) {
            return refuse(format!("not activated: {e}"));
        }
    }
    let response = SetCalibrationResponse {
        success: true,
        message: format!(
            "`{}` ({model}) fitted to {} points and active{}",
            request.name,
            report.inliers(),
            if request.persist {
                ", saved"
            } else {
                " (not saved)"
            }
        ),
        rms_residual_px: report.rms_px,
        max_residual_px: report.max_px,
        rms_residual_um: report.rms_um,
        max_residual_um: report.max_um,
        outliers: report.outliers.iter().map(|&i| i as u32).collect(),
    };
    let active = ActiveCalibration {
        calibration: Arc::new(report.calibration),
        name: request.name.clone(),
        set: Arc::new(next),
    };
    (response, Some(active))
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

    fn grid(scale: f64, offset: [f64; 2]) -> SetCalibrationRequest {
        let mut req = SetCalibrationRequest {
            model: "similarity".into(),
            name: "zoom_test".into(),
            ..Default::default()
        };
        for (x, y) in [
            (100.0, 100.0),
            (1500.0, 120.0),
            (800.0, 1100.0),
            (200.0, 900.0),
            (1300.0, 700.0),
        ] {
            req.pixels.push(Point::new(x, y, 0.0));
            req.table_points.push(Point::new(
                offset[0] + x * scale,
                offset[1] - y * scale,
                0.0,
            ));
        }
        req
    }

    #[test]
    fn set_calibration_fits_activates_and_reports_residuals() {
        // Without a file the fit starts from the default setup (no lens model), so
        // exact similarity data must fit exactly.
        let bare = NodeSettings::default()
            .with_param("allow_calibration_updates", &ParameterValue::Boolean(true))
            .unwrap();
        let (resp, next) = set_calibration(None, &bare, &grid(5e-6, [0.01, 0.02]));
        assert!(resp.success, "{}", resp.message);
        assert!(
            resp.rms_residual_px < 1e-6 && resp.max_residual_um < 1e-3,
            "{resp:?}"
        );
        let next = next.unwrap();
        assert_eq!(next.name, "zoom_test");
        let p = CalibratedMapper::new(next.clone(), &bare)
            .map([800.0, 600.0], "")
            .unwrap();
        assert!((p.x - (0.01 + 800.0 * 5e-6)).abs() < 1e-9);
        assert!((p.y - (0.02 - 600.0 * 5e-6)).abs() < 1e-9);
        let got = get_calibration(Some(&next), &GetCalibrationRequest::default());
        assert!(got.success && got.name == "zoom_test" && got.model == "similarity");

        // With the example file the new fit joins the file's other calibrations
        // (and keeps the active one's lens model, hence non-zero residuals).
        let s = settings(&[("allow_calibration_updates", ParameterValue::Boolean(true))]);
        let active = load_calibration(&s).unwrap();
        let (resp, next) = set_calibration(active.as_ref(), &s, &grid(5e-6, [0.01, 0.02]));
        assert!(resp.success, "{}", resp.message);
        assert!(
            resp.max_residual_px.is_finite() && resp.max_residual_px < 2.0,
            "{resp:?}"
        );
        let names = next.unwrap().set.names();
        assert!(names.contains(&"zoom_3x".to_string()) && names.contains(&"zoom_test".to_string()));
    }

    #[test]
    fn set_calibration_refusals_keep_the_active_calibration() {
        let off = settings(&[]);
        let active = load_calibration(&off).unwrap();
        let (resp, next) = set_calibration(active.as_ref(), &off, &grid(5e-6, [0.0, 0.0]));
        assert!(
            !resp.success && resp.message.contains("allow_calibration_updates") && next.is_none()
        );

        let on = settings(&[("allow_calibration_updates", ParameterValue::Boolean(true))]);
        let mut too_few = grid(5e-6, [0.0, 0.0]);
        too_few.model = "homography".into();
        too_few.pixels.truncate(3);
        too_few.table_points.truncate(3);
        let mut unpaired = grid(5e-6, [0.0, 0.0]);
        unpaired.table_points.pop();
        let mut nan = grid(5e-6, [0.0, 0.0]);
        nan.pixels[1].x = f64::NAN;
        let mut bad_model = grid(5e-6, [0.0, 0.0]);
        bad_model.model = "spline".into();
        let absurd_scale = grid(1.0, [0.0, 0.0]);
        let mut collinear = grid(5e-6, [0.0, 0.0]);
        for (i, p) in collinear.pixels.iter_mut().enumerate() {
            *p = Point::new(100.0 * i as f64, 100.0 * i as f64, 0.0);
        }
        for (i, t) in collinear.table_points.iter_mut().enumerate() {
            *t = Point::new(5e-4 * i as f64, 5e-4 * i as f64, 0.0);
        }
        for (what, req) in [
            ("too few", too_few),
            ("unpaired", unpaired),
            ("nan", nan),
            ("model", bad_model),
            ("scale", absurd_scale),
            ("collinear", collinear),
        ] {
            let (resp, next) = set_calibration(active.as_ref(), &on, &req);
            assert!(!resp.success, "{what} accepted: {resp:?}");
            assert!(next.is_none() && !resp.message.is_empty(), "{what}");
        }
        let mut persist = grid(5e-6, [0.0, 0.0]);
        persist.persist = true;
        let no_file = NodeSettings::default()
            .with_param("allow_calibration_updates", &ParameterValue::Boolean(true))
            .unwrap();
        let (resp, _) = set_calibration(None, &no_file, &persist);
        assert!(!resp.success && resp.message.contains("calibration_file"));
    }

    #[test]
    fn get_calibration_without_one_or_unknown_name_fails() {
        assert!(!get_calibration(None, &GetCalibrationRequest::default()).success);
        let s = settings(&[]);
        let active = load_calibration(&s).unwrap();
        let r = get_calibration(
            active.as_ref(),
            &GetCalibrationRequest {
                name: "zoom_99x".into(),
            },
        );
        assert!(!r.success && r.message.contains("zoom_99x"));
        let r = get_calibration(
            active.as_ref(),
            &GetCalibrationRequest {
                name: "zoom_3x".into(),
            },
        );
        assert!(r.success && r.message.contains("zoom_1x"));
    }
}
