//! The detector's input: an 8-bit or 16-bit grayscale image, row-major.

/// A grayscale image the detector can process.
///
/// Pixel centers are at integer coordinates, x to the right, y down.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum GrayImage {
    /// 8-bit samples, `width * height` of them.
    U8 {
        width: usize,
        height: usize,
        pixels: Vec<u8>,
    },
    /// 16-bit samples, `width * height` of them.
    U16 {
        width: usize,
        height: usize,
        pixels: Vec<u16>,
    },
}

/// Why a buffer cannot become a [`GrayImage`].
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ImageError {
    #[error("image is empty ({width}x{height})")]
    Empty { width: usize, height: usize },
    #[error("{width}x{height} needs {expected} samples, got {actual}")]
    WrongLength {
        width: usize,
        height: usize,
        expected: usize,
        actual: usize,
    },
}

fn check_len(width: usize, height: usize, actual: usize) -> Result<(), ImageError> {
    if width == 0 || height == 0 {
        return Err(ImageError::Empty { width, height });
    }
    let expected = width
        .checked_mul(height)
        .ok_or(ImageError::Empty { width, height })?;
    if expected != actual {
        return Err(ImageError::WrongLength {
            width,
            height,
            expected,
            actual,
        });
    }
    Ok(())
}

impl GrayImage {
    /// Wraps 8-bit samples, checking that their count matches the size.
    pub fn from_u8(width: usize, height: usize, pixels: Vec<u8>) -> Result<Self, ImageError> {
        check_len(width, height, pixels.len())?;
        Ok(GrayImage::U8 {
            width,
            height,
            pixels,
        })
    }

    /// Wraps 16-bit samples, checking that their count matches the size.
    pub fn from_u16(width: usize, height: usize, pixels: Vec<u16>) -> Result<Self, ImageError> {
        check_len(width, height, pixels.len())?;
        Ok(GrayImage::U16 {
            width,
            height,
            pixels,
        })
    }

    pub fn width(&self) -> usize {
        match self {
            GrayImage::U8 { width, .. } | GrayImage::U16 { width, .. } => *width,
        }
    }

    pub fn height(&self) -> usize {
        match self {
            GrayImage::U8 { height, .. } | GrayImage::U16 { height, .. } => *height,
        }
    }

    /// Whether the sample at `index` (row-major) is the largest the format holds: the sensor
    /// clipped it. `false` outside the image.
    pub fn is_saturated(&self, index: usize) -> bool {
        match self {
            GrayImage::U8 { pixels, .. } => pixels.get(index) == Some(&u8::MAX),
            GrayImage::U16 { pixels, .. } => pixels.get(index) == Some(&u16::MAX),
        }
    }

    /// The sample at `index` (row-major) scaled to [0, 1] (0 = black), as MATLAB's `im2double`
    /// does. Panics when `index` is outside the image.
    ///
    /// ```
    /// use fiber_ends::detector::GrayImage;
    /// let image = GrayImage::from_u16(2, 1, vec![0, 65535]).unwrap();
    /// assert_eq!((image.unit(0), image.unit(1)), (0.0, 1.0));
    /// ```
    pub fn unit(&self, index: usize) -> f64 {
        match self {
            GrayImage::U8 { pixels, .. } => f64::from(pixels[index]) / 255.0,
            GrayImage::U16 { pixels, .. } => f64::from(pixels[index]) / 65535.0,
        }
    }

    /// The samples scaled to [0, 1] (0 = black), as MATLAB's `im2double` does.
    pub fn to_unit_f32(&self) -> Vec<f32> {
        match self {
            GrayImage::U8 { pixels, .. } => pixels.iter().map(|&p| p as f32 / 255.0).collect(),
            GrayImage::U16 { pixels, .. } => pixels.iter().map(|&p| p as f32 / 65535.0).collect(),
        }
    }
}
