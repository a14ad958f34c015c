//! The whole method of the paper, stage after stage (sections 3.1 to 3.5).

use super::{DetectorConfig, Detection, GrayImage};

/// Finds the fibers in `image` and the two ends of each.
pub fn detect(image: &GrayImage, config: &DetectorConfig) -> Detection {
    let _ = (image, config);
    unimplemented!("the stages are being written; see the stage modules")
}
