//! The node's ROS parameters: names, defaults, validation, and the ROS 2
//! params-file format (`node_name: ros__parameters: ...`, `/**` wildcards).
//! Pure: text and values in, settings or a reason out.
//!
//! Every [`DetectorConfig`] field is a parameter `detector.<field>`, derived
//! from the config's serde form so a new detector setting becomes a parameter
//! without touching this file.

use ros2_client::ParameterValue;
use serde_json::Value as Json;

use crate::detector::DetectorConfig;

use super::args::yaml_to_param;

/// Prefix of the detector's parameters.
pub const DETECTOR_PREFIX: &str = "detector.";

/// Everything the node can be told through parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeSettings {
    pub detector: DetectorConfig,
    /// `sensor_msgs/Image` input.
    pub image_topic: String,
    /// Also subscribe `<image_topic>/compressed` (`sensor_msgs/CompressedImage`).
    pub subscribe_compressed: bool,
    pub endpoints_topic: String,
    pub debug_image_topic: String,
    pub publish_debug_image: bool,
    /// Scale of the debug image, in (0, 1]. Below 1 by default: reliable samples
    /// larger than about 4 MB from ros2-client did not reach Fast DDS (rclpy)
    /// subscribers in our tests, and a full 1600x1200 rgb8 overlay is 5.8 MB.
    pub debug_image_scale: f64,
    /// Frame of the published ends when a calibration is active.
    pub output_frame: String,
    /// Calibration file; empty = none (ends in `camera_pixels_scaled`).
    pub calibration_file: String,
    /// Calibration in the file to use; empty = the file's default.
    pub calibration_name: String,
    /// The XY table's current position (x, y, z meters, table frame); empty: the
    /// calibration's reference position.
    pub table_position: Vec<f64>,
    /// Scale of `ends` without a calibration.
    pub meters_per_pixel: f64,
    /// Images with more pixels are refused before anything is allocated.
    pub max_image_pixels: i64,
    pub pixel_to_stage_service: String,
    /// Whether `set_calibration` may change the calibration (off in production cells).
    pub allow_calibration_updates: bool,
    /// `geometry_msgs/PointStamped` topic with the table position; empty = none. Its newest
    /// message overrides `table_position`.
    pub table_position_topic: String,
    pub set_calibration_service: String,
    pub get_calibration_service: String,
}

impl Default for NodeSettings {
    fn default() -> Self {
        NodeSettings {
            detector: DetectorConfig::default(),
            image_topic: "/camera/image_raw".into(),
            subscribe_compressed: false,
            endpoints_topic: "/fiber_ends/endpoints".into(),
            debug_image_topic: "/fiber_ends/debug_image".into(),
            publish_debug_image: false,
            debug_image_scale: 0.5,
            output_frame: "xy_table".into(),
            calibration_file: String::new(),
            calibration_name: String::new(),
            table_position: Vec::new(),
            meters_per_pixel: 1.0e-6,
            max_image_pixels: crate::interfaces::image_convert::ConvertLimits::DEFAULT_MAX_PIXELS
                as i64,
            pixel_to_stage_service: "/fiber_ends/pixel_to_stage".into(),
            allow_calibration_updates: false,
            table_position_topic: String::new(),
            set_calibration_service: "/fiber_ends/set_calibration".into(),
            get_calibration_service: "/fiber_ends/get_calibration".into(),
        }
    }
}

/// Parameters read only at start-up: changing them needs a restart, so a
/// run-time set is refused rather than silently ignored.
pub const START_UP_ONLY: &[&str] = &[
    "image_topic",
    "subscribe_compressed",
    "endpoints_topic",
    "debug_image_topic",
    "pixel_to_stage_service",
    "allow_calibration_updates",
    "table_position_topic",
    "set_calibration_service",
    "get_calibration_service",
];

fn json_to_param(value: &Json) -> Option<ParameterValue> {
    Some(match value {
        Json::Bool(b) => ParameterValue::Boolean(*b),
        Json::Number(n) if n.is_f64() => ParameterValue::Double(n.as_f64()?),
        Json::Number(n) => ParameterValue::Integer(n.as_i64()?),
        Json::String(s) => ParameterValue::String(s.clone()),
        Json::Array(items) if items.iter().all(Json::is_f64) => {
            ParameterValue::DoubleArray(items.iter().filter_map(Json::as_f64).collect())
        }
        Json::Array(items) if items.iter().all(|i| i.is_i64()) => {
            ParameterValue::IntegerArray(items.iter().filter_map(Json::as_i64).collect())
        }
        _ => return None,
    })
}

fn param_to_json(value: &ParameterValue) -> Json {
    match value {
        ParameterValue::NotSet => Json::Null,
        ParameterValue::Boolean(b) => Json::Bool(*b),
        ParameterValue::Integer(i) => Json::from(*i),
        ParameterValue::Double(d) => Json::from(*d),
        ParameterValue::String(s) => Json::from(s.clone()),
        ParameterValue::ByteArray(v) => Json::from(v.clone()),
        ParameterValue::BooleanArray(v) => Json::from(v.clone()),
        ParameterValue::IntegerArray(v) => Json::from(v.clone()),
        ParameterValue::DoubleArray(v) => Json::from(v.clone()),
        ParameterValue::StringArray(v) => Json::from(v.clone()),
    }
}

/// `detector.a.b` -> value, for every (nested) field of the config.
fn flatten(prefix: &str, value: &Json, out: &mut Vec<(String, ParameterValue)>) {
    match value {
        Json::Object(map) => {
            for (k, v) in map {
                flatten(&format!("{prefix}{k}."), v, out);
            }
        }
        other => {
            if let Some(p) = json_to_param(other) {
                out.push((prefix.trim_end_matches('.').to_string(), p));
            }
        }
    }
}

fn type_name(v: &ParameterValue) -> &'static str {
    match v {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "bool",
        ParameterValue::Integer(_) => "integer",
        ParameterValue::Double(_) => "double",
        ParameterValue::String(_) => "string",
        ParameterValue::ByteArray(_) => "byte array",
        ParameterValue::BooleanArray(_) => "bool array",
        ParameterValue::IntegerArray(_) => "integer array",
        ParameterValue::DoubleArray(_) => "double array",
        ParameterValue::StringArray(_) => "string array",
    }
}

impl NodeSettings {
    /// The table position as x, y, z; `None` when not given.
    pub fn table_position_xyz(&self) -> Option<[f64; 3]> {
        <[f64; 3]>::try_from(self.table_position.as_slice()).ok()
    }

    /// Every parameter with its current value, for declaration.
    pub fn parameters(&self) -> Vec<(String, ParameterValue)> {
        let mut out = Vec::new();
        if let Ok(json) = serde_json::to_value(&self.detector) {
            flatten(DETECTOR_PREFIX, &json, &mut out);
        }
        let s = |v: &String| ParameterValue::String(v.clone());
        out.extend([
            ("image_topic".into(), s(&self.image_topic)),
            (
                "subscribe_compressed".into(),
                ParameterValue::Boolean(self.subscribe_compressed),
            ),
            ("endpoints_topic".into(), s(&self.endpoints_topic)),
            ("debug_image_topic".into(), s(&self.debug_image_topic)),
            (
                "publish_debug_image".into(),
                ParameterValue::Boolean(self.publish_debug_image),
            ),
            (
                "debug_image_scale".into(),
                ParameterValue::Double(self.debug_image_scale),
            ),
            ("output_frame".into(), s(&self.output_frame)),
            ("calibration_file".into(), s(&self.calibration_file)),
            ("calibration_name".into(), s(&self.calibration_name)),
            (
                "table_position".into(),
                ParameterValue::DoubleArray(self.table_position.clone()),
            ),
            (
                "meters_per_pixel".into(),
                ParameterValue::Double(self.meters_per_pixel),
            ),
            (
                "max_image_pixels".into(),
                ParameterValue::Integer(self.max_image_pixels),
            ),
            (
                "pixel_to_stage_service".into(),
                s(&self.pixel_to_stage_service),
            ),
            (
                "allow_calibration_updates".into(),
                ParameterValue::Boolean(self.allow_calibration_updates),
            ),
            ("table_position_topic".into(), s(&self.table_position_topic)),
            (
                "set_calibration_service".into(),
                s(&self.set_calibration_service),
            ),
            (
                "get_calibration_service".into(),
                s(&self.get_calibration_service),
            ),
        ]);
        out
    }

    /// The settings with one parameter changed, or why the value is refused.
    pub fn with_param(&self, name: &str, value: &ParameterValue) -> Result<NodeSettings, String> {
        let mut next = self.clone();
        if let Some(field) = name.strip_prefix(DETECTOR_PREFIX) {
            let mut json = serde_json::to_value(&self.detector).map_err(|e| e.to_string())?;
            let mut slot = &mut json;
            for key in field.split('.') {
                slot = slot
                    .get_mut(key)
                    .ok_or_else(|| format!("unknown parameter `{name}`"))?;
            }
            *slot = param_to_json(value);
            next.detector = serde_json::from_value(json).map_err(|e| format!("`{name}`: {e}"))?;
            next.detector.validate().map_err(|e| e.to_string())?;
            return Ok(next);
        }
        let want_string = |v: &ParameterValue| match v {
            ParameterValue::String(s) => Ok(s.clone()),
            other => Err(format!(
                "`{name}` must be a string, got {}",
                type_name(other)
            )),
        };
        let want_bool = |v: &ParameterValue| match v {
            ParameterValue::Boolean(b) => Ok(*b),
            other => Err(format!("`{name}` must be a bool, got {}", type_name(other))),
        };
        let topic = |v: &ParameterValue| {
            let t = want_string(v)?;
            if t.is_empty() || t.ends_with('/') || t.contains("//") {
                Err(format!("`{name}`: `{t}` is not a valid topic name"))
            } else {
                Ok(t)
            }
        };
        match name {
            "image_topic" => next.image_topic = topic(value)?,
            "subscribe_compressed" => next.subscribe_compressed = want_bool(value)?,
            "endpoints_topic" => next.endpoints_topic = topic(value)?,
            "debug_image_topic" => next.debug_image_topic = topic(value)?,
            "pixel_to_stage_service" => next.pixel_to_stage_service = topic(value)?,
            "set_calibration_service" => next.set_calibration_service = topic(value)?,
            "get_calibration_service" => next.get_calibration_service = topic(value)?,
            "allow_calibration_updates" => next.allow_calibration_updates = want_bool(value)?,
            "table_position_topic" => {
                next.table_position_topic = if want_string(value)?.is_empty() {
                    String::new()
                } else {
                    topic(value)?
                };
            }
            "publish_debug_image" => next.publish_debug_image = want_bool(value)?,
            "output_frame" => {
                let f = want_string(value)?;
                if f.is_empty() {
                    return Err("`output_frame` must not be empty".into());
                }
                next.output_frame = f;
            }
            "debug_image_scale" => match value {
                ParameterValue::Double(d) if *d > 0.0 && *d <= 1.0 => next.debug_image_scale = *d,
                other => {
                    return Err(format!(
                        "`debug_image_scale` must be a double in (0, 1], got {other:?}"
                    ))
                }
            },
            "calibration_file" => next.calibration_file = want_string(value)?,
            "calibration_name" => next.calibration_name = want_string(value)?,
            "table_position" => {
                let v: Vec<f64> = match value {
                    ParameterValue::DoubleArray(v) => v.clone(),
                    ParameterValue::IntegerArray(v) => v.iter().map(|&i| i as f64).collect(),
                    other => {
                        return Err(format!(
                            "`table_position` must be a double array, got {}",
                            type_name(other)
                        ))
                    }
                };
                if !(v.is_empty() || v.len() == 3) || v.iter().any(|x| !x.is_finite()) {
                    return Err(format!(
                        "`table_position` must be [] or three finite numbers [x, y, z], got {v:?}"
                    ));
                }
                next.table_position = v;
            }
            "meters_per_pixel" => {
                let v = match value {
                    ParameterValue::Double(d) => *d,
                    ParameterValue::Integer(i) => *i as f64,
                    other => {
                        return Err(format!(
                            "`meters_per_pixel` must be a double, got {}",
                            type_name(other)
                        ))
                    }
                };
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!(
                        "`meters_per_pixel` must be finite and positive, got {v}"
                    ));
                }
                next.meters_per_pixel = v;
            }
            "max_image_pixels" => match value {
                ParameterValue::Integer(i) if *i > 0 => next.max_image_pixels = *i,
                other => {
                    return Err(format!(
                        "`max_image_pixels` must be a positive integer, got {other:?}"
                    ))
                }
            },
            _ => return Err(format!("unknown parameter `{name}`")),
        }
        Ok(next)
    }
}

/// Glob match of `/`-separated tokens: `*` is one token, `**` any number.
fn node_pattern_matches(pattern: &[&str], name: &[&str]) -> bool {
    match (pattern.first(), name.first()) {
        (None, None) => true,
        (Some(&"**"), _) => {
            node_pattern_matches(&pattern[1..], name)
                || (!name.is_empty() && node_pattern_matches(pattern, &name[1..]))
        }
        (Some(p), Some(n)) => {
            (*p == "*" || p == n) && node_pattern_matches(&pattern[1..], &name[1..])
        }
        _ => false,
    }
}

/// Whether a params-file key (`/**`, `node`, `/ns/node`, `/**/node`) names the node
/// with fully qualified name `fqn` (e.g. `/fiber_ends` or `/cell2/fiber_ends`).
pub fn key_matches_node(key: &str, fqn: &str) -> bool {
    let key = key.trim_start_matches('/');
    let pattern: Vec<&str> = key.split('/').collect();
    let name: Vec<&str> = fqn.trim_start_matches('/').split('/').collect();
    node_pattern_matches(&pattern, &name)
}

fn flatten_yaml(
    prefix: &str,
    yaml: &serde_norway::Value,
    out: &mut Vec<(String, ParameterValue)>,
) -> Result<(), String> {
    match yaml {
        serde_norway::Value::Mapping(map) => {
            for (k, v) in map {
                let key = match k {
                    serde_norway::Value::String(s) => s.clone(),
                    other => serde_norway::to_string(other)
                        .map_err(|e| e.to_string())?
                        .trim()
                        .to_string(),
                };
                flatten_yaml(&format!("{prefix}{key}."), v, out)?;
            }
            Ok(())
        }
        other => {
            let name = prefix.trim_end_matches('.').to_string();
            let value = yaml_to_param(other).map_err(|e| format!("parameter `{name}`: {e}"))?;
            out.push((name, value));
            Ok(())
        }
    }
}

/// The parameters a params file gives the node `fqn`, in file order
/// (sections matching later in the file override earlier ones when applied in order).
pub fn params_from_yaml(text: &str, fqn: &str) -> Result<Vec<(String, ParameterValue)>, String> {
    let doc: serde_norway::Value =
        serde_norway::from_str(text).map_err(|e| format!("not valid YAML: {e}"))?;
    let serde_norway::Value::Mapping(top) = doc else {
        return Err("expected a mapping of node names at the top level".into());
    };
    let mut out = Vec::new();
    for (key, section) in &top {
        let serde_norway::Value::String(key) = key else {
            return Err(format!("node name {key:?} is not a string"));
        };
        if !key_matches_node(key, fqn) {
            continue;
        }
        let params = section
            .get("ros__parameters")
            .ok_or_else(|| format!("section `{key}` has no `ros__parameters`"))?;
        flatten_yaml("", params, &mut out)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::Polarity;

    #[test]
    fn every_detector_field_is_a_parameter() {
        let s = NodeSettings::default();
        let params = s.parameters();
        let names: Vec<&str> = params.iter().map(|(n, _)| n.as_str()).collect();
        for field in [
            "polarity",
            "median_window",
            "min_major_axis_ratio",
            "min_object_pixels",
            "method",
        ] {
            assert!(
                names.contains(&format!("detector.{field}").as_str()),
                "{field}"
            );
        }
        assert!(params.contains(&(
            "detector.min_major_axis_ratio".into(),
            ParameterValue::Double(0.3)
        )));
        assert!(params.contains(&(
            "detector.polarity".into(),
            ParameterValue::String("auto".into())
        )));
        assert!(params.contains(&("meters_per_pixel".into(), ParameterValue::Double(1e-6))));
    }

    #[test]
    fn each_declared_default_is_accepted_as_it_is() {
        let s = NodeSettings::default();
        for (name, value) in s.parameters() {
            assert_eq!(s.with_param(&name, &value).unwrap(), s, "{name}");
        }
    }

    #[test]
    fn valid_sets_change_the_settings() {
        let s = NodeSettings::default();
        let t = s
            .with_param("detector.median_window", &ParameterValue::Integer(51))
            .unwrap()
            .with_param("detector.polarity", &ParameterValue::String("dark".into()))
            .unwrap()
            .with_param("meters_per_pixel", &ParameterValue::Double(2.5e-6))
            .unwrap();
        assert_eq!(t.detector.median_window, 51);
        assert_eq!(t.detector.polarity, Polarity::Dark);
        assert_eq!(t.meters_per_pixel, 2.5e-6);
    }

    #[test]
    fn invalid_sets_are_refused_with_a_reason() {
        let s = NodeSettings::default();
        let refuse = |name: &str, v: ParameterValue| s.with_param(name, &v).unwrap_err();
        assert!(
            refuse("detector.min_major_axis_ratio", ParameterValue::Double(1.5))
                .contains("min_major_axis_ratio")
        );
        assert!(
            refuse("detector.median_window", ParameterValue::Integer(-3)).contains("median_window")
        );
        assert!(
            refuse("detector.polarity", ParameterValue::String("purple".into()))
                .contains("polarity")
        );
        assert!(refuse("detector.nonexistent", ParameterValue::Integer(1)).contains("unknown"));
        assert!(refuse("meters_per_pixel", ParameterValue::Double(0.0)).contains("positive"));
        assert!(refuse("meters_per_pixel", ParameterValue::Double(f64::NAN)).contains("positive"));
        assert!(refuse("image_topic", ParameterValue::String("".into())).contains("topic"));
        assert!(refuse("publish_debug_image", ParameterValue::Integer(1)).contains("bool"));
        assert!(refuse("max_image_pixels", ParameterValue::Integer(0)).contains("positive"));
        assert!(refuse("whatever", ParameterValue::Integer(0)).contains("unknown"));
    }

    #[test]
    fn node_keys_and_wildcards() {
        assert!(key_matches_node("/**", "/fiber_ends"));
        assert!(key_matches_node("/**", "/a/b/fiber_ends"));
        assert!(key_matches_node("fiber_ends", "/fiber_ends"));
        assert!(key_matches_node("/fiber_ends", "/fiber_ends"));
        assert!(!key_matches_node("fiber_ends", "/cell/fiber_ends"));
        assert!(key_matches_node("/cell/fiber_ends", "/cell/fiber_ends"));
        assert!(key_matches_node("/**/fiber_ends", "/cell/fiber_ends"));
        assert!(key_matches_node("/*/fiber_ends", "/cell/fiber_ends"));
        assert!(!key_matches_node("/*/fiber_ends", "/fiber_ends"));
        assert!(!key_matches_node("/other", "/fiber_ends"));
    }

    #[test]
    fn params_file_sections_apply_in_order() {
        let text = r#"
/**:
  ros__parameters:
    meters_per_pixel: 2.0e-6
    detector:
      median_window: 25
other_node:
  ros__parameters:
    meters_per_pixel: 9.0
fiber_ends:
  ros__parameters:
    detector:
      median_window: 51
      polarity: dark
    publish_debug_image: true
"#;
        let got = params_from_yaml(text, "/fiber_ends").unwrap();
        assert_eq!(
            got,
            vec![
                ("meters_per_pixel".into(), ParameterValue::Double(2e-6)),
                ("detector.median_window".into(), ParameterValue::Integer(25)),
                ("detector.median_window".into(), ParameterValue::Integer(51)),
                (
                    "detector.polarity".into(),
                    ParameterValue::String("dark".into())
                ),
                ("publish_debug_image".into(), ParameterValue::Boolean(true)),
            ]
        );
    }

    #[test]
    fn broken_params_files_are_errors() {
        assert!(params_from_yaml("[1, 2]", "/n").is_err());
        assert!(params_from_yaml("n: {x: 1}", "/n")
            .unwrap_err()
            .contains("ros__parameters"));
        assert!(params_from_yaml("n: [", "/n").unwrap_err().contains("YAML"));
        assert!(params_from_yaml("n:\n  ros__parameters:\n    a: [1, x]\n", "/n").is_err());
    }
}

#[cfg(test)]
mod shipped_config {
    use super::*;

    /// The shipped params file documents exactly the defaults: every parameter, each
    /// with its default value, and nothing unknown.
    #[test]
    fn shipped_params_file_lists_every_parameter_with_its_default() {
        let text = include_str!("../../launch-config/fiber_ends.params.yaml");
        let from_file = params_from_yaml(text, "/fiber_ends").unwrap();
        let defaults = NodeSettings::default();
        let mut applied = defaults.clone();
        for (name, value) in &from_file {
            applied = applied.with_param(name, value).unwrap();
        }
        assert_eq!(
            applied, defaults,
            "a documented value differs from the default"
        );
        let mut in_file: Vec<&str> = from_file.iter().map(|(n, _)| n.as_str()).collect();
        let mut declared: Vec<String> = defaults.parameters().into_iter().map(|(n, _)| n).collect();
        in_file.sort();
        declared.sort();
        assert_eq!(
            in_file, declared,
            "the file must document every parameter once"
        );
    }
}
