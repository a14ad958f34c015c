//! The `fiber-ends` subcommands, one module each; `src/main.rs` only dispatches.

pub mod calibrate;
pub mod detect;
pub mod evaluate;
pub mod settings;
pub mod synth;
