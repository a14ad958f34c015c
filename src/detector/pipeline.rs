//! The whole method of the paper, stage after stage (sections 3.1 to 3.5).

use super::endpoints::skeletons_by_label;
use super::pca::{fiber_ends_paper, EndRule};
use super::segment::segment;
use super::thinning::thin;
use super::{Detection, DetectorConfig, Fiber, FiberFlag, GrayImage, Method, Polarity};

/// Finds the fibers in `image` and the two ends of each, as the paper does:
/// background correction when `median_window` is set (3.5), Otsu, hole
/// filling, components and the major-axis rule (3.1), thinning and skeleton
/// endpoints (3.2), and the principal-axis choice among them (3.3, 3.4). With
/// `method: graph` (the default) it runs [`detect_graph`](super::graph::detect::detect_graph)
/// instead.
///
/// ```
/// use fiber_ends::detector::{detect, DetectorConfig, GrayImage, Method};
/// // One dark diagonal-ish bar, 5 pixels thick, on a bright background.
/// let (w, h) = (60, 40);
/// let mut pixels = vec![200u8; w * h];
/// for x in 10..50 {
///     for y in 18..23 {
///         pixels[y * w + x] = 40;
///     }
/// }
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// let paper = DetectorConfig { method: Method::Paper, ..DetectorConfig::default() };
/// let detection = detect(&image, &paper);
/// assert_eq!(detection.fibers.len(), 1);
/// let ends = &detection.fibers[0].endpoints_px;
/// assert_eq!(ends.len(), 2);
/// assert!(ends.iter().any(|e| e[0] < 15.0) && ends.iter().any(|e| e[0] > 45.0));
/// ```
pub fn detect(image: &GrayImage, config: &DetectorConfig) -> Detection {
    if config.method == Method::Graph {
        return super::graph::detect::detect_graph(image, config);
    }
    let segmentation = segment(image, config);
    let skeleton = thin(&segmentation.mask);
    let info = segmentation.info();
    let skeletons = skeletons_by_label(&skeleton, &segmentation.components.labels, info.len());

    let fibers = info
        .iter()
        .zip(skeletons)
        .enumerate()
        .map(|(index, (component, skeleton))| {
            let choice = fiber_ends_paper(&skeleton.pixels, &skeleton.endpoints);
            let mut flags = Vec::new();
            if component.touches_border {
                flags.push(FiberFlag::TouchesBorder);
            }
            if choice.rule == EndRule::TooFewCandidates {
                flags.push(FiberFlag::SingleEndpoint);
            }
            Fiber {
                id: index as u32,
                endpoints_px: choice
                    .ends
                    .iter()
                    .map(|&[x, y]| [x as f64, y as f64])
                    .collect(),
                candidates_px: skeleton.endpoints,
                pixel_count: component.pixel_count,
                major_axis_length: component.major_axis_length,
                skeleton_length: skeleton.pixels.len(),
                bbox: component.bbox,
                flags,
                skeleton_px: skeleton.pixels,
                ..Fiber::default()
            }
        })
        .collect();

    Detection {
        width: image.width(),
        height: image.height(),
        threshold: segmentation.threshold,
        fibers_dark: segmentation.polarity == Polarity::Dark,
        fibers,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's pipeline, which these tests describe (the default method is the graph one).
    fn paper() -> DetectorConfig {
        DetectorConfig {
            method: Method::Paper,
            ..DetectorConfig::default()
        }
    }

    fn image_with(
        w: usize,
        h: usize,
        background: u8,
        draw: impl Fn(usize, usize) -> bool,
    ) -> GrayImage {
        let pixels = (0..w * h)
            .map(|i| {
                if draw(i % w, i / w) {
                    255 - background
                } else {
                    background
                }
            })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    #[test]
    fn empty_image_gives_no_fibers_and_no_panic() {
        let image = GrayImage::from_u8(8, 8, vec![128; 64]).unwrap();
        let detection = detect(&image, &paper());
        assert!(detection.fibers.is_empty());
    }

    #[test]
    fn fiber_cut_by_the_border_is_flagged() {
        let image = image_with(40, 20, 220, |x, y| x < 30 && (8..12).contains(&y));
        let detection = detect(&image, &paper());
        assert_eq!(detection.fibers.len(), 1);
        assert!(detection.fibers[0]
            .flags
            .contains(&FiberFlag::TouchesBorder));
        assert!(detection.fibers_dark);
    }

    #[test]
    fn lone_speck_has_too_few_endpoints() {
        // Hole filling turns a closed ring into a disc, so the case that is
        // left in practice is an object that thins to a single pixel.
        let image = image_with(20, 20, 220, |x, y| (x, y) == (9, 9));
        let detection = detect(&image, &paper());
        assert_eq!(detection.fibers.len(), 1);
        let fiber = &detection.fibers[0];
        assert!(fiber.flags.contains(&FiberFlag::SingleEndpoint));
        assert_eq!(fiber.endpoints_px, vec![[9.0, 9.0]]);
    }

    #[test]
    fn light_fibers_on_dark_ground_are_found_with_auto_polarity() {
        let image = image_with(60, 30, 30, |x, y| {
            (5..55).contains(&x) && (12..16).contains(&y)
        });
        let detection = detect(&image, &paper());
        assert!(!detection.fibers_dark);
        assert_eq!(detection.fibers.len(), 1);
        assert_eq!(detection.fibers[0].endpoints_px.len(), 2);
    }
}
