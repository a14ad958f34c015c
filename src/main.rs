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
    /// Fit a pixel-to-table calibration to point correspondences and store it in a calibration file.
    Calibrate(fiber_ends::cli::calibrate::CalibrateArgs),
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Calibrate(args) => {
            fiber_ends::cli::calibrate::run(args).map_err(|e| e.to_string())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("fiber-ends: {message}");
            ExitCode::FAILURE
        }
    }
}
