//! The `fiber-ends` command line: parses the subcommand and hands it to `fiber_ends::cli`
//! (or, for `node`, to `fiber_ends::ros`, which parses the ROS arguments itself).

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
    /// Run the ROS 2 node: `fiber-ends node [--ros-args ...]`.
    Node {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        ros_args: Vec<String>,
    },
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // The node takes rclcpp-style arguments (`--ros-args -p a:=b`) verbatim.
    if args.first().map(String::as_str) == Some("node") {
        return fiber_ends::ros::run(&args[1..]);
    }
    let result = match Cli::parse().command {
        Command::Calibrate(args) => {
            fiber_ends::cli::calibrate::run(args).map_err(|e| e.to_string())
        }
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
