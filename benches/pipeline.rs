//! The whole detector on one synthetic 1600x1200 frame: the paper's dry
//! pipeline, the wet pipeline with a 51x51 background median, and the graph
//! method, so their costs can be compared (paper: 0.5 s per frame in Matlab).
//! Each stage alone is in the `segmentation` and `skeleton` benches.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use fiber_ends::detector::{detect, DetectorConfig, Method};
use fiber_ends::synth::{generate, Scenario, SynthParams};

fn pipeline(c: &mut Criterion) {
    let params = SynthParams::default();
    let dry =
        generate(Scenario::DryStraight, 7, 0, &params).expect("default synth parameters are valid");
    let wet = generate(Scenario::Wet, 7, 0, &params).expect("default synth parameters are valid");

    let paper = DetectorConfig {
        method: Method::Paper,
        ..DetectorConfig::default()
    };
    let paper_wet = DetectorConfig {
        median_window: 51,
        ..paper.clone()
    };
    let graph = DetectorConfig {
        method: Method::Graph,
        ..DetectorConfig::default()
    };

    let mut group = c.benchmark_group("pipeline_1600x1200");
    group.sample_size(10);
    group.bench_function("paper_dry", |b| {
        b.iter(|| detect(black_box(&dry.image), &paper))
    });
    group.bench_function("paper_wet_median51", |b| {
        b.iter(|| detect(black_box(&wet.image), &paper_wet))
    });
    group.bench_function("graph_dry", |b| {
        b.iter(|| detect(black_box(&dry.image), &graph))
    });
    group.bench_function("graph_wet", |b| {
        b.iter(|| detect(black_box(&wet.image), &graph))
    });
    group.finish();
}

criterion_group!(benches, pipeline);
criterion_main!(benches);
