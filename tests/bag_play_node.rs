//! `ros2 bag play` into the node: an rclpy peer reads a test bag with `rosbags` and publishes its
//! images to a running `fiber-ends node`; the node's results equal `fiber-ends replay`'s.
//! Loopback only, on a private ROS_DOMAIN_ID.
//!
//! Needs the Python environment: `tests/support/setup_python_env.sh`.

mod support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;
use support::{domain_id, peer, repo_root, ros_env, ProcessGuard};

fn replay_jsonl(bag: &Path, out: &Path) -> Vec<Value> {
    let output = Command::new(env!("CARGO_BIN_EXE_fiber-ends"))
        .arg("replay")
        .arg(bag)
        .arg("--out")
        .arg(out)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    std::fs::read_to_string(out)
        .unwrap()
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect()
}

#[test]
fn playing_the_test_bag_into_the_node_gives_the_replay_results() {
    support::venv_python(); // fails with the setup hint when missing
    let tmp = tempfile::tempdir().unwrap();
    let bag = repo_root().join("testdata/bags/mono8_mcap");
    let expected = replay_jsonl(&bag, &tmp.path().join("replay.jsonl"));

    let domain = domain_id(71);
    let log_path = tmp.path().join("node.log");
    let mut node = Command::new(env!("CARGO_BIN_EXE_fiber-ends"));
    node.arg("node");
    ros_env(&mut node, domain);
    node.stdout(Stdio::null())
        .stderr(std::fs::File::create(&log_path).unwrap());
    let mut guard = ProcessGuard::default();
    guard.spawn("fiber-ends node", &mut node);

    let out_path = tmp.path().join("peer.out");
    let err_path = tmp.path().join("peer.err");
    let mut player = peer("bag_publisher.py", domain);
    player
        .arg(&bag)
        .args(["--topic", "/camera/image_raw", "--timeout", "90"])
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap());
    let index = guard.spawn("rclpy bag player", &mut player);
    let status = guard.wait_timeout(index, Duration::from_secs(120));
    let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "player failed ({status:?})\nstdout:\n{stdout}\nstderr:\n{}\nnode log:\n{}",
        std::fs::read_to_string(&err_path).unwrap_or_default(),
        std::fs::read_to_string(&log_path).unwrap_or_default()
    );
    let results: Vec<Value> = stdout
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .filter(|event: &Value| event["event"] == "result")
        .collect();

    assert_eq!(results.len(), expected.len());
    for (result, record) in results.iter().zip(&expected) {
        assert_eq!(result["bag_time_ns"], record["bag_time_ns"]);
        assert_eq!(result["stamp"][0], record["header_stamp"]["sec"]);
        assert_eq!(result["stamp"][1], record["header_stamp"]["nanosec"]);
        let fibers = result["fibers"].as_array().unwrap();
        let reference = record["fibers"].as_array().unwrap();
        assert_eq!(
            fibers.len(),
            reference.len(),
            "frame {}",
            record["frame_index"]
        );
        for (fiber, reference) in fibers.iter().zip(reference) {
            assert_eq!(fiber["id"], reference["id"]);
            let ends = reference["endpoints_px"].as_array().unwrap();
            assert_eq!(fiber["end_count"], ends.len());
            assert_eq!(
                &fiber["ends_px"].as_array().unwrap()[..ends.len()],
                &ends[..]
            );
        }
    }
}
