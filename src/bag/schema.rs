//! The `ros2msg` schema text rosbag2 embeds in MCAP: the root `.msg` definition followed by every
//! type it depends on, each after a line of 80 `=` and a `MSG: pkg/Type` line.

use std::collections::BTreeSet;

/// The line rosbag2 puts between concatenated definitions.
pub const SEPARATOR: &str =
    "================================================================================";

/// Definitions of the standard types our messages use, as their packages ship them (comments
/// dropped), so the schema is complete without a ROS installation.
pub const STANDARD_DEFINITIONS: &[(&str, &str)] = &[
    (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    ),
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n"),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
];

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SchemaError {
    #[error("no definition for message type `{0}`")]
    Unknown(String),
}

/// `pkg/msg/Type` or `pkg/Type` as `pkg/Type`, the form `MSG:` lines use.
pub fn short_name(type_name: &str) -> String {
    let parts: Vec<&str> = type_name.split('/').collect();
    match parts.as_slice() {
        [package, "msg", name] => format!("{package}/{name}"),
        _ => type_name.to_string(),
    }
}

/// The message types a `.msg` text refers to, as `pkg/Type`, in order of first use.
pub fn dependencies(package: &str, text: &str) -> Vec<String> {
    let mut found = Vec::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some(field_type) = line.split_whitespace().next() else {
            continue;
        };
        // `Type[2]`, `Type[]`, `Type[<=5]`, `string<=10`.
        let base = field_type
            .split('[')
            .next()
            .unwrap_or(field_type)
            .split("<=")
            .next()
            .unwrap_or(field_type);
        if PRIMITIVES.contains(&base) {
            continue;
        }
        let full = if base == "Header" {
            "std_msgs/Header".to_string()
        } else if base.contains('/') {
            short_name(base)
        } else {
            format!("{package}/{base}")
        };
        if !found.contains(&full) {
            found.push(full);
        }
    }
    found
}

/// The full schema text of `root` (`pkg/msg/Type`), its dependencies looked up by `pkg/Type`
/// with `lookup`.
///
/// ```
/// use fiber_ends::bag::schema::{ros2msg_definition, STANDARD_DEFINITIONS};
/// let text = ros2msg_definition("demo_msgs/msg/Stamped", |name| match name {
///     "demo_msgs/Stamped" => Some("std_msgs/Header header\nuint32 count\n"),
///     other => STANDARD_DEFINITIONS.iter().find(|(n, _)| *n == other).map(|(_, t)| *t),
/// })
/// .unwrap();
/// assert!(text.starts_with("std_msgs/Header header\nuint32 count\n===="));
/// assert!(text.contains("\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\n"));
/// assert!(text.ends_with("MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"));
/// ```
pub fn ros2msg_definition<'a>(
    root: &str,
    lookup: impl Fn(&str) -> Option<&'a str>,
) -> Result<String, SchemaError> {
    let root = short_name(root);
    let mut text = String::new();
    let mut seen = BTreeSet::new();
    let mut pending = vec![root.clone()];
    seen.insert(root.clone());
    // Depth-first, each type once, as rosbag2 orders them.
    while let Some(name) = pending.pop() {
        let definition = lookup(&name).ok_or_else(|| SchemaError::Unknown(name.clone()))?;
        if name != root {
            text.push_str(SEPARATOR);
            text.push_str("\nMSG: ");
            text.push_str(&name);
            text.push('\n');
        }
        text.push_str(definition);
        if !definition.ends_with('\n') {
            text.push('\n');
        }
        let package = name.split('/').next().unwrap_or_default();
        for dependency in dependencies(package, definition).into_iter().rev() {
            if seen.insert(dependency.clone()) {
                pending.push(dependency);
            }
        }
    }
    Ok(text)
}

/// The package's own definitions, from the interface package in `msg/`.
const FIBER_ENDS_DEFINITIONS: &[(&str, &str)] = &[
    (
        "fiber_ends_msgs/FiberEndpoints",
        include_str!("../../msg/msg/FiberEndpoints.msg"),
    ),
    (
        "fiber_ends_msgs/Fiber",
        include_str!("../../msg/msg/Fiber.msg"),
    ),
    (
        "fiber_ends_msgs/GraspPoint",
        include_str!("../../msg/msg/GraspPoint.msg"),
    ),
];

/// The schema text of `fiber_ends_msgs/msg/FiberEndpoints` as rosbag2 would embed it.
pub fn fiber_endpoints_definition() -> Result<String, SchemaError> {
    ros2msg_definition("fiber_ends_msgs/msg/FiberEndpoints", |name| {
        FIBER_ENDS_DEFINITIONS
            .iter()
            .chain(STANDARD_DEFINITIONS)
            .find(|(known, _)| *known == name)
            .map(|(_, text)| *text)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_relative_absolute_and_array_dependencies() {
        let text = "# comment Fake\nuint32 FLAG = 1\nFiber[] fibers\ngeometry_msgs/Point[2] ends\n\
                    string<=8 name\nHeader header\nbuiltin_interfaces/msg/Duration d\n";
        assert_eq!(
            dependencies("fiber_ends_msgs", text),
            [
                "fiber_ends_msgs/Fiber",
                "geometry_msgs/Point",
                "std_msgs/Header",
                "builtin_interfaces/Duration"
            ]
        );
    }

    #[test]
    fn fiber_endpoints_schema_holds_every_dependency_once() {
        let text = fiber_endpoints_definition().unwrap();
        assert!(text.starts_with(include_str!("../../msg/msg/FiberEndpoints.msg")));
        for name in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Point",
            "fiber_ends_msgs/Fiber",
            "fiber_ends_msgs/GraspPoint",
            "geometry_msgs/Vector3",
            "builtin_interfaces/Duration",
        ] {
            let line = format!("{SEPARATOR}\nMSG: {name}\n");
            assert_eq!(text.matches(&line).count(), 1, "{name} in\n{text}");
        }
    }

    #[test]
    fn a_missing_definition_is_named() {
        let err = ros2msg_definition("a/msg/B", |name| (name == "a/B").then_some("c/D d\n"));
        assert_eq!(err, Err(SchemaError::Unknown("c/D".into())));
    }
}
