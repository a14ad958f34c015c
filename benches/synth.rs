//! Cost of rendering one synthetic 1600x1200 frame (the generator feeds
//! `evaluate` with hundreds of them, so it must stay well under a second).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use fiber_ends::synth::{generate, generate_rgb, Scenario, SynthParams};

fn synth(c: &mut Criterion) {
    let params = SynthParams::default();
    let mut group = c.benchmark_group("synth_1600x1200");
    group.sample_size(10);
    for scenario in [
        Scenario::DryStraight,
        Scenario::DryCurved,
        Scenario::Wet,
        Scenario::Crossing,
    ] {
        group.bench_function(scenario.name(), |b| {
            b.iter(|| generate(black_box(scenario), 1, 0, &params))
        });
    }
    group.bench_function("dry_straight_rgb", |b| {
        b.iter(|| generate_rgb(black_box(Scenario::DryStraight), 1, 0, &params))
    });
    group.finish();
}

criterion_group!(benches, synth);
criterion_main!(benches);
