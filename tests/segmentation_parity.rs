//! The segmentation stages against SciPy / scikit-image / NumPy oracles.
//!
//! The fixtures and their manifest are written by
//! `tests/oracle/make_segmentation_fixtures.py`; see that script for how each
//! expected value was computed (MATLAB rules the libraries lack, such as
//! graythresh's averaged ties and regionprops' 1/12 term, are spelled out
//! there in NumPy on top of the library results).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use fiber_ends::detector::background::median_filter;
use fiber_ends::detector::components::Components;
use fiber_ends::detector::fill_holes::fill_holes;
use fiber_ends::detector::segment::segment;
use fiber_ends::detector::threshold::{above_level, otsu_level};
use fiber_ends::detector::{BoundingBox, DetectorConfig, GrayImage, Mask, Polarity};
use serde::Deserialize;

#[derive(Deserialize)]
struct Manifest {
    otsu: Vec<OtsuCase>,
    fill_holes: Vec<FillCase>,
    components: Vec<ComponentCase>,
    median: Vec<MedianCase>,
    segment: Vec<SegmentCase>,
}

#[derive(Deserialize)]
struct OtsuCase {
    image: String,
    bit_depth: u32,
    level_bits: String,
    above_level: String,
}

#[derive(Deserialize)]
struct FillCase {
    input: String,
    filled: String,
}

#[derive(Deserialize)]
struct Region {
    label: u32,
    pixel_count: usize,
    /// `[x, y, width, height]`
    bbox: [usize; 4],
    major_axis_length: f64,
}

#[derive(Deserialize)]
struct ComponentCase {
    input: String,
    labels: String,
    regions: Vec<Region>,
}

#[derive(Deserialize)]
struct MedianCase {
    input: String,
    size: usize,
    output: String,
}

#[derive(Deserialize)]
struct SegmentCase {
    image: String,
    polarity: Polarity,
    median_window: usize,
    level_bits: String,
    polarity_used: Polarity,
    mask: String,
    labels: String,
    components: Vec<Region>,
}

/// A level stored as the 16 hex digits of its f64 bits, so it survives JSON exactly.
fn level_from_bits(hex: &str) -> f64 {
    let bits = u64::from_str_radix(hex, 16).unwrap_or_else(|e| panic!("level bits {hex:?}: {e}"));
    f64::from_bits(bits)
}

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/segmentation")
}

fn manifest() -> Manifest {
    let path = fixture_dir().join("manifest.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn load(name: &str) -> image::DynamicImage {
    let path = fixture_dir().join(name);
    image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn load_gray(name: &str) -> GrayImage {
    match load(name) {
        image::DynamicImage::ImageLuma8(img) => {
            let (w, h) = img.dimensions();
            GrayImage::from_u8(w as usize, h as usize, img.into_raw()).expect(name)
        }
        image::DynamicImage::ImageLuma16(img) => {
            let (w, h) = img.dimensions();
            GrayImage::from_u16(w as usize, h as usize, img.into_raw()).expect(name)
        }
        other => panic!("{name}: expected a grayscale PNG, got {:?}", other.color()),
    }
}

fn load_mask(name: &str) -> Mask {
    let img = load(name).into_luma8();
    let (w, h) = img.dimensions();
    Mask {
        width: w as usize,
        height: h as usize,
        data: img.into_raw().into_iter().map(|v| v > 127).collect(),
    }
}

fn load_labels(name: &str) -> Vec<u32> {
    load(name)
        .into_luma16()
        .into_raw()
        .into_iter()
        .map(u32::from)
        .collect()
}

fn assert_masks_equal(got: &Mask, want: &Mask, what: &str) {
    assert_eq!(
        (got.width, got.height),
        (want.width, want.height),
        "{what}: size"
    );
    let differing: Vec<(usize, usize)> = (0..got.data.len())
        .filter(|&i| got.data[i] != want.data[i])
        .map(|i| (i % got.width, i / got.width))
        .collect();
    assert!(
        differing.is_empty(),
        "{what}: {} pixels differ, first at {:?}",
        differing.len(),
        &differing[..differing.len().min(5)]
    );
}

/// Our labels and the oracle's describe the same partition of the pixels,
/// and every component's measurements match the oracle's region.
fn assert_same_components(
    ours: &Components,
    oracle_labels: &[u32],
    regions: &[Region],
    what: &str,
) {
    assert_eq!(ours.labels.len(), oracle_labels.len(), "{what}: size");
    let mut ours_to_oracle: HashMap<u32, u32> = HashMap::new();
    let mut oracle_to_ours: HashMap<u32, u32> = HashMap::new();
    for (i, (&a, &b)) in ours.labels.iter().zip(oracle_labels).enumerate() {
        assert_eq!(a == 0, b == 0, "{what}: background differs at pixel {i}");
        if a == 0 {
            continue;
        }
        assert_eq!(
            *ours_to_oracle.entry(a).or_insert(b),
            b,
            "{what}: our label {a} is split"
        );
        assert_eq!(
            *oracle_to_ours.entry(b).or_insert(a),
            a,
            "{what}: oracle label {b} is split"
        );
    }
    assert_eq!(
        ours.info.len(),
        regions.len(),
        "{what}: number of components"
    );
    for region in regions {
        let label = oracle_to_ours[&region.label];
        let info = &ours.info[label as usize - 1];
        let [x, y, width, height] = region.bbox;
        assert_eq!(
            info.pixel_count, region.pixel_count,
            "{what}: region {}",
            region.label
        );
        assert_eq!(
            info.bbox,
            BoundingBox {
                x,
                y,
                width,
                height
            },
            "{what}: region {}",
            region.label
        );
        let relative =
            (info.major_axis_length - region.major_axis_length).abs() / region.major_axis_length;
        assert!(
            relative <= 1e-9,
            "{what}: region {} major axis {} vs {}",
            region.label,
            info.major_axis_length,
            region.major_axis_length
        );
    }
}

#[test]
fn otsu_level_and_im2bw_mask_match_graythresh() {
    let cases = manifest().otsu;
    assert!(cases.len() >= 8);
    for case in cases {
        let image = load_gray(&case.image);
        let depth = if matches!(image, GrayImage::U8 { .. }) {
            8
        } else {
            16
        };
        assert_eq!(depth, case.bit_depth, "{}", case.image);
        let level = otsu_level(&image);
        assert_eq!(
            level,
            level_from_bits(&case.level_bits),
            "{}: level",
            case.image
        );
        assert_masks_equal(
            &above_level(&image, level),
            &load_mask(&case.above_level),
            &case.image,
        );
    }
}

#[test]
fn fill_holes_matches_binary_fill_holes() {
    for case in manifest().fill_holes {
        let filled = fill_holes(&load_mask(&case.input));
        assert_masks_equal(&filled, &load_mask(&case.filled), &case.input);
    }
}

#[test]
fn labels_and_major_axes_match_skimage() {
    let cases = manifest().components;
    assert!(cases.len() >= 8);
    for case in cases {
        let ours = Components::label(&load_mask(&case.input));
        assert_same_components(
            &ours,
            &load_labels(&case.labels),
            &case.regions,
            &case.input,
        );
    }
}

#[test]
fn median_filter_matches_scipy_nearest() {
    for case in manifest().median {
        let got = median_filter(&load_gray(&case.input), case.size);
        let want = load_gray(&case.output);
        let what = format!("{} size {}", case.input, case.size);
        let (got, want): (Vec<u32>, Vec<u32>) = match (got, want) {
            (GrayImage::U8 { pixels: g, .. }, GrayImage::U8 { pixels: w, .. }) => (
                g.into_iter().map(u32::from).collect(),
                w.into_iter().map(u32::from).collect(),
            ),
            (GrayImage::U16 { pixels: g, .. }, GrayImage::U16 { pixels: w, .. }) => (
                g.into_iter().map(u32::from).collect(),
                w.into_iter().map(u32::from).collect(),
            ),
            _ => panic!("{what}: sample type changed"),
        };
        let differing = got.iter().zip(&want).filter(|(g, w)| g != w).count();
        assert_eq!(differing, 0, "{what}: {differing} pixels differ");
    }
}

#[test]
fn segment_matches_the_oracle_pipeline() {
    let cases = manifest().segment;
    assert!(cases.iter().any(|c| c.median_window > 1));
    for case in cases {
        let what = format!("{} median {}", case.image, case.median_window);
        let config = DetectorConfig {
            polarity: case.polarity,
            median_window: case.median_window,
            ..DetectorConfig::default()
        };
        let s = segment(&load_gray(&case.image), &config);
        assert_eq!(
            s.threshold,
            level_from_bits(&case.level_bits),
            "{what}: level"
        );
        assert_eq!(s.polarity, case.polarity_used, "{what}: polarity");
        let want_mask = load_mask(&case.mask);
        assert_masks_equal(&s.mask, &want_mask, &what);
        assert_same_components(
            &s.components,
            &load_labels(&case.labels),
            &case.components,
            &what,
        );
    }
}
