//! The debug overlay: a detection drawn over its gray image (skeleton green,
//! endpoint candidates yellow, chosen ends red). Pure; the CLI and the node's
//! `debug_image` topic share it.

use crate::detector::{Detection, GrayImage};

pub const SKELETON: [u8; 3] = [0, 220, 0];
pub const CANDIDATE: [u8; 3] = [255, 220, 0];
pub const END: [u8; 3] = [255, 0, 0];

/// Radius of the disc marking a chosen end, pixels.
const END_RADIUS: i64 = 4;

fn put(out: &mut image::RgbImage, x: i64, y: i64, color: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < out.width() && (y as u32) < out.height() {
        out.put_pixel(x as u32, y as u32, image::Rgb(color));
    }
}

/// Draws `detection` over `image` (16-bit images are shown by their high byte).
///
/// ```
/// use fiber_ends::detector::{Detection, GrayImage};
/// let img = GrayImage::from_u8(4, 3, vec![9; 12]).unwrap();
/// let none = Detection { width: 4, height: 3, threshold: 0.5, fibers_dark: true, fibers: vec![] };
/// let rgb = fiber_ends::overlay::draw(&none, &img);
/// assert_eq!(rgb.get_pixel(1, 1).0, [9, 9, 9]);
/// ```
pub fn draw(detection: &Detection, image: &GrayImage) -> image::RgbImage {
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
        for &[x, y] in &fiber.endpoints_px {
            let (cx, cy) = (x.round() as i64, y.round() as i64);
            for dy in -END_RADIUS..=END_RADIUS {
                for dx in -END_RADIUS..=END_RADIUS {
                    if dx * dx + dy * dy <= END_RADIUS * END_RADIUS {
                        put(&mut out, cx + dx, cy + dy, END);
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::{BoundingBox, Fiber};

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
        let rgb = draw(&det, &img);
        assert_eq!(rgb.get_pixel(19, 9).0, [0x80; 3]);
        assert_eq!(rgb.get_pixel(15, 5).0, SKELETON);
        assert_eq!(rgb.get_pixel(10, 5).0, CANDIDATE); // candidates over the skeleton
        assert_eq!(rgb.get_pixel(0, 0).0, END); // an end at the corner is clipped, not a panic
        assert_eq!(rgb.get_pixel(4, 0).0, END);
        assert_eq!(rgb.get_pixel(4, 4).0, [0x80; 3]);
    }
}
