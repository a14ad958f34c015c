//! `fiber-ends node` against real ROS 2: rclpy peers (tests/peers/node_peer.py)
//! publish images, read results, call the service and the parameter services.
//! Each test runs its own node on its own ROS_DOMAIN_ID, loopback only.
//!
//! Needs the Python environment: `tests/support/setup_python_env.sh`.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;
use support::{domain_id, peer, ros_env, ProcessGuard};

const PEER_TIMEOUT: Duration = Duration::from_secs(90);

/// A running node with its stderr captured to a file.
struct NodeRun {
    guard: ProcessGuard,
    node: usize,
    log_path: PathBuf,
    domain: u32,
    _dir: tempfile::TempDir,
}

impl NodeRun {
    fn start(test_offset: u32, ros_args: &[&str]) -> NodeRun {
        support::venv_python(); // fails with the setup hint when missing
        let dir = tempfile::tempdir().unwrap();
        let domain = domain_id(test_offset);
        let log_path = dir.path().join("node.log");
        let log = std::fs::File::create(&log_path).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_fiber-ends"));
        cmd.arg("node");
        if !ros_args.is_empty() {
            cmd.arg("--ros-args").args(ros_args);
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
            _dir: dir,
        }
    }

    fn dir(&self) -> &Path {
        self._dir.path()
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log_path).unwrap_or_default()
    }

    fn assert_alive(&mut self) {
        let status = self.guard.child(self.node).try_wait().unwrap();
        assert!(
            status.is_none(),
            "the node exited ({status:?}); log:\n{}",
            self.log()
        );
    }

    /// Runs a peer subcommand to completion (bounded) and returns its JSON events.
    fn peer(&mut self, args: &[&str]) -> Vec<Value> {
        let out_path = self.dir().join(format!("peer-{}.out", rand_suffix()));
        let err_path = out_path.with_extension("err");
        let mut cmd = peer("node_peer.py", self.domain);
        cmd.args(args)
            .stdout(std::fs::File::create(&out_path).unwrap())
            .stderr(std::fs::File::create(&err_path).unwrap());
        let index = self.guard.spawn("rclpy peer", &mut cmd);
        let status = self.guard.wait_timeout(index, PEER_TIMEOUT);
        let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
        let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
        assert!(
            status.is_some_and(|s| s.success()),
            "peer {args:?} failed ({status:?})\nstdout:\n{stdout}\nstderr:\n{stderr}\nnode log:\n{}",
            self.log()
        );
        stdout
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad peer line {l}: {e}")))
            .collect()
    }
}

/// A parameter value as the peer's `plain` reports it.
fn plain(value: &ros2_client::ParameterValue) -> Value {
    use ros2_client::ParameterValue as P;
    match value {
        P::NotSet => Value::Null,
        P::Boolean(b) => (*b).into(),
        P::Integer(i) => (*i).into(),
        P::Double(d) => (*d).into(),
        P::String(s) => s.as_str().into(),
        P::ByteArray(v) => v.clone().into(),
        P::BooleanArray(v) => v.clone().into(),
        P::IntegerArray(v) => v.clone().into(),
        P::DoubleArray(v) => v.clone().into(),
        P::StringArray(v) => v.clone().into(),
    }
}

fn rand_suffix() -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    N.fetch_add(1, Ordering::Relaxed).to_string()
}

fn event<'a>(events: &'a [Value], name: &str) -> &'a Value {
    events
        .iter()
        .find(|e| e["event"] == name)
        .unwrap_or_else(|| panic!("no `{name}` event in {events:?}"))
}

/// The test images: the synthetic testdata when present, else stand-ins drawn
/// here (dark fibers as thick line segments on a lighter, uneven background).
fn test_image(name: &str, colour: bool, dir: &Path) -> PathBuf {
    let shipped = support::repo_root().join("testdata").join(name);
    if shipped.exists() {
        return shipped;
    }
    let (w, h) = (1600u32, 1200u32);
    let segments: [((f64, f64), (f64, f64)); 5] = [
        ((200.0, 150.0), (700.0, 400.0)),
        ((900.0, 900.0), (1450.0, 700.0)),
        ((300.0, 1000.0), (500.0, 600.0)),
        ((1000.0, 200.0), (1300.0, 450.0)),
        ((700.0, 700.0), (760.0, 1100.0)),
    ];
    let on_fiber = |x: f64, y: f64| {
        segments.iter().any(|&((x0, y0), (x1, y1))| {
            let (dx, dy) = (x1 - x0, y1 - y0);
            let t = (((x - x0) * dx + (y - y0) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
            let (px, py) = (x0 + t * dx - x, y0 + t * dy - y);
            px * px + py * py <= 16.0
        })
    };
    let path = dir.join(name);
    if colour {
        image::RgbImage::from_fn(w, h, |x, y| {
            let (xf, yf) = (x as f64, y as f64);
            if on_fiber(xf, yf) {
                image::Rgb([60, 40, 30])
            } else {
                image::Rgb([200 + (x % 7) as u8, 190, 170 + (y % 5) as u8])
            }
        })
        .save(&path)
        .unwrap();
    } else {
        image::GrayImage::from_fn(w, h, |x, y| {
            if on_fiber(x as f64, y as f64) {
                image::Luma([50])
            } else {
                image::Luma([200 + ((x + y) % 9) as u8])
            }
        })
        .save(&path)
        .unwrap();
    }
    path
}

/// Writes the raw frame spec node_peer.py publishes; mono8 stays mono8, colour becomes `encoding`.
fn raw_frame(png: &Path, encoding: &str, dir: &Path) -> PathBuf {
    let img = image::open(png).unwrap();
    let (w, h) = (img.width(), img.height());
    let (data, channels) = match encoding {
        "mono8" => (img.to_luma8().into_raw(), 1),
        "rgb8" => (img.to_rgb8().into_raw(), 3),
        "bgr8" => (
            img.to_rgb8()
                .into_raw()
                .chunks_exact(3)
                .flat_map(|p| [p[2], p[1], p[0]])
                .collect(),
            3,
        ),
        other => panic!("no test encoding {other}"),
    };
    let stem = png.file_stem().unwrap().to_string_lossy().to_string();
    let data_path = dir.join(format!("{stem}.{encoding}.raw"));
    std::fs::write(&data_path, data).unwrap();
    let spec = serde_json::json!({
        "width": w, "height": h, "encoding": encoding, "step": w * channels,
        "is_bigendian": 0, "data_file": data_path, "frame_id": "camera_optical",
    });
    let spec_path = dir.join(format!("{stem}.{encoding}.json"));
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    spec_path
}

/// What `fiber-ends detect --json` gives for the image: the ends of every fiber, pixels.
/// The ends `fiber-ends detect` finds at the node's default scale (its micrometer settings use it).
fn reference_ends(png: &Path) -> Vec<Vec<[f64; 2]>> {
    let scale = fiber_ends::ros::params::NodeSettings::default()
        .meters_per_pixel
        .to_string();
    reference_fibers(png, &["--meters-per-pixel", &scale])
        .iter()
        .map(|f| {
            f["endpoints_px"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
                .collect()
        })
        .collect()
}

fn published_ends(result: &Value) -> Vec<Vec<[f64; 2]>> {
    result["fibers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let n = f["end_count"].as_u64().unwrap() as usize;
            f["ends_px"].as_array().unwrap()[..n]
                .iter()
                .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
                .collect()
        })
        .collect()
}

fn assert_result_matches(result: &Value, png: &Path, stamp_sec: i64) {
    assert_eq!(result["stamp"][0], stamp_sec, "stamp not copied: {result}");
    assert_eq!(result["stamp"][1], 123_456_789);
    assert_eq!(result["frame_id"], "camera_pixels_scaled");
    assert_eq!(result["image_frame_id"], "camera_optical");
    assert_eq!(
        (
            result["image_width"].as_u64(),
            result["image_height"].as_u64()
        ),
        (Some(1600), Some(1200))
    );
    assert_eq!(published_ends(result), reference_ends(png));
    // Without calibration, ends are ends_px scaled by the default 1e-6 m/px.
    for f in result["fibers"].as_array().unwrap() {
        for i in 0..f["end_count"].as_u64().unwrap() as usize {
            let (px, m) = (&f["ends_px"][i], &f["ends"][i]);
            assert!((m[0].as_f64().unwrap() - px[0].as_f64().unwrap() * 1e-6).abs() < 1e-12);
        }
    }
}

#[test]
fn mono8_frames_reliable_and_best_effort_give_the_detect_result_and_late_joiners_get_it() {
    let mut node = NodeRun::start(1, &[]);
    let png = test_image("dry_straight_1600x1200.png", false, node.dir());
    let spec = raw_frame(&png, "mono8", node.dir());
    let spec = spec.to_str().unwrap();

    let reliable = node.peer(&[
        "roundtrip",
        spec,
        "--qos",
        "reliable",
        "--stamp-sec",
        "1000",
    ]);
    let result = event(&reliable, "result");
    assert_result_matches(result, &png, result["stamp"][0].as_i64().unwrap());
    assert!(result["stamp"][0].as_i64().unwrap() >= 1000);

    // Large best-effort frames can be lost in transit; the peer keeps publishing
    // new frames until one is answered, and says how many it sent.
    let best_effort = node.peer(&[
        "roundtrip",
        spec,
        "--qos",
        "best_effort",
        "--stamp-sec",
        "2000",
    ]);
    let result = event(&best_effort, "result");
    let answered = result["stamp"][0].as_i64().unwrap();
    assert!(answered >= 2000);
    assert_result_matches(result, &png, answered);
    let sent = best_effort
        .iter()
        .filter(|e| e["event"] == "published")
        .count();
    eprintln!(
        "best effort: answered frame {} of {sent} published",
        answered - 1999
    );

    // A subscriber that starts now still gets the latest result (transient local).
    // Frames still in flight when the peer left may have been answered after
    // `answered`; the latest result is one of the frames it published.
    //
    // ros2-client's transient-local writer (depth 1) may also replay an older
    // sample that a departed reliable reader never acknowledged (seen: the
    // reliable peer's frame 1000 before the latest). The latest still arrives,
    // and last; a planner must go by the stamp.
    let late = node.peer(&["listen"]);
    let last_published = 1999 + sent as i64;
    let results: Vec<&Value> = late.iter().filter(|e| e["event"] == "result").collect();
    let stamps: Vec<i64> = results
        .iter()
        .map(|e| e["stamp"][0].as_i64().unwrap())
        .collect();
    eprintln!("late joiner received frames {stamps:?}");
    let latest = *results.last().unwrap();
    let late_stamp = stamps[stamps.len() - 1];
    assert!(
        (answered..=last_published).contains(&late_stamp),
        "late joiner's last message is frame {late_stamp}, expected one of {answered}..={last_published}"
    );
    assert!(
        stamps.windows(2).all(|w| w[0] < w[1]),
        "out of order: {stamps:?}"
    );
    assert_result_matches(latest, &png, late_stamp);
    node.assert_alive();
}

#[test]
fn colour_frames_are_converted_to_gray_like_the_detect_command() {
    let mut node = NodeRun::start(2, &["-p", "publish_debug_image:=true"]);
    let png = test_image("colour_1600x1200.png", true, node.dir());
    for (encoding, stamp) in [("rgb8", "3000"), ("bgr8", "4000")] {
        let spec = raw_frame(&png, encoding, node.dir());
        let events = node.peer(&[
            "roundtrip",
            spec.to_str().unwrap(),
            "--stamp-sec",
            stamp,
            "--debug-image",
            "--period",
            "1.0",
            "--timeout",
            "80",
        ]);
        let result = event(&events, "result");
        assert_result_matches(result, &png, result["stamp"][0].as_i64().unwrap());
        let debug = event(&events, "debug_image");
        assert_eq!(debug["encoding"], "rgb8");
        // debug_image_scale defaults to 0.5.
        assert_eq!(
            (debug["width"].as_u64(), debug["height"].as_u64()),
            (Some(800), Some(600))
        );
        assert_eq!(debug["size"].as_u64(), Some(800 * 600 * 3));
    }
    node.assert_alive();
}

/// `fiber-ends detect --json` with extra options: the fibers as JSON.
fn reference_fibers(png: &Path, options: &[&str]) -> Vec<Value> {
    let cli = Command::new(env!("CARGO_BIN_EXE_fiber-ends"))
        .args(["detect", "--json"])
        .args(options)
        .arg(png)
        .output()
        .unwrap();
    assert!(
        cli.status.success(),
        "fiber-ends detect failed: {}",
        String::from_utf8_lossy(&cli.stderr)
    );
    let json: Value = serde_json::from_slice(&cli.stdout).unwrap();
    json["fibers"].as_array().unwrap().clone()
}

fn close(a: &Value, b: f64, tolerance: f64) -> bool {
    a.as_f64().is_some_and(|a| (a - b).abs() <= tolerance)
}

#[test]
fn graph_method_results_carry_border_ends_grasp_points_and_measurements() {
    let scale = 4e-6;
    let mut node = NodeRun::start(
        11,
        &[
            "-p",
            "detector.method:=graph",
            "-p",
            "meters_per_pixel:=4.0e-6",
            "-p",
            "detector.graph.grasp_offset_px:=30.0",
        ],
    );
    let png = test_image("border_0000.png", false, node.dir());
    let spec = raw_frame(&png, "mono8", node.dir());
    let events = node.peer(&["roundtrip", spec.to_str().unwrap(), "--stamp-sec", "7000"]);
    let result = event(&events, "result");
    let published = result["fibers"].as_array().unwrap();
    // The graph setting given at start-up is the one the detect command is given here.
    let config = node.dir().join("graph.yaml");
    std::fs::write(&config, "graph:\n  grasp_offset_px: 30.0\n").unwrap();
    let reference = reference_fibers(
        &png,
        &[
            "--method",
            "graph",
            "--meters-per-pixel",
            "4e-6",
            "--config",
            config.to_str().unwrap(),
        ],
    );
    assert_eq!(published.len(), reference.len(), "{result}");
    assert!(!published.is_empty());
    let mut border_ends = 0;
    for (f, r) in published.iter().zip(&reference) {
        assert_eq!(f["border_ends"], r["border_ends"], "{f}\n{r}");
        border_ends += f["border_ends"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|b| b == &&Value::Bool(true))
            .count();
        let m = &r["measurements"];
        assert!(close(
            &f["contour_length_px"],
            m["contour_length_px"].as_f64().unwrap(),
            1e-9
        ));
        assert!(close(
            &f["contour_length"],
            m["contour_length_px"].as_f64().unwrap() * scale,
            1e-15
        ));
        assert!(close(
            &f["contour_length"],
            r["measurements_um"]["contour_length_um"].as_f64().unwrap() * 1e-6,
            1e-15
        ));
        assert!(close(
            &f["end_to_end"],
            m["end_to_end_px"].as_f64().unwrap() * scale,
            1e-15
        ));
        assert!(close(
            &f["mean_width"],
            m["mean_width_px"].as_f64().unwrap() * scale,
            1e-15
        ));
        assert!(close(
            &f["curl_index"],
            m["curl_index"].as_f64().unwrap(),
            1e-12
        ));
        assert_eq!(f["kink_count"], m["kinks"]);
        assert_eq!(f["width_profile_px"], m["width_profile_px"]);
        assert_eq!(
            f["width_profile"].as_array().unwrap().len(),
            f["width_profile_px"].as_array().unwrap().len()
        );
        let grasps = f["grasp_points"].as_array().unwrap();
        let reference_grasps = r["grasp_points"].as_array().unwrap();
        assert_eq!(grasps.len(), 2, "{f}");
        for (g, rg) in grasps.iter().zip(reference_grasps) {
            assert_eq!(g["graspable"], rg["graspable"]);
            for axis in 0..2 {
                let px = rg["position_px"][axis].as_f64().unwrap();
                assert!(close(&g["position_px"][axis], px, 1e-9), "{g} vs {rg}");
                assert!(close(&g["position"][axis], px * scale, 1e-15), "{g}");
                let d = rg["direction"][axis].as_f64().unwrap();
                assert!(close(&g["direction_px"][axis], d, 1e-12), "{g}");
                // A uniform scale leaves directions as they are.
                assert!(close(&g["direction"][axis], d, 1e-9), "{g}");
            }
        }
    }
    assert!(
        border_ends > 0,
        "border_0000 has fibers cut by the border: {result}"
    );
    node.assert_alive();
}

#[test]
fn compressed_png_frames_are_processed_when_enabled() {
    let mut node = NodeRun::start(3, &["-p", "subscribe_compressed:=true"]);
    let png = test_image("dry_straight_1600x1200.png", false, node.dir());
    let events = node.peer(&[
        "roundtrip",
        png.to_str().unwrap(),
        "--compressed",
        "--stamp-sec",
        "5000",
    ]);
    let result = event(&events, "result");
    assert_eq!(result["image_frame_id"], "camera");
    assert_eq!(published_ends(result), reference_ends(&png));
    node.assert_alive();
}

#[test]
fn pixel_to_stage_maps_pixels_and_refuses_bad_requests() {
    let mut node = NodeRun::start(4, &["-p", "meters_per_pixel:=2.5e-6"]);
    let requests = node.dir().join("requests.json");
    std::fs::write(
        &requests,
        r#"[{"pixels": [[0, 0], [800, 600], [1599.5, 1199]], "target_frame": ""},
            {"pixels": [[10, 10]], "target_frame": "camera_pixels_scaled"},
            {"pixels": [[10, 10]], "target_frame": "gripper_9"},
            {"pixels": [[10, 10], ["nan", 5]], "target_frame": ""},
            {"pixels": [["inf", 5]], "target_frame": ""}]"#,
    )
    .unwrap();
    let events = node.peer(&["pixel_to_stage", requests.to_str().unwrap()]);
    let responses: Vec<&Value> = events.iter().filter(|e| e["event"] == "response").collect();
    assert_eq!(responses.len(), 5);

    let ok = responses[0];
    assert_eq!(ok["success"], true);
    assert_eq!(ok["frame_id"], "camera_pixels_scaled");
    assert!(ok["message"].as_str().unwrap().contains("no calibration"));
    let expected = [
        [0.0, 0.0],
        [800.0 * 2.5e-6, 600.0 * 2.5e-6],
        [1599.5 * 2.5e-6, 1199.0 * 2.5e-6],
    ];
    for (got, want) in ok["points"].as_array().unwrap().iter().zip(expected) {
        assert!((got[0].as_f64().unwrap() - want[0]).abs() < 1e-15, "{got}");
        assert!((got[1].as_f64().unwrap() - want[1]).abs() < 1e-15, "{got}");
    }
    assert_eq!(responses[1]["success"], true);

    for (bad, needle) in [
        (responses[2], "gripper_9"),
        (responses[3], "finite"),
        (responses[4], "finite"),
    ] {
        assert_eq!(bad["success"], false, "{bad}");
        assert!(bad["points"].as_array().unwrap().is_empty());
        assert!(bad["message"].as_str().unwrap().contains(needle), "{bad}");
    }
    node.assert_alive();
}

#[test]
fn parameters_are_listed_got_and_set_and_a_valid_set_changes_the_next_result() {
    let mut node = NodeRun::start(5, &[]);
    let sets = r#"[["detector.min_major_axis_ratio", 1.5],
                   ["detector.polarity", "purple"],
                   ["image_topic", "/elsewhere"],
                   ["meters_per_pixel", 0.0],
                   ["meters_per_pixel", 3.0e-6],
                   ["detector.median_window", 0],
                   ["detector.graph.spur_factor", -1.0],
                   ["detector.graph.clearance_radius_px", 15.0]]"#;
    let events = node.peer(&["params", "fiber_ends", "--sets", sets]);

    let names = event(&events, "list")["names"].as_array().unwrap().clone();
    let defaults = fiber_ends::ros::params::NodeSettings::default().parameters();
    for (name, _) in &defaults {
        assert!(names.iter().any(|n| n == name), "{name} not listed");
    }
    let got = &event(&events, "get")["values"];
    assert_eq!(got["detector.min_major_axis_ratio"], 0.3);
    assert_eq!(got["meters_per_pixel"], 1e-6);
    assert_eq!(got["detector.polarity"], "auto");
    assert_eq!(got["detector.graph.grasp_offset_px"], 20.0);
    // Every declared value comes back, the graph settings included.
    let all = event(&events, "get_all")["values"].as_object().unwrap();
    for (name, value) in &defaults {
        assert_eq!(all[name.as_str()], plain(value), "{name}");
    }

    let sets: Vec<&Value> = events.iter().filter(|e| e["event"] == "set").collect();
    let outcome: Vec<(bool, &str)> = sets
        .iter()
        .map(|s| {
            (
                s["successful"].as_bool().unwrap(),
                s["reason"].as_str().unwrap(),
            )
        })
        .collect();
    assert!(
        !outcome[0].0 && outcome[0].1.contains("min_major_axis_ratio"),
        "{outcome:?}"
    );
    assert!(
        !outcome[1].0 && outcome[1].1.contains("polarity"),
        "{outcome:?}"
    );
    assert!(
        !outcome[2].0 && outcome[2].1.contains("start-up"),
        "{outcome:?}"
    );
    assert!(
        !outcome[3].0 && outcome[3].1.contains("positive"),
        "{outcome:?}"
    );
    assert!(outcome[4].0 && outcome[5].0, "{outcome:?}");
    assert!(
        !outcome[6].0 && outcome[6].1.contains("graph.spur_factor"),
        "{outcome:?}"
    );
    assert!(outcome[7].0, "{outcome:?}");

    // Refused sets kept the old values.
    let after = event(&events, "after")["values"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(after[0], 0.3);
    assert_eq!(after[1], "auto");
    assert_eq!(after[2], "/camera/image_raw");
    assert_eq!(after[4], 3.0e-6);
    assert_eq!(after[6], 1.5);
    assert_eq!(after[7], 15.0);

    // The next result uses the new scale.
    let png = test_image("dry_straight_1600x1200.png", false, node.dir());
    let spec = raw_frame(&png, "mono8", node.dir());
    let events = node.peer(&["roundtrip", spec.to_str().unwrap(), "--stamp-sec", "6000"]);
    let result = event(&events, "result");
    let fibers = result["fibers"].as_array().unwrap();
    assert!(!fibers.is_empty(), "the test image has fibers: {result}");
    for f in fibers {
        let (px, m) = (&f["ends_px"][0], &f["ends"][0]);
        assert!(
            (m[0].as_f64().unwrap() - px[0].as_f64().unwrap() * 3e-6).abs() < 1e-12,
            "{f}"
        );
    }
    node.assert_alive();
}

#[test]
fn malformed_images_are_each_logged_once_to_stderr_and_rosout_and_the_next_good_frame_is_processed()
{
    let mut node = NodeRun::start(6, &[]);
    let png = test_image("dry_straight_1600x1200.png", false, node.dir());
    let spec = raw_frame(&png, "mono8", node.dir());
    let events = node.peer(&["malformed", spec.to_str().unwrap()]);
    let result = event(&events, "result");
    assert!(result["stamp"][0].as_i64().unwrap() >= 900);
    assert_eq!(published_ends(result), reference_ends(&png));
    node.assert_alive();

    let log = node.log();
    for (stamp, needle) in [
        ("500.000000000", "unsupported encoding `yuv422_weird`"),
        (
            "501.000000000",
            "step 8 x height 4 = 32 bytes, but data has only 16",
        ),
        ("502.000000000", "image is empty (0x0)"),
        ("503.000000000", "100000x100000 exceeds the limit"),
    ] {
        let lines: Vec<&str> = log
            .lines()
            .filter(|l| l.contains(&format!("stamped {stamp}")))
            .collect();
        assert_eq!(
            lines.len(),
            1,
            "expected one log line for frame {stamp}:\n{log}"
        );
        assert!(lines[0].contains(needle), "{}", lines[0]);
        assert!(lines[0].starts_with("[ERROR]"), "{}", lines[0]);
        // The same line went to /rosout, at level ERROR (40).
        let rosout = event(&events, "rosout")["logs"].as_array().unwrap();
        let on_rosout: Vec<&Value> = rosout
            .iter()
            .filter(|l| {
                l["msg"]
                    .as_str()
                    .unwrap()
                    .contains(&format!("stamped {stamp}"))
            })
            .collect();
        assert_eq!(on_rosout.len(), 1, "{stamp} on /rosout: {rosout:?}");
        assert_eq!(on_rosout[0]["level"], 40);
        assert_eq!(on_rosout[0]["name"], "fiber_ends");
    }
}

#[test]
fn ros_args_rename_the_node_remap_the_image_topic_and_load_params_files() {
    let params = support::repo_root().join("launch-config/fiber_ends.params.yaml");
    let dir = tempfile::tempdir().unwrap();
    let extra = dir.path().join("extra.yaml");
    std::fs::write(
        &extra,
        "/**:\n  ros__parameters:\n    meters_per_pixel: 4.0e-6\ncam_ends:\n  ros__parameters:\n    detector:\n      min_object_pixels: 7\nsomeone_else:\n  ros__parameters:\n    detector:\n      min_object_pixels: 99\n",
    )
    .unwrap();
    let mut node = NodeRun::start(
        7,
        &[
            "-r",
            "__node:=cam_ends",
            "-r",
            "/camera/image_raw:=/cam1/image",
            "--params-file",
            params.to_str().unwrap(),
            "--params-file",
            extra.to_str().unwrap(),
            "-p",
            "detector.min_major_axis_ratio:=0.25",
        ],
    );
    let events = node.peer(&["params", "cam_ends"]);
    let got = &event(&events, "get")["values"];
    assert_eq!(got["meters_per_pixel"], 4e-6);
    assert_eq!(got["detector.min_major_axis_ratio"], 0.25);

    let png = test_image("dry_straight_1600x1200.png", false, node.dir());
    let spec = raw_frame(&png, "mono8", node.dir());
    let events = node.peer(&[
        "roundtrip",
        spec.to_str().unwrap(),
        "--topic",
        "/cam1/image",
        "--stamp-sec",
        "7000",
    ]);
    assert!(event(&events, "result")["stamp"][0].as_i64().unwrap() >= 7000);
    node.assert_alive();
}

#[test]
fn bad_start_up_arguments_stop_the_node_with_a_clear_message() {
    support::venv_python();
    for (args, needle) in [
        (
            vec!["--ros-args", "-p", "detector.min_major_axis_ratio:=2.0"],
            "min_major_axis_ratio",
        ),
        (
            vec!["--ros-args", "--params-file", "/nonexistent/params.yaml"],
            "cannot read params file",
        ),
        (vec!["--ros-args", "-r", "__ns:=relative"], "namespace"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_fiber-ends"))
            .arg("node")
            .args(&args)
            .env("ROS_DOMAIN_ID", domain_id(8).to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

#[test]
fn with_a_calibration_ends_and_pixel_to_stage_are_in_stage_frames_and_follow_the_table() {
    use fiber_ends::calibration::CalibrationSet;
    let example = support::repo_root().join("launch-config/calibration.example.yaml");
    let set = CalibrationSet::load(&example).unwrap();
    let cal = set.get(None).unwrap();
    let reference = cal.spec().reference_table_position;
    let arg = format!("calibration_file:={}", example.display());
    let mut node = NodeRun::start(9, &["-p", &arg]);

    let pixels = [[0.0, 0.0], [800.0, 600.0], [1599.0, 1199.0]];
    let requests = node.dir().join("requests.json");
    let request = |frame: &str| serde_json::json!({"pixels": pixels, "target_frame": frame});
    std::fs::write(
        &requests,
        serde_json::json!([
            request(""),
            request("gripper_1"),
            request("gripper_2"),
            request("gripper_9")
        ])
        .to_string(),
    )
    .unwrap();
    let check = |responses: &[&Value], table_position: Option<[f64; 3]>| {
        for (response, frame) in responses.iter().zip(["xy_table", "gripper_1", "gripper_2"]) {
            assert_eq!(response["success"], true, "{response}");
            assert_eq!(response["frame_id"], frame);
            for (got, px) in response["points"].as_array().unwrap().iter().zip(pixels) {
                let want = cal.pixel_to_frame(px, frame, table_position).unwrap();
                for axis in 0..3 {
                    assert!(
                        (got[axis].as_f64().unwrap() - want[axis]).abs() < 1e-12,
                        "{frame} {px:?}: {got} vs {want:?}"
                    );
                }
            }
        }
        assert_eq!(responses[3]["success"], false);
        assert!(responses[3]["message"]
            .as_str()
            .unwrap()
            .contains("gripper_9"));
    };
    let events = node.peer(&["pixel_to_stage", requests.to_str().unwrap()]);
    let responses: Vec<&Value> = events.iter().filter(|e| e["event"] == "response").collect();
    check(&responses, None);

    // Published ends are the calibration's mapping of ends_px, in xy_table.
    let png = test_image("dry_straight_1600x1200.png", false, node.dir());
    let spec = raw_frame(&png, "mono8", node.dir());
    let events = node.peer(&["roundtrip", spec.to_str().unwrap(), "--stamp-sec", "8000"]);
    let result = event(&events, "result");
    assert_eq!(result["frame_id"], "xy_table");
    let fibers = result["fibers"].as_array().unwrap();
    assert!(!fibers.is_empty());
    for f in fibers {
        for i in 0..f["end_count"].as_u64().unwrap() as usize {
            let px = [
                f["ends_px"][i][0].as_f64().unwrap(),
                f["ends_px"][i][1].as_f64().unwrap(),
            ];
            let want = cal.pixel_to_frame(px, "xy_table", None).unwrap();
            assert!(
                (f["ends"][i][0].as_f64().unwrap() - want[0]).abs() < 1e-12,
                "{f}"
            );
            assert!(
                (f["ends"][i][1].as_f64().unwrap() - want[1]).abs() < 1e-12,
                "{f}"
            );
        }
    }

    // The table moves 2 mm in +x and 1 mm in -y: table coordinates follow exactly.
    let moved = [reference[0] + 0.002, reference[1] - 0.001, reference[2]];
    let sets = serde_json::json!([["table_position", moved], ["calibration_name", "zoom_99x"]])
        .to_string();
    let events = node.peer(&["params", "fiber_ends", "--sets", &sets]);
    let sets: Vec<&Value> = events.iter().filter(|e| e["event"] == "set").collect();
    assert_eq!(sets[0]["successful"], true, "{:?}", sets[0]);
    assert_eq!(
        sets[1]["successful"], false,
        "an unknown calibration must be refused"
    );
    assert!(sets[1]["reason"].as_str().unwrap().contains("zoom_99x"));
    let events = node.peer(&["pixel_to_stage", requests.to_str().unwrap()]);
    let moved_responses: Vec<&Value> = events.iter().filter(|e| e["event"] == "response").collect();
    check(&moved_responses, Some(moved));
    let (before, after) = (&responses[0]["points"][1], &moved_responses[0]["points"][1]);
    assert!((before[0].as_f64().unwrap() - after[0].as_f64().unwrap() - 0.002).abs() < 1e-12);
    assert!((before[1].as_f64().unwrap() - after[1].as_f64().unwrap() + 0.001).abs() < 1e-12);
    node.assert_alive();
}

#[test]
fn a_calibration_file_that_does_not_load_leaves_the_node_uncalibrated_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.yaml");
    std::fs::write(
        &broken,
        "calibrations: {zoom: {model: homography, pixel_to_table: [[0,0,0],[0,0,0],[0,0,0]]}}\n",
    )
    .unwrap();
    let arg = format!("calibration_file:={}", broken.display());
    let mut node = NodeRun::start(10, &["-p", &arg]);
    let requests = node.dir().join("requests.json");
    std::fs::write(&requests, r#"[{"pixels": [[10, 20]], "target_frame": ""}]"#).unwrap();
    let events = node.peer(&["pixel_to_stage", requests.to_str().unwrap()]);
    assert_eq!(
        event(&events, "response")["frame_id"],
        "camera_pixels_scaled"
    );
    let log = node.log();
    assert!(
        log.lines().any(|l| l.starts_with("[ERROR]")
            && l.contains("CALIBRATION NOT LOADED")
            && l.contains("broken.yaml")),
        "{log}"
    );
    node.assert_alive();
}
