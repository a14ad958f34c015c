//! `fiber-ends calibrate` as a user runs it: CSV in, report out, calibration file merged
//! atomically, and nothing written when anything is wrong.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use fiber_ends::calibration::{backup_path, synthetic, CalibrationSet};

fn repo_path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative)
}

fn calibrate(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fiber-ends"))
        .arg("calibrate")
        .args(args)
        .output()
        .unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn path_str(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn fits_the_testdata_and_merges_named_calibrations() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("calib.yaml");
    let points = repo_path("testdata/calibration/points_homography.csv");

    let first = calibrate(&[
        path_str(&points),
        "--model",
        "homography",
        "--name",
        "zoom_1x",
        "--out",
        path_str(&out),
    ]);
    let stdout = text(&first.stdout);
    assert!(first.status.success(), "{stdout}{}", text(&first.stderr));
    assert!(
        stdout.contains("fitted homography `zoom_1x` to 63 of 63 points"),
        "{stdout}"
    );
    assert!(stdout.contains("image side (px):  rms 0.2"), "{stdout}");
    assert!(stdout.contains("table side (um):  rms 1."), "{stdout}");
    assert!(stdout.contains("image mirrored: yes"), "{stdout}");
    let set = CalibrationSet::load(&out).unwrap();
    assert_eq!(set.active_name(), Some("zoom_1x"));
    let record = set.get(None).unwrap().spec().fit.clone().unwrap();
    assert_eq!(record.points.len(), 63);
    assert!(
        stdout.contains(&format!("rms {:.4}", record.rms_px)),
        "{stdout}"
    );
    assert!(!backup_path(&out).exists());

    // A second calibration joins the first; the active one stays unless asked.
    let second = calibrate(&[
        path_str(&points),
        "--model",
        "affine",
        "--name",
        "zoom_affine",
        "--max-residual-px",
        "3",
        "--out",
        path_str(&out),
    ]);
    assert!(second.status.success(), "{}", text(&second.stderr));
    let set = CalibrationSet::load(&out).unwrap();
    assert_eq!(set.names(), vec!["zoom_1x", "zoom_affine"]);
    assert_eq!(set.active_name(), Some("zoom_1x"));
    assert_eq!(set.limits().max_residual_px, Some(3.0));
    assert!(CalibrationSet::load(backup_path(&out)).unwrap().names() == vec!["zoom_1x"]);

    // Measured with the table elsewhere: stored as the reference, and compensated.
    let third = calibrate(&[
        path_str(&points),
        "--model",
        "homography",
        "--name",
        "moved",
        "--table-position",
        "-0.01,0.02,0.0",
        "--table-height",
        "0.0005",
        "--out",
        path_str(&out),
    ]);
    assert!(third.status.success(), "{}", text(&third.stderr));
    let set = CalibrationSet::load(&out).unwrap();
    let moved = set.get(Some("moved")).unwrap();
    assert_eq!(moved.spec().reference_table_position, [-0.01, 0.02, 0.0]);
    let at_reference = moved
        .pixel_to_frame([800.0, 600.0], "xy_table", Some([-0.01, 0.02, 0.0]))
        .unwrap();
    let unmoved = set
        .get(Some("zoom_1x"))
        .unwrap()
        .pixel_to_frame([800.0, 600.0], "xy_table", None)
        .unwrap();
    assert_eq!(at_reference[..2], unmoved[..2]);
    assert_eq!(at_reference[2], 0.0005);
}

#[test]
fn ransac_reports_outliers_by_csv_line() {
    let dir = tempfile::tempdir().unwrap();
    let mut points = synthetic::grid_correspondences(
        &synthetic::example_pixel_to_table(),
        None,
        [1600, 1200],
        [6, 5],
        0.2,
        4,
    );
    points[4].0[0] += 60.0;
    points[11].0[1] -= 25.0;
    let csv = dir.path().join("points.csv");
    // write_csv puts a header on line 1, so point i is on line i + 2.
    std::fs::write(&csv, synthetic::write_csv(&points)).unwrap();
    let out = dir.path().join("calib.yaml");
    let run = calibrate(&[
        path_str(&csv),
        "--model",
        "homography",
        "--ransac",
        "--threshold",
        "1.5",
        "--out",
        path_str(&out),
    ]);
    let stdout = text(&run.stdout);
    assert!(run.status.success(), "{stdout}{}", text(&run.stderr));
    assert!(stdout.contains("to 28 of 30 points"), "{stdout}");
    assert!(
        stdout.contains("outliers (threshold 1.5 px): 2"),
        "{stdout}"
    );
    assert!(stdout.contains("line 6: residual 6"), "{stdout}");
    assert!(stdout.contains("line 13: residual 2"), "{stdout}");
    let set = CalibrationSet::load(&out).unwrap();
    assert_eq!(
        set.get(Some("default"))
            .unwrap()
            .spec()
            .fit
            .as_ref()
            .unwrap()
            .outliers,
        vec![4, 11]
    );
}

#[test]
fn bad_input_is_refused_and_the_existing_file_is_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("calib.yaml");
    std::fs::copy(repo_path("launch-config/calibration.example.yaml"), &out).unwrap();
    let before = std::fs::read(&out).unwrap();

    let good = synthetic::write_csv(&synthetic::grid_correspondences(
        &synthetic::example_pixel_to_table(),
        None,
        [1600, 1200],
        [4, 3],
        0.1,
        1,
    ));
    let mut lines: Vec<&str> = good.lines().collect();
    let duplicate_line = lines[2].to_string();
    let cases: Vec<(String, &[&str], &str)> = vec![
        (
            "px,py,tx,ty\n1,2,3\n".into(),
            &[],
            "line 2: expected 4 comma-separated values",
        ),
        (
            "1,2,3,4\n5,6,seven,8\n".into(),
            &[],
            "line 2: value 3 `seven` is not a number",
        ),
        ("# nothing\n".into(), &[], "holds no points"),
        (
            {
                lines.push(&duplicate_line);
                lines.join("\n")
            },
            &[],
            "lines 3 and 14: duplicate pixel positions",
        ),
        (
            good.clone(),
            &["--table-units", "mm"],
            "is outside the allowed",
        ),
        (
            good.lines().take(4).collect::<Vec<_>>().join("\n"),
            &[],
            "at least 4 distinct points, got 3",
        ),
    ];
    for (i, (csv_text, extra, expected)) in cases.iter().enumerate() {
        let csv = dir.path().join(format!("bad{i}.csv"));
        std::fs::write(&csv, csv_text).unwrap();
        let mut args = vec![
            path_str(&csv),
            "--model",
            "homography",
            "--name",
            "zoom_1x",
            "--out",
            path_str(&out),
        ];
        args.extend_from_slice(extra);
        let run = calibrate(&args);
        let stderr = text(&run.stderr);
        assert!(!run.status.success(), "case {i} accepted");
        assert!(stderr.contains(expected), "case {i}: {stderr}");
        assert_eq!(
            std::fs::read(&out).unwrap(),
            before,
            "case {i} touched the file"
        );
    }
    assert!(!backup_path(&out).exists());

    // A calibration file that does not load is left alone rather than overwritten.
    let broken = dir.path().join("broken.yaml");
    std::fs::write(&broken, "calibrations: [").unwrap();
    let csv = dir.path().join("good.csv");
    std::fs::write(&csv, &good).unwrap();
    let run = calibrate(&[
        path_str(&csv),
        "--model",
        "homography",
        "--out",
        path_str(&broken),
    ]);
    assert!(!run.status.success());
    assert!(
        text(&run.stderr).contains("exists but does not load"),
        "{}",
        text(&run.stderr)
    );
    assert_eq!(std::fs::read_to_string(&broken).unwrap(), "calibrations: [");
}
