//! The `fiber-ends` command line: one module per subcommand.
//!
//! A subcommand is a `clap::Args` struct and a `run(args) -> Result<(), String>`;
//! adding one means a variant in [`Command`] and a line in [`run`].

pub mod calibrate;
pub mod detect;
pub mod evaluate;
pub mod replay;
pub mod settings;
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
    /// Find the fibers and their ends in image files.
    Detect(detect::DetectArgs),
    /// Run the ROS 2 node: camera images in, fiber endpoints out.
    ///
    /// Takes the ROS 2 command-line subset: `--ros-args -p name:=value
    /// --params-file FILE -r __node:=name -r __ns:=/ns -r from:=to`.
    Node {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        ros_args: Vec<String>,
    },
    /// Fit a pixel-to-table calibration to point correspondences and store it in a calibration file.
    Calibrate(calibrate::CalibrateArgs),
    /// Render synthetic fiber images with ground truth (PNG + JSON per image).
    Synth(synth::SynthArgs),
    /// Run the detector on synthetic images and score its ends against the ground truth.
    Evaluate(evaluate::EvaluateArgs),
    /// Run the detector over every image of a rosbag2 recording, without a ROS graph.
    Replay(replay::ReplayArgs),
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
    let result = match cli.command {
        Command::Detect(args) => detect::run(args)
            .map(|()| ExitCode::SUCCESS)
            .map_err(CliError::Other),
        Command::Node { ros_args } => return crate::ros::run(&ros_args),
        Command::Calibrate(args) => calibrate::run(args)
            .map(|()| ExitCode::SUCCESS)
            .map_err(|e| CliError::Other(e.to_string())),
        Command::Synth(args) => synth::run(args)
            .map(|()| ExitCode::SUCCESS)
            .map_err(CliError::Other),
        Command::Evaluate(args) => evaluate::run(args)
            .map(|()| ExitCode::SUCCESS)
            .map_err(CliError::Other),
        Command::Replay(args) => replay::run(args)
            .map(|_| ExitCode::SUCCESS)
            .map_err(|e| CliError::Other(format!("error: {e}"))),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("fiber-ends: {err}");
            ExitCode::FAILURE
        }
    }
}
