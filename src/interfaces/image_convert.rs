//! `sensor_msgs/Image` and `sensor_msgs/CompressedImage` to the detector's
//! [`GrayImage`], with every size and layout checked before anything is allocated.
//!
//! Colour is reduced to gray with the ITU-R BT.601 luma weights
//! `Y = 0.299 R + 0.587 G + 0.114 B` (what MATLAB's `rgb2gray`, used by the
//! paper, and OpenCV's `cvtColor` use), in OpenCV's 14-bit fixed point so the
//! result is bit-identical to `cv2.cvtColor(..., COLOR_RGB2GRAY)`. Alpha is ignored.
//!
//! ```
//! use fiber_ends::interfaces::{image_convert::{image_to_gray, ConvertLimits}, Image};
//! use fiber_ends::detector::GrayImage;
//! let msg = Image {
//!     width: 2, height: 1, encoding: "rgb8".into(), step: 6,
//!     data: vec![255, 0, 0, 0, 0, 255], ..Default::default()
//! };
//! let gray = image_to_gray(&msg, &ConvertLimits::default()).unwrap();
//! assert_eq!(gray, GrayImage::from_u8(2, 1, vec![76, 29]).unwrap());
//! ```

use std::io::Cursor;

use crate::detector::GrayImage;

use super::standard::{CompressedImage, Image};

/// Bounds on what a message may ask us to allocate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvertLimits {
    /// Largest accepted `width * height`.
    pub max_pixels: u64,
}

impl ConvertLimits {
    /// 64 Mpixel: 30x the 1600x1200 camera, far below what would exhaust memory.
    pub const DEFAULT_MAX_PIXELS: u64 = 64 * 1024 * 1024;
}

impl Default for ConvertLimits {
    fn default() -> Self {
        ConvertLimits {
            max_pixels: Self::DEFAULT_MAX_PIXELS,
        }
    }
}

/// Why an image message cannot be converted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageConvertError {
    #[error("image is empty ({width}x{height})")]
    Empty { width: u64, height: u64 },
    #[error("image {width}x{height} exceeds the limit of {max_pixels} pixels")]
    TooLarge {
        width: u64,
        height: u64,
        max_pixels: u64,
    },
    #[error("unsupported encoding `{0}` (supported: mono8, mono16, rgb8, bgr8, rgba8, bgra8)")]
    UnsupportedEncoding(String),
    #[error("step {step} is shorter than a row of {width} pixels x {bytes_per_pixel} bytes")]
    StepTooSmall {
        step: u64,
        width: u64,
        bytes_per_pixel: u64,
    },
    #[error("step {step} x height {height} = {needed} bytes, but data has only {actual}")]
    DataTooShort {
        step: u64,
        height: u64,
        needed: u64,
        actual: u64,
    },
    #[error("unsupported compressed format `{0}` (supported: png, jpeg)")]
    UnsupportedFormat(String),
    #[error("cannot decode compressed image: {0}")]
    Decode(String),
}

/// Layout of one supported raw encoding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    Mono8,
    Mono16,
    /// Channel count and the byte offsets of R, G, B in a pixel.
    Color {
        channels: usize,
        r: usize,
        g: usize,
        b: usize,
    },
}

impl Layout {
    fn of(encoding: &str) -> Option<Layout> {
        Some(match encoding {
            "mono8" | "8UC1" => Layout::Mono8,
            "mono16" | "16UC1" => Layout::Mono16,
            "rgb8" => Layout::Color {
                channels: 3,
                r: 0,
                g: 1,
                b: 2,
            },
            "bgr8" => Layout::Color {
                channels: 3,
                r: 2,
                g: 1,
                b: 0,
            },
            "rgba8" => Layout::Color {
                channels: 4,
                r: 0,
                g: 1,
                b: 2,
            },
            "bgra8" => Layout::Color {
                channels: 4,
                r: 2,
                g: 1,
                b: 0,
            },
            _ => return None,
        })
    }

    fn bytes_per_pixel(self) -> usize {
        match self {
            Layout::Mono8 => 1,
            Layout::Mono16 => 2,
            Layout::Color { channels, .. } => channels,
        }
    }
}

/// BT.601 luma of an 8-bit RGB triple, rounded as OpenCV does.
#[inline]
pub fn luma_bt601(r: u8, g: u8, b: u8) -> u8 {
    const R: u32 = 4899; // round(0.299 * 2^14)
    const G: u32 = 9617; // round(0.587 * 2^14)
    const B: u32 = 1868; // round(0.114 * 2^14)
    ((u32::from(r) * R + u32::from(g) * G + u32::from(b) * B + (1 << 13)) >> 14) as u8
}

fn check_size(width: u64, height: u64, limits: &ConvertLimits) -> Result<(), ImageConvertError> {
    if width == 0 || height == 0 {
        return Err(ImageConvertError::Empty { width, height });
    }
    match width.checked_mul(height) {
        Some(n) if n <= limits.max_pixels => Ok(()),
        _ => Err(ImageConvertError::TooLarge {
            width,
            height,
            max_pixels: limits.max_pixels,
        }),
    }
}

/// Converts a raw image message to gray (8-bit, or 16-bit for mono16).
pub fn image_to_gray(msg: &Image, limits: &ConvertLimits) -> Result<GrayImage, ImageConvertError> {
    let (width, height, step) = (
        u64::from(msg.width),
        u64::from(msg.height),
        u64::from(msg.step),
    );
    check_size(width, height, limits)?;
    let layout = Layout::of(&msg.encoding)
        .ok_or_else(|| ImageConvertError::UnsupportedEncoding(msg.encoding.clone()))?;
    let bpp = layout.bytes_per_pixel() as u64;
    if step < width * bpp {
        return Err(ImageConvertError::StepTooSmall {
            step,
            width,
            bytes_per_pixel: bpp,
        });
    }
    let needed = step * height; // both < 2^32: no overflow in u64
    if needed > msg.data.len() as u64 {
        return Err(ImageConvertError::DataTooShort {
            step,
            height,
            needed,
            actual: msg.data.len() as u64,
        });
    }
    // All sizes are now known to fit in memory we already hold.
    let (w, h, step) = (width as usize, height as usize, step as usize);
    let rows = msg.data.chunks_exact(step).take(h);
    let gray = match layout {
        Layout::Mono8 => {
            let mut pixels = Vec::with_capacity(w * h);
            for row in rows {
                pixels.extend_from_slice(&row[..w]);
            }
            GrayImage::U8 {
                width: w,
                height: h,
                pixels,
            }
        }
        Layout::Mono16 => {
            let mut pixels = Vec::with_capacity(w * h);
            let big = msg.is_bigendian != 0;
            for row in rows {
                pixels.extend(row[..2 * w].chunks_exact(2).map(|s| {
                    if big {
                        u16::from_be_bytes([s[0], s[1]])
                    } else {
                        u16::from_le_bytes([s[0], s[1]])
                    }
                }));
            }
            GrayImage::U16 {
                width: w,
                height: h,
                pixels,
            }
        }
        Layout::Color { channels, r, g, b } => {
            let mut pixels = Vec::with_capacity(w * h);
            for row in rows {
                pixels.extend(
                    row[..channels * w]
                        .chunks_exact(channels)
                        .map(|p| luma_bt601(p[r], p[g], p[b])),
                );
            }
            GrayImage::U8 {
                width: w,
                height: h,
                pixels,
            }
        }
    };
    Ok(gray)
}

/// Reduces a decoded image to gray: 16-bit gray stays 16-bit, colour uses BT.601.
pub fn dynamic_to_gray(img: image::DynamicImage) -> GrayImage {
    use image::DynamicImage as D;
    let (w, h) = (img.width() as usize, img.height() as usize);
    match img {
        D::ImageLuma8(buf) => GrayImage::U8 {
            width: w,
            height: h,
            pixels: buf.into_raw(),
        },
        D::ImageLuma16(buf) => GrayImage::U16 {
            width: w,
            height: h,
            pixels: buf.into_raw(),
        },
        D::ImageLumaA8(_) | D::ImageLumaA16(_) => {
            let is16 = matches!(img, D::ImageLumaA16(_));
            if is16 {
                GrayImage::U16 {
                    width: w,
                    height: h,
                    pixels: img.to_luma16().into_raw(),
                }
            } else {
                GrayImage::U8 {
                    width: w,
                    height: h,
                    pixels: img.to_luma8().into_raw(),
                }
            }
        }
        other => {
            let rgb = other.to_rgb8();
            GrayImage::U8 {
                width: w,
                height: h,
                pixels: rgb
                    .pixels()
                    .map(|p| luma_bt601(p.0[0], p.0[1], p.0[2]))
                    .collect(),
            }
        }
    }
}

/// Decodes a png or jpeg `CompressedImage` to gray. The format is taken from the
/// data itself (the `format` string varies between publishers), and must be png or jpeg.
pub fn compressed_to_gray(
    msg: &CompressedImage,
    limits: &ConvertLimits,
) -> Result<GrayImage, ImageConvertError> {
    let format = image::guess_format(&msg.data)
        .map_err(|_| ImageConvertError::UnsupportedFormat(msg.format.clone()))?;
    if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
        return Err(ImageConvertError::UnsupportedFormat(format!(
            "{} ({format:?} data)",
            msg.format
        )));
    }
    let mut reader = image::ImageReader::with_format(Cursor::new(&msg.data), format);
    // The header's size is checked before any pixel buffer exists.
    let (width, height) = image::ImageReader::with_format(Cursor::new(&msg.data), format)
        .into_dimensions()
        .map_err(|e| ImageConvertError::Decode(e.to_string()))?;
    check_size(u64::from(width), u64::from(height), limits)?;
    let mut decode_limits = image::Limits::default();
    decode_limits.max_image_width = Some(width);
    decode_limits.max_image_height = Some(height);
    decode_limits.max_alloc = Some(limits.max_pixels.saturating_mul(8));
    reader.limits(decode_limits);
    let img = reader
        .decode()
        .map_err(|e| ImageConvertError::Decode(e.to_string()))?;
    Ok(dynamic_to_gray(img))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(width: u32, height: u32, encoding: &str, step: u32, data: Vec<u8>) -> Image {
        Image {
            width,
            height,
            encoding: encoding.into(),
            step,
            data,
            ..Default::default()
        }
    }

    fn limits() -> ConvertLimits {
        ConvertLimits::default()
    }

    #[test]
    fn mono8_with_row_padding_drops_the_padding() {
        let msg = raw(2, 2, "mono8", 3, vec![1, 2, 99, 3, 4, 99]);
        assert_eq!(
            image_to_gray(&msg, &limits()).unwrap(),
            GrayImage::from_u8(2, 2, vec![1, 2, 3, 4]).unwrap()
        );
    }

    #[test]
    fn mono16_honours_endianness() {
        let mut msg = raw(2, 1, "mono16", 4, vec![0x01, 0x02, 0xff, 0x00]);
        assert_eq!(
            image_to_gray(&msg, &limits()).unwrap(),
            GrayImage::from_u16(2, 1, vec![0x0201, 0x00ff]).unwrap()
        );
        msg.is_bigendian = 1;
        assert_eq!(
            image_to_gray(&msg, &limits()).unwrap(),
            GrayImage::from_u16(2, 1, vec![0x0102, 0xff00]).unwrap()
        );
    }

    #[test]
    fn colour_orders_give_the_same_gray() {
        // One pixel (R, G, B) = (200, 100, 50).
        let expected = luma_bt601(200, 100, 50);
        // 0.299*200 + 0.587*100 + 0.114*50 = 124.2
        assert_eq!(expected, 124);
        for (enc, px) in [
            ("rgb8", vec![200, 100, 50]),
            ("bgr8", vec![50, 100, 200]),
            ("rgba8", vec![200, 100, 50, 7]),
            ("bgra8", vec![50, 100, 200, 7]),
        ] {
            let step = px.len() as u32;
            let gray = image_to_gray(&raw(1, 1, enc, step, px), &limits()).unwrap();
            assert_eq!(
                gray,
                GrayImage::from_u8(1, 1, vec![expected]).unwrap(),
                "{enc}"
            );
        }
    }

    #[test]
    fn luma_extremes() {
        assert_eq!(luma_bt601(0, 0, 0), 0);
        assert_eq!(luma_bt601(255, 255, 255), 255);
    }

    #[test]
    fn bad_layouts_are_refused() {
        let e = image_to_gray(&raw(2, 2, "yuv422", 4, vec![0; 8]), &limits()).unwrap_err();
        assert_eq!(e, ImageConvertError::UnsupportedEncoding("yuv422".into()));
        let e = image_to_gray(&raw(4, 2, "rgb8", 11, vec![0; 24]), &limits()).unwrap_err();
        assert!(matches!(
            e,
            ImageConvertError::StepTooSmall { step: 11, .. }
        ));
        let e = image_to_gray(&raw(4, 3, "mono8", 4, vec![0; 11]), &limits()).unwrap_err();
        assert!(matches!(
            e,
            ImageConvertError::DataTooShort {
                needed: 12,
                actual: 11,
                ..
            }
        ));
        let e = image_to_gray(&raw(0, 0, "mono8", 0, vec![]), &limits()).unwrap_err();
        assert_eq!(
            e,
            ImageConvertError::Empty {
                width: 0,
                height: 0
            }
        );
    }

    #[test]
    fn absurd_sizes_are_refused_before_allocating() {
        // A declared 100000x100000 image with no data: the size check comes first.
        let e =
            image_to_gray(&raw(100_000, 100_000, "mono8", 100_000, vec![]), &limits()).unwrap_err();
        assert!(matches!(e, ImageConvertError::TooLarge { .. }));
        let tight = ConvertLimits { max_pixels: 3 };
        let e = image_to_gray(&raw(2, 2, "mono8", 2, vec![0; 4]), &tight).unwrap_err();
        assert!(matches!(
            e,
            ImageConvertError::TooLarge { max_pixels: 3, .. }
        ));
        // u32::MAX squared does not overflow the check.
        let e = image_to_gray(
            &raw(u32::MAX, u32::MAX, "mono8", u32::MAX, vec![]),
            &limits(),
        )
        .unwrap_err();
        assert!(matches!(e, ImageConvertError::TooLarge { .. }));
    }

    fn encode(img: image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        img.write_to(&mut out, format).unwrap();
        out.into_inner()
    }

    #[test]
    fn png_gray_and_colour_decode() {
        let gray = image::GrayImage::from_raw(3, 1, vec![0, 128, 255]).unwrap();
        let msg = CompressedImage {
            format: "png".into(),
            data: encode(gray.into(), image::ImageFormat::Png),
            ..Default::default()
        };
        assert_eq!(
            compressed_to_gray(&msg, &limits()).unwrap(),
            GrayImage::from_u8(3, 1, vec![0, 128, 255]).unwrap()
        );
        let rgb = image::RgbImage::from_raw(1, 1, vec![200, 100, 50]).unwrap();
        let msg = CompressedImage {
            format: "rgb8; png compressed rgb8".into(),
            data: encode(rgb.into(), image::ImageFormat::Png),
            ..Default::default()
        };
        assert_eq!(
            compressed_to_gray(&msg, &limits()).unwrap(),
            GrayImage::from_u8(1, 1, vec![124]).unwrap()
        );
    }

    #[test]
    fn png_16_bit_stays_16_bit() {
        let buf = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(2, 1, vec![1000u16, 60000])
            .unwrap();
        let msg = CompressedImage {
            format: "png".into(),
            data: encode(
                image::DynamicImage::ImageLuma16(buf),
                image::ImageFormat::Png,
            ),
            ..Default::default()
        };
        assert_eq!(
            compressed_to_gray(&msg, &limits()).unwrap(),
            GrayImage::from_u16(2, 1, vec![1000, 60000]).unwrap()
        );
    }

    #[test]
    fn jpeg_decodes_to_the_right_size() {
        let gray = image::GrayImage::from_pixel(16, 8, image::Luma([100]));
        let msg = CompressedImage {
            format: "jpeg".into(),
            data: encode(gray.into(), image::ImageFormat::Jpeg),
            ..Default::default()
        };
        let out = compressed_to_gray(&msg, &limits()).unwrap();
        assert_eq!((out.width(), out.height()), (16, 8));
        match out {
            GrayImage::U8 { pixels, .. } => assert!(pixels.iter().all(|&p| p.abs_diff(100) <= 2)),
            GrayImage::U16 { .. } => panic!("jpeg is 8-bit"),
        }
    }

    #[test]
    fn broken_and_foreign_compressed_data_are_errors() {
        let garbage = CompressedImage {
            format: "png".into(),
            data: b"not an image at all".to_vec(),
            ..Default::default()
        };
        assert!(matches!(
            compressed_to_gray(&garbage, &limits()),
            Err(ImageConvertError::UnsupportedFormat(_))
        ));
        let gray = image::GrayImage::from_pixel(4, 4, image::Luma([1]));
        let mut png = encode(gray.clone().into(), image::ImageFormat::Png);
        png.truncate(png.len() / 2);
        let truncated = CompressedImage {
            format: "png".into(),
            data: png,
            ..Default::default()
        };
        assert!(matches!(
            compressed_to_gray(&truncated, &limits()),
            Err(ImageConvertError::Decode(_))
        ));
        let bmp = CompressedImage {
            format: "bmp".into(),
            data: encode(gray.clone().into(), image::ImageFormat::Bmp),
            ..Default::default()
        };
        assert!(matches!(
            compressed_to_gray(&bmp, &limits()),
            Err(ImageConvertError::UnsupportedFormat(_))
        ));
        let png = encode(gray.into(), image::ImageFormat::Png);
        let big = CompressedImage {
            format: "png".into(),
            data: png,
            ..Default::default()
        };
        assert!(matches!(
            compressed_to_gray(&big, &ConvertLimits { max_pixels: 15 }),
            Err(ImageConvertError::TooLarge { .. })
        ));
    }
}
