//! Guards the detector's accuracy on the committed synthetic set
//! (`testdata/`): per scenario, recall and precision of the detected ends may
//! not fall more than `tolerance_points` percentage points below the figures
//! recorded in `testdata/accuracy_baseline.json`.
//!
//! The baseline holds one or more runs, each a detector config and the figures
//! measured with it (e.g. the wet scenario with and without the median filter).
//! A figure that is `null` has not been recorded yet, and the test fails on it:
//! a guard without a baseline guards nothing.

use std::collections::BTreeMap;
use std::path::Path;

use fiber_ends::detector::{detect, DetectorConfig};
use fiber_ends::synth::dataset::list_dir;
use fiber_ends::synth::score::{by_scenario, score_image};
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Baseline {
    tolerance_points: f64,
    runs: Vec<Run>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Run {
    name: String,
    config: DetectorConfig,
    scenarios: BTreeMap<String, Figures>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Figures {
    recall: Option<f64>,
    precision: Option<f64>,
}

#[test]
fn detector_accuracy_stays_at_the_recorded_baseline() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata");
    let text = std::fs::read_to_string(dir.join("accuracy_baseline.json")).unwrap();
    let baseline: Baseline = serde_json::from_str(&text).unwrap();
    let images: Vec<_> = list_dir(&dir)
        .unwrap()
        .iter()
        .map(|entry| entry.load().unwrap())
        .collect();
    assert!(
        !images.is_empty(),
        "no synthetic images in {}",
        dir.display()
    );

    let mut failures = Vec::new();
    for run in &baseline.runs {
        run.config.validate().unwrap();
        let scored = images
            .iter()
            .filter(|(_, truth)| run.scenarios.contains_key(&truth.scenario))
            .map(|(image, truth)| {
                // The image's scale, as a calibrated cell knows it (`fiber-ends evaluate` does the same).
                let config = DetectorConfig {
                    meters_per_pixel: Some(truth.um_per_px * 1e-6),
                    ..run.config.clone()
                };
                let detection = detect(image, &config);
                let ends: Vec<Vec<[f64; 2]>> = detection
                    .fibers
                    .iter()
                    .map(|f| f.endpoints_px.clone())
                    .collect();
                (truth.scenario.as_str(), score_image(truth, &ends))
            });
        let measured = by_scenario(scored);
        for (scenario, expected) in &run.scenarios {
            let Some(got) = measured.iter().find(|m| &m.scenario == scenario) else {
                failures.push(format!("{}: no images of scenario {scenario}", run.name));
                continue;
            };
            let pairs = [
                ("recall", expected.recall, got.recall),
                ("precision", expected.precision, got.precision),
            ];
            for (what, want, have) in pairs {
                let have = have.unwrap_or(0.0);
                match want {
                    None => failures.push(format!(
                        "{} / {scenario}: {what} baseline not recorded (measured {:.1} %)",
                        run.name,
                        100.0 * have
                    )),
                    Some(want) if 100.0 * (want - have) > baseline.tolerance_points => {
                        failures.push(format!(
                            "{} / {scenario}: {what} {:.1} % is more than {} points below the baseline {:.1} %",
                            run.name,
                            100.0 * have,
                            baseline.tolerance_points,
                            100.0 * want
                        ))
                    }
                    Some(_) => {}
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
