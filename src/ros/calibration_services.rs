//! The node's calibration endpoints: `set_calibration` and `get_calibration`
//! (`fiber_ends_msgs/srv`, Enhanced service mapping) and the optional table position topic
//! (`geometry_msgs/PointStamped`).
//!
//! [`set_calibration`] and [`get_calibration`] are the pure answers (state in, response and
//! next state out); [`start`] wires them to ros2-client.
//!
//! `set_calibration` is refused unless `allow_calibration_updates` (start-up only) is set. It
//! fits the correspondences, checks the result against the calibration file's limits, writes
//! the file with `save_atomic` when `persist` is set, and only then makes the result active:
//! any refusal leaves the calibration in use untouched. A new name inherits the gripper frames
//! and table setup of the calibration in use (not its lens); an existing name keeps its own.

use std::sync::Arc;
use std::time::Duration;

use futures::executor::block_on;
use ros2_client::{
    qos::{Durability, History},
    Node, QosProfile,
};

use crate::calibration::{fit, CalibrationSet, Correspondence, FitOptions, Model, Setup};
use crate::interfaces::fiber_ends_msgs::services;
use crate::interfaces::{
    GetCalibrationRequest, GetCalibrationResponse, PointStamped, RosMessage, SetCalibrationRequest,
    SetCalibrationResponse,
};

use super::calibrated::ActiveCalibration;
use super::logging::Logger;
use super::node::{lock, message_type, ros_name, serve, NodeState, ParameterUpdates, Shared};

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

/// Answers `set_calibration`; on success also the state to switch to.
pub fn set_calibration(
    state: &NodeState,
    request: &SetCalibrationRequest,
) -> (SetCalibrationResponse, Option<NodeState>) {
    let settings = &state.settings;
    if !settings.allow_calibration_updates {
        return (
            refused(
                "calibration updates are disabled (parameter allow_calibration_updates is false)"
                    .into(),
            ),
            None,
        );
    }
    let model: Model = match request.model.parse() {
        Ok(m) => m,
        Err(e) => return (refused(e.to_string()), None),
    };
    let name = request.name.trim();
    if name.is_empty() {
        return (refused("`name` must not be empty".into()), None);
    }
    if request.pixels.len() != request.table_points.len() {
        let reason = format!(
            "{} pixels but {} table points; they must pair up",
            request.pixels.len(),
            request.table_points.len()
        );
        return (refused(reason), None);
    }
    let correspondences: Vec<Correspondence> = request
        .pixels
        .iter()
        .zip(&request.table_points)
        .map(|(p, t)| ([p.x, p.y], [t.x, t.y]))
        .collect();
    let file = &settings.calibration_file;
    if request.persist && file.is_empty() {
        return (
            refused("persist requested but the node has no calibration_file".into()),
            None,
        );
    }
    // The file as it is now (other calibrations, limits), so a save keeps them.
    let base = if file.is_empty() {
        CalibrationSet::default()
    } else {
        match CalibrationSet::load(file) {
            Ok(set) => set,
            Err(e) if request.persist => {
                let reason = format!("not saved, the calibration in use is kept: {e}");
                return (refused(reason), None);
            }
            Err(_) => CalibrationSet::default(),
        }
    };
    let setup = match (base.get(Some(name)), &state.calibration) {
        (Ok(same), _) => same.spec().setup(),
        (Err(_), Some(active)) => Setup {
            camera: None,
            ..active.calibration.spec().setup()
        },
        (Err(_), None) => Setup::default(),
    };
    let options = FitOptions {
        setup,
        limits: base.limits().clone(),
        ..FitOptions::default()
    };
    let kept = |e: &dyn std::fmt::Display| {
        refused(format!("refused, the calibration in use is kept: {e}"))
    };
    let report = match fit(&correspondences, model, &options) {
        Ok(r) => r,
        Err(e) => return (kept(&e), None),
    };
    let next = match base.updated(name, &report.calibration, true) {
        Ok(next) => next,
        Err(e) => return (kept(&e), None),
    };
    if !report.calibration.frames().contains(&settings.output_frame) {
        let reason = format!(
            "output_frame `{}` is not a frame of the fitted calibration ({})",
            settings.output_frame,
            report.calibration.frames().join(", ")
        );
        return (kept(&reason), None);
    }
    if request.persist {
        if let Err(e) = next.save_atomic(file) {
            let reason = format!("not saved, the calibration in use is kept: {e}");
            return (refused(reason), None);
        }
    }
    let mut next_state = state.clone();
    next_state.settings.calibration_name = name.to_string();
    next_state.calibration = Some(ActiveCalibration {
        calibration: Arc::new(report.calibration.clone()),
        name: name.to_string(),
        available: next.names(),
    });
    let response = SetCalibrationResponse {
        success: true,
        message: format!(
            "calibration `{name}` ({model}, {} of {} points) is active{}",
            report.inliers(),
            report.residuals.len(),
            if request.persist {
                format!(" and saved to {file}")
            } else {
                " (not saved)".into()
            }
        ),
        rms_residual_px: report.rms_px,
        max_residual_px: report.max_px,
        rms_residual_um: report.rms_um,
        max_residual_um: report.max_um,
        outliers: report.outliers.iter().map(|&i| i as u32).collect(),
    };
    (response, Some(next_state))
}

/// Answers `get_calibration` for `request.name` (empty: the one in use; another name is
/// read from the calibration file).
pub fn get_calibration(
    state: &NodeState,
    request: &GetCalibrationRequest,
) -> GetCalibrationResponse {
    let mut response = GetCalibrationResponse {
        rms_residual_px: f64::NAN,
        rms_residual_um: f64::NAN,
        pixel_to_table: [f64::NAN; 9],
        table_z: f64::NAN,
        ..GetCalibrationResponse::default()
    };
    let active = state.calibration.as_ref();
    let in_use = active.is_some_and(|a| request.name.is_empty() || a.name == request.name);
    let (name, calibration) = if in_use {
        let Some(a) = active else { unreachable!() };
        response.available = a.available.clone();
        (a.name.clone(), a.calibration.as_ref().clone())
    } else if request.name.is_empty() {
        response.message = "no calibration is active".into();
        return response;
    } else {
        let file = &state.settings.calibration_file;
        if file.is_empty() {
            response.message = format!("no calibration file, so no calibration `{}`", request.name);
            return response;
        }
        let set = match CalibrationSet::load(file) {
            Ok(set) => set,
            Err(e) => {
                response.message = e.to_string();
                return response;
            }
        };
        response.available = set.names();
        match set.get(Some(&request.name)) {
            Ok(c) => (request.name.clone(), c.clone()),
            Err(e) => {
                response.message = e.to_string();
                return response;
            }
        }
    };
    let spec = calibration.spec();
    response.success = true;
    response.message = format!(
        "calibration `{name}` ({})",
        if in_use { "in use" } else { "not in use" }
    );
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

/// Resolved (remapped) names; an empty `table_position` means no topic.
pub struct Names<'a> {
    pub set_calibration: &'a str,
    pub get_calibration: &'a str,
    pub table_position: &'a str,
}

/// Starts both services and, when configured, the table position subscription.
/// `parameters` updates the node's declared `calibration_name` when `set_calibration`
/// activates another calibration.
pub fn start(
    node: &mut Node,
    names: &Names<'_>,
    shared: &Shared<NodeState>,
    parameters: ParameterUpdates,
    log: &Arc<Logger>,
) -> Result<(), String> {
    let (state, log_set, name) = (
        shared.clone(),
        log.clone(),
        names.set_calibration.to_string(),
    );
    serve(
        node,
        names.set_calibration,
        services::SET_CALIBRATION,
        log,
        move |request: SetCalibrationRequest| -> SetCalibrationResponse {
            // Fit and save outside the lock (fsync can take a while); requests are handled
            // one at a time by this service's thread, and only the calibration is swapped in,
            // so a parameter set meanwhile is not undone.
            let snapshot = lock(&state).clone();
            let (response, next) = set_calibration(&snapshot, &request);
            if let Some(next) = next {
                let active_name = next.settings.calibration_name.clone();
                {
                    let mut current = lock(&state);
                    current.calibration = next.calibration;
                    current.settings.calibration_name = active_name.clone();
                }
                // The parameter shows the calibration in use before the caller hears back.
                if let Err(e) = parameters.set(
                    "calibration_name",
                    ros2_client::ParameterValue::String(active_name),
                ) {
                    log_set.warn(&format!(
                        "{name}: parameter calibration_name not updated: {e}"
                    ));
                }
            }
            if response.success {
                log_set.info(&format!("{name}: {}", response.message));
            } else {
                log_set.warn(&format!("{name}: refused: {}", response.message));
            }
            response
        },
    )?;

    let state = shared.clone();
    serve(
        node,
        names.get_calibration,
        services::GET_CALIBRATION,
        log,
        move |request: GetCalibrationRequest| -> GetCalibrationResponse {
            get_calibration(&lock(&state).clone(), &request)
        },
    )?;

    if !names.table_position.is_empty() {
        // Best effort keep-last: matches reliable and sensor-data publishers; only the newest
        // position matters.
        let qos = QosProfile::subscription_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1 });
        let topic = node
            .create_topic(
                &ros_name(names.table_position)?,
                message_type(PointStamped::TYPE_NAME),
                &qos,
            )
            .map_err(|e| format!("topic {}: {e:?}", names.table_position))?;
        let subscription = node
            .create_subscription::<PointStamped>(&topic, Some(qos))
            .map_err(|e| format!("subscription {}: {e:?}", names.table_position))?;
        let (shared, log) = (shared.clone(), log.clone());
        let name = names.table_position.to_string();
        std::thread::Builder::new()
            .name("table-position".into())
            .spawn(move || loop {
                match block_on(subscription.async_take()) {
                    Ok((msg, _)) => {
                        let p = [msg.point.x, msg.point.y, msg.point.z];
                        if p.iter().all(|v| v.is_finite()) {
                            lock(&shared).table_from_topic = Some((p, msg.header.stamp));
                        } else {
                            log.warn(&format!(
                                "{name}: table position {p:?} is not finite; ignored"
                            ));
                        }
                    }
                    Err(e) => {
                        log.warn(&format!("{name}: cannot read a message: {e:?}"));
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
            })
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::synthetic;
    use crate::interfaces::Point;
    use crate::ros::calibrated::load_calibration;
    use crate::ros::node::mapper_for;
    use crate::ros::params::NodeSettings;
    use ros2_client::ParameterValue;

    const EXAMPLE: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/launch-config/calibration.example.yaml"
    );

    fn state(file: &str, allow: bool) -> NodeState {
        let settings = NodeSettings::default()
            .with_param("calibration_file", &ParameterValue::String(file.into()))
            .unwrap()
            .with_param("allow_calibration_updates", &ParameterValue::Boolean(allow))
            .unwrap();
        let calibration = load_calibration(&settings).unwrap();
        NodeState {
            settings,
            calibration,
            table_from_topic: None,
        }
    }

    fn request(shift: [f64; 2], name: &str, persist: bool) -> SetCalibrationRequest {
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

    fn map(state: &NodeState, px: [f64; 2]) -> Point {
        mapper_for(state).map(px, "").unwrap()
    }

    #[test]
    fn set_calibration_is_all_or_nothing() {
        let current = state(EXAMPLE, true);
        let px = [700.0, 400.0];
        let before = map(&current, px);

        let (r, next) = set_calibration(&state(EXAMPLE, false), &request([0.0; 2], "f", false));
        assert!(!r.success && next.is_none());
        assert!(
            r.message.contains("allow_calibration_updates"),
            "{}",
            r.message
        );

        let mut bad_requests = vec![
            SetCalibrationRequest {
                model: "spline".into(),
                ..request([0.0; 2], "f", false)
            },
            SetCalibrationRequest {
                name: " ".into(),
                ..request([0.0; 2], "f", false)
            },
        ];
        let mut unpaired = request([0.0; 2], "f", false);
        unpaired.table_points.pop();
        let mut nan = request([0.0; 2], "f", false);
        nan.pixels[3].x = f64::NAN;
        let mut few = request([0.0; 2], "f", false);
        few.pixels.truncate(3);
        few.table_points.truncate(3);
        let mut millimetres = request([0.0; 2], "f", false);
        for t in &mut millimetres.table_points {
            t.x *= 1e3;
            t.y *= 1e3;
        }
        bad_requests.extend([unpaired, nan, few, millimetres]);
        for bad in &bad_requests {
            let (r, next) = set_calibration(&current, bad);
            assert!(!r.success && next.is_none(), "{bad:?}");
            assert!(r.rms_residual_px.is_nan());
        }
        assert_eq!(map(&current, px), before);

        // Accepted: 1 mm further along table x, so the ends move by that.
        let (r, next) = set_calibration(&current, &request([0.001, 0.0], "fitted", false));
        assert!(r.success, "{}", r.message);
        assert!(r.message.contains("not saved"));
        assert!(
            r.rms_residual_px > 0.05 && r.rms_residual_px < 0.3,
            "{}",
            r.rms_residual_px
        );
        assert!((r.rms_residual_um / r.rms_residual_px - 4.8).abs() < 0.1);
        let next = next.unwrap();
        let active = next.calibration.as_ref().unwrap();
        assert_eq!(active.name, "fitted");
        assert!(
            active.calibration.lens().is_none(),
            "a new name inherits no lens"
        );
        assert_eq!(
            active.calibration.frames(),
            ["xy_table", "gripper_1", "gripper_2"]
        );
        let truth =
            crate::calibration::plane::apply(&synthetic::example_pixel_to_table(), px).unwrap();
        let after = map(&next, px);
        assert!(
            (after.x - (truth[0] + 0.001)).abs() < 2e-6,
            "{after:?} vs {truth:?}"
        );
        assert!((after.y - truth[1]).abs() < 2e-6);
        // The example file was not touched (persist was false).
        assert!(CalibrationSet::load(EXAMPLE)
            .unwrap()
            .get(Some("fitted"))
            .is_err());
    }

    #[test]
    fn persisting_writes_atomically_and_keeps_the_lens_of_a_replaced_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calibration.yaml");
        std::fs::copy(EXAMPLE, &path).unwrap();
        let current = state(path.to_str().unwrap(), true);
        let (r, next) = set_calibration(&current, &request([0.0; 2], "zoom_1x", true));
        assert!(r.success, "{}", r.message);
        assert!(r.message.contains("saved to"));
        assert!(next
            .unwrap()
            .calibration
            .unwrap()
            .calibration
            .lens()
            .is_some());
        let reloaded = CalibrationSet::load(&path).unwrap();
        assert_eq!(reloaded.active_name(), Some("zoom_1x"));
        assert_eq!(reloaded.names(), ["zoom_1x", "zoom_3x"]);
        assert!(reloaded.get(None).unwrap().spec().fit.is_some());
        assert!(crate::calibration::backup_path(&path).exists());

        // A file that no longer loads is not overwritten.
        std::fs::write(&path, "calibrations: [").unwrap();
        let (r, next) = set_calibration(&current, &request([0.0; 2], "zoom_1x", true));
        assert!(!r.success && next.is_none(), "{}", r.message);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "calibrations: [");

        let uncalibrated = state("", true);
        let (r, _) = set_calibration(&uncalibrated, &request([0.0; 2], "a", true));
        assert!(!r.success && r.message.contains("no calibration_file"));
        let (r, next) = set_calibration(&uncalibrated, &request([0.0; 2], "a", false));
        assert!(r.success, "{}", r.message);
        assert_eq!(next.unwrap().calibration.unwrap().name, "a");
    }

    #[test]
    fn get_calibration_reports_the_one_in_use_or_one_from_the_file() {
        let current = state(EXAMPLE, false);
        let r = get_calibration(
            &current,
            &GetCalibrationRequest {
                name: String::new(),
            },
        );
        assert!(r.success, "{}", r.message);
        assert_eq!(
            (r.name.as_str(), r.model.as_str()),
            ("zoom_1x", "homography")
        );
        assert!(r.message.contains("in use"));
        assert_eq!(r.gripper_frames, ["gripper_1", "gripper_2"]);
        assert_eq!(r.available, ["zoom_1x", "zoom_3x"]);
        assert_eq!(r.pixel_to_table[8], 1.0);
        assert!(r.rms_residual_px.is_nan(), "the example records no fit");
        let r = get_calibration(
            &current,
            &GetCalibrationRequest {
                name: "zoom_3x".into(),
            },
        );
        assert!(
            r.success && r.message.contains("not in use"),
            "{}",
            r.message
        );
        assert_eq!(r.model, "similarity");
        assert_eq!(r.pixel_to_table[0], 1.26e-6);
        let r = get_calibration(
            &current,
            &GetCalibrationRequest {
                name: "zoom_9x".into(),
            },
        );
        assert!(!r.success && r.message.contains("zoom_9x"));
        let r = get_calibration(&state("", false), &GetCalibrationRequest::default());
        assert!(!r.success && r.message.contains("no calibration"));
    }

    #[test]
    fn the_table_topic_overrides_the_parameter() {
        let mut current = state(EXAMPLE, false);
        let px = [700.0, 400.0];
        let reference = map(&current, px);
        current.settings = current
            .settings
            .with_param(
                "table_position",
                &ParameterValue::DoubleArray(vec![0.051, 0.048, 0.0]),
            )
            .unwrap();
        let by_parameter = map(&current, px);
        assert!((by_parameter.x - (reference.x - 0.001)).abs() < 1e-15);
        assert!((by_parameter.y - (reference.y + 0.002)).abs() < 1e-15);
        current.table_from_topic = Some(([0.05, 0.0505, 0.0], Default::default()));
        let mapper = mapper_for(&current);
        let by_topic = mapper.map(px, "").unwrap();
        assert!((by_topic.x - reference.x).abs() < 1e-15);
        assert!((by_topic.y - (reference.y - 0.0005)).abs() < 1e-15);
        assert_eq!(mapper.table_position(), Point::new(0.05, 0.0505, 0.0));
    }
}
