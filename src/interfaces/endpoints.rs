//! From a [`Detection`] to the `FiberEndpoints` message, with the pixel-to-stage
//! mapping behind the [`PixelMapper`] trait so a calibration can replace the
//! plain pixel scaling without touching the node or the bag tools.

use crate::detector::{self, Detection, FiberFlag};

use super::fiber_ends_msgs::{Fiber, FiberEndpoints, GraspPoint};
use super::standard::{Duration, Header, Point, Vector3};

/// `config` with the scale `mapper` gives at the centre of a `width` x `height` image, so the
/// detector's micrometer settings (minimum fiber length, grasp offset, clearance) use the scale
/// the published lengths use. The node and `replay` both detect with it, so they agree.
pub fn config_at_mapper_scale(
    config: &detector::DetectorConfig,
    mapper: &dyn PixelMapper,
    width: usize,
    height: usize,
) -> detector::DetectorConfig {
    let centre = [width as f64 / 2.0, height as f64 / 2.0];
    detector::DetectorConfig {
        meters_per_pixel: mapper
            .meters_per_pixel_at(centre)
            .filter(|s| s.is_finite() && *s > 0.0),
        ..config.clone()
    }
}

/// Why a pixel could not be mapped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    #[error("unknown frame `{frame}` (known: {})", known.join(", "))]
    UnknownFrame { frame: String, known: Vec<String> },
    #[error("pixel ({x}, {y}) is not a finite number")]
    NotFinite { x: f64, y: f64 },
    #[error("{0}")]
    Failed(String),
}

/// Maps image pixels to stage coordinates (meters).
pub trait PixelMapper: Send + Sync {
    /// Frame of the published `ends` (the header's frame_id).
    fn output_frame(&self) -> &str;
    /// Frames `map` accepts besides the empty name (= the output frame).
    fn frames(&self) -> Vec<String>;
    /// Maps pixel `[x, y]` to `target_frame` (empty = the output frame).
    fn map(&self, px: [f64; 2], target_frame: &str) -> Result<Point, MapError>;
    /// Meters per pixel near `px`, to express lengths and widths; `None` if unknown.
    fn meters_per_pixel_at(&self, px: [f64; 2]) -> Option<f64>;
    /// Name of the active calibration, empty when there is none.
    fn calibration_name(&self) -> &str;
    /// Table position the mapping is computed for.
    fn table_position(&self) -> Point;
}

/// The mapping without calibration: pixels times a fixed scale, in a frame whose
/// name (`camera_pixels_scaled`) says that no calibration was applied.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaledPixels {
    meters_per_pixel: f64,
}

impl ScaledPixels {
    /// The frame_id of scaled pixel coordinates.
    pub const FRAME: &'static str = "camera_pixels_scaled";

    /// A scale must be finite and positive.
    pub fn new(meters_per_pixel: f64) -> Result<Self, String> {
        if meters_per_pixel.is_finite() && meters_per_pixel > 0.0 {
            Ok(ScaledPixels { meters_per_pixel })
        } else {
            Err(format!(
                "meters_per_pixel must be finite and positive, got {meters_per_pixel}"
            ))
        }
    }

    pub fn meters_per_pixel(&self) -> f64 {
        self.meters_per_pixel
    }
}

impl Default for ScaledPixels {
    /// 1 µm per pixel.
    fn default() -> Self {
        ScaledPixels {
            meters_per_pixel: 1e-6,
        }
    }
}

impl PixelMapper for ScaledPixels {
    fn output_frame(&self) -> &str {
        Self::FRAME
    }

    fn frames(&self) -> Vec<String> {
        vec![Self::FRAME.to_string()]
    }

    fn map(&self, px: [f64; 2], target_frame: &str) -> Result<Point, MapError> {
        if !target_frame.is_empty() && target_frame != Self::FRAME {
            return Err(MapError::UnknownFrame {
                frame: target_frame.to_string(),
                known: self.frames(),
            });
        }
        if !(px[0].is_finite() && px[1].is_finite()) {
            return Err(MapError::NotFinite { x: px[0], y: px[1] });
        }
        Ok(Point::new(
            px[0] * self.meters_per_pixel,
            px[1] * self.meters_per_pixel,
            0.0,
        ))
    }

    fn meters_per_pixel_at(&self, _px: [f64; 2]) -> Option<f64> {
        Some(self.meters_per_pixel)
    }

    fn calibration_name(&self) -> &str {
        ""
    }

    fn table_position(&self) -> Point {
        Point::default()
    }
}

/// The `Fiber::flags` bit of a detector flag.
pub fn flag_bit(flag: FiberFlag) -> u32 {
    match flag {
        FiberFlag::TouchesBorder => Fiber::TOUCHES_BORDER,
        FiberFlag::SingleEndpoint => Fiber::SINGLE_ENDPOINT,
        FiberFlag::Entangled => Fiber::ENTANGLED,
        FiberFlag::Crossing => Fiber::CROSSING,
        // A border end always touches the border; planners checking only that bit stay safe.
        FiberFlag::BorderEnd => Fiber::BORDER_END | Fiber::TOUCHES_BORDER,
    }
}

/// Counters the node reports in every message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameCounters {
    pub received: u64,
    pub dropped: u64,
}

/// The unit vector of image direction `d` at pixel `px` in the output frame: the mapped
/// displacement of a one-pixel step, so a homography's local stretch and rotation apply to it
/// as to a direction (not as to a point). NaN when it cannot be mapped.
fn map_direction(mapper: &dyn PixelMapper, px: [f64; 2], d: [f64; 2]) -> Vector3 {
    let (Ok(a), Ok(b)) = (
        mapper.map(px, ""),
        mapper.map([px[0] + d[0], px[1] + d[1]], ""),
    ) else {
        return Vector3::NAN;
    };
    let v = [b.x - a.x, b.y - a.y, b.z - a.z];
    let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if norm > 0.0 && norm.is_finite() {
        Vector3::new(v[0] / norm, v[1] / norm, v[2] / norm)
    } else {
        Vector3::NAN
    }
}

fn grasp_message(grasp: &detector::GraspPoint, mapper: &dyn PixelMapper) -> GraspPoint {
    let [x, y] = grasp.position_px;
    let [dx, dy] = grasp.direction;
    GraspPoint {
        position: mapper.map(grasp.position_px, "").unwrap_or(Point::NAN),
        position_px: Point::new(x, y, 0.0),
        direction: map_direction(mapper, grasp.position_px, grasp.direction),
        direction_px: Vector3::new(dx, dy, 0.0),
        graspable: grasp.graspable,
    }
}

/// One detected fiber as a message; ends that cannot be mapped become NaN. Lengths are
/// scaled by the mapper's meters per pixel at the fiber's centre.
pub fn fiber_message(fiber: &detector::Fiber, mapper: &dyn PixelMapper) -> Fiber {
    let mut ends = [Point::NAN; 2];
    let mut ends_px = [Point::NAN; 2];
    for (i, px) in fiber.endpoints_px.iter().take(2).enumerate() {
        ends_px[i] = Point::new(px[0], px[1], 0.0);
        ends[i] = mapper.map(*px, "").unwrap_or(Point::NAN);
    }
    let end_count = fiber.endpoints_px.len().min(2) as u8;
    let center = match fiber.endpoints_px.as_slice() {
        [a, b, ..] => [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0],
        [a] => *a,
        [] => [
            fiber.bbox.x as f64 + fiber.bbox.width as f64 / 2.0,
            fiber.bbox.y as f64 + fiber.bbox.height as f64 / 2.0,
        ],
    };
    let scale = mapper.meters_per_pixel_at(center).unwrap_or(f64::NAN);
    let length_px = if fiber.skeleton_length > 0 {
        fiber.skeleton_length as f64
    } else {
        f64::NAN
    };
    // Area over length is the mean width of a ribbon; meaningless without a skeleton.
    let width_px = fiber.pixel_count as f64 / length_px;
    let measured = fiber.measurements.as_ref();
    let measure = |f: fn(&detector::FiberMeasurements) -> f64| measured.map_or(f64::NAN, f);
    let width_profile_px = measured.map_or_else(Vec::new, |m| m.width_profile_px.clone());
    Fiber {
        id: fiber.id,
        ends,
        ends_px,
        end_count,
        flags: fiber.flags.iter().fold(0, |acc, &f| acc | flag_bit(f)),
        length_px,
        length: length_px * scale,
        width_px,
        width: width_px * scale,
        pixel_count: u32::try_from(fiber.pixel_count).unwrap_or(u32::MAX),
        border_ends: fiber.border_ends.unwrap_or_default(),
        grasp_points: fiber
            .grasp_points
            .iter()
            .flatten()
            .map(|g| grasp_message(g, mapper))
            .collect(),
        contour_length_px: measure(|m| m.contour_length_px),
        contour_length: measure(|m| m.contour_length_px) * scale,
        end_to_end_px: measure(|m| m.end_to_end_px),
        end_to_end: measure(|m| m.end_to_end_px) * scale,
        mean_width_px: measure(|m| m.mean_width_px),
        mean_width: measure(|m| m.mean_width_px) * scale,
        width_profile: width_profile_px.iter().map(|w| w * scale).collect(),
        width_profile_px,
        curl_index: measure(|m| m.curl_index),
        kink_count: measured.map_or(-1, |m| i32::try_from(m.kinks).unwrap_or(i32::MAX)),
    }
}

/// The message for one processed image. `source` is the image's header.
pub fn endpoints_message(
    detection: &Detection,
    source: &Header,
    mapper: &dyn PixelMapper,
    processing_time: std::time::Duration,
    counters: FrameCounters,
) -> FiberEndpoints {
    FiberEndpoints {
        header: Header {
            stamp: source.stamp,
            frame_id: mapper.output_frame().to_string(),
        },
        image_frame_id: source.frame_id.clone(),
        image_width: u32::try_from(detection.width).unwrap_or(u32::MAX),
        image_height: u32::try_from(detection.height).unwrap_or(u32::MAX),
        table_position: mapper.table_position(),
        calibration_name: mapper.calibration_name().to_string(),
        threshold: detection.threshold,
        fibers: detection
            .fibers
            .iter()
            .map(|f| fiber_message(f, mapper))
            .collect(),
        processing_time: Duration::from(processing_time),
        frames_received: counters.received,
        frames_dropped: counters.dropped,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::BoundingBox;
    use crate::interfaces::Time;

    fn detected(endpoints: Vec<[f64; 2]>, flags: Vec<FiberFlag>) -> detector::Fiber {
        detector::Fiber {
            id: 3,
            endpoints_px: endpoints,
            candidates_px: vec![],
            pixel_count: 40,
            major_axis_length: 20.0,
            skeleton_length: 20,
            bbox: BoundingBox {
                x: 10,
                y: 10,
                width: 20,
                height: 3,
            },
            flags,
            skeleton_px: vec![],
            ..detector::Fiber::default()
        }
    }

    #[test]
    fn scaled_pixels_refuses_bad_scales_and_frames() {
        assert!(ScaledPixels::new(0.0).is_err());
        assert!(ScaledPixels::new(f64::NAN).is_err());
        assert!(ScaledPixels::new(-1e-6).is_err());
        let m = ScaledPixels::new(0.5).unwrap();
        assert_eq!(
            m.map([100.0, 50.0], "").unwrap(),
            Point::new(50.0, 25.0, 0.0)
        );
        assert_eq!(
            m.map([1.0, 3.0], ScaledPixels::FRAME).unwrap(),
            Point::new(0.5, 1.5, 0.0)
        );
        assert!(matches!(
            m.map([1.0, 1.0], "gripper_1"),
            Err(MapError::UnknownFrame { .. })
        ));
        assert!(matches!(
            m.map([f64::NAN, 1.0], ""),
            Err(MapError::NotFinite { .. })
        ));
    }

    #[test]
    fn fiber_message_scales_ends_and_sizes() {
        let m = ScaledPixels::new(1e-6).unwrap();
        let f = fiber_message(
            &detected(
                vec![[10.0, 11.0], [29.0, 12.0]],
                vec![FiberFlag::TouchesBorder],
            ),
            &m,
        );
        assert_eq!(f.id, 3);
        assert_eq!(f.end_count, 2);
        assert_eq!(f.ends_px[1], Point::new(29.0, 12.0, 0.0));
        assert!((f.ends[1].x - 29e-6).abs() < 1e-18);
        assert_eq!(f.flags, Fiber::TOUCHES_BORDER);
        assert_eq!(f.length_px, 20.0);
        assert!((f.width_px - 2.0).abs() < 1e-12);
        assert!((f.width - 2e-6).abs() < 1e-18);
    }

    #[test]
    fn without_graph_results_the_graph_fields_say_unknown() {
        let m = ScaledPixels::new(1e-6).unwrap();
        let f = fiber_message(&detected(vec![[10.0, 11.0], [29.0, 12.0]], vec![]), &m);
        assert_eq!(f.border_ends, [false, false]);
        assert!(f.grasp_points.is_empty() && f.width_profile_px.is_empty());
        assert!(f.contour_length_px.is_nan() && f.contour_length.is_nan());
        assert!(f.curl_index.is_nan() && f.mean_width.is_nan());
        assert_eq!(f.kink_count, -1);
    }

    #[test]
    fn graph_results_are_scaled_and_grasp_points_mapped() {
        let mut d = detected(
            vec![[0.0, 11.0], [29.0, 12.0]],
            vec![FiberFlag::BorderEnd, FiberFlag::TouchesBorder],
        );
        d.border_ends = Some([true, false]);
        let grasp = |x: f64, dir: [f64; 2], graspable: bool| detector::GraspPoint {
            position_px: [x, 11.5],
            direction: dir,
            graspable,
        };
        d.grasp_points = Some([
            grasp(8.0, [-1.0, 0.0], false),
            grasp(21.0, [0.6, 0.8], true),
        ]);
        d.measurements = Some(detector::FiberMeasurements {
            contour_length_px: 30.0,
            end_to_end_px: 29.0,
            mean_width_px: 2.5,
            width_profile_px: vec![2.0, 3.0],
            curl_index: 30.0 / 29.0 - 1.0,
            kinks: 1,
        });
        let m = ScaledPixels::new(2e-6).unwrap();
        let f = fiber_message(&d, &m);
        assert_eq!(f.flags, Fiber::BORDER_END | Fiber::TOUCHES_BORDER);
        assert_eq!(f.border_ends, [true, false]);
        assert_eq!(f.grasp_points.len(), 2);
        let g = &f.grasp_points[1];
        assert_eq!(g.position_px, Point::new(21.0, 11.5, 0.0));
        assert!((g.position.x - 42e-6).abs() < 1e-18 && (g.position.y - 23e-6).abs() < 1e-18);
        // A uniform scale keeps directions; they stay unit vectors, not scaled.
        assert!((g.direction.x - 0.6).abs() < 1e-12 && (g.direction.y - 0.8).abs() < 1e-12);
        assert_eq!(g.direction_px, Vector3::new(0.6, 0.8, 0.0));
        assert!(g.graspable && !f.grasp_points[0].graspable);
        assert_eq!(f.contour_length_px, 30.0);
        assert!((f.contour_length - 60e-6).abs() < 1e-18);
        assert!((f.end_to_end - 58e-6).abs() < 1e-18);
        assert!((f.mean_width - 5e-6).abs() < 1e-18);
        assert_eq!(f.width_profile_px, vec![2.0, 3.0]);
        assert_eq!(f.width_profile.len(), 2);
        assert!((f.width_profile[1] - 6e-6).abs() < 1e-18);
        assert!((f.curl_index - 1.0 / 29.0).abs() < 1e-12);
        assert_eq!(f.kink_count, 1);
    }

    /// A mapper that stretches x by 2 and swaps the axes: directions follow the local
    /// stretch and are normalised again.
    struct Anisotropic;
    impl PixelMapper for Anisotropic {
        fn output_frame(&self) -> &str {
            "stage"
        }
        fn frames(&self) -> Vec<String> {
            vec!["stage".into()]
        }
        fn map(&self, px: [f64; 2], _: &str) -> Result<Point, MapError> {
            Ok(Point::new(px[1], 2.0 * px[0], 0.0))
        }
        fn meters_per_pixel_at(&self, _: [f64; 2]) -> Option<f64> {
            None
        }
        fn calibration_name(&self) -> &str {
            "a"
        }
        fn table_position(&self) -> Point {
            Point::default()
        }
    }

    #[test]
    fn directions_are_mapped_as_directions() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let v = map_direction(&Anisotropic, [100.0, 50.0], [s, s]);
        // (s, s) -> (s, 2s), normalised: (1, 2) / sqrt(5).
        assert!((v.x - 1.0 / 5f64.sqrt()).abs() < 1e-12, "{v:?}");
        assert!((v.y - 2.0 / 5f64.sqrt()).abs() < 1e-12, "{v:?}");
        assert!(map_direction(&Anisotropic, [f64::NAN, 0.0], [1.0, 0.0])
            .x
            .is_nan());
    }

    #[test]
    fn single_endpoint_leaves_nan_in_the_unused_slot() {
        let m = ScaledPixels::new(1e-6).unwrap();
        let f = fiber_message(
            &detected(vec![[5.0, 5.0]], vec![FiberFlag::SingleEndpoint]),
            &m,
        );
        assert_eq!(f.end_count, 1);
        assert!(f.ends_px[1].x.is_nan() && f.ends[1].y.is_nan());
        assert_eq!(f.flags, Fiber::SINGLE_ENDPOINT);
    }

    #[test]
    fn endpoints_message_copies_stamp_and_names_the_frame() {
        let m = ScaledPixels::new(1e-6).unwrap();
        let detection = Detection {
            width: 64,
            height: 48,
            threshold: 0.5,
            fibers_dark: true,
            fibers: vec![],
        };
        let source = Header {
            stamp: Time {
                sec: 12,
                nanosec: 34,
            },
            frame_id: "camera".into(),
        };
        let msg = endpoints_message(
            &detection,
            &source,
            &m,
            std::time::Duration::from_millis(1500),
            FrameCounters {
                received: 5,
                dropped: 1,
            },
        );
        assert_eq!(msg.header.stamp, source.stamp);
        assert_eq!(msg.header.frame_id, "camera_pixels_scaled");
        assert_eq!(msg.image_frame_id, "camera");
        assert_eq!((msg.image_width, msg.image_height), (64, 48));
        assert!(msg.fibers.is_empty());
        assert_eq!(msg.processing_time.sec, 1);
        assert_eq!(msg.processing_time.nanosec, 500_000_000);
        assert_eq!((msg.frames_received, msg.frames_dropped), (5, 1));
    }
}
