use std::process::ExitCode;

use clap::Parser;
use fiber_ends::cli::{run, Cli};

fn main() -> ExitCode {
    run(Cli::parse())
}
