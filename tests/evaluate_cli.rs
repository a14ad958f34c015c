//! `fiber-ends evaluate --data` as a user runs it on images from another generator: every
//! scenario the ground truth names is scored, and `--scenario` picks one of them by name.

use std::path::Path;
use std::process::Command;

/// Runs `fiber-ends` with `args`, which must succeed, and returns its standard output.
fn fiber_ends(args: &[&str]) -> Vec<u8> {
    let out = Command::new(env!("CARGO_BIN_EXE_fiber-ends"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "fiber-ends {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn scenario_names(report: &[u8]) -> Vec<String> {
    let report: serde_json::Value = serde_json::from_slice(report).unwrap();
    report["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["scenario"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn scenarios_named_by_another_generator_are_scored() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    fiber_ends(&[
        "synth",
        "--out",
        out,
        "--n",
        "1",
        "--scenario",
        "dry_straight",
        "--width",
        "320",
        "--height",
        "240",
    ]);
    // A second image whose ground truth names a scenario this project's generator does not have.
    let truth = dir.path().join("dry_straight_0000.json");
    let renamed = std::fs::read_to_string(&truth)
        .unwrap()
        .replace("\"dry_straight\"", "\"elsewhere_dry\"");
    assert!(renamed.contains("elsewhere_dry"));
    std::fs::write(dir.path().join("other_0000.json"), renamed).unwrap();
    std::fs::copy(
        dir.path().join("dry_straight_0000.png"),
        Path::new(dir.path()).join("other_0000.png"),
    )
    .unwrap();

    let all = fiber_ends(&["evaluate", "--data", out, "--json"]);
    assert_eq!(scenario_names(&all), ["dry_straight", "elsewhere_dry"]);

    let one = fiber_ends(&[
        "evaluate",
        "--data",
        out,
        "--json",
        "--scenario",
        "elsewhere_dry",
    ]);
    assert_eq!(scenario_names(&one), ["elsewhere_dry"]);
}
