//! `fiber-ends replay` end to end: every test bag (written by rosbags) gives the same fibers
//! as `fiber-ends detect --json` on the bag's PNG frames; results bags read back with rosbags; damaged
//! bags give clear errors and keep everything before the damage.

mod support;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use fiber_ends::bag::ResultBagWriter;
use serde_json::Value;
use support::{repo_root, venv_python};

/// Timing of the test bags, as tests/support/make_test_bags.py writes them.
const START_NS: u64 = 1_765_000_000_000_000_000;
const PERIOD_NS: u64 = 66_666_666;
const LATENCY_NS: u64 = 4_000_000;

fn testdata(name: &str) -> PathBuf {
    repo_root().join("testdata/bags").join(name)
}

/// Runs tests/peers/read_results_bag.py (rosbags) on `bag` and returns what it printed.
fn read_with_rosbags(bag: &Path) -> Value {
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

/// Arguments of mixed `&str` and paths.
macro_rules! args {
    ($($arg:expr),* $(,)?) => { vec![$(std::ffi::OsString::from($arg)),*] };
}

fn fiber_ends(args: Vec<std::ffi::OsString>) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fiber-ends"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn read_jsonl(path: &Path) -> Vec<Value> {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect()
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

fn scratch_copy(tmp: &Path, name: &str) -> PathBuf {
    let dir = tmp.join(name);
    copy_dir(&testdata(name), &dir);
    dir
}

/// The scale the bags' frames were drawn at (`um_per_px` in their ground truth): at `replay`'s
/// default of 1 um/px their fibers would be 5-6 um lines and 190 um fines.
const FRAMES_METERS_PER_PIXEL: &str = "3e-6";

/// `fiber-ends detect --json` on the bag's PNG frames: one report per frame, in frame order, at
/// `meters_per_pixel` (the scale `replay` was given, or its `--meters-per-pixel` default).
fn detect_json_of_the_frames(
    count: usize,
    meters_per_pixel: &str,
    settings: &[&str],
) -> Vec<Value> {
    let frames: Vec<PathBuf> = (0..count)
        .map(|i| testdata("frames").join(format!("frame_{i:02}.png")))
        .collect();
    let mut command = args!["detect", "--json", "--meters-per-pixel", meters_per_pixel];
    command.extend(settings.iter().map(std::ffi::OsString::from));
    command.extend(frames.iter().map(std::ffi::OsString::from));
    let output = fiber_ends(command);
    assert!(output.status.success(), "{}", stderr(&output));
    String::from_utf8(output.stdout)
        .unwrap()
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect()
}

/// Compares one JSONL record's fibers with the reference, fiber by fiber.
fn assert_same_fibers(record: &Value, expected: &Value, context: &str) {
    for field in ["width", "height", "threshold", "fibers_dark"] {
        assert_eq!(record[field], expected[field], "{context}: {field}");
    }
    let got = record["fibers"].as_array().unwrap();
    let expected = expected["fibers"].as_array().unwrap();
    assert_eq!(got.len(), expected.len(), "{context}: fiber count");
    for (got, expected) in got.iter().zip(expected) {
        assert_eq!(got["id"], expected["id"], "{context}");
        assert_eq!(
            got["endpoints_px"], expected["endpoints_px"],
            "{context}: fiber {}",
            got["id"]
        );
        assert_eq!(got["pixel_count"], expected["pixel_count"], "{context}");
        assert_eq!(got["flags"], expected["flags"], "{context}");
    }
}

fn assert_frame(record: &Value, bag_index: u64, topic: &str, bag_time_offset: u64) {
    let stamp = START_NS + bag_index * PERIOD_NS;
    assert_eq!(record["frame_index"], bag_index);
    assert_eq!(record["image"], topic);
    assert_eq!(record["width"], 320);
    assert_eq!(record["height"], 240);
    assert_eq!(record["bag_time_ns"], stamp + LATENCY_NS + bag_time_offset);
    assert_eq!(record["header_stamp"]["sec"], stamp / 1_000_000_000);
    assert_eq!(record["header_stamp"]["nanosec"], stamp % 1_000_000_000);
    assert!(record["elapsed_ms"].as_f64().unwrap() >= 0.0);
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

#[test]
fn every_test_bag_replays_to_the_detections_of_its_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let raw = "/camera/image_raw";
    // (bag, --topic, topic replayed, frames it holds); the second camera is stored 1 us later.
    let cases: &[(&str, Option<&str>, &str, &[usize])] = &[
        ("mono8_mcap", None, raw, &[0, 1, 2, 3, 4]),
        ("mono8_db3", None, raw, &[0, 1, 2, 3, 4]),
        ("mono8_cdr_be_mcap", None, raw, &[0, 1]),
        ("split_mcap", None, raw, &[0, 1, 2, 3, 4]),
        (
            "compressed_png_mcap",
            None,
            "/camera/image_raw/compressed",
            &[0, 1, 2, 3, 4],
        ),
        ("two_cameras_mcap", Some(raw), raw, &[0, 1, 2]),
        (
            "two_cameras_mcap",
            Some("/camera2/image_raw"),
            "/camera2/image_raw",
            &[5, 6, 5],
        ),
    ];
    let references = detect_json_of_the_frames(7, FRAMES_METERS_PER_PIXEL, &[]);
    assert_eq!(references.len(), 7);
    for (number, (bag, topic, expect_topic, frames)) in cases.iter().enumerate() {
        let out = tmp.path().join(format!("{number}.jsonl"));
        let mut command = args![
            "replay",
            &testdata(bag),
            "--out",
            &out,
            "--meters-per-pixel",
            FRAMES_METERS_PER_PIXEL
        ];
        if let Some(topic) = topic {
            command.extend(args!["--topic", topic]);
        }
        let output = fiber_ends(command);
        assert!(output.status.success(), "{bag}: {}", stderr(&output));
        let summary = format!("{} frames, 0 skipped, 0 errors", frames.len());
        assert!(
            stderr(&output).contains(&summary),
            "{bag}: {}",
            stderr(&output)
        );
        let records = read_jsonl(&out);
        assert_eq!(records.len(), frames.len(), "{bag}");
        for (bag_index, (record, &frame)) in records.iter().zip(frames.iter()).enumerate() {
            let offset = if *expect_topic == "/camera2/image_raw" {
                1000
            } else {
                0
            };
            assert_frame(record, bag_index as u64, expect_topic, offset);
            assert_same_fibers(
                record,
                &references[frame],
                &format!("{bag} frame {bag_index}"),
            );
        }
    }
    // The frames are not trivial: the reference finds fibers in every one.
    assert!(references
        .iter()
        .all(|r| !r["fibers"].as_array().unwrap().is_empty()));
}

#[test]
fn the_results_bag_reads_back_with_rosbags_and_matches_the_jsonl() {
    let tmp = tempfile::tempdir().unwrap();
    let jsonl = tmp.path().join("results.jsonl");
    let bag = tmp.path().join("results_bag");
    let output = fiber_ends(args![
        "replay",
        &testdata("mono8_db3"),
        "--out",
        &jsonl,
        "--out",
        &bag
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let records = read_jsonl(&jsonl);
    let read = read_with_rosbags(&bag);
    assert_eq!(read["connections"][0]["topic"], "/fiber_ends/endpoints");
    assert_eq!(
        read["connections"][0]["msgtype"],
        "fiber_ends_msgs/msg/FiberEndpoints"
    );
    let messages = read["messages"].as_array().unwrap();
    assert_eq!(messages.len(), records.len());
    for (message, record) in messages.iter().zip(&records) {
        assert_eq!(message["timestamp"], record["bag_time_ns"]);
        let msg = &message["message"];
        assert_eq!(msg["header"]["stamp"]["sec"], record["header_stamp"]["sec"]);
        assert_eq!(
            msg["header"]["stamp"]["nanosec"],
            record["header_stamp"]["nanosec"]
        );
        assert_eq!(msg["header"]["frame_id"], "camera_pixels_scaled");
        assert_eq!(msg["image_frame_id"], "camera");
        assert_eq!(msg["image_width"], 320);
        let fibers = msg["fibers"].as_array().unwrap();
        let expected = record["fibers"].as_array().unwrap();
        assert_eq!(fibers.len(), expected.len());
        for (fiber, expected) in fibers.iter().zip(expected) {
            assert_eq!(fiber["id"], expected["id"]);
            assert_eq!(fiber["pixel_count"], expected["pixel_count"]);
            let ends = expected["endpoints_px"].as_array().unwrap();
            assert_eq!(fiber["end_count"], ends.len());
            for (end, px) in fiber["ends_px"].as_array().unwrap().iter().zip(ends) {
                assert_eq!(end["x"], px[0]);
                assert_eq!(end["y"], px[1]);
                assert_eq!(end["z"], 0.0);
            }
        }
    }
    // Our own reader takes the results bag too.
    let ours = fiber_ends::bag::Bag::open(&bag).unwrap();
    assert_eq!(ours.topics()[0].message_count, records.len() as u64);
}

#[test]
fn replay_takes_the_settings_detect_takes() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("detector.yaml");
    fs::write(&config, "median_window: 15\nmin_major_axis_ratio: 0.5\n").unwrap();
    let settings = ["--config", config.to_str().unwrap(), "--polarity", "dark"];
    let default_scale = fiber_ends::cli::replay::DEFAULT_METERS_PER_PIXEL.to_string();
    let references = detect_json_of_the_frames(5, &default_scale, &settings);
    let out = tmp.path().join("configured.jsonl");
    let mut command = args!["replay", &testdata("mono8_mcap"), "--out", &out];
    command.extend(settings.iter().map(std::ffi::OsString::from));
    let output = fiber_ends(command);
    assert!(output.status.success(), "{}", stderr(&output));
    for (index, (record, reference)) in read_jsonl(&out).iter().zip(&references).enumerate() {
        assert_same_fibers(record, reference, &format!("configured frame {index}"));
    }

    fs::write(&config, "median_windw: 15\n").unwrap();
    let output = fiber_ends(args![
        "replay",
        &testdata("mono8_mcap"),
        "--config",
        &config
    ]);
    assert!(!output.status.success());
    let text = stderr(&output);
    assert!(
        text.contains("median_windw") && text.contains("detector.yaml"),
        "{text}"
    );
}

#[test]
fn with_a_calibration_the_results_bag_holds_the_calibrated_ends() {
    let tmp = tempfile::tempdir().unwrap();
    let calibration = repo_root().join("launch-config/calibration.example.yaml");
    let bag = tmp.path().join("calibrated");
    let output = fiber_ends(args![
        "replay",
        &testdata("mono8_mcap"),
        "--calibration",
        &calibration,
        "--output-frame",
        "gripper_1",
        "--out",
        &bag
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let set = fiber_ends::calibration::CalibrationSet::load(&calibration).unwrap();
    let model = set.get(None).unwrap();
    let read = read_with_rosbags(&bag);
    let mut checked = 0;
    for message in read["messages"].as_array().unwrap() {
        let msg = &message["message"];
        assert_eq!(msg["header"]["frame_id"], "gripper_1");
        assert_eq!(msg["calibration_name"], set.active_name().unwrap());
        for fiber in msg["fibers"].as_array().unwrap() {
            for (px, end) in fiber["ends_px"]
                .as_array()
                .unwrap()
                .iter()
                .zip(fiber["ends"].as_array().unwrap())
            {
                let Some(x) = px["x"].as_f64() else { continue };
                let y = px["y"].as_f64().unwrap();
                let expected = model.pixel_to_frame([x, y], "gripper_1", None).unwrap();
                for (axis, value) in ["x", "y", "z"].iter().zip(expected) {
                    let got = end[*axis].as_f64().unwrap();
                    assert!((got - value).abs() < 1e-12, "{axis}: {got} vs {value}");
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 0);

    let output = fiber_ends(args![
        "replay",
        &testdata("mono8_mcap"),
        "--calibration",
        &calibration,
        "--output-frame",
        "nowhere"
    ]);
    assert!(!output.status.success());
    assert!(
        stderr(&output).contains("output_frame `nowhere`"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn several_image_topics_without_topic_is_an_error_listing_them() {
    let output = fiber_ends(args!["replay", &testdata("two_cameras_mcap")]);
    assert!(!output.status.success());
    let text = stderr(&output);
    assert!(text.contains("--topic"), "{text}");
    assert!(
        text.contains("/camera/image_raw") && text.contains("/camera2/image_raw"),
        "{text}"
    );
}

#[test]
fn a_truncated_mcap_keeps_the_frames_before_the_cut_in_every_output() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scratch_copy(tmp.path(), "mono8_mcap");
    let file = dir.join("mono8_mcap.mcap");
    let full = fs::read(&file).unwrap();
    fs::write(&file, &full[..full.len() * 3 / 4]).unwrap();
    let jsonl = tmp.path().join("cut.jsonl");
    let bag = tmp.path().join("cut_bag");
    let output = fiber_ends(args!["replay", &dir, "--out", &jsonl, "--out", &bag]);
    assert!(!output.status.success());
    let text = stderr(&output);
    assert!(
        text.contains("mono8_mcap.mcap") && text.contains("truncated"),
        "{text}"
    );
    let records = read_jsonl(&jsonl);
    assert!(
        !records.is_empty() && records.len() < 5,
        "{}",
        records.len()
    );
    assert!(
        text.contains(&format!("{} frames, 0 skipped, 1 errors", records.len())),
        "{text}"
    );
    let read = read_with_rosbags(&bag);
    assert_eq!(read["messages"].as_array().unwrap().len(), records.len());
}

#[test]
fn missing_metadata_and_unknown_storage_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scratch_copy(tmp.path(), "mono8_db3");
    fs::remove_file(dir.join("metadata.yaml")).unwrap();
    let output = fiber_ends(args!["replay", &dir]);
    assert!(!output.status.success());
    let text = stderr(&output);
    assert!(
        text.contains("no metadata.yaml") && text.contains("mono8_db3"),
        "{text}"
    );

    let dir = scratch_copy(tmp.path(), "mono8_mcap");
    let meta = dir.join("metadata.yaml");
    let yaml = fs::read_to_string(&meta).unwrap();
    fs::write(
        &meta,
        yaml.replace("storage_identifier: mcap", "storage_identifier: hdf5"),
    )
    .unwrap();
    let output = fiber_ends(args!["replay", &dir]);
    assert!(!output.status.success());
    let text = stderr(&output);
    assert!(text.contains("unknown storage_identifier `hdf5`"), "{text}");
}

#[test]
fn inconsistent_metadata_keeps_the_frames_of_the_files_that_are_there() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scratch_copy(tmp.path(), "split_mcap");
    fs::remove_file(dir.join("split_mcap_1.mcap")).unwrap();
    let jsonl = tmp.path().join("split.jsonl");
    let output = fiber_ends(args!["replay", &dir, "--out", &jsonl]);
    assert!(!output.status.success());
    let text = stderr(&output);
    assert!(
        text.contains("split_mcap_1.mcap") && text.contains("does not exist"),
        "{text}"
    );
    assert_eq!(read_jsonl(&jsonl).len(), 3);
}

/// Rewrites an MCAP bag, passing each message's payload through `edit` and adding one
/// `std_msgs/msg/String` on the image topic after the second message when `foreign` is set.
fn rewrite_mcap(path: &Path, foreign: bool, edit: impl Fn(usize, &mut Vec<u8>)) {
    use mcap::records::MessageHeader;
    let original = fs::read(path).unwrap();
    let messages: Vec<_> = mcap::MessageStream::new(&original)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let file = fs::File::create(path).unwrap();
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(file))
        .unwrap();
    let channel = messages[0].channel.clone();
    let schema = channel.schema.clone().unwrap();
    let image_schema = writer
        .add_schema(&schema.name, &schema.encoding, &schema.data)
        .unwrap();
    let image_channel = writer
        .add_channel(image_schema, &channel.topic, "cdr", &Default::default())
        .unwrap();
    let string_schema = writer
        .add_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        .unwrap();
    let string_channel = writer
        .add_channel(string_schema, &channel.topic, "cdr", &Default::default())
        .unwrap();
    for (index, message) in messages.iter().enumerate() {
        let header = |channel_id, log_time| MessageHeader {
            channel_id,
            sequence: index as u32,
            log_time,
            publish_time: log_time,
        };
        let mut data = message.data.to_vec();
        edit(index, &mut data);
        writer
            .write_to_known_channel(&header(image_channel, message.log_time), &data)
            .unwrap();
        if foreign && index == 1 {
            let text = [0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0];
            writer
                .write_to_known_channel(&header(string_channel, message.log_time + 1), &text)
                .unwrap();
        }
    }
    writer.finish().unwrap();
}

#[test]
fn a_message_of_the_wrong_type_is_an_error_and_the_other_frames_are_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scratch_copy(tmp.path(), "mono8_mcap");
    rewrite_mcap(&dir.join("mono8_mcap.mcap"), true, |_, _| {});
    let jsonl = tmp.path().join("typed.jsonl");
    let output = fiber_ends(args!["replay", &dir, "--out", &jsonl]);
    assert!(!output.status.success());
    let text = stderr(&output);
    assert!(
        text.contains("std_msgs/msg/String") && text.contains("mono8_mcap.mcap"),
        "{text}"
    );
    assert!(text.contains("5 frames, 0 skipped, 1 errors"), "{text}");
    assert_eq!(read_jsonl(&jsonl).len(), 5);
}

#[test]
fn corrupt_image_payloads_are_skipped_with_a_warning_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    // A PNG whose pixel data is scrambled (its CRC no longer matches), in frame 2.
    let dir = scratch_copy(tmp.path(), "compressed_png_mcap");
    rewrite_mcap(
        &dir.join("compressed_png_mcap.mcap"),
        false,
        |index, data| {
            if index == 2 {
                let len = data.len();
                for byte in &mut data[len / 2..len / 2 + 64] {
                    *byte ^= 0x5a;
                }
            }
        },
    );
    // A raw image whose CDR payload is cut short, in frame 3 of the SQLite3 bag.
    let db3_dir = scratch_copy(tmp.path(), "mono8_db3");
    let connection = rusqlite::Connection::open(db3_dir.join("mono8_db3.db3")).unwrap();
    connection
        .execute(
            "UPDATE messages SET data = substr(data, 1, 200) WHERE id = \
             (SELECT id FROM messages ORDER BY timestamp LIMIT 1 OFFSET 3)",
            [],
        )
        .unwrap();
    drop(connection);

    for (bag, bad_frame) in [(&dir, 2u64), (&db3_dir, 3)] {
        let jsonl = tmp.path().join(format!("corrupt{bad_frame}.jsonl"));
        let output = fiber_ends(args!["replay", bag, "--out", &jsonl]);
        let text = stderr(&output);
        assert!(output.status.success(), "{text}");
        assert!(
            text.contains(&format!("skipping frame {bad_frame}")),
            "{text}"
        );
        assert!(text.contains("4 frames, 1 skipped, 0 errors"), "{text}");
        let indexes: Vec<u64> = read_jsonl(&jsonl)
            .iter()
            .map(|r| r["frame_index"].as_u64().unwrap())
            .collect();
        let expected: Vec<u64> = (0..5).filter(|&i| i != bad_frame).collect();
        assert_eq!(indexes, expected);
    }
}

/// A long bag (the test frames over and over) so a replay can be interrupted mid-way.
fn long_bag(dir: &Path, copies: usize) {
    use mcap::records::MessageHeader;
    let source = fs::read(testdata("mono8_mcap").join("mono8_mcap.mcap")).unwrap();
    let messages: Vec<_> = mcap::MessageStream::new(&source)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let file = fs::File::create(dir).unwrap();
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(file))
        .unwrap();
    let channel = messages[0].channel.clone();
    let schema = channel.schema.clone().unwrap();
    let schema_id = writer
        .add_schema(&schema.name, &schema.encoding, &schema.data)
        .unwrap();
    let channel_id = writer
        .add_channel(schema_id, &channel.topic, "cdr", &Default::default())
        .unwrap();
    for copy in 0..copies {
        for (index, message) in messages.iter().enumerate() {
            let n = (copy * messages.len() + index) as u64;
            let header = MessageHeader {
                channel_id,
                sequence: n as u32,
                log_time: START_NS + n * PERIOD_NS,
                publish_time: START_NS + n * PERIOD_NS,
            };
            writer
                .write_to_known_channel(&header, &message.data)
                .unwrap();
        }
    }
    writer.finish().unwrap();
}

#[test]
fn a_killed_replay_leaves_complete_jsonl_lines_and_a_recoverable_bag() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("long.mcap");
    long_bag(&input, 400);
    let jsonl = tmp.path().join("killed.jsonl");
    let bag = tmp.path().join("killed_bag");
    let mut child = Command::new(env!("CARGO_BIN_EXE_fiber-ends"))
        .arg("replay")
        .arg(&input)
        .arg("--out")
        .arg(&jsonl)
        .arg("--out")
        .arg(&bag)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for a few results, then kill without warning (SIGKILL: no cleanup runs).
    let deadline = Instant::now() + Duration::from_secs(120);
    while fs::read_to_string(&jsonl).map_or(0, |t| t.lines().count()) < 3 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "replay ended before it was killed"
        );
        assert!(Instant::now() < deadline, "no results within two minutes");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();

    let text = fs::read_to_string(&jsonl).unwrap();
    let complete: Vec<Value> = text
        .lines()
        .filter_map(|line| serde_json::from_str(line).ok())
        .collect();
    assert!(complete.len() >= 3 && complete.len() < 2000);
    // Every line but possibly a last one cut mid-write is whole.
    assert!(text.lines().count() - complete.len() <= 1);

    // The results bag lacks its footer; our reader recovers every flushed result.
    let results = fiber_ends::bag::Bag::open(&bag).unwrap();
    let topic = results.topics()[0].clone();
    let mut messages = results.messages(&topic);
    let recovered = messages.by_ref().filter(|m| m.is_ok()).count();
    assert!(
        recovered + 1 >= complete.len() && recovered <= complete.len() + 1,
        "{recovered} results in the bag, {} in the JSONL",
        complete.len()
    );
    assert_eq!(messages.unfinished_files.len(), 1);
}
