//! The whole method of the paper, stage after stage (sections 3.1 to 3.5).

use super::{Detection, DetectorConfig, GrayImage, Method};

/// Finds the fibers in `image` and the two ends of each.
pub fn detect(image: &GrayImage, config: &DetectorConfig) -> Detection {
    if config.method == Method::Graph {
        return super::graph::detect::detect_graph(image, config);
    }
    let _ = (image, config);
    unimplemented!("the stages are being written; see the stage modules")
}
