//! `fiber-ends evaluate`: runs the detector on synthetic images and scores its ends.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde::Serialize;

use super::CliError;
use crate::detector::{detect, Detection, DetectorConfig};
use crate::synth::dataset::list_dir;
use crate::synth::score::{by_scenario, markdown_table, score_image, ImageScore, ScenarioScore};
use crate::synth::{generate, Scenario, SynthParams};

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// Scenario name, or `all`.
    #[arg(long, default_value = "all")]
    pub scenario: String,
    /// Images per scenario generated on the fly (ignored with --data).
    #[arg(long, default_value_t = 20)]
    pub n: u32,
    /// Seed of the generated images (ignored with --data).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Detector settings, YAML or JSON.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Background median window, overriding the config (0 = off).
    #[arg(long)]
    pub median: Option<usize>,
    /// Read images and ground truth written by `fiber-ends synth` from this
    /// directory instead of generating them.
    #[arg(long)]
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
}

#[derive(Serialize)]
struct Report<'a> {
    source: String,
    config: &'a DetectorConfig,
    scenarios: Vec<ScenarioScore>,
}

/// The ends a detection reports, fiber by fiber, as the scorer takes them.
pub fn detected_ends(detection: &Detection) -> Vec<Vec<[f64; 2]>> {
    detection
        .fibers
        .iter()
        .map(|f| f.endpoints_px.clone())
        .collect()
}

/// Reads a detector config file (YAML, of which JSON is a subset) and checks it.
pub fn load_config(path: &std::path::Path) -> Result<DetectorConfig, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
    let config: DetectorConfig = serde_norway::from_str(&text)
        .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
    config
        .validate()
        .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
    Ok(config)
}

impl EvaluateArgs {
    fn config(&self) -> Result<DetectorConfig, CliError> {
        let mut config = match &self.config {
            Some(path) => load_config(path)?,
            None => DetectorConfig::default(),
        };
        if let Some(window) = self.median {
            config.median_window = window;
        }
        config
            .validate()
            .map_err(|e| CliError::Other(e.to_string()))?;
        Ok(config)
    }

    pub fn run(&self) -> Result<ExitCode, CliError> {
        let scenarios = Scenario::parse_list(&self.scenario)?;
        let config = self.config()?;
        let mut scored: Vec<(String, ImageScore)> = Vec::new();
        let mut failures = 0usize;
        let source = if let Some(dir) = &self.data {
            for entry in list_dir(dir)? {
                match entry.load() {
                    Ok((image, truth)) => {
                        if !scenarios.iter().any(|s| s.name() == truth.scenario) {
                            continue;
                        }
                        let detection = detect(&image, &config);
                        let score = score_image(&truth, &detected_ends(&detection));
                        scored.push((truth.scenario, score));
                    }
                    Err(err) => {
                        eprintln!("fiber-ends: {err}");
                        failures += 1;
                    }
                }
            }
            format!("directory {}", dir.display())
        } else {
            let params = SynthParams {
                width: self.width,
                height: self.height,
                ..SynthParams::default()
            };
            params.validate()?;
            for &scenario in &scenarios {
                for index in 0..self.n {
                    let made = generate(scenario, self.seed, index, &params)?;
                    let detection = detect(&made.image, &config);
                    let score = score_image(&made.truth, &detected_ends(&detection));
                    scored.push((made.truth.scenario, score));
                }
            }
            format!(
                "generated: seed {}, {} images per scenario, {}x{}",
                self.seed, self.n, self.width, self.height
            )
        };
        let totals = by_scenario(scored.iter().map(|(n, s)| (n.as_str(), s.clone())));
        if self.json {
            let report = Report {
                source,
                config: &config,
                scenarios: totals,
            };
            let text = serde_json::to_string_pretty(&report)
                .map_err(|e| CliError::Other(e.to_string()))?;
            println!("{text}");
        } else {
            println!("Source: {source}\n");
            print!("{}", markdown_table(&totals));
        }
        Ok(if failures > 0 {
            ExitCode::FAILURE
        } else {
            ExitCode::SUCCESS
        })
    }
}
