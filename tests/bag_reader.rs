//! The rosbag2 reader against bags written by the Python `rosbags` package (testdata/bags, made
//! by tests/support/make_test_bags.py), and against damaged copies of them made here.

use std::fs;
use std::path::{Path, PathBuf};

use fiber_ends::bag::{Bag, BagError, BagErrorKind, BagMessage, ResultBagWriter};

fn testdata(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("testdata/bags")
        .join(name)
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

/// Copies a test bag into a fresh temporary directory, to damage it.
fn scratch_copy(name: &str) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join(name);
    copy_dir(&testdata(name), &dir);
    (tmp, dir)
}

fn read_all(bag: &Bag, topic: Option<&str>) -> (Vec<BagMessage>, Vec<BagError>) {
    let topic = bag.image_topic(topic).unwrap().clone();
    let mut messages = Vec::new();
    let mut errors = Vec::new();
    for item in bag.messages(&topic) {
        match item {
            Ok(message) => messages.push(message),
            Err(err) => errors.push(err),
        }
    }
    (messages, errors)
}

fn assert_increasing(messages: &[BagMessage]) {
    for pair in messages.windows(2) {
        assert!(
            pair[0].log_time_ns < pair[1].log_time_ns,
            "not in timestamp order"
        );
    }
}

#[test]
fn every_test_bag_reads_in_timestamp_order() {
    for (name, count, message_type) in [
        ("mono8_mcap", 5, "sensor_msgs/msg/Image"),
        ("mono8_db3", 5, "sensor_msgs/msg/Image"),
        ("mono8_cdr_be_mcap", 2, "sensor_msgs/msg/Image"),
        ("split_mcap", 5, "sensor_msgs/msg/Image"),
        ("compressed_png_mcap", 5, "sensor_msgs/msg/CompressedImage"),
    ] {
        let bag = Bag::open(&testdata(name)).unwrap();
        let (messages, errors) = read_all(&bag, None);
        assert!(errors.is_empty(), "{name}: {errors:?}");
        assert_eq!(messages.len(), count, "{name}");
        assert!(messages.iter().all(|m| m.message_type == message_type));
        assert_increasing(&messages);
    }
}

#[test]
fn the_mcap_test_bags_have_zstd_chunks() {
    for name in ["mono8_mcap", "split_mcap", "compressed_png_mcap"] {
        let bag = Bag::open(&testdata(name)).unwrap();
        for file in bag.files() {
            let data = fs::read(file).unwrap();
            let summary = mcap::Summary::read(&data).unwrap().unwrap();
            assert!(!summary.chunk_indexes.is_empty());
            for chunk in &summary.chunk_indexes {
                assert_eq!(chunk.compression, "zstd", "{}", file.display());
            }
        }
    }
}

#[test]
fn mcap_db3_split_and_lone_file_hold_the_same_messages() {
    let (reference, _) = read_all(&Bag::open(&testdata("mono8_mcap")).unwrap(), None);
    let lone = testdata("mono8_mcap").join("mono8_mcap.mcap");
    for bag in [
        Bag::open(&testdata("mono8_db3")).unwrap(),
        Bag::open(&testdata("split_mcap")).unwrap(),
        Bag::open(&lone).unwrap(),
    ] {
        assert_eq!(bag.topics()[0].message_count, 5, "{}", bag.path().display());
        let (messages, errors) = read_all(&bag, None);
        assert!(errors.is_empty(), "{errors:?}");
        let key = |m: &BagMessage| (m.log_time_ns, m.data.clone());
        assert_eq!(
            messages.iter().map(key).collect::<Vec<_>>(),
            reference.iter().map(key).collect::<Vec<_>>(),
            "{}",
            bag.path().display()
        );
    }
    // The split bag really has two files, read in order.
    let split = Bag::open(&testdata("split_mcap")).unwrap();
    assert_eq!(split.files().len(), 2);
}

#[test]
fn several_image_topics_need_a_choice_and_the_error_lists_them() {
    let bag = Bag::open(&testdata("two_cameras_mcap")).unwrap();
    let err = bag.image_topic(None).unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(err.kind, BagErrorKind::SeveralImageTopics(_)),
        "{text}"
    );
    assert!(
        text.contains("/camera/image_raw") && text.contains("/camera2/image_raw"),
        "{text}"
    );
    assert!(!text.contains("/notes"), "{text}");

    let (messages, errors) = read_all(&bag, Some("/camera2/image_raw"));
    assert!(errors.is_empty());
    assert_eq!(messages.len(), 3);
    assert!(messages.iter().all(|m| m.topic == "/camera2/image_raw"));

    let err = bag.image_topic(Some("/notes")).unwrap_err();
    assert!(
        matches!(err.kind, BagErrorKind::NotAnImageTopic { .. }),
        "{err}"
    );
    let err = bag.image_topic(Some("/nope")).unwrap_err();
    assert!(err.to_string().contains("/notes"), "{err}");
}

#[test]
fn truncated_mcap_yields_what_precedes_the_cut_then_an_error_naming_the_file() {
    let (_tmp, dir) = scratch_copy("mono8_mcap");
    let file = dir.join("mono8_mcap.mcap");
    let full = fs::read(&file).unwrap();
    fs::write(&file, &full[..full.len() * 3 / 4]).unwrap();
    let bag = Bag::open(&dir).unwrap();
    let (messages, errors) = read_all(&bag, None);
    assert!(
        !messages.is_empty() && messages.len() < 5,
        "{}",
        messages.len()
    );
    assert_eq!(errors.len(), 1);
    assert_eq!(errors[0].path, file);
    assert!(
        matches!(errors[0].kind, BagErrorKind::TruncatedMcap { .. }),
        "{}",
        errors[0]
    );
    assert!(errors[0].to_string().contains("truncated"), "{}", errors[0]);
}

#[test]
fn missing_metadata_is_an_error_that_names_the_directory() {
    let (_tmp, dir) = scratch_copy("mono8_mcap");
    fs::remove_file(dir.join("metadata.yaml")).unwrap();
    let err = Bag::open(&dir).unwrap_err();
    assert!(matches!(err.kind, BagErrorKind::MissingMetadata));
    assert_eq!(err.path, dir);
    assert!(err.to_string().contains("metadata.yaml"), "{err}");
}

fn edit_metadata(dir: &Path, from: &str, to: &str) {
    let path = dir.join("metadata.yaml");
    let text = fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{from} not in {text}");
    fs::write(&path, text.replace(from, to)).unwrap();
}

#[test]
fn unparsable_metadata_and_unknown_storage_are_errors() {
    let (_tmp, dir) = scratch_copy("mono8_mcap");
    edit_metadata(&dir, "relative_file_paths", "relative_paths");
    let err = Bag::open(&dir).unwrap_err();
    assert!(matches!(err.kind, BagErrorKind::BadMetadata(_)), "{err}");
    assert!(err.to_string().contains("relative_file_paths"), "{err}");
    assert_eq!(err.path, dir.join("metadata.yaml"));

    let (_tmp, dir) = scratch_copy("mono8_mcap");
    edit_metadata(
        &dir,
        "storage_identifier: mcap",
        "storage_identifier: rosbag_v3",
    );
    let err = Bag::open(&dir).unwrap_err();
    assert!(
        matches!(err.kind, BagErrorKind::UnknownStorage(ref id) if id == "rosbag_v3"),
        "{err}"
    );
}

#[test]
fn metadata_that_disagrees_with_the_files_is_reported_per_file() {
    // A split bag whose second file is gone: the first file's messages still come.
    let (_tmp, dir) = scratch_copy("split_mcap");
    fs::remove_file(dir.join("split_mcap_1.mcap")).unwrap();
    let bag = Bag::open(&dir).unwrap();
    let (messages, errors) = read_all(&bag, None);
    assert_eq!(messages.len(), 3);
    assert_eq!(errors.len(), 1);
    assert_eq!(errors[0].path, dir.join("split_mcap_1.mcap"));
    assert!(
        matches!(errors[0].kind, BagErrorKind::InconsistentMetadata(_)),
        "{}",
        errors[0]
    );

    // The storage id says sqlite3 but the file is MCAP.
    let (_tmp, dir) = scratch_copy("mono8_mcap");
    edit_metadata(
        &dir,
        "storage_identifier: mcap",
        "storage_identifier: sqlite3",
    );
    let bag = Bag::open(&dir).unwrap();
    let (messages, errors) = read_all(&bag, None);
    assert!(messages.is_empty());
    assert!(
        errors[0]
            .to_string()
            .contains("storage_identifier is sqlite3 but the file is mcap"),
        "{}",
        errors[0]
    );
}

/// Rewrites the MCAP bag with one `std_msgs/msg/String` message slipped onto the image topic.
fn with_foreign_message(dir: &Path, file_name: &str) {
    use mcap::records::MessageHeader;
    let path = dir.join(file_name);
    let original = fs::read(&path).unwrap();
    let messages: Vec<_> = mcap::MessageStream::new(&original)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let file = fs::File::create(&path).unwrap();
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
        writer
            .write_to_known_channel(&header(image_channel, message.log_time), &message.data)
            .unwrap();
        if index == 1 {
            let text = [0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0];
            writer
                .write_to_known_channel(&header(string_channel, message.log_time + 1), &text)
                .unwrap();
        }
    }
    writer.finish().unwrap();
}

#[test]
fn a_message_of_another_type_on_the_topic_is_an_error_and_the_rest_still_reads() {
    let (_tmp, dir) = scratch_copy("mono8_mcap");
    with_foreign_message(&dir, "mono8_mcap.mcap");
    let bag = Bag::open(&dir).unwrap();
    let (messages, errors) = read_all(&bag, None);
    assert_eq!(messages.len(), 5);
    assert_eq!(errors.len(), 1);
    assert!(errors[0].is_recoverable());
    let text = errors[0].to_string();
    assert!(
        text.contains("std_msgs/msg/String") && text.contains("mono8_mcap.mcap"),
        "{text}"
    );
}

#[test]
fn an_unfinished_mcap_without_footer_is_recovered() {
    // What a killed writer leaves: whole chunks, no summary, no footer.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("results");
    let mut writer = ResultBagWriter::create(
        &dir,
        "/camera/image_raw",
        "sensor_msgs/msg/Image",
        "uint8 x\n",
    )
    .unwrap();
    for stamp in [10u64, 20, 30] {
        writer.write(stamp, &[0, 1, 0, 0, 7]).unwrap();
    }
    writer.finish().unwrap();
    let file = dir.join("results_0.mcap");
    let full = fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&full).unwrap().unwrap();
    // The first chunk holds the schema and channel, then one chunk per message.
    assert_eq!(summary.chunk_indexes.len(), 4);
    let cut = summary.chunk_indexes[3].chunk_start_offset as usize;
    fs::write(&file, &full[..cut]).unwrap();

    let bag = Bag::open(&dir).unwrap();
    let topic = bag.image_topic(None).unwrap().clone();
    let mut messages = bag.messages(&topic);
    let times: Vec<u64> = messages.by_ref().map(|m| m.unwrap().log_time_ns).collect();
    assert_eq!(times, [10, 20]);
    assert_eq!(messages.unfinished_files, std::slice::from_ref(&file));
    // And as a lone file without metadata.
    let lone = Bag::open(&file).unwrap();
    assert_eq!(lone.topics()[0].message_count, 2);
}

#[test]
fn an_absurd_record_length_is_an_error_not_an_allocation() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("absurd.mcap");
    let original = fs::read(testdata("mono8_mcap").join("mono8_mcap.mcap")).unwrap();
    // Keep the magic and the header record, then claim a chunk of 2^60 bytes.
    let header_len = u64::from_le_bytes(original[9..17].try_into().unwrap()) as usize;
    let mut data = original[..17 + header_len].to_vec();
    data.push(0x06);
    data.extend_from_slice(&(1u64 << 60).to_le_bytes());
    data.extend_from_slice(&[0u8; 64]);
    fs::write(&path, &data).unwrap();
    let err = Bag::open(&path).unwrap_err();
    assert_eq!(err.path, path);
    let text = err.to_string();
    assert!(text.contains("MCAP"), "{text}");
}
