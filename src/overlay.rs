//! The debug overlay: a detection drawn over its gray image (skeleton green, endpoint
//! candidates yellow, chosen ends red discs, ends cut by the image border magenta squares,
//! grasp points with their clearance circle green when graspable, red when not). Pure; the CLI
//! and the node's `debug_image` topic share it.

use crate::detector::{Detection, GrayImage};

pub const SKELETON: [u8; 3] = [0, 220, 0];
pub const CANDIDATE: [u8; 3] = [255, 220, 0];
pub const END: [u8; 3] = [255, 0, 0];
/// An end on the image border: where the fiber is cut, not a fiber end.
pub const BORDER_END: [u8; 3] = [255, 0, 255];
pub const GRASPABLE: [u8; 3] = [0, 255, 0];
pub const NOT_GRASPABLE: [u8; 3] = [255, 60, 60];

/// Radius of the disc marking a chosen end, pixels.
const END_RADIUS: i64 = 4;
/// Half side of the square marking a border end, pixels.
const BORDER_END_HALF: i64 = 5;
/// Radius of the dot at a grasp point, pixels.
const GRASP_DOT_RADIUS: i64 = 2;

fn put(out: &mut image::RgbImage, x: i64, y: i64, color: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < out.width() && (y as u32) < out.height() {
        out.put_pixel(x as u32, y as u32, image::Rgb(color));
    }
}

fn disc(out: &mut image::RgbImage, [x, y]: [f64; 2], radius: i64, color: [u8; 3]) {
    let (cx, cy) = (x.round() as i64, y.round() as i64);
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            if dx * dx + dy * dy <= radius * radius {
                put(out, cx + dx, cy + dy, color);
            }
        }
    }
}

/// The outline of a circle: pixels whose centre lies within half a pixel of it.
fn circle(out: &mut image::RgbImage, [x, y]: [f64; 2], radius: f64, color: [u8; 3]) {
    if !(radius.is_finite() && radius > 0.0 && x.is_finite() && y.is_finite()) {
        return;
    }
    let reach = radius.ceil() as i64 + 1;
    let (cx, cy) = (x.round() as i64, y.round() as i64);
    for py in cy - reach..=cy + reach {
        for px in cx - reach..=cx + reach {
            let d = ((px as f64 - x).powi(2) + (py as f64 - y).powi(2)).sqrt();
            if (d - radius).abs() <= 0.5 {
                put(out, px, py, color);
            }
        }
    }
}

fn square_outline(out: &mut image::RgbImage, [x, y]: [f64; 2], half: i64, color: [u8; 3]) {
    let (cx, cy) = (x.round() as i64, y.round() as i64);
    for d in -half..=half {
        put(out, cx + d, cy - half, color);
        put(out, cx + d, cy + half, color);
        put(out, cx - half, cy + d, color);
        put(out, cx + half, cy + d, color);
    }
}

/// Draws `detection` over `image` (16-bit images are shown by their high byte);
/// `clearance_radius_px` is the radius of the clearance circle drawn around each grasp point
/// (the detector's setting in pixels, `GraphParams::in_pixels`).
///
/// ```
/// use fiber_ends::detector::{Detection, GrayImage};
/// let img = GrayImage::from_u8(4, 3, vec![9; 12]).unwrap();
/// let none = Detection { width: 4, height: 3, threshold: 0.5, fibers_dark: true, fibers: vec![] };
/// let rgb = fiber_ends::overlay::draw(&none, &img, 12.0);
/// assert_eq!(rgb.get_pixel(1, 1).0, [9, 9, 9]);
/// ```
pub fn draw(detection: &Detection, image: &GrayImage, clearance_radius_px: f64) -> image::RgbImage {
    let (w, h) = (image.width() as u32, image.height() as u32);
    let gray: Vec<u8> = match image {
        GrayImage::U8 { pixels, .. } => pixels.clone(),
        GrayImage::U16 { pixels, .. } => pixels.iter().map(|&p| (p >> 8) as u8).collect(),
    };
    let mut out = image::RgbImage::from_fn(w, h, |x, y| {
        let g = gray[(y * w + x) as usize];
        image::Rgb([g, g, g])
    });
    for fiber in &detection.fibers {
        for &[x, y] in &fiber.skeleton_px {
            put(&mut out, x as i64, y as i64, SKELETON);
        }
        for &[x, y] in &fiber.candidates_px {
            let (x, y) = (x as i64, y as i64);
            for d in -2..=2 {
                put(&mut out, x + d, y, CANDIDATE);
                put(&mut out, x, y + d, CANDIDATE);
            }
        }
        for grasp in fiber.grasp_points.iter().flatten() {
            let color = if grasp.graspable {
                GRASPABLE
            } else {
                NOT_GRASPABLE
            };
            circle(&mut out, grasp.position_px, clearance_radius_px, color);
            disc(&mut out, grasp.position_px, GRASP_DOT_RADIUS, color);
        }
        let border_ends = fiber.border_ends.unwrap_or_default();
        for (i, &end) in fiber.endpoints_px.iter().enumerate() {
            if border_ends.get(i).copied().unwrap_or(false) {
                square_outline(&mut out, end, BORDER_END_HALF, BORDER_END);
            } else {
                disc(&mut out, end, END_RADIUS, END);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::{BoundingBox, Fiber, GraspPoint};

    #[test]
    fn layers_are_drawn_in_order_and_clipped() {
        let img = GrayImage::from_u16(20, 10, vec![0x8000; 200]).unwrap();
        let fiber = Fiber {
            id: 0,
            endpoints_px: vec![[0.0, 0.0]],
            candidates_px: vec![[10, 5]],
            pixel_count: 3,
            major_axis_length: 3.0,
            skeleton_length: 3,
            bbox: BoundingBox {
                x: 9,
                y: 5,
                width: 3,
                height: 1,
            },
            flags: vec![],
            skeleton_px: vec![[9, 5], [10, 5], [11, 5], [15, 5]],
            ..Fiber::default()
        };
        let det = Detection {
            width: 20,
            height: 10,
            threshold: 0.5,
            fibers_dark: true,
            fibers: vec![fiber],
        };
        let rgb = draw(&det, &img, 5.0);
        assert_eq!(rgb.get_pixel(19, 9).0, [0x80; 3]);
        assert_eq!(rgb.get_pixel(15, 5).0, SKELETON);
        assert_eq!(rgb.get_pixel(10, 5).0, CANDIDATE); // candidates over the skeleton
        assert_eq!(rgb.get_pixel(0, 0).0, END); // an end at the corner is clipped, not a panic
        assert_eq!(rgb.get_pixel(4, 0).0, END);
        assert_eq!(rgb.get_pixel(4, 4).0, [0x80; 3]);
    }

    #[test]
    fn grasp_points_show_their_clearance_and_border_ends_are_squares() {
        let img = GrayImage::from_u8(60, 40, vec![200; 2400]).unwrap();
        let grasp = |x: f64, graspable: bool| GraspPoint {
            position_px: [x, 20.0],
            direction: [1.0, 0.0],
            graspable,
        };
        let fiber = Fiber {
            endpoints_px: vec![[0.0, 20.0], [55.0, 20.0]],
            border_ends: Some([true, false]),
            grasp_points: Some([grasp(12.0, false), grasp(43.0, true)]),
            ..Fiber::default()
        };
        let det = Detection {
            width: 60,
            height: 40,
            threshold: 0.5,
            fibers_dark: true,
            fibers: vec![fiber],
        };
        let rgb = draw(&det, &img, 8.0);
        // Clearance circles of radius 8 around each grasp point, in the grasp point's colour.
        assert_eq!(rgb.get_pixel(43, 12).0, GRASPABLE);
        assert_eq!(rgb.get_pixel(35, 20).0, GRASPABLE);
        assert_eq!(rgb.get_pixel(12, 28).0, NOT_GRASPABLE);
        assert_eq!(rgb.get_pixel(43, 20).0, GRASPABLE); // the dot at the point
                                                        // Inside the circle, off the dot: untouched.
        assert_eq!(rgb.get_pixel(43, 16).0, [200; 3]);
        // The real end is a red disc (drawn last, over the circle); the border end a magenta
        // square outline, hollow.
        assert_eq!(rgb.get_pixel(55, 20).0, END);
        assert_eq!(rgb.get_pixel(5, 17).0, BORDER_END);
        assert_eq!(rgb.get_pixel(0, 15).0, BORDER_END);
        assert_ne!(rgb.get_pixel(0, 20).0, END);
    }
}
