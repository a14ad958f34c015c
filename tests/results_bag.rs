//! Our results bag writer checked by a third party: the Python `rosbags` package must open the
//! bag, build the message types from the schema embedded in it, and decode every message.

use std::path::{Path, PathBuf};
use std::process::Command;

use fiber_ends::bag::ResultBagWriter;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The repo venv's Python (made by tests/support/setup_python_env.sh), never a silent skip.
fn venv_python() -> PathBuf {
    let python = repo_root().join(".venv/bin/python");
    assert!(
        python.exists(),
        "the Python test environment is missing: run `tests/support/setup_python_env.sh` first"
    );
    python
}

/// Runs tests/peers/read_results_bag.py on `bag` and returns what it printed.
pub fn read_with_rosbags(bag: &Path) -> serde_json::Value {
    let output = Command::new(venv_python())
        .arg(repo_root().join("tests/peers/read_results_bag.py"))
        .arg(bag)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "rosbags could not read {}:\n{}",
        bag.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

#[test]
fn rosbags_reads_a_bag_of_a_standard_type_from_its_embedded_schema() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("notes");
    let mut writer =
        ResultBagWriter::create(&dir, "/notes", "std_msgs/msg/String", "string data\n").unwrap();
    for (stamp, text) in [(100u64, "one"), (200, "two")] {
        let data = fiber_ends::interfaces::cdr::to_cdr_bytes(&text.to_string()).unwrap();
        writer.write(stamp, &data).unwrap();
    }
    writer.finish().unwrap();
    let read = read_with_rosbags(&dir);
    assert_eq!(read["connections"][0]["topic"], "/notes");
    assert_eq!(read["connections"][0]["msgcount"], 2);
    let messages = read["messages"].as_array().unwrap();
    assert_eq!(messages.len(), 2);
    assert_eq!(messages[0]["timestamp"], 100);
    assert_eq!(messages[1]["message"]["data"], "two");
}
