//! Every detector setting in one place, with the paper's values as defaults.

use serde::{Deserialize, Serialize};

/// Whether fibers are darker or lighter than the background.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// Fibers are whichever class is the minority after thresholding.
    #[default]
    Auto,
    /// Fibers are darker than the background (transmitted light, the paper's images).
    Dark,
    /// Fibers are lighter than the background.
    Light,
}

/// How the two ends of a fiber are chosen among its skeleton endpoints.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's rule: extreme endpoint candidates along the first principal axis.
    #[default]
    Paper,
}

/// Detector settings. Missing fields take the defaults documented on each.
///
/// ```
/// use fiber_ends::detector::DetectorConfig;
/// let cfg: DetectorConfig = serde_json::from_str(r#"{"median_window": 51}"#).unwrap();
/// assert_eq!(cfg.median_window, 51);
/// assert_eq!(cfg.min_major_axis_ratio, 0.3);
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Fiber polarity. Default `auto`.
    pub polarity: Polarity,
    /// Side of the square median window used to estimate the background
    /// (paper section 3.5 used 50). `0` turns background correction off
    /// (the default, as in the paper's dry images).
    pub median_window: usize,
    /// Components whose ellipse major axis is under this fraction of the
    /// largest one are dropped (paper section 3.1). Default `0.3`.
    pub min_major_axis_ratio: f64,
    /// Components with fewer pixels than this are dropped before the ratio
    /// rule, so a lone speck never sets the scale. Default `0` (the paper has no such rule).
    pub min_object_pixels: usize,
    /// End selection method. Default `paper`.
    pub method: Method,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            polarity: Polarity::Auto,
            median_window: 0,
            min_major_axis_ratio: 0.3,
            min_object_pixels: 0,
            method: Method::Paper,
        }
    }
}

/// A setting outside the range the detector can work with.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid detector setting `{field}`: {reason}")]
pub struct ConfigError {
    pub field: &'static str,
    pub reason: String,
}

impl DetectorConfig {
    /// Checks ranges; the node uses this to refuse a bad parameter and keep the old value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(0.0..=1.0).contains(&self.min_major_axis_ratio) {
            return Err(ConfigError {
                field: "min_major_axis_ratio",
                reason: format!("must be in [0, 1], got {}", self.min_major_axis_ratio),
            });
        }
        if self.median_window > 1001 {
            return Err(ConfigError {
                field: "median_window",
                reason: format!("must be at most 1001, got {}", self.median_window),
            });
        }
        Ok(())
    }
}
