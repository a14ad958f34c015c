//! The node's calibration: the file it loaded, the calibration in use, the table position, and
//! the answers of `set_calibration` / `get_calibration`. Pure (no DDS, no clocks): `node.rs`
//! wires it to ros2-client.
//!
//! Table position: the `table_position` parameter (`[x, y, z]` meters, empty = the
//! calibration's reference position) is used until a `geometry_msgs/PointStamped` arrives on
//! `table_position_topic` (when configured); from then on the newest message is used. Every
//! `FiberEndpoints` message carries the position its ends were computed with.

use std::path::PathBuf;
use std::sync::Arc;

use crate::calibration::{
    fit, Calibration, CalibrationError, CalibrationSet, Correspondence, FitOptions, Model, Setup,
};
use crate::interfaces::endpoints::{MapError, PixelMapper};
use crate::interfaces::{
    GetCalibrationRequest, GetCalibrationResponse, Point, SetCalibrationRequest,
    SetCalibrationResponse, Time,
};

/// Where the table position in use came from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TableSource {
    /// Nothing given: the calibration's own reference position (no compensation).
    Reference,
    /// The `table_position` parameter.
    Parameter([f64; 3]),
    /// The newest `PointStamped` on the table position topic, with its stamp.
    Topic([f64; 3], Time),
}

impl TableSource {
    pub fn position(&self) -> Option<[f64; 3]> {
        match self {
            TableSource::Reference => None,
            TableSource::Parameter(p) | TableSource::Topic(p, _) => Some(*p),
        }
    }
}

/// Everything about calibration the node keeps between requests.
#[derive(Clone, Debug)]
pub struct CalibrationState {
    /// The file calibrations are loaded from and persisted to.
    file: Option<PathBuf>,
    /// `None`: no usable calibration; ends are published as scaled pixels.
    set: Option<CalibrationSet>,
    /// The calibration in use, by name.
    selected: Option<String>,
    topic_position: Option<([f64; 3], Time)>,
}

impl Default for CalibrationState {
    fn default() -> Self {
        CalibrationState::none(None)
    }
}

/// A calibration made into the node's pixel mapper.
#[derive(Clone, Debug)]
pub struct CalibratedPixels {
    calibration: Arc<Calibration>,
    name: String,
    output_frame: String,
    table: TableSource,
}

impl CalibratedPixels {
    fn map_point(&self, px: [f64; 2], frame: &str) -> Result<Point, MapError> {
        if !(px[0].is_finite() && px[1].is_finite()) {
            return Err(MapError::NotFinite { x: px[0], y: px[1] });
        }
        let frame = if frame.is_empty() {
            self.output_frame.as_str()
        } else {
            frame
        };
        match self
            .calibration
            .pixel_to_frame(px, frame, self.table.position())
        {
            Ok([x, y, z]) => Ok(Point::new(x, y, z)),
            Err(CalibrationError::UnknownFrame { frame, known }) => {
                Err(MapError::UnknownFrame { frame, known })
            }
            Err(e) => Err(MapError::Failed(e.to_string())),
        }
    }
}

impl PixelMapper for CalibratedPixels {
    fn output_frame(&self) -> &str {
        &self.output_frame
    }

    fn frames(&self) -> Vec<String> {
        self.calibration.frames()
    }

    fn map(&self, px: [f64; 2], target_frame: &str) -> Result<Point, MapError> {
        self.map_point(px, target_frame)
    }

    fn meters_per_pixel_at(&self, px: [f64; 2]) -> Option<f64> {
        // Lengths along an unknown direction: the geometric mean of the two local scales.
        let [large, small] = self.calibration.meters_per_pixel_at(px).ok()?;
        Some((large * small).sqrt())
    }

    fn calibration_name(&self) -> &str {
        &self.name
    }

    fn table_position(&self) -> Point {
        let [x, y, z] = self
            .table
            .position()
            .unwrap_or(self.calibration.spec().reference_table_position);
        Point::new(x, y, z)
    }
}

fn refused(message: String) -> SetCalibrationResponse {
    SetCalibrationResponse {
        success: false,
        message,
        rms_residual_px: f64::NAN,
        max_residual_px: f64::NAN,
        rms_residual_um: f64::NAN,
        max_residual_um: f64::NAN,
        outliers: vec![],
    }
}

impl CalibrationState {
    /// No calibration; `file` (if any) is where `persist` would write.
    pub fn none(file: Option<PathBuf>) -> Self {
        CalibrationState {
            file,
            set: None,
            selected: None,
            topic_position: None,
        }
    }

    /// A state that keeps the table position messages received so far but loads `file`.
    pub fn reloaded(&self, file: &str, name: &str) -> (Self, Result<String, String>) {
        let (mut state, result) = Self::load(file, name);
        state.topic_position = self.topic_position;
        (state, result)
    }

    /// Loads `file` and selects `name` (empty: the file's active calibration). On error the
    /// state has no calibration and the reason is returned for the node to log loudly.
    pub fn load(file: &str, name: &str) -> (Self, Result<String, String>) {
        if file.is_empty() {
            return (
                CalibrationState::none(None),
                Ok("no calibration_file set".into()),
            );
        }
        let path = PathBuf::from(file);
        let mut state = CalibrationState::none(Some(path.clone()));
        let set = match CalibrationSet::load(&path) {
            Ok(set) => set,
            Err(e) => return (state, Err(e.to_string())),
        };
        let wanted = (!name.is_empty()).then_some(name);
        let selected = match set.get(wanted) {
            Ok(_) => wanted.or(set.active_name()).map(str::to_string),
            Err(e) => return (state, Err(format!("{}: {e}", path.display()))),
        };
        let message = format!(
            "calibration `{}` from {} (of {})",
            selected.as_deref().unwrap_or(""),
            path.display(),
            set.names().join(", ")
        );
        state.set = Some(set);
        state.selected = selected;
        (state, Ok(message))
    }

    /// The calibration in use and its name.
    pub fn active(&self) -> Option<(&str, &Calibration)> {
        let set = self.set.as_ref()?;
        let name = self.selected.as_deref()?;
        set.get(Some(name)).ok().map(|c| (name, c))
    }

    /// Selects another calibration of the loaded file (the `calibration_name` parameter), or
    /// says why not; the selection is unchanged on error.
    pub fn select(&mut self, name: &str) -> Result<(), String> {
        let Some(set) = &self.set else {
            return if name.is_empty() {
                Ok(())
            } else {
                Err(format!(
                    "no calibration file is loaded, so `{name}` cannot be selected"
                ))
            };
        };
        let wanted = (!name.is_empty()).then_some(name);
        set.get(wanted).map_err(|e| e.to_string())?;
        self.selected = wanted.or(set.active_name()).map(str::to_string);
        Ok(())
    }

    /// A table position message; refused (and the previous one kept) when not finite.
    pub fn set_topic_position(&mut self, position: [f64; 3], stamp: Time) -> Result<(), String> {
        if !position.iter().all(|v| v.is_finite()) {
            return Err(format!(
                "table position {position:?} is not finite; ignored"
            ));
        }
        self.topic_position = Some((position, stamp));
        Ok(())
    }

    /// The table position in use, given the `table_position` parameter's value.
    pub fn table_source(&self, parameter: Option<[f64; 3]>) -> TableSource {
        match (self.topic_position, parameter) {
            (Some((p, stamp)), _) => TableSource::Topic(p, stamp),
            (None, Some(p)) => TableSource::Parameter(p),
            (None, None) => TableSource::Reference,
        }
    }

    /// The pixel mapper for the calibration in use, publishing in `output_frame` when the
    /// calibration has it and in its table frame otherwise; `None` without a calibration.
    pub fn mapper(
        &self,
        output_frame: &str,
        parameter_position: Option<[f64; 3]>,
    ) -> Option<CalibratedPixels> {
        let (name, calibration) = self.active()?;
        let output_frame = if calibration.frames().iter().any(|f| f == output_frame) {
            output_frame.to_string()
        } else {
            calibration.table_frame().to_string()
        };
        Some(CalibratedPixels {
            calibration: Arc::new(calibration.clone()),
            name: name.to_string(),
            output_frame,
            table: self.table_source(parameter_position),
        })
    }

    /// Answers `set_calibration`: fits, validates, persists when asked and activates, all or
    /// nothing. Refused when updates are not allowed.
    pub fn set_calibration(
        &mut self,
        request: &SetCalibrationRequest,
        allow_updates: bool,
    ) -> SetCalibrationResponse {
        if !allow_updates {
            return refused(
                "calibration updates are disabled (parameter allow_calibration_updates is false)"
                    .into(),
            );
        }
        let model: Model = match request.model.parse() {
            Ok(m) => m,
            Err(e) => return refused(e.to_string()),
        };
        let name = request.name.trim();
        if name.is_empty() {
            return refused("`name` must not be empty".into());
        }
        if request.pixels.len() != request.table_points.len() {
            return refused(format!(
                "{} pixels but {} table points; they must pair up",
                request.pixels.len(),
                request.table_points.len()
            ));
        }
        let correspondences: Vec<Correspondence> = request
            .pixels
            .iter()
            .zip(&request.table_points)
            .map(|(p, t)| ([p.x, p.y], [t.x, t.y]))
            .collect();
        let persist_to = match (request.persist, &self.file) {
            (true, None) => {
                return refused("persist requested but the node has no calibration_file".into())
            }
            (true, Some(path)) => Some(path.clone()),
            (false, _) => None,
        };
        let base = match &self.set {
            Some(set) => set.clone(),
            None => match CalibrationSet::new(Default::default()) {
                Ok(set) => set,
                Err(e) => return refused(e.to_string()),
            },
        };
        // Same inheritance as the command line: the entry of that name, else the one in use
        // without its lens, else the defaults.
        let setup = match (base.get(Some(name)), self.active()) {
            (Ok(same), _) => same.spec().setup(),
            (Err(_), Some((_, active))) => Setup {
                camera: None,
                ..active.spec().setup()
            },
            (Err(_), None) => Setup::default(),
        };
        let options = FitOptions {
            setup,
            limits: base.limits().clone(),
            ..FitOptions::default()
        };
        let report = match fit(&correspondences, model, &options) {
            Ok(r) => r,
            Err(e) => return refused(format!("refused, the calibration in use is kept: {e}")),
        };
        let next = match base.updated(name, &report.calibration, true) {
            Ok(next) => next,
            Err(e) => return refused(format!("refused, the calibration in use is kept: {e}")),
        };
        if let Some(path) = &persist_to {
            if let Err(e) = next.save_atomic(path) {
                return refused(format!("not saved, the calibration in use is kept: {e}"));
            }
        }
        self.set = Some(next);
        self.selected = Some(name.to_string());
        SetCalibrationResponse {
            success: true,
            message: format!(
                "calibration `{name}` ({model}, {} points) is active{}",
                report.inliers(),
                match &persist_to {
                    Some(p) => format!(" and saved to {}", p.display()),
                    None => " (not saved)".into(),
                }
            ),
            rms_residual_px: report.rms_px,
            max_residual_px: report.max_px,
            rms_residual_um: report.rms_um,
            max_residual_um: report.max_um,
            outliers: report.outliers.iter().map(|&i| i as u32).collect(),
        }
    }

    /// Answers `get_calibration` for `request.name` (empty: the one in use).
    pub fn get_calibration(&self, request: &GetCalibrationRequest) -> GetCalibrationResponse {
        let mut response = GetCalibrationResponse {
            rms_residual_px: f64::NAN,
            rms_residual_um: f64::NAN,
            pixel_to_table: [f64::NAN; 9],
            table_z: f64::NAN,
            ..GetCalibrationResponse::default()
        };
        let Some(set) = &self.set else {
            response.message = "no calibration is loaded".into();
            return response;
        };
        response.available = set.names();
        let found = if request.name.is_empty() {
            self.active()
                .map(|(n, c)| (n.to_string(), c))
                .ok_or_else(|| "no calibration is active".to_string())
        } else {
            set.get(Some(&request.name))
                .map(|c| (request.name.clone(), c))
                .map_err(|e| e.to_string())
        };
        let (name, calibration) = match found {
            Ok(found) => found,
            Err(message) => {
                response.message = message;
                return response;
            }
        };
        let spec = calibration.spec();
        response.success = true;
        response.message = if Some(name.as_str()) == self.selected.as_deref() {
            format!("calibration `{name}` (in use)")
        } else {
            format!("calibration `{name}` (not in use)")
        };
        response.model = spec.model.to_string();
        response.pixel_to_table = std::array::from_fn(|i| spec.pixel_to_table[i / 3][i % 3]);
        response.table_z = spec.table_height;
        response.gripper_frames = calibration
            .gripper_frames()
            .iter()
            .map(|g| g.name.clone())
            .collect();
        if let Some(fit) = &spec.fit {
            response.rms_residual_px = fit.rms_px;
            response.rms_residual_um = fit.rms_um;
        }
        response.name = name;
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::synthetic;

    const EXAMPLE: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/launch-config/calibration.example.yaml"
    );

    fn example() -> CalibrationState {
        let (state, result) = CalibrationState::load(EXAMPLE, "");
        result.unwrap();
        state
    }

    fn points_request(shift: [f64; 2], name: &str, persist: bool) -> SetCalibrationRequest {
        let points = synthetic::grid_correspondences(
            &synthetic::example_pixel_to_table(),
            None,
            [1600, 1200],
            [6, 5],
            0.1,
            5,
        );
        SetCalibrationRequest {
            pixels: points
                .iter()
                .map(|(p, _)| Point::new(p[0], p[1], 0.0))
                .collect(),
            table_points: points
                .iter()
                .map(|(_, t)| Point::new(t[0] + shift[0], t[1] + shift[1], 0.0))
                .collect(),
            model: "homography".into(),
            name: name.into(),
            persist,
        }
    }

    fn map(
        state: &CalibrationState,
        px: [f64; 2],
        frame: &str,
        parameter: Option<[f64; 3]>,
    ) -> Point {
        state
            .mapper("xy_table", parameter)
            .unwrap()
            .map(px, frame)
            .unwrap()
    }

    #[test]
    fn loading_selects_and_refuses_loudly() {
        let state = example();
        assert_eq!(state.active().unwrap().0, "zoom_1x");
        let (state, result) = CalibrationState::load(EXAMPLE, "zoom_3x");
        assert!(result.unwrap().contains("zoom_3x"));
        assert_eq!(state.active().unwrap().0, "zoom_3x");
        let (state, result) = CalibrationState::load(EXAMPLE, "zoom_9x");
        assert!(result.unwrap_err().contains("zoom_9x"));
        assert!(state.active().is_none() && state.mapper("xy_table", None).is_none());
        let (state, result) = CalibrationState::load("/nonexistent/calibration.yaml", "");
        assert!(result.is_err() && state.active().is_none());
        let (state, result) = CalibrationState::load("", "");
        assert!(result.is_ok() && state.active().is_none());
    }

    #[test]
    fn selecting_another_calibration_keeps_the_old_one_on_error() {
        let mut state = example();
        assert!(state.select("zoom_9x").is_err());
        assert_eq!(state.active().unwrap().0, "zoom_1x");
        state.select("zoom_3x").unwrap();
        assert_eq!(state.active().unwrap().0, "zoom_3x");
        state.select("").unwrap();
        assert_eq!(state.active().unwrap().0, "zoom_1x");
    }

    #[test]
    fn table_position_comes_from_the_topic_then_the_parameter_then_the_reference() {
        let mut state = example();
        let px = [700.0, 400.0];
        let reference = map(&state, px, "", None);
        let mapper = state.mapper("xy_table", None).unwrap();
        assert_eq!(mapper.table_position(), Point::new(0.05, 0.05, 0.0));
        let by_parameter = map(&state, px, "", Some([0.051, 0.048, 0.0]));
        assert!((by_parameter.x - (reference.x - 0.001)).abs() < 1e-15);
        assert!((by_parameter.y - (reference.y + 0.002)).abs() < 1e-15);
        state
            .set_topic_position([0.05, 0.0505, 0.0], Time { sec: 7, nanosec: 0 })
            .unwrap();
        let by_topic = map(&state, px, "", Some([0.051, 0.048, 0.0]));
        assert!((by_topic.x - reference.x).abs() < 1e-15);
        assert!((by_topic.y - (reference.y - 0.0005)).abs() < 1e-15);
        let mapper = state.mapper("xy_table", Some([0.051, 0.048, 0.0])).unwrap();
        assert_eq!(mapper.table_position(), Point::new(0.05, 0.0505, 0.0));
        assert!(state
            .set_topic_position([f64::NAN, 0.0, 0.0], Time::default())
            .is_err());
        assert!(
            matches!(state.table_source(None), TableSource::Topic(p, _) if p == [0.05, 0.0505, 0.0])
        );
    }

    #[test]
    fn mapper_uses_the_output_frame_when_the_calibration_has_it() {
        let state = example();
        assert_eq!(
            state.mapper("gripper_1", None).unwrap().output_frame(),
            "gripper_1"
        );
        assert_eq!(
            state.mapper("robot_base", None).unwrap().output_frame(),
            "xy_table"
        );
        let m = state.mapper("xy_table", None).unwrap();
        assert!(matches!(
            m.map([1.0, 1.0], "gripper_7"),
            Err(MapError::UnknownFrame { .. })
        ));
        assert!(matches!(
            m.map([f64::NAN, 1.0], ""),
            Err(MapError::NotFinite { .. })
        ));
        let scale = m.meters_per_pixel_at([800.0, 600.0]).unwrap();
        assert!((scale / 4.8e-6 - 1.0).abs() < 0.01, "{scale}");
        assert_eq!(m.calibration_name(), "zoom_1x");
    }

    #[test]
    fn set_calibration_is_all_or_nothing() {
        let mut state = example();
        let px = [700.0, 400.0];
        let before = map(&state, px, "", None);

        let refused = state.set_calibration(&points_request([0.0, 0.0], "fitted", false), false);
        assert!(!refused.success && refused.message.contains("allow_calibration_updates"));
        for bad in [
            SetCalibrationRequest {
                model: "spline".into(),
                ..points_request([0.0, 0.0], "fitted", false)
            },
            SetCalibrationRequest {
                name: " ".into(),
                ..points_request([0.0, 0.0], "fitted", false)
            },
            {
                let mut r = points_request([0.0, 0.0], "fitted", false);
                r.table_points.pop();
                r
            },
            {
                let mut r = points_request([0.0, 0.0], "fitted", false);
                r.pixels[3].x = f64::NAN;
                r
            },
            {
                let mut r = points_request([0.0, 0.0], "fitted", false);
                r.pixels.truncate(3);
                r.table_points.truncate(3);
                r
            },
            // Table points in millimetres: far outside the zoom's scale range.
            {
                let mut r = points_request([0.0, 0.0], "fitted", false);
                for t in &mut r.table_points {
                    t.x *= 1e3;
                    t.y *= 1e3;
                }
                r
            },
            // No file to persist to... but this state has one; see below for the none case.
        ] {
            let response = state.set_calibration(&bad, true);
            assert!(!response.success, "{bad:?}");
            assert!(response.rms_residual_px.is_nan());
            assert_eq!(state.active().unwrap().0, "zoom_1x");
            assert_eq!(map(&state, px, "", None), before);
        }

        // A good fit, 1 mm further along x on the table: the ends move by exactly that.
        let response = state.set_calibration(&points_request([0.001, 0.0], "fitted", false), true);
        assert!(response.success, "{}", response.message);
        assert!(response.message.contains("not saved"));
        assert!(response.rms_residual_px > 0.05 && response.rms_residual_px < 0.3);
        assert!((response.rms_residual_um / response.rms_residual_px - 4.8).abs() < 0.1);
        assert_eq!(state.active().unwrap().0, "fitted");
        let ideal = state.active().unwrap().1.undistort(px).unwrap();
        assert_eq!(ideal, px, "a new name inherits no lens");
        let truth =
            crate::calibration::plane::apply(&synthetic::example_pixel_to_table(), px).unwrap();
        let after = map(&state, px, "", None);
        assert!(
            (after.x - (truth[0] + 0.001)).abs() < 2e-6,
            "{after:?} vs {truth:?}"
        );
        assert!((after.y - truth[1]).abs() < 2e-6);
        // It kept the grippers of the calibration that was in use.
        assert_eq!(
            state.active().unwrap().1.frames(),
            vec!["xy_table", "gripper_1", "gripper_2"]
        );
    }

    #[test]
    fn set_calibration_persists_atomically_when_asked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calibration.yaml");
        std::fs::copy(EXAMPLE, &path).unwrap();
        let (mut state, result) = CalibrationState::load(path.to_str().unwrap(), "");
        result.unwrap();
        let response = state.set_calibration(&points_request([0.0, 0.0], "zoom_1x", true), true);
        assert!(response.success, "{}", response.message);
        assert!(response.message.contains("saved to"));
        let reloaded = CalibrationSet::load(&path).unwrap();
        assert_eq!(reloaded.active_name(), Some("zoom_1x"));
        let fitted = reloaded.get(None).unwrap();
        assert!(fitted.spec().fit.is_some());
        assert!(fitted.lens().is_some(), "replacing zoom_1x keeps its lens");
        assert!(crate::calibration::backup_path(&path).exists());

        let mut no_file = CalibrationState::none(None);
        let response = no_file.set_calibration(&points_request([0.0, 0.0], "a", true), true);
        assert!(!response.success && response.message.contains("no calibration_file"));
        // Without persisting, a node that started without a calibration gets one.
        let response = no_file.set_calibration(&points_request([0.0, 0.0], "a", false), true);
        assert!(response.success, "{}", response.message);
        assert_eq!(no_file.active().unwrap().0, "a");
    }

    #[test]
    fn get_calibration_reports_the_one_in_use_or_a_named_one() {
        let state = example();
        let r = state.get_calibration(&GetCalibrationRequest {
            name: String::new(),
        });
        assert!(r.success, "{}", r.message);
        assert_eq!(
            (r.name.as_str(), r.model.as_str()),
            ("zoom_1x", "homography")
        );
        assert!(r.message.contains("in use"));
        assert_eq!(r.gripper_frames, vec!["gripper_1", "gripper_2"]);
        assert_eq!(r.available, vec!["zoom_1x", "zoom_3x"]);
        assert_eq!(r.pixel_to_table[8], 1.0);
        assert!(r.rms_residual_px.is_nan(), "the example records no fit");
        let r = state.get_calibration(&GetCalibrationRequest {
            name: "zoom_3x".into(),
        });
        assert!(r.success && r.message.contains("not in use"));
        assert_eq!(r.model, "similarity");
        assert_eq!(r.pixel_to_table[0], 1.26e-6);
        let r = state.get_calibration(&GetCalibrationRequest {
            name: "zoom_9x".into(),
        });
        assert!(!r.success && r.message.contains("zoom_9x"));
        let r = CalibrationState::none(None).get_calibration(&GetCalibrationRequest::default());
        assert!(!r.success && r.message.contains("no calibration"));
    }
}
