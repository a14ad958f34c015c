//! The `fiber-ends` command line: parses the subcommand and hands it to `fiber_ends::cli`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "fiber-ends",
    version,
    about = "Finds both ends of every paper fiber in a camera image"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Find the fibers and their ends in image files.
    Detect(fiber_ends::cli::detect::DetectArgs),
    /// Fit a pixel-to-table calibration to point correspondences and store it in a calibration file.
    Calibrate(fiber_ends::cli::calibrate::CalibrateArgs),
    /// Render synthetic fiber images with ground truth (a PNG and a JSON per image).
    Synth(fiber_ends::cli::synth::SynthArgs),
    /// Run the detector on synthetic images and score its ends against the ground truth.
    Evaluate(fiber_ends::cli::evaluate::EvaluateArgs),
    /// Run the ROS 2 node: camera images in, fiber endpoints out.
    ///
    /// Takes the ROS 2 command-line subset: `--ros-args -p name:=value
    /// --params-file FILE -r __node:=name -r __ns:=/ns -r from:=to`.
    Node {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        ros_args: Vec<String>,
    },
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Detect(args) => fiber_ends::cli::detect::run(args),
        Command::Calibrate(args) => {
            fiber_ends::cli::calibrate::run(args).map_err(|e| e.to_string())
        }
        Command::Synth(args) => fiber_ends::cli::synth::run(args),
        Command::Evaluate(args) => fiber_ends::cli::evaluate::run(args),
        Command::Node { ros_args } => return fiber_ends::ros::run(&ros_args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("fiber-ends: {message}");
            ExitCode::FAILURE
        }
    }
}
