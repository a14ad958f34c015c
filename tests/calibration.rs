//! Calibration end to end: the committed test data, the shipped example file, and the
//! guarantee that a refused calibration never displaces the one in use.

use std::path::PathBuf;

use fiber_ends::calibration::{
    fit, plane, synthetic, CalibrationError, CalibrationSet, Correspondence, FitOptions, Model,
    Mount, ValidationLimits,
};

fn repo_path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative)
}

const POINTS_CSV: &str = "testdata/calibration/points_homography.csv";
const EXAMPLE: &str = "launch-config/calibration.example.yaml";

/// The generator call documented in `calibration::synthetic`.
fn generated_points() -> Vec<Correspondence> {
    synthetic::grid_correspondences(
        &synthetic::example_pixel_to_table(),
        None,
        [1600, 1200],
        [9, 7],
        0.2,
        2026,
    )
}

#[test]
fn testdata_points_match_their_generator() {
    let expected = synthetic::write_csv(&generated_points());
    let path = repo_path(POINTS_CSV);
    if std::env::var_os("FIBER_ENDS_WRITE_TESTDATA").is_some() {
        std::fs::write(&path, &expected).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        committed, expected,
        "regenerate with FIBER_ENDS_WRITE_TESTDATA=1 cargo test --test calibration"
    );
}

#[test]
fn fitting_the_testdata_recovers_the_known_homography() {
    let text = std::fs::read_to_string(repo_path(POINTS_CSV)).unwrap();
    let points: Vec<Correspondence> = fiber_ends::cli::calibrate::parse_points_csv(&text, 1.0)
        .unwrap()
        .into_iter()
        .map(|(_, c)| c)
        .collect();
    assert_eq!(points.len(), 63);
    let report = fit(&points, Model::Homography, &FitOptions::default()).unwrap();
    let truth = synthetic::example_pixel_to_table();
    // The tolerance of the unit tests: 0.4 px (1.9 µm) anywhere in the image.
    for gx in 0..=16 {
        for gy in 0..=12 {
            let px = [100.0 * f64::from(gx), 100.0 * f64::from(gy)];
            let expected = plane::apply(&truth, px).unwrap();
            let got = report
                .calibration
                .pixel_to_frame(px, "xy_table", None)
                .unwrap();
            let error = (got[0] - expected[0]).hypot(got[1] - expected[1]);
            assert!(error < 0.4 * 4.8e-6, "{px:?}: {:.3} µm", error * 1e6);
        }
    }
    assert!(
        report.rms_px > 0.2 && report.rms_px < 0.36,
        "{}",
        report.rms_px
    );
}

#[test]
fn the_example_file_loads_and_means_what_its_comments_say() {
    let set = CalibrationSet::load(repo_path(EXAMPLE)).unwrap();
    assert_eq!(set.names(), vec!["zoom_1x", "zoom_3x"]);
    assert_eq!(set.active_name(), Some("zoom_1x"));
    assert_eq!(set.limits(), &ValidationLimits::default());
    let cal = set.get(None).unwrap();
    assert_eq!(cal.frames(), vec!["xy_table", "gripper_1", "gripper_2"]);
    assert_eq!(cal.gripper_frames()[0].mounted_on, Mount::Station);
    assert_eq!(cal.gripper_frames()[1].mounted_on, Mount::Table);
    let reference = Some([0.05, 0.05, 0.0]);
    // "The image centre (800, 600) on table (1 mm, 2 mm)", as an ideal pixel.
    let lens = cal.lens().unwrap();
    let centre = cal
        .pixel_to_frame(lens.distort([800.0, 600.0]), "xy_table", reference)
        .unwrap();
    assert!(
        (centre[0] - 1e-3).abs() < 1e-12 && (centre[1] - 2e-3).abs() < 1e-12,
        "{centre:?}"
    );
    // "gripper_1: origin at table (3 mm, 2.5 mm), 1 mm above the surface."
    let origin_px = cal
        .frame_to_pixel([0.0, 0.0, 0.0], "gripper_1", reference)
        .unwrap();
    let on_table = cal
        .pixel_to_frame(origin_px, "xy_table", reference)
        .unwrap();
    assert!(
        (on_table[0] - 0.003).abs() < 1e-12 && (on_table[1] - 0.0025).abs() < 1e-12,
        "{on_table:?}"
    );
    // Turned half round: a point 1 mm further along table x is 1 mm behind along gripper x.
    let ahead = cal
        .frame_to_pixel([0.004, 0.0025, 0.0], "xy_table", reference)
        .unwrap();
    let in_gripper = cal.pixel_to_frame(ahead, "gripper_1", reference).unwrap();
    assert!(
        (in_gripper[0] + 0.001).abs() < 1e-12 && in_gripper[1].abs() < 1e-12,
        "{in_gripper:?}"
    );
    assert!((in_gripper[2] + 0.001).abs() < 1e-15);

    let zoom = set.get(Some("zoom_3x")).unwrap();
    let [large, small] = zoom.meters_per_pixel_at([800.0, 600.0]).unwrap();
    assert!((large - 1.26e-6).abs() < 1e-15 && (small - 1.26e-6).abs() < 1e-15);
    let centre = zoom
        .pixel_to_frame([800.0, 600.0], "xy_table", None)
        .unwrap();
    assert!(
        (centre[0] - 1e-3).abs() < 1e-15 && (centre[1] - 2e-3).abs() < 1e-15,
        "{centre:?}"
    );
    assert!(zoom.frames() == vec!["xy_table"]);
}

#[test]
fn a_refused_calibration_never_replaces_the_active_one() {
    let mut set = CalibrationSet::load(repo_path(EXAMPLE)).unwrap();
    let before = set
        .get(None)
        .unwrap()
        .pixel_to_frame([321.0, 654.0], "gripper_2", None)
        .unwrap();

    let good = generated_points();
    let mut nan = good.clone();
    nan[3].1[0] = f64::NAN;
    let millimetres: Vec<_> = good
        .iter()
        .map(|&(p, t)| (p, [t[0] * 1e3, t[1] * 1e3]))
        .collect();
    let collinear: Vec<_> = good.iter().take(9).copied().collect();
    let too_few = good[..3].to_vec();
    for bad in [&nan, &millimetres, &collinear, &too_few] {
        assert!(fit(bad, Model::Homography, &FitOptions::default()).is_err());
    }
    // A calibration that passed a looser fit is refused by the set's own, stricter limits.
    let loose = FitOptions {
        limits: ValidationLimits {
            max_residual_px: None,
            ..ValidationLimits::default()
        },
        ..FitOptions::default()
    };
    let noisy = synthetic::grid_correspondences(
        &synthetic::example_pixel_to_table(),
        None,
        [1600, 1200],
        [5, 4],
        4.0,
        3,
    );
    let sloppy = fit(&noisy, Model::Homography, &loose).unwrap();
    let err = set.insert("zoom_1x", &sloppy.calibration).unwrap_err();
    assert!(
        matches!(err.root(), CalibrationError::ResidualTooLarge { .. }),
        "{err}"
    );

    let after = set
        .get(None)
        .unwrap()
        .pixel_to_frame([321.0, 654.0], "gripper_2", None)
        .unwrap();
    assert_eq!(before, after);
}
