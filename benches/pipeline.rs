//! The whole detector on one synthetic 1600x1200 frame: the paper's dry
//! pipeline, the wet pipeline with a 51x51 background median, and the graph
//! method on dry, wet and low-contrast frames (the last takes its faint-fiber
//! segmentation), so their costs can be compared (paper: 0.5 s per frame in Matlab).
//! Each stage alone is in the `segmentation` and `skeleton` benches.
//!
//! Every benchmark runs twice: by the wall clock (criterion's default) and by the CPU time of
//! the benchmark thread, the cost on one core even when other processes share the machine.

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, Criterion};
use fiber_ends::detector::{detect, DetectorConfig, Method};
use fiber_ends::synth::{generate, Scenario, SynthParams};

#[path = "support/thread_cpu.rs"]
mod thread_cpu;
use thread_cpu::ThreadCpuTime;

fn wall_clock(c: &mut Criterion) {
    pipeline(c, "pipeline_1600x1200");
}

fn thread_cpu(c: &mut Criterion<ThreadCpuTime>) {
    pipeline(c, "pipeline_1600x1200_cpu");
}

fn pipeline<M: Measurement>(c: &mut Criterion<M>, group_name: &str) {
    let params = SynthParams::default();
    let dry =
        generate(Scenario::DryStraight, 7, 0, &params).expect("default synth parameters are valid");
    let wet = generate(Scenario::Wet, 7, 0, &params).expect("default synth parameters are valid");
    let faint =
        generate(Scenario::LowContrast, 7, 0, &params).expect("default synth parameters are valid");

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
    // With the scale known, as in the node: the micrometer rules (line cutting, hole widths,
    // minimum length and width) apply.
    let graph_at_scale = DetectorConfig {
        meters_per_pixel: Some(dry.truth.um_per_px * 1e-6),
        ..graph.clone()
    };

    let mut group = c.benchmark_group(group_name);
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
    group.bench_function("graph_dry_at_scale", |b| {
        b.iter(|| detect(black_box(&dry.image), &graph_at_scale))
    });
    group.bench_function("graph_wet_at_scale", |b| {
        b.iter(|| detect(black_box(&wet.image), &graph_at_scale))
    });
    group.bench_function("paper_low_contrast", |b| {
        b.iter(|| detect(black_box(&faint.image), &paper))
    });
    group.bench_function("graph_low_contrast", |b| {
        b.iter(|| detect(black_box(&faint.image), &graph))
    });
    group.finish();
}

criterion_group!(wall, wall_clock);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = thread_cpu
}
criterion_main!(wall, cpu);
