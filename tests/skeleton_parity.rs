//! Parity of thinning, skeleton endpoints and the paper's PCA end rule with
//! the scikit-image / SciPy / numpy oracle fixtures written by
//! `tests/oracle/make_skeleton_fixtures.py`.

use std::path::{Path, PathBuf};

use fiber_ends::detector::endpoints::{endpoints, skeletons_by_label};
use fiber_ends::detector::pca::{fiber_ends_paper, EndRule};
use fiber_ends::detector::thinning::thin;
use fiber_ends::detector::Mask;
use serde::Deserialize;

#[derive(Deserialize)]
struct Index {
    fixtures: Vec<String>,
}

#[derive(Deserialize)]
struct Fixture {
    name: String,
    width: usize,
    height: usize,
    foreground_pixels: usize,
    skeleton_pixels: usize,
    endpoints: Vec<[usize; 2]>,
    components: Vec<Component>,
}

#[derive(Deserialize)]
struct Component {
    first_pixel: [usize; 2],
    skeleton_pixel_count: usize,
    candidates: Vec<[usize; 2]>,
    ends: Vec<[usize; 2]>,
    rule: String,
}

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/skeleton")
}

fn load_mask(path: &Path) -> Mask {
    let image = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_luma8();
    let (width, height) = (image.width() as usize, image.height() as usize);
    Mask {
        width,
        height,
        data: image.pixels().map(|p| p.0[0] > 127).collect(),
    }
}

fn load_fixture(name: &str) -> (Mask, Mask, Fixture) {
    let dir = fixture_dir();
    let json = std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap();
    let fixture: Fixture = serde_json::from_str(&json).unwrap();
    let input = load_mask(&dir.join(format!("{name}.png")));
    let thinned = load_mask(&dir.join(format!("{name}.thin.png")));
    assert_eq!((input.width, input.height), (fixture.width, fixture.height));
    assert_eq!(input.count(), fixture.foreground_pixels, "{name}");
    assert_eq!(thinned.count(), fixture.skeleton_pixels, "{name}");
    (input, thinned, fixture)
}

fn fixture_names() -> Vec<String> {
    let index = std::fs::read_to_string(fixture_dir().join("index.json")).unwrap();
    let index: Index = serde_json::from_str(&index).unwrap();
    // Guards against an emptied fixture set passing vacuously.
    assert!(index.fixtures.len() >= 30, "fixture set too small");
    index.fixtures
}

/// 8-connected labels in raster order of each component's first pixel
/// (0 = background), independent of the crate's own components stage.
fn label_8_connected(mask: &Mask) -> (Vec<u32>, usize) {
    let (w, h) = (mask.width, mask.height);
    let mut labels = vec![0u32; w * h];
    let mut count = 0;
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !mask.data[start] || labels[start] != 0 {
            continue;
        }
        count += 1;
        labels[start] = count as u32;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if mask.get_padded(nx, ny) {
                        let j = ny as usize * w + nx as usize;
                        if labels[j] == 0 {
                            labels[j] = count as u32;
                            stack.push(j);
                        }
                    }
                }
            }
        }
    }
    (labels, count)
}

fn first_difference(a: &Mask, b: &Mask) -> Option<(usize, usize, usize)> {
    let differing = a.data.iter().zip(&b.data).filter(|(p, q)| p != q).count();
    let first = a.data.iter().zip(&b.data).position(|(p, q)| p != q)?;
    Some((differing, first % a.width, first / a.width))
}

#[test]
fn thinning_matches_skimage_pixel_for_pixel() {
    for name in fixture_names() {
        let (input, oracle, _) = load_fixture(&name);
        let ours = thin(&input);
        if let Some((count, x, y)) = first_difference(&ours, &oracle) {
            panic!("{name}: {count} pixels differ from skimage thin, first at ({x}, {y})");
        }
    }
}

#[test]
fn endpoints_match_the_matlab_definition() {
    let mut total = 0;
    for name in fixture_names() {
        let (_, oracle_skeleton, fixture) = load_fixture(&name);
        assert_eq!(endpoints(&oracle_skeleton), fixture.endpoints, "{name}");
        total += fixture.endpoints.len();
    }
    assert!(total > 500, "only {total} endpoints in the fixtures");
}

#[test]
fn grouped_candidates_and_pca_ends_match_numpy() {
    let mut principal_axis_cases = 0;
    for name in fixture_names() {
        let (input, _, fixture) = load_fixture(&name);
        let skeleton = thin(&input);
        let (labels, count) = label_8_connected(&input);
        assert_eq!(count, fixture.components.len(), "{name}: component count");
        let parts = skeletons_by_label(&skeleton, &labels, count);
        for (k, (part, expected)) in parts.iter().zip(&fixture.components).enumerate() {
            let first = labels.iter().position(|&l| l == k as u32 + 1).unwrap();
            let first = [first % input.width, first / input.width];
            assert_eq!(first, expected.first_pixel, "{name}: component {k} order");
            assert_eq!(
                part.pixels.len(),
                expected.skeleton_pixel_count,
                "{name} #{k}"
            );
            assert_eq!(
                part.endpoints, expected.candidates,
                "{name} #{k}: candidates"
            );

            let choice = fiber_ends_paper(&part.pixels, &part.endpoints);
            assert_eq!(choice.ends, expected.ends, "{name} #{k}: ends");
            let rule = match choice.rule {
                EndRule::PrincipalAxisExtremes => "principal_axis_extremes",
                EndRule::BothCandidates => "both_candidates",
                EndRule::TooFewCandidates => "too_few_candidates",
            };
            assert_eq!(rule, expected.rule, "{name} #{k}: rule");
            if choice.rule == EndRule::PrincipalAxisExtremes {
                principal_axis_cases += 1;
            }
        }
        assert_eq!(fixture.name, name);
    }
    assert!(
        principal_axis_cases >= 20,
        "only {principal_axis_cases} PCA cases"
    );
}
