//! Detector settings for the commands: a config file, then the flags people change most.

use std::path::{Path, PathBuf};

use crate::detector::{DetectorConfig, Method, Polarity};

/// `--config` and the flags that override it; flattened into every command that runs the detector.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct DetectorArgs {
    /// Detector settings, YAML or JSON (the `DetectorConfig` fields; missing ones take their defaults).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Background median window in pixels (the paper used 50 for wet images); 0 = off.
    #[arg(long, value_name = "N")]
    pub median: Option<usize>,
    /// Whether fibers are darker or lighter than the background.
    #[arg(long, value_enum)]
    pub polarity: Option<PolarityArg>,
    /// How the two ends are chosen among the skeleton's endpoints.
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum PolarityArg {
    Auto,
    Dark,
    Light,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum MethodArg {
    Paper,
    Graph,
}

impl DetectorArgs {
    /// The file's settings (or the defaults) with the flags applied, validated.
    pub fn resolve(&self) -> Result<DetectorConfig, String> {
        let mut config = match &self.config {
            Some(path) => load_config(path)?,
            None => DetectorConfig::default(),
        };
        if let Some(median) = self.median {
            config.median_window = median;
        }
        if let Some(polarity) = self.polarity {
            config.polarity = match polarity {
                PolarityArg::Auto => Polarity::Auto,
                PolarityArg::Dark => Polarity::Dark,
                PolarityArg::Light => Polarity::Light,
            };
        }
        if let Some(method) = self.method {
            config.method = match method {
                MethodArg::Paper => Method::Paper,
                MethodArg::Graph => Method::Graph,
            };
        }
        config.validate().map_err(|e| e.to_string())?;
        Ok(config)
    }
}

/// Reads a `DetectorConfig` from YAML (JSON is valid YAML too).
pub fn load_config(path: &Path) -> Result<DetectorConfig, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read config: {e}", path.display()))?;
    if text.trim().is_empty() {
        return Ok(DetectorConfig::default());
    }
    serde_norway::from_str(&text).map_err(|e| format!("{}: invalid config: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> tempfile::NamedTempFile {
        let file = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(file.path(), text).unwrap();
        file
    }

    #[test]
    fn flags_override_the_file() {
        let file = write("median_window: 31\npolarity: light\n");
        let args = DetectorArgs {
            config: Some(file.path().into()),
            median: Some(51),
            ..DetectorArgs::default()
        };
        let config = args.resolve().unwrap();
        assert_eq!(config.median_window, 51);
        assert_eq!(config.polarity, Polarity::Light);
    }

    #[test]
    fn json_files_are_read_too() {
        let file = write(r#"{"min_major_axis_ratio": 0.5}"#);
        assert_eq!(load_config(file.path()).unwrap().min_major_axis_ratio, 0.5);
    }

    #[test]
    fn unknown_fields_and_bad_values_are_refused_with_the_file_name() {
        let file = write("median_windw: 31\n");
        let err = load_config(file.path()).unwrap_err();
        assert!(err.contains("median_windw"), "{err}");
        assert!(err.contains(&file.path().display().to_string()), "{err}");

        let file = write("min_major_axis_ratio: 7\n");
        let args = DetectorArgs {
            config: Some(file.path().into()),
            ..DetectorArgs::default()
        };
        assert!(args.resolve().unwrap_err().contains("min_major_axis_ratio"));
    }
}
