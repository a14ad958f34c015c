use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("node") => fiber_ends::ros::run(&args[1..]),
        _ => {
            eprintln!("usage: fiber-ends node [--ros-args ...]");
            ExitCode::from(2)
        }
    }
}
