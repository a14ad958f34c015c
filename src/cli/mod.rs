//! The `fiber-ends` command line: one module per subcommand.

use clap::{Parser, Subcommand};

pub mod replay;

/// Finds both ends of every paper fiber in camera images.
#[derive(Parser, Debug)]
#[command(name = "fiber-ends", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run the detector over every image of a rosbag2 recording, without a ROS graph.
    Replay(replay::ReplayArgs),
}

/// Runs the parsed command; the error is what the user sees.
pub fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    match cli.command {
        Command::Replay(args) => replay::run(args).map(|_| ()).map_err(Into::into),
    }
}
