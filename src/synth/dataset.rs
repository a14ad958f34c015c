//! Synthetic sets on disk: one PNG plus one ground-truth JSON per image.

use std::fs;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};

use super::truth::ImageTruth;
use super::RgbImage;
use crate::detector::GrayImage;
use crate::interfaces::image_convert::dynamic_to_gray;

/// Why a synthetic set could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot decode image: {source}")]
    Image {
        path: PathBuf,
        source: image::ImageError,
    },
    #[error("{path}: invalid ground truth: {source}")]
    Truth {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error(
        "{path}: image is {actual_w}x{actual_h} but its ground truth says {truth_w}x{truth_h}"
    )]
    SizeMismatch {
        path: PathBuf,
        actual_w: usize,
        actual_h: usize,
        truth_w: usize,
        truth_h: usize,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn encoder(path: &Path) -> Result<PngEncoder<BufWriter<fs::File>>, DatasetError> {
    let file = fs::File::create(path).map_err(io_err(path))?;
    Ok(PngEncoder::new_with_quality(
        BufWriter::new(file),
        CompressionType::Best,
        FilterType::Adaptive,
    ))
}

fn encode_err(path: &Path) -> impl FnOnce(image::ImageError) -> DatasetError + '_ {
    move |source| DatasetError::Image {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes an 8-bit or 16-bit grayscale PNG.
pub fn save_gray_png(path: &Path, image: &GrayImage) -> Result<(), DatasetError> {
    let (w, h) = (image.width() as u32, image.height() as u32);
    match image {
        GrayImage::U8 { pixels, .. } => encoder(path)?
            .write_image(pixels, w, h, ExtendedColorType::L8)
            .map_err(encode_err(path)),
        GrayImage::U16 { pixels, .. } => {
            let bytes: Vec<u8> = pixels.iter().flat_map(|v| v.to_ne_bytes()).collect();
            encoder(path)?
                .write_image(&bytes, w, h, ExtendedColorType::L16)
                .map_err(encode_err(path))
        }
    }
}

/// Writes an 8-bit RGB PNG.
pub fn save_rgb_png(path: &Path, image: &RgbImage) -> Result<(), DatasetError> {
    encoder(path)?
        .write_image(
            &image.pixels,
            image.width as u32,
            image.height as u32,
            ExtendedColorType::Rgb8,
        )
        .map_err(encode_err(path))
}

/// Writes ground truth as JSON: one line per fiber, so files stay small and diffable.
pub fn save_truth(path: &Path, truth: &ImageTruth) -> Result<(), DatasetError> {
    let text = truth_to_json(truth).map_err(|source| DatasetError::Truth {
        path: path.to_path_buf(),
        source,
    })?;
    fs::write(path, text).map_err(io_err(path))
}

/// Ground truth as JSON text with the image fields and each fiber and
/// debris item on a line of its own.
pub fn truth_to_json(truth: &ImageTruth) -> Result<String, serde_json::Error> {
    let value = serde_json::to_value(truth)?;
    let mut out = String::from("{\n");
    let serde_json::Value::Object(map) = value else {
        return Ok(serde_json::to_string(truth)? + "\n");
    };
    let count = map.len();
    for (i, (key, item)) in map.iter().enumerate() {
        out.push_str(&format!("  {}: ", serde_json::to_string(key)?));
        match item {
            serde_json::Value::Array(list) if !list.is_empty() => {
                out.push_str("[\n");
                for (j, element) in list.iter().enumerate() {
                    let sep = if j + 1 < list.len() { "," } else { "" };
                    out.push_str(&format!("    {}{sep}\n", serde_json::to_string(element)?));
                }
                out.push_str("  ]");
            }
            other => out.push_str(&serde_json::to_string(other)?),
        }
        out.push_str(if i + 1 < count { ",\n" } else { "\n" });
    }
    out.push_str("}\n");
    Ok(out)
}

/// Reads an image file as the detector's input, converted as `detect` converts it.
pub fn load_gray(path: &Path) -> Result<GrayImage, DatasetError> {
    let decoded = image::ImageReader::open(path)
        .map_err(io_err(path))?
        .with_guessed_format()
        .map_err(io_err(path))?
        .decode()
        .map_err(encode_err(path))?;
    Ok(dynamic_to_gray(decoded))
}

/// Reads a ground-truth JSON file.
pub fn load_truth(path: &Path) -> Result<ImageTruth, DatasetError> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    serde_json::from_str(&text).map_err(|source| DatasetError::Truth {
        path: path.to_path_buf(),
        source,
    })
}

/// One image of a set on disk.
#[derive(Clone, Debug)]
pub struct Entry {
    pub image_path: PathBuf,
    pub truth_path: PathBuf,
}

impl Entry {
    /// Loads the image and its truth, checking they describe the same size.
    pub fn load(&self) -> Result<(GrayImage, ImageTruth), DatasetError> {
        let truth = load_truth(&self.truth_path)?;
        let image = load_gray(&self.image_path)?;
        if image.width() != truth.width || image.height() != truth.height {
            return Err(DatasetError::SizeMismatch {
                path: self.image_path.clone(),
                actual_w: image.width(),
                actual_h: image.height(),
                truth_w: truth.width,
                truth_h: truth.height,
            });
        }
        Ok((image, truth))
    }
}

/// Every `NAME.json` in `dir` that has a `NAME.png` beside it, sorted by name.
pub fn list_dir(dir: &Path) -> Result<Vec<Entry>, DatasetError> {
    let mut entries = Vec::new();
    for item in fs::read_dir(dir).map_err(io_err(dir))? {
        let path = item.map_err(io_err(dir))?.path();
        if path.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        let image_path = path.with_extension("png");
        if image_path.is_file() {
            entries.push(Entry {
                image_path,
                truth_path: path,
            });
        }
    }
    entries.sort_by(|a, b| a.truth_path.cmp(&b.truth_path));
    Ok(entries)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{generate, Scenario, SynthParams};

    #[test]
    fn images_and_truth_round_trip_through_files() {
        let dir = tempfile::tempdir().unwrap();
        for bit_depth in [8, 16] {
            let params = SynthParams {
                width: 160,
                height: 120,
                bit_depth,
                ..SynthParams::default()
            };
            let made = generate(Scenario::LowContrast, 3, 1, &params).unwrap();
            let png = dir.path().join(format!("x{bit_depth}.png"));
            let json = dir.path().join(format!("x{bit_depth}.json"));
            save_gray_png(&png, &made.image).unwrap();
            save_truth(&json, &made.truth).unwrap();
            let entries = list_dir(dir.path()).unwrap();
            let entry = entries.iter().find(|e| e.image_path == png).unwrap();
            let (image, truth) = entry.load().unwrap();
            assert_eq!(image, made.image);
            assert_eq!(truth, made.truth);
        }
    }

    #[test]
    fn broken_files_give_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("bad.png");
        let json = dir.path().join("bad.json");
        fs::write(&png, b"not a png").unwrap();
        fs::write(&json, b"{\"scenario\": 3}").unwrap();
        let err = load_gray(&png).unwrap_err().to_string();
        assert!(err.contains("bad.png"), "{err}");
        let err = load_truth(&json).unwrap_err().to_string();
        assert!(err.contains("bad.json"), "{err}");
        assert!(load_gray(&dir.path().join("missing.png")).is_err());
    }
}
