use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("node") {
        return fiber_ends::ros::run(&args[1..]);
    }
    let cli = fiber_ends::cli::Cli::parse();
    match fiber_ends::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("fiber-ends: error: {err}");
            ExitCode::FAILURE
        }
    }
}
