//! Speed of the segmentation stages on a 1600x1200 8-bit frame, the camera's
//! size: each stage alone, and `segment` without and with the 51x51 median.
//!
//! Every benchmark runs twice: timed by the wall clock (criterion's default)
//! and by the CPU time of the benchmark thread, which is what the stage costs
//! on one core even when other processes compete for the machine.

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, Criterion};
use fiber_ends::detector::background::{correct_background, flat_field, median_filter};
use fiber_ends::detector::components::Components;
use fiber_ends::detector::fill_holes::fill_holes;
use fiber_ends::detector::segment::segment;
use fiber_ends::detector::threshold::{otsu_level, threshold};
use fiber_ends::detector::{DetectorConfig, GrayImage, Polarity};

#[path = "support/thread_cpu.rs"]
mod thread_cpu;
use thread_cpu::ThreadCpuTime;

const WIDTH: usize = 1600;
const HEIGHT: usize = 1200;

/// A quadratic Bezier centreline (start, control, end) and its half-width.
type Curve = ([f64; 2], [f64; 2], [f64; 2], f64);

/// A few thick dark curves on a bright, noisy background whose lighting
/// falls off by 40 % across the frame. Seeded, so every run sees the same image.
fn synthetic_frame() -> GrayImage {
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut fiber = vec![false; WIDTH * HEIGHT];
    // Quadratic Bezier centrelines, stamped with disks.
    let curves: [Curve; 5] = [
        ([100.0, 150.0], [800.0, 900.0], [1500.0, 200.0], 6.0),
        ([200.0, 1100.0], [600.0, 300.0], [1400.0, 1000.0], 5.0),
        ([50.0, 600.0], [900.0, 500.0], [1580.0, 700.0], 4.0),
        ([700.0, 50.0], [1100.0, 600.0], [800.0, 1150.0], 7.0),
        ([1200.0, 100.0], [1300.0, 300.0], [1450.0, 380.0], 5.0),
    ];
    for (p0, p1, p2, radius) in curves {
        let steps = 4000;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let cx = (1.0 - t).powi(2) * p0[0] + 2.0 * (1.0 - t) * t * p1[0] + t * t * p2[0];
            let cy = (1.0 - t).powi(2) * p0[1] + 2.0 * (1.0 - t) * t * p1[1] + t * t * p2[1];
            let r = radius as isize;
            for dy in -r..=r {
                for dx in -r..=r {
                    if (dx * dx + dy * dy) as f64 > radius * radius {
                        continue;
                    }
                    let (x, y) = (cx as isize + dx, cy as isize + dy);
                    if (0..WIDTH as isize).contains(&x) && (0..HEIGHT as isize).contains(&y) {
                        fiber[y as usize * WIDTH + x as usize] = true;
                    }
                }
            }
        }
    }
    // Trash particles: small dark specks the major-axis rule should drop.
    for _ in 0..60 {
        let (x, y) = (
            (next() % WIDTH as u64) as usize,
            (next() % HEIGHT as u64) as usize,
        );
        for yy in y..(y + 3).min(HEIGHT) {
            for xx in x..(x + 3).min(WIDTH) {
                fiber[yy * WIDTH + xx] = true;
            }
        }
    }
    let mut pixels = Vec::with_capacity(WIDTH * HEIGHT);
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let light = 230.0 * (1.0 - 0.4 * (x + y) as f64 / (WIDTH + HEIGHT) as f64);
            let value = if fiber[y * WIDTH + x] {
                light * 0.35
            } else {
                light
            };
            let noise = (next() % 25) as f64 - 12.0;
            pixels.push((value + noise).clamp(0.0, 255.0) as u8);
        }
    }
    match GrayImage::from_u8(WIDTH, HEIGHT, pixels) {
        Ok(image) => image,
        Err(e) => panic!("synthetic frame: {e}"),
    }
}

fn wall_clock(c: &mut Criterion) {
    stages(c, "segmentation_1600x1200");
}

fn thread_cpu(c: &mut Criterion<ThreadCpuTime>) {
    stages(c, "segmentation_1600x1200_cpu");
}

fn stages<M: Measurement>(c: &mut Criterion<M>, group_name: &str) {
    let frame = synthetic_frame();
    let background = median_filter(&frame, 51);
    let corrected = correct_background(&frame, 51);
    let fibers = threshold(&corrected, Polarity::Auto).fibers;
    let filled = fill_holes(&fibers);
    let labelled = Components::label(&filled);

    let mut group = c.benchmark_group(group_name);
    group.sample_size(10);
    for window in [11, 51] {
        group.bench_function(format!("median_filter_{window}"), |b| {
            b.iter(|| median_filter(black_box(&frame), window))
        });
    }
    group.bench_function("median_filter_50", |b| {
        b.iter(|| median_filter(black_box(&frame), 50))
    });
    group.bench_function("flat_field", |b| {
        b.iter(|| flat_field(black_box(&frame), black_box(&background)))
    });
    group.bench_function("otsu_level", |b| {
        b.iter(|| otsu_level(black_box(&corrected)))
    });
    group.bench_function("threshold_auto", |b| {
        b.iter(|| threshold(black_box(&corrected), Polarity::Auto))
    });
    group.bench_function("fill_holes", |b| b.iter(|| fill_holes(black_box(&fibers))));
    group.bench_function("label_components", |b| {
        b.iter(|| Components::label(black_box(&filled)))
    });
    group.bench_function("filter_components", |b| {
        b.iter(|| black_box(&labelled).filter(0, 0.3))
    });
    let dry = DetectorConfig::default();
    let wet = DetectorConfig {
        median_window: 51,
        ..DetectorConfig::default()
    };
    group.bench_function("segment_median_off", |b| {
        b.iter(|| segment(black_box(&frame), &dry))
    });
    group.bench_function("segment_median_51", |b| {
        b.iter(|| segment(black_box(&frame), &wet))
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
