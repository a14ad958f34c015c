//! The `fiber-ends` command line: one module per subcommand.
//!
//! A subcommand is a `clap::Args` struct with a `run(&self) -> Result<ExitCode, CliError>`;
//! adding one means a variant in [`Command`] and a line in [`run`].

pub mod evaluate;
pub mod synth;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Finds both ends of every paper fiber in a camera image.
#[derive(Debug, Parser)]
#[command(name = "fiber-ends", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render synthetic fiber images with ground truth (PNG + JSON per image).
    Synth(synth::SynthArgs),
    /// Run the detector on synthetic images and score its ends against the ground truth.
    Evaluate(evaluate::EvaluateArgs),
}

/// A failure that stops a subcommand; printed as one line.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Dataset(#[from] crate::synth::dataset::DatasetError),
    #[error(transparent)]
    Synth(#[from] crate::synth::SynthError),
    #[error(transparent)]
    Scenario(#[from] crate::synth::UnknownScenario),
    #[error("{0}")]
    Other(String),
}

/// Runs the parsed command; errors are printed to stderr and give exit code 1.
pub fn run(cli: Cli) -> ExitCode {
    let result = match &cli.command {
        Command::Synth(args) => args.run(),
        Command::Evaluate(args) => args.run(),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("fiber-ends: {err}");
            ExitCode::FAILURE
        }
    }
}
