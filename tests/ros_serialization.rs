//! Our CDR bytes equal rclpy's for the fiber_ends_msgs types, and each side
//! decodes the other's bytes to the same values.

mod support;

use fiber_ends::interfaces::cdr::{from_cdr_bytes, to_cdr_bytes};
use fiber_ends::interfaces::*;
use serde::{de::DeserializeOwned, Serialize};
use serde_json::{json, Value};

/// Decodes rclpy's bytes and checks they give our value.
type DecodeCheck = Box<dyn Fn(&[u8])>;

struct Case {
    type_name: String,
    fields: Value,
    cdr: Vec<u8>,
    check_decode: DecodeCheck,
}

fn case<T>(value: T) -> Case
where
    T: RosMessage + Serialize + DeserializeOwned + PartialEq + std::fmt::Debug + 'static,
{
    let cdr = to_cdr_bytes(&value).unwrap();
    Case {
        type_name: T::TYPE_NAME.full(),
        fields: serde_json::to_value(&value).unwrap(),
        cdr,
        check_decode: Box::new(move |bytes| {
            let decoded: T = from_cdr_bytes(bytes).unwrap();
            assert_eq!(
                decoded,
                value,
                "rclpy bytes decode to a different {}",
                T::TYPE_NAME.full()
            );
        }),
    }
}

fn p(x: f64, y: f64, z: f64) -> Point {
    Point::new(x, y, z)
}

fn v(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3::new(x, y, z)
}

fn grasp(x: f64, graspable: bool) -> GraspPoint {
    GraspPoint {
        position: p(x * 1e-6, 2.5e-4, 0.0125),
        position_px: p(x, 250.0, 0.0),
        direction: v(0.6, -0.8, 0.0),
        direction_px: v(0.6, 0.8, 0.0),
        graspable,
    }
}

/// A fiber as the paper method reports it: no graph results (odd-length sequences and a bool
/// array next to doubles exercise alignment).
fn fiber(id: u32, flags: u32) -> Fiber {
    Fiber {
        id,
        ends: [p(1.5e-3, 2.25e-3, 0.0), p(-4.0e-4, 1e-9, 0.0125)],
        ends_px: [p(150.0, 225.5, 0.0), p(1599.0, 0.0, 0.0)],
        end_count: 2,
        flags,
        length_px: 812.0,
        length: 8.12e-4,
        width_px: 3.75,
        width: 3.75e-6,
        pixel_count: 3045,
        border_ends: [false, false],
        grasp_points: vec![],
        contour_length_px: 812.5,
        contour_length: -0.0,
        end_to_end_px: 1e300,
        end_to_end: 5e-324,
        mean_width_px: 3.0,
        mean_width: 3e-6,
        width_profile_px: vec![],
        width_profile: vec![],
        curl_index: 0.0,
        kink_count: -1,
    }
}

/// A fiber with the graph method's border ends, grasp points and measurements.
fn graph_fiber(id: u32) -> Fiber {
    Fiber {
        border_ends: [true, false],
        grasp_points: vec![grasp(170.0, false), grasp(1579.5, true)],
        contour_length_px: 1490.25,
        contour_length: 1.49025e-3,
        end_to_end_px: 1449.0,
        end_to_end: 1.449e-3,
        mean_width_px: 3.5,
        mean_width: 3.5e-6,
        width_profile_px: vec![3.0, 3.5, 4.0],
        width_profile: vec![3e-6, 3.5e-6, 4e-6],
        curl_index: 1490.25 / 1449.0 - 1.0,
        kink_count: 2,
        ..fiber(id, Fiber::BORDER_END | Fiber::TOUCHES_BORDER)
    }
}

fn cases() -> Vec<Case> {
    let header = Header {
        stamp: Time {
            sec: 1_765_000_123,
            nanosec: 456_789_012,
        },
        frame_id: "xy_table".into(),
    };
    vec![
        case(fiber(7, Fiber::TOUCHES_BORDER | Fiber::CROSSING)),
        case(graph_fiber(8)),
        case(grasp(3.0, true)),
        case(FiberEndpoints {
            header: header.clone(),
            image_frame_id: "camera_optical".into(),
            image_width: 1600,
            image_height: 1200,
            table_position: p(0.1, -0.2, 0.003),
            calibration_name: "zoom_2x".into(),
            threshold: 0.41960784313725,
            fibers: vec![
                fiber(0, 0),
                graph_fiber(1),
                fiber(2, Fiber::SINGLE_ENDPOINT),
                graph_fiber(3),
            ],
            processing_time: Duration {
                sec: 0,
                nanosec: 43_000_001,
            },
            frames_received: 123_456_789_012,
            frames_dropped: 17,
        }),
        // Odd string lengths and an empty sequence exercise alignment padding.
        case(FiberEndpoints {
            header: Header {
                stamp: Time::default(),
                frame_id: "a".into(),
            },
            image_frame_id: "".into(),
            image_width: 3,
            image_height: 5,
            calibration_name: "ab".into(),
            ..Default::default()
        }),
        case(PixelToStageRequest {
            pixels: vec![p(0.0, 0.0, 0.0), p(799.5, 600.25, 0.0)],
            target_frame: "gripper_1".into(),
        }),
        case(PixelToStageResponse {
            success: true,
            message: "ok".into(),
            points: vec![p(0.001, 0.002, 0.0)],
            frame_id: "xy_table".into(),
        }),
        case(PixelToStageResponse {
            success: false,
            message: "unknown frame `gripper_9`".into(),
            points: vec![],
            frame_id: "".into(),
        }),
        case(SetCalibrationRequest {
            pixels: vec![p(0.0, 0.0, 0.0), p(1599.0, 0.0, 0.0), p(0.0, 1199.0, 0.0)],
            table_points: vec![
                p(0.0, 0.0, 0.01),
                p(0.0016, 0.0, 0.01),
                p(0.0, 0.0012, 0.01),
            ],
            model: "affine".into(),
            name: "zoom_1x".into(),
            persist: true,
        }),
        case(SetCalibrationResponse {
            success: true,
            message: "fitted".into(),
            rms_residual_px: 0.25,
            max_residual_px: 0.5,
            rms_residual_um: 0.25,
            max_residual_um: 0.5,
            outliers: vec![3, 9],
        }),
        case(GetCalibrationRequest {
            name: "zoom_1x".into(),
        }),
        case(GetCalibrationResponse {
            success: true,
            message: "".into(),
            name: "zoom_1x".into(),
            model: "homography".into(),
            pixel_to_table: [1e-6, 0.0, 0.0, 0.0, 1e-6, 0.0, 1e-9, 0.0, 1.0],
            table_z: 0.01,
            gripper_frames: vec!["gripper_1".into(), "gripper_2".into()],
            available: vec!["zoom_1x".into()],
            rms_residual_px: 0.1,
            rms_residual_um: 0.1,
        }),
        case(Image {
            header,
            height: 2,
            width: 3,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 3,
            data: vec![0, 1, 2, 253, 254, 255],
        }),
    ]
}

/// Byte equality except for alignment padding, whose content CDR leaves
/// unspecified: rclpy (Fast CDR) leaves whatever was in its buffer there (seen:
/// 0x55, 0x7f), we write zeros. A differing run is accepted only if we wrote
/// zeros and it lies in a zero run ending on a 2-, 4- or 8-byte boundary of the CDR
/// body, shorter than that alignment, which is what padding looks like; the decode checks then
/// confirm that both sides read the same values.
fn assert_equal_but_padding(type_name: &str, rclpy: &[u8], ours: &[u8]) {
    let mut i = 0;
    while i < ours.len() {
        if rclpy[i] == ours[i] {
            i += 1;
            continue;
        }
        let start = i;
        while i < ours.len() && rclpy[i] != ours[i] {
            i += 1;
        }
        // Padding fills up to the next multiple of the alignment; a garbage byte that
        // happens to be zero may end the differing run early, so look for that boundary.
        let is_padding = [2usize, 4, 8].iter().any(|&align| {
            let boundary = 4 + (i - 4).div_ceil(align) * align;
            boundary - start < align
                && boundary <= ours.len()
                && ours[start..boundary].iter().all(|&b| b == 0)
        });
        assert!(
            is_padding,
            "{type_name}: bytes {start}..{i} differ and are not padding: rclpy {:02x?}, ours {:02x?}",
            &rclpy[start..i],
            &ours[start..i]
        );
    }
}

/// Empty sequences of numbers in a message's JSON form (the float64[] fields; our messages have
/// no other number sequences that can be empty).
fn empty_f64_sequences(fields: &Value) -> usize {
    match fields {
        Value::Object(map) => map
            .iter()
            .map(|(name, v)| match v {
                Value::Array(a) if a.is_empty() && name.starts_with("width_profile") => 1,
                other => empty_f64_sequences(other),
            })
            .sum(),
        Value::Array(items) => items.iter().map(empty_f64_sequences).sum(),
        _ => 0,
    }
}

#[test]
fn cdr_bytes_match_rclpy_both_ways() {
    let python = support::venv_python();
    let cases = cases();
    let input: Vec<Value> = cases
        .iter()
        .map(|c| {
            json!({
                "type": c.type_name,
                "fields": c.fields,
                "cdr_hex": c.cdr.iter().map(|b| format!("{b:02x}")).collect::<String>(),
            })
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let input_path = dir.path().join("cases.json");
    std::fs::write(&input_path, serde_json::to_vec(&input).unwrap()).unwrap();

    let mut cmd = std::process::Command::new(python);
    cmd.arg(support::repo_root().join("tests/peers/cdr_peer.py"))
        .arg(&input_path);
    support::ros_env(&mut cmd, support::domain_id(0));
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "cdr_peer.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let answers: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(answers.len(), cases.len());

    for (c, answer) in cases.iter().zip(&answers) {
        let rclpy_hex = answer["cdr_hex"].as_str().unwrap();
        let rclpy_bytes: Vec<u8> = (0..rclpy_hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&rclpy_hex[i..i + 2], 16).unwrap())
            .collect();
        // rclpy's buffer is as long as Fast CDR's size estimate, which counts 8-byte alignment
        // for every empty float64 sequence (none is written): a longer tail of uninitialised
        // bytes after the last field, 8 at most per empty sequence, plus up to 3 rounding the
        // message up to 4 bytes. Everything before it must be ours.
        let tail = rclpy_bytes.len().checked_sub(c.cdr.len());
        assert!(
            tail.is_some_and(|t| t <= 8 * empty_f64_sequences(&c.fields) + 3),
            "{}: rclpy wrote {} bytes, we wrote {}",
            c.type_name,
            rclpy_bytes.len(),
            c.cdr.len()
        );
        assert_equal_but_padding(&c.type_name, &rclpy_bytes[..c.cdr.len()], &c.cdr);
        (c.check_decode)(&rclpy_bytes);
        assert_eq!(
            answer["decoded"], c.fields,
            "{}: rclpy decodes our bytes to different values",
            c.type_name
        );
    }
}
