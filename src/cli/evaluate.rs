//! `fiber-ends evaluate`: runs the detector on synthetic images and scores its ends.

use std::path::PathBuf;

use clap::Args;
use serde::Serialize;

use super::settings::DetectorArgs;
use crate::detector::{detect, Detection, DetectorConfig};
use crate::synth::dataset::list_dir;
use crate::synth::score::{
    by_scenario, markdown_table, score_image, FlagCounts, ImageScore, ScenarioScore,
};
use crate::synth::truth::ImageTruth;
use crate::synth::{generate, Scenario, SynthParams};

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// Scenario name, or `all`. With --data, any scenario name the ground truth files use.
    #[arg(long, default_value = "all")]
    pub scenario: String,
    /// Images per scenario generated on the fly (ignored with --data).
    #[arg(long, default_value_t = 20)]
    pub n: u32,
    /// Seed of the generated images (ignored with --data).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Read images and ground truth written by `fiber-ends synth` from this
    /// directory instead of generating them.
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Width of generated images.
    #[arg(long, default_value_t = 1600)]
    pub width: usize,
    /// Height of generated images.
    #[arg(long, default_value_t = 1200)]
    pub height: usize,
    /// Print JSON instead of a markdown table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub detector: DetectorArgs,
}

#[derive(Serialize)]
struct Report<'a> {
    source: String,
    config: &'a DetectorConfig,
    scenarios: Vec<ScenarioScore>,
    flags: FlagCounts,
}

/// The ends a detection reports, fiber by fiber, as the scorer takes them.
pub fn detected_ends(detection: &Detection) -> Vec<Vec<[f64; 2]>> {
    detection
        .fibers
        .iter()
        .map(|f| f.endpoints_px.clone())
        .collect()
}

/// `config` with the image's scale, as a calibrated cell knows it (the micrometer settings of
/// the graph method need it).
fn calibrated(config: &DetectorConfig, truth: &ImageTruth) -> DetectorConfig {
    DetectorConfig {
        meters_per_pixel: Some(truth.um_per_px * 1e-6).filter(|s| s.is_finite() && *s > 0.0),
        ..config.clone()
    }
}

pub fn run(args: EvaluateArgs) -> Result<(), String> {
    let config = args.detector.resolve()?;
    let mut scored: Vec<(String, ImageScore)> = Vec::new();
    let mut failures = 0usize;
    let mut flags = FlagCounts::default();
    let source = if let Some(dir) = &args.data {
        // Images from elsewhere may name scenarios of their own.
        let wanted = |name: &str| args.scenario == "all" || args.scenario == name;
        for entry in list_dir(dir).map_err(|e| e.to_string())? {
            match entry.load() {
                Ok((image, truth)) => {
                    if wanted(&truth.scenario) {
                        let detection = detect(&image, &calibrated(&config, &truth));
                        let score = score_image(&truth, &detected_ends(&detection));
                        flags.add(&FlagCounts::of_image(&truth, &detection.fibers, &score));
                        scored.push((truth.scenario, score));
                    }
                }
                Err(err) => {
                    eprintln!("fiber-ends: {err}");
                    failures += 1;
                }
            }
        }
        format!("directory {}", dir.display())
    } else {
        let scenarios = Scenario::parse_list(&args.scenario).map_err(|e| e.to_string())?;
        let params = SynthParams {
            width: args.width,
            height: args.height,
            ..SynthParams::default()
        };
        params.validate().map_err(|e| e.to_string())?;
        for &scenario in &scenarios {
            for index in 0..args.n {
                let made =
                    generate(scenario, args.seed, index, &params).map_err(|e| e.to_string())?;
                let detection = detect(&made.image, &calibrated(&config, &made.truth));
                let score = score_image(&made.truth, &detected_ends(&detection));
                flags.add(&FlagCounts::of_image(
                    &made.truth,
                    &detection.fibers,
                    &score,
                ));
                scored.push((made.truth.scenario, score));
            }
        }
        format!(
            "generated, seed {}, {} images per scenario, {}x{}",
            args.seed, args.n, args.width, args.height
        )
    };
    let totals = by_scenario(scored.iter().map(|(n, s)| (n.as_str(), s.clone())));
    if args.json {
        let report = Report {
            source,
            config: &config,
            scenarios: totals,
            flags,
        };
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        println!("{text}");
    } else {
        println!("Source: {source}\n");
        print!("{}", markdown_table(&totals));
        println!("\nFlags over all scenarios (entangled: graph method only):\n");
        print!("{}", flags.markdown());
    }
    match failures {
        0 => Ok(()),
        n => Err(format!("{n} images could not be read")),
    }
}
