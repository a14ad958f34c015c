//! The subset of rcl's command-line arguments users type after `--ros-args`:
//! `-p name:=value`, `--params-file FILE`, `-r __node:=name`, `-r __ns:=/ns`,
//! topic remaps `-r from:=to`, `--log-level LEVEL`, `--enable/--disable-rosout-logs`.
//! Pure parsing, no I/O.

use std::path::PathBuf;

use ros2_client::ParameterValue;

/// One parameter source, in command-line order (later sources win, as in rcl).
#[derive(Clone, Debug, PartialEq)]
pub enum ParamSource {
    /// `-p name:=value`.
    Value(String, ParameterValue),
    /// `--params-file FILE`.
    File(PathBuf),
}

/// What the ROS arguments ask for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RosArgs {
    pub params: Vec<ParamSource>,
    /// `-r __node:=name`.
    pub node_name: Option<String>,
    /// `-r __ns:=/ns`.
    pub namespace: Option<String>,
    /// Topic and service remaps `from:=to`, in order (the first match wins, as in rcl).
    pub remaps: Vec<(String, String)>,
    /// `--log-level LEVEL` (debug, info, warn, error, fatal).
    pub log_level: Option<String>,
    /// `--disable-rosout-logs` turns rosout off.
    pub rosout: Option<bool>,
    /// Arguments outside `--ros-args ... [--]` sections.
    pub other: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArgsError {
    #[error("`{0}` needs a value")]
    MissingValue(String),
    #[error("`{flag} {value}`: expected NAME:=VALUE")]
    NoAssignment { flag: String, value: String },
    #[error("`-p {name}:={value}`: {reason}")]
    BadValue {
        name: String,
        value: String,
        reason: String,
    },
    #[error("invalid node name `{0}`: letters, digits and underscores, not starting with a digit")]
    BadNodeName(String),
    #[error("invalid namespace `{0}`: must be absolute (start with `/`), tokens of letters, digits, underscores")]
    BadNamespace(String),
    #[error("unknown ROS argument `{0}`")]
    Unknown(String),
    #[error("invalid log level `{0}` (debug, info, warn, error, fatal)")]
    BadLogLevel(String),
}

fn is_token(s: &str) -> bool {
    !s.is_empty()
        && !s.starts_with(|c: char| c.is_ascii_digit())
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Whether `ns` is a valid absolute namespace (`/` alone is the root).
pub fn valid_namespace(ns: &str) -> bool {
    ns == "/" || (ns.starts_with('/') && ns[1..].split('/').all(is_token))
}

/// Whether `name` is a valid node base name.
pub fn valid_node_name(name: &str) -> bool {
    is_token(name)
}

/// Parses a parameter value as rcl does: as a YAML scalar or flow sequence.
pub fn parse_param_value(text: &str) -> Result<ParameterValue, String> {
    let yaml: serde_norway::Value =
        serde_norway::from_str(text).map_err(|e| format!("not a YAML value: {e}"))?;
    yaml_to_param(&yaml)
}

/// A YAML value as a ROS parameter (scalars and homogeneous sequences).
pub fn yaml_to_param(yaml: &serde_norway::Value) -> Result<ParameterValue, String> {
    use serde_norway::Value as Y;
    Ok(match yaml {
        Y::Bool(b) => ParameterValue::Boolean(*b),
        Y::Number(n) if n.is_i64() => ParameterValue::Integer(n.as_i64().unwrap_or_default()),
        Y::Number(n) if n.is_u64() => {
            return Err(format!("integer {n} does not fit in 64 signed bits"))
        }
        Y::Number(n) => ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN)),
        Y::String(s) => ParameterValue::String(s.clone()),
        Y::Null => ParameterValue::String(String::new()),
        Y::Sequence(items) => {
            let values: Vec<ParameterValue> =
                items.iter().map(yaml_to_param).collect::<Result<_, _>>()?;
            if values
                .iter()
                .all(|v| matches!(v, ParameterValue::Boolean(_)))
                && !values.is_empty()
            {
                ParameterValue::BooleanArray(
                    values
                        .into_iter()
                        .map(|v| matches!(v, ParameterValue::Boolean(true)))
                        .collect(),
                )
            } else if values
                .iter()
                .all(|v| matches!(v, ParameterValue::Integer(_)))
            {
                ParameterValue::IntegerArray(
                    values
                        .into_iter()
                        .filter_map(|v| match v {
                            ParameterValue::Integer(i) => Some(i),
                            _ => None,
                        })
                        .collect(),
                )
            } else if values
                .iter()
                .all(|v| matches!(v, ParameterValue::Double(_) | ParameterValue::Integer(_)))
            {
                ParameterValue::DoubleArray(
                    values
                        .into_iter()
                        .filter_map(|v| match v {
                            ParameterValue::Double(d) => Some(d),
                            ParameterValue::Integer(i) => Some(i as f64),
                            _ => None,
                        })
                        .collect(),
                )
            } else if values
                .iter()
                .all(|v| matches!(v, ParameterValue::String(_)))
            {
                ParameterValue::StringArray(
                    values
                        .into_iter()
                        .filter_map(|v| match v {
                            ParameterValue::String(s) => Some(s),
                            _ => None,
                        })
                        .collect(),
                )
            } else {
                return Err("a parameter array must hold values of one type".into());
            }
        }
        Y::Mapping(_) => return Err("a mapping is not a parameter value".into()),
        Y::Tagged(t) => return yaml_to_param(&t.value),
    })
}

fn split_assignment<'a>(flag: &str, value: &'a str) -> Result<(&'a str, &'a str), ArgsError> {
    value
        .split_once(":=")
        .filter(|(name, _)| !name.is_empty())
        .ok_or_else(|| ArgsError::NoAssignment {
            flag: flag.to_string(),
            value: value.to_string(),
        })
}

/// Splits the command line (after the subcommand) into ROS arguments and the rest.
pub fn parse(args: &[String]) -> Result<RosArgs, ArgsError> {
    let mut out = RosArgs::default();
    let mut in_ros = false;
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        let a = arg.as_str();
        if a == "--ros-args" {
            in_ros = true;
            continue;
        }
        if !in_ros {
            out.other.push(arg.clone());
            continue;
        }
        let mut value_of = |flag: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| ArgsError::MissingValue(flag.to_string()))
        };
        match a {
            "--" => in_ros = false,
            "-p" | "--param" => {
                let v = value_of(a)?;
                let (name, text) = split_assignment(a, &v)?;
                let value = parse_param_value(text).map_err(|reason| ArgsError::BadValue {
                    name: name.to_string(),
                    value: text.to_string(),
                    reason,
                })?;
                out.params.push(ParamSource::Value(name.to_string(), value));
            }
            "--params-file" => out.params.push(ParamSource::File(value_of(a)?.into())),
            "-r" | "--remap" => {
                let v = value_of(a)?;
                let (from, to) = split_assignment(a, &v)?;
                match from {
                    "__node" | "__name" => {
                        if !valid_node_name(to) {
                            return Err(ArgsError::BadNodeName(to.to_string()));
                        }
                        out.node_name = Some(to.to_string());
                    }
                    "__ns" => {
                        if !valid_namespace(to) {
                            return Err(ArgsError::BadNamespace(to.to_string()));
                        }
                        out.namespace = Some(to.to_string());
                    }
                    _ => out.remaps.push((from.to_string(), to.to_string())),
                }
            }
            "--log-level" => {
                let level = value_of(a)?.to_ascii_lowercase();
                if !matches!(
                    level.as_str(),
                    "debug" | "info" | "warn" | "error" | "fatal"
                ) {
                    return Err(ArgsError::BadLogLevel(level));
                }
                out.log_level = Some(level);
            }
            "--enable-rosout-logs" => out.rosout = Some(true),
            "--disable-rosout-logs" => out.rosout = Some(false),
            // Accepted for compatibility; they change nothing here.
            "--enable-stdout-logs"
            | "--disable-stdout-logs"
            | "--enable-external-lib-logs"
            | "--disable-external-lib-logs" => {}
            "-e" | "--enclave" => {
                value_of(a)?;
            }
            _ => return Err(ArgsError::Unknown(arg.clone())),
        }
    }
    Ok(out)
}

/// Resolves a topic or service name against the node's namespace as rcl does:
/// absolute names stay, `~/x` is private to the node, others are relative to the namespace.
pub fn resolve_name(name: &str, namespace: &str, node_name: &str) -> String {
    let ns = namespace.trim_end_matches('/');
    if name.starts_with('/') {
        name.to_string()
    } else if let Some(rest) = name.strip_prefix("~/") {
        format!("{ns}/{node_name}/{rest}")
    } else if name == "~" {
        format!("{ns}/{node_name}")
    } else {
        format!("{ns}/{name}")
    }
}

/// Applies the first remap rule whose resolved `from` equals the resolved `name`.
pub fn remap(name: &str, args: &RosArgs, namespace: &str, node_name: &str) -> String {
    let resolved = resolve_name(name, namespace, node_name);
    args.remaps
        .iter()
        .find(|(from, _)| resolve_name(from, namespace, node_name) == resolved)
        .map(|(_, to)| resolve_name(to, namespace, node_name))
        .unwrap_or(resolved)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn parameters_keep_their_yaml_types_and_order() {
        let a = parse(&args(
            "--ros-args -p median_window:=50 -p ratio:=0.3 -p debug:=true -p frame:=xy_table \
             --params-file p.yaml -p list:=[1,2] -p mixed:=[1,2.5] -p names:=[a,b]",
        ))
        .unwrap();
        assert_eq!(
            a.params,
            vec![
                ParamSource::Value("median_window".into(), ParameterValue::Integer(50)),
                ParamSource::Value("ratio".into(), ParameterValue::Double(0.3)),
                ParamSource::Value("debug".into(), ParameterValue::Boolean(true)),
                ParamSource::Value("frame".into(), ParameterValue::String("xy_table".into())),
                ParamSource::File("p.yaml".into()),
                ParamSource::Value("list".into(), ParameterValue::IntegerArray(vec![1, 2])),
                ParamSource::Value("mixed".into(), ParameterValue::DoubleArray(vec![1.0, 2.5])),
                ParamSource::Value(
                    "names".into(),
                    ParameterValue::StringArray(vec!["a".into(), "b".into()])
                ),
            ]
        );
    }

    #[test]
    fn node_name_namespace_and_remaps() {
        let a = parse(&args(
            "--ros-args -r __node:=cam1_ends -r __ns:=/cell2 -r /camera/image_raw:=/cam1/image \
             --remap image:=other",
        ))
        .unwrap();
        assert_eq!(a.node_name.as_deref(), Some("cam1_ends"));
        assert_eq!(a.namespace.as_deref(), Some("/cell2"));
        assert_eq!(
            remap("/camera/image_raw", &a, "/cell2", "cam1_ends"),
            "/cam1/image"
        );
        assert_eq!(remap("image", &a, "/cell2", "n"), "/cell2/other");
        assert_eq!(
            remap("/fiber_ends/endpoints", &a, "/cell2", "n"),
            "/fiber_ends/endpoints"
        );
    }

    #[test]
    fn arguments_outside_ros_sections_are_kept() {
        let a = parse(&args(
            "--verbose --ros-args -p a:=1 -- extra --ros-args --log-level WARN",
        ))
        .unwrap();
        assert_eq!(a.other, vec!["--verbose", "extra"]);
        assert_eq!(a.log_level.as_deref(), Some("warn"));
        assert_eq!(a.params.len(), 1);
    }

    #[test]
    fn bad_arguments_are_errors_with_the_offender() {
        assert_eq!(
            parse(&args("--ros-args -p")).unwrap_err(),
            ArgsError::MissingValue("-p".into())
        );
        assert!(matches!(
            parse(&args("--ros-args -p novalue")).unwrap_err(),
            ArgsError::NoAssignment { .. }
        ));
        assert!(matches!(
            parse(&args("--ros-args -p :=3")).unwrap_err(),
            ArgsError::NoAssignment { .. }
        ));
        assert_eq!(
            parse(&args("--ros-args -r __node:=9bad")).unwrap_err(),
            ArgsError::BadNodeName("9bad".into())
        );
        assert_eq!(
            parse(&args("--ros-args -r __ns:=relative")).unwrap_err(),
            ArgsError::BadNamespace("relative".into())
        );
        assert_eq!(
            parse(&args("--ros-args --frobnicate")).unwrap_err(),
            ArgsError::Unknown("--frobnicate".into())
        );
        assert!(matches!(
            parse(&args("--ros-args -p a:=[1,x]")).unwrap_err(),
            ArgsError::BadValue { .. }
        ));
        assert!(matches!(
            parse(&args("--ros-args --log-level loud")).unwrap_err(),
            ArgsError::BadLogLevel(_)
        ));
    }

    #[test]
    fn name_resolution_follows_rcl() {
        assert_eq!(resolve_name("/a/b", "/ns", "n"), "/a/b");
        assert_eq!(resolve_name("a/b", "/ns", "n"), "/ns/a/b");
        assert_eq!(resolve_name("a", "/", "n"), "/a");
        assert_eq!(resolve_name("~/dbg", "/ns", "n"), "/ns/n/dbg");
        assert!(valid_namespace("/") && valid_namespace("/a/b_2"));
        assert!(!valid_namespace("/a//b") && !valid_namespace("/a/"));
    }

    #[test]
    fn quoted_strings_stay_strings() {
        assert_eq!(
            parse_param_value("'50'").unwrap(),
            ParameterValue::String("50".into())
        );
        assert_eq!(
            parse_param_value("1e-6").unwrap(),
            ParameterValue::Double(1e-6)
        );
    }
}
