//! The node's calibration against real ROS 2: an rclpy peer (tests/peers/calibration_peer.py)
//! sets and gets calibrations through the services, moves the table through the parameter
//! and the PointStamped topic, and checks what the published `ends` do. Each test runs its
//! own node on its own ROS_DOMAIN_ID, loopback only.
//!
//! Needs the Python environment: `tests/support/setup_python_env.sh`.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use fiber_ends::calibration::{plane, synthetic, CalibrationSet};
use serde_json::{json, Value};
use support::{domain_id, peer, ros_env, ProcessGuard};

const PEER_TIMEOUT: Duration = Duration::from_secs(120);
const EXAMPLE: &str = "launch-config/calibration.example.yaml";
/// The example file's reference table position.
const REFERENCE: [f64; 3] = [0.05, 0.05, 0.0];

struct NodeRun {
    guard: ProcessGuard,
    node: usize,
    log_path: PathBuf,
    domain: u32,
    dir: tempfile::TempDir,
}

impl NodeRun {
    fn start(test_offset: u32, dir: tempfile::TempDir, params: &[String]) -> NodeRun {
        support::venv_python(); // fails with the setup hint when missing
        let domain = domain_id(1000 + test_offset);
        let log_path = dir.path().join("node.log");
        let log = std::fs::File::create(&log_path).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_fiber-ends"));
        cmd.args(["node", "--ros-args"]);
        for p in params {
            cmd.args(["-p", p]);
        }
        ros_env(&mut cmd, domain);
        cmd.stdout(Stdio::null()).stderr(log);
        let mut guard = ProcessGuard::default();
        let node = guard.spawn("fiber-ends node", &mut cmd);
        NodeRun {
            guard,
            node,
            log_path,
            domain,
            dir,
        }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log_path).unwrap_or_default()
    }

    /// Runs the peer over `steps` and returns one JSON event per step.
    fn steps(&mut self, frame_spec: &Path, steps: &Value) -> Vec<Value> {
        let steps_path = self.dir.path().join("steps.json");
        std::fs::write(&steps_path, steps.to_string()).unwrap();
        let out_path = self.dir.path().join("peer.out");
        let err_path = self.dir.path().join("peer.err");
        let mut cmd = peer("calibration_peer.py", self.domain);
        cmd.arg("steps")
            .arg(frame_spec)
            .arg(&steps_path)
            .stdout(std::fs::File::create(&out_path).unwrap())
            .stderr(std::fs::File::create(&err_path).unwrap());
        let index = self.guard.spawn("rclpy peer", &mut cmd);
        let status = self.guard.wait_timeout(index, PEER_TIMEOUT);
        let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
        let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
        let alive = self.guard.child(self.node).try_wait().unwrap().is_none();
        assert!(
            status.is_some_and(|s| s.success()) && alive,
            "peer failed ({status:?}, node alive: {alive})\nstdout:\n{stdout}\nstderr:\n{stderr}\nnode log:\n{}",
            self.log()
        );
        stdout
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad peer line {l}: {e}")))
            .collect()
    }
}

/// Dark fibers (thick segments) on a light, slightly uneven background, as a raw mono8
/// frame file for the peer.
fn frame_spec(dir: &Path) -> PathBuf {
    let (w, h) = (1600usize, 1200usize);
    let segments: [((f64, f64), (f64, f64)); 3] = [
        ((200.0, 150.0), (700.0, 400.0)),
        ((900.0, 900.0), (1450.0, 700.0)),
        ((1000.0, 200.0), (1300.0, 450.0)),
    ];
    let mut data = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (x as f64, y as f64);
            let on_fiber = segments.iter().any(|&((x0, y0), (x1, y1))| {
                let (dx, dy) = (x1 - x0, y1 - y0);
                let t = (((xf - x0) * dx + (yf - y0) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
                let (px, py) = (x0 + t * dx - xf, y0 + t * dy - yf);
                px * px + py * py <= 16.0
            });
            data[y * w + x] = if on_fiber { 50 } else { 200 + (x % 7) as u8 };
        }
    }
    let data_file = dir.join("frame.raw");
    std::fs::write(&data_file, &data).unwrap();
    let spec = dir.join("frame.json");
    let spec_json = json!({
        "width": w, "height": h, "encoding": "mono8", "step": w,
        "data_file": data_file.to_str().unwrap(),
    });
    std::fs::write(&spec, spec_json.to_string()).unwrap();
    spec
}

fn event<'a>(events: &'a [Value], index: usize, name: &str) -> &'a Value {
    let e = &events[index];
    assert_eq!(e["event"], name, "step {index}: {e}");
    e
}

/// Every fiber end of a result: (pixel, published point).
fn ends(result: &Value) -> Vec<([f64; 2], [f64; 3])> {
    let mut out = Vec::new();
    for fiber in result["fibers"].as_array().unwrap() {
        let count = fiber["end_count"].as_u64().unwrap() as usize;
        for i in 0..count {
            let px = &fiber["ends_px"][i];
            let p = &fiber["ends"][i];
            let f = |v: &Value| v.as_f64().unwrap();
            out.push(([f(&px[0]), f(&px[1])], [f(&p[0]), f(&p[1]), f(&p[2])]));
        }
    }
    assert!(!out.is_empty(), "no fiber ends in {result}");
    out
}

fn copy_example(dir: &Path) -> PathBuf {
    let path = dir.join("calibration.yaml");
    std::fs::copy(support::repo_root().join(EXAMPLE), &path).unwrap();
    path
}

/// Noise-free correspondences of `truth` over the image, as the service takes them.
fn set_step(truth: &nalgebra::Matrix3<f64>, name: &str, persist: bool, count: usize) -> Value {
    let points = synthetic::grid_correspondences(truth, None, [1600, 1200], [6, 5], 0.0, 1);
    let points = &points[..count.min(points.len())];
    json!({
        "do": "set", "model": "homography", "name": name, "persist": persist,
        "pixels": points.iter().map(|(p, _)| vec![p[0], p[1]]).collect::<Vec<_>>(),
        "table_points": points.iter().map(|(_, t)| vec![t[0], t[1]]).collect::<Vec<_>>(),
    })
}

#[test]
fn set_calibration_moves_the_published_ends_and_refusals_keep_the_old_one() {
    let dir = tempfile::tempdir().unwrap();
    let file = copy_example(dir.path());
    let spec = frame_spec(dir.path());
    let mut node = NodeRun::start(
        1,
        dir,
        &[
            format!("calibration_file:={}", file.display()),
            "allow_calibration_updates:=true".into(),
            "table_position_topic:=/xy_table/position".into(),
        ],
    );
    // The fitted calibration: the example's plane map with the table 1 mm further in +x.
    let mut shifted = synthetic::example_pixel_to_table();
    let shift = nalgebra::Matrix3::new(1.0, 0.0, 1e-3, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    shifted = shift * shifted;
    let moved = [REFERENCE[0] + 0.002, REFERENCE[1] - 0.001, REFERENCE[2]];
    let steps = json!([
        {"do": "frame"},
        {"do": "get", "name": ""},
        // Refused: collinear points (one image row) and then too few points.
        set_step(&shifted, "fitted", true, 5),
        set_step(&shifted, "fitted", true, 3),
        {"do": "frame"},
        set_step(&shifted, "fitted", true, 30),
        {"do": "frame"},
        {"do": "get", "name": ""},
        {"do": "table", "topic": "/xy_table/position", "point": moved},
        {"do": "frame", "expect_table": moved},
        {"do": "param_get", "names": ["calibration_name"]},
    ]);
    let events = node.steps(&spec, &steps);

    // 0: ends through the example's zoom_1x (with its lens), at the reference position.
    let first = event(&events, 0, "result");
    assert_eq!(first["frame_id"], "xy_table");
    assert_eq!(first["calibration_name"], "zoom_1x");
    assert_eq!(first["table_position"], json!(REFERENCE));
    let example = CalibrationSet::load(support::repo_root().join(EXAMPLE)).unwrap();
    let zoom_1x = example.get(None).unwrap();
    for (px, p) in ends(first) {
        let expected = zoom_1x.pixel_to_frame(px, "xy_table", None).unwrap();
        for axis in 0..3 {
            assert!(
                (p[axis] - expected[axis]).abs() < 1e-12,
                "{px:?}: {p:?} vs {expected:?}"
            );
        }
    }
    let got = event(&events, 1, "get");
    assert_eq!(got["name"], "zoom_1x");
    assert_eq!(got["available"], json!(["zoom_1x", "zoom_3x"]));

    // 2, 3: refused with a reason, and the next frame still uses zoom_1x.
    for (i, reason) in [(2, "collinear"), (3, "at least 4")] {
        let r = event(&events, i, "set");
        assert_eq!(r["success"], false, "{r}");
        assert!(r["message"].as_str().unwrap().contains(reason), "{r}");
    }
    let after_refusal = event(&events, 4, "result");
    assert_eq!(after_refusal["calibration_name"], "zoom_1x");
    assert_eq!(ends(after_refusal), ends(first));

    // 5, 6: accepted, persisted, and the ends follow the new map exactly.
    let r = event(&events, 5, "set");
    assert_eq!(r["success"], true, "{r}");
    assert!(r["max_px"].as_f64().unwrap() < 1e-6, "{r}");
    let second = event(&events, 6, "result");
    assert_eq!(second["calibration_name"], "fitted");
    for (px, p) in ends(second) {
        // A new name inherits the grippers and table setup but not the lens.
        let expected = plane::apply(&shifted, px).unwrap();
        assert!(
            (p[0] - expected[0]).abs() < 1e-9 && (p[1] - expected[1]).abs() < 1e-9,
            "{p:?} vs {expected:?}"
        );
    }
    let got = event(&events, 7, "get");
    assert_eq!(got["name"], "fitted");
    assert_eq!(got["gripper_frames"], json!(["gripper_1", "gripper_2"]));
    let saved = CalibrationSet::load(&file).unwrap();
    assert_eq!(saved.active_name(), Some("fitted"));

    // 8, 9: the table moved by (2 mm, -1 mm): every end moves by exactly minus that.
    event(&events, 8, "table");
    let third = event(&events, 9, "result");
    assert_eq!(third["table_position"], json!(moved));
    for ((px2, p2), (px3, p3)) in ends(second).into_iter().zip(ends(third)) {
        assert_eq!(px2, px3);
        assert!((p3[0] - (p2[0] - 0.002)).abs() < 1e-12, "{p2:?} -> {p3:?}");
        assert!((p3[1] - (p2[1] + 0.001)).abs() < 1e-12, "{p2:?} -> {p3:?}");
        assert_eq!(p3[2], p2[2]);
    }

    // 10: the calibration_name parameter names the calibration set_calibration activated.
    let params = event(&events, 10, "param_get");
    assert_eq!(params["values"]["calibration_name"], "fitted", "{params}");
}

#[test]
fn without_permission_updates_are_refused_and_parameters_select_and_move() {
    let dir = tempfile::tempdir().unwrap();
    let file = copy_example(dir.path());
    let before = std::fs::read(&file).unwrap();
    let spec = frame_spec(dir.path());
    let mut node = NodeRun::start(2, dir, &[format!("calibration_file:={}", file.display())]);
    let moved = [REFERENCE[0] - 0.003, REFERENCE[1] + 0.0005, REFERENCE[2]];
    let steps = json!([
        {"do": "frame"},
        set_step(&synthetic::example_pixel_to_table(), "fitted", true, 30),
        {"do": "param", "name": "allow_calibration_updates", "value": true},
        {"do": "param", "name": "table_position", "value": moved},
        {"do": "frame", "expect_table": moved},
        {"do": "param", "name": "calibration_name", "value": "zoom_9x"},
        {"do": "param", "name": "calibration_name", "value": "zoom_3x"},
        {"do": "frame", "expect_table": moved},
        {"do": "get", "name": ""},
    ]);
    let events = node.steps(&spec, &steps);
    let first = event(&events, 0, "result");
    let r = event(&events, 1, "set");
    assert_eq!(r["success"], false);
    assert!(
        r["message"]
            .as_str()
            .unwrap()
            .contains("allow_calibration_updates"),
        "{r}"
    );
    let p = event(&events, 2, "param");
    assert_eq!(p["successful"], false, "start-up only: {p}");

    assert_eq!(event(&events, 3, "param")["successful"], true);
    let shifted = event(&events, 4, "result");
    for ((_, a), (_, b)) in ends(first).into_iter().zip(ends(shifted)) {
        assert!((b[0] - (a[0] + 0.003)).abs() < 1e-12, "{a:?} -> {b:?}");
        assert!((b[1] - (a[1] - 0.0005)).abs() < 1e-12, "{a:?} -> {b:?}");
    }

    let bad = event(&events, 5, "param");
    assert_eq!(bad["successful"], false);
    assert!(bad["reason"].as_str().unwrap().contains("zoom_9x"), "{bad}");
    assert_eq!(event(&events, 6, "param")["successful"], true);
    let zoomed = event(&events, 7, "result");
    assert_eq!(zoomed["calibration_name"], "zoom_3x");
    let example = CalibrationSet::load(support::repo_root().join(EXAMPLE)).unwrap();
    let zoom_3x = example.get(Some("zoom_3x")).unwrap();
    for (px, p) in ends(zoomed) {
        let expected = zoom_3x.pixel_to_frame(px, "xy_table", Some(moved)).unwrap();
        assert!((p[0] - expected[0]).abs() < 1e-12 && (p[1] - expected[1]).abs() < 1e-12);
    }
    assert_eq!(event(&events, 8, "get")["name"], "zoom_3x");
    assert_eq!(std::fs::read(&file).unwrap(), before, "nothing was written");
}

#[test]
fn a_broken_calibration_file_starts_the_node_without_calibration_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("calibration.yaml");
    // 1 mm per pixel: far outside the zoom range, refused at load.
    std::fs::write(
        &file,
        "calibrations:\n  a:\n    model: affine\n    pixel_to_table: [[1.0e-3, 0, 0], [0, 1.0e-3, 0], [0, 0, 1]]\n",
    )
    .unwrap();
    let spec = frame_spec(dir.path());
    let mut node = NodeRun::start(3, dir, &[format!("calibration_file:={}", file.display())]);
    let events = node.steps(&spec, &json!([{"do": "frame"}, {"do": "get", "name": ""}]));
    let result = event(&events, 0, "result");
    assert_eq!(result["frame_id"], "camera_pixels_scaled");
    assert_eq!(result["calibration_name"], "");
    assert_eq!(event(&events, 1, "get")["success"], false);
    let log = node.log();
    assert!(
        log.contains("CALIBRATION NOT LOADED") && log.contains("outside the allowed"),
        "{log}"
    );
}
