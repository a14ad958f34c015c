//! `fiber-ends synth`: writes synthetic images and their ground truth to a directory.

use std::fs;
use std::path::PathBuf;

use clap::Args;

use crate::synth::dataset::{save_gray_png, save_rgb_png, save_truth};
use crate::synth::{file_stem, generate, generate_rgb, Scenario, SynthParams};

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Directory to write `SCENARIO_NNNN.png` and `SCENARIO_NNNN.json` into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Images per scenario.
    #[arg(long, default_value_t = 10)]
    pub n: u32,
    /// Seed; the same seed always gives the same images.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scenario name, or `all`.
    #[arg(long, default_value = "all")]
    pub scenario: String,
    /// Index of the first image (image `i` of a seed is the same whatever the others are).
    #[arg(long, default_value_t = 0)]
    pub first: u32,
    #[arg(long, default_value_t = 1600)]
    pub width: usize,
    #[arg(long, default_value_t = 1200)]
    pub height: usize,
    /// Micrometres per pixel.
    #[arg(long, default_value_t = 3.0)]
    pub um_per_px: f64,
    /// Sample depth of the grayscale PNG: 8 or 16.
    #[arg(long, default_value_t = 8)]
    pub bit_depth: u8,
    /// Write 8-bit RGB images (a colour camera's view) instead of grayscale.
    #[arg(long)]
    pub rgb: bool,
    /// File stem for a single image (one scenario, `--n 1`) instead of `SCENARIO_NNNN`.
    #[arg(long)]
    pub name: Option<String>,
}

pub fn run(args: SynthArgs) -> Result<(), String> {
    args.run()
}

impl SynthArgs {
    fn run(&self) -> Result<(), String> {
        let scenarios = Scenario::parse_list(&self.scenario).map_err(|e| e.to_string())?;
        let params = SynthParams {
            width: self.width,
            height: self.height,
            um_per_px: self.um_per_px,
            bit_depth: self.bit_depth,
        };
        params.validate().map_err(|e| e.to_string())?;
        if let Some(name) = &self.name {
            if scenarios.len() != 1 || self.n != 1 {
                return Err("--name needs a single scenario and --n 1".to_string());
            }
            if name.is_empty() || name.contains(['/', '\\']) {
                return Err(format!("--name {name:?} is not a plain file name"));
            }
        }
        fs::create_dir_all(&self.out)
            .map_err(|e| format!("{}: cannot create directory: {e}", self.out.display()))?;
        let mut written = 0usize;
        for &scenario in &scenarios {
            for index in self.first..self.first.saturating_add(self.n) {
                let stem = self
                    .name
                    .clone()
                    .unwrap_or_else(|| file_stem(scenario, index));
                let png = self.out.join(format!("{stem}.png"));
                let json = self.out.join(format!("{stem}.json"));
                let truth = if self.rgb {
                    let (image, truth) = generate_rgb(scenario, self.seed, index, &params)
                        .map_err(|e| e.to_string())?;
                    save_rgb_png(&png, &image).map_err(|e| e.to_string())?;
                    truth
                } else {
                    let made =
                        generate(scenario, self.seed, index, &params).map_err(|e| e.to_string())?;
                    save_gray_png(&png, &made.image).map_err(|e| e.to_string())?;
                    made.truth
                };
                save_truth(&json, &truth).map_err(|e| e.to_string())?;
                written += 1;
            }
        }
        eprintln!("wrote {written} images to {}", self.out.display());
        Ok(())
    }
}
