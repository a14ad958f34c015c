//! Thinning, endpoint detection and the PCA end rule on a 1600x1200 mask
//! with a dozen thick curved fibers (paper sections 3.2-3.4), each stage alone.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use fiber_ends::detector::endpoints::{endpoints, skeletons_by_label};
use fiber_ends::detector::pca::fiber_ends_paper;
use fiber_ends::detector::thinning::thin;
use fiber_ends::detector::Mask;

/// Small deterministic generator so the bench needs no extra crate.
struct SplitMix(u64);

impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

fn stamp_disk(mask: &mut Mask, cx: f64, cy: f64, r: f64) {
    let (x_hi, y_hi) = ((cx + r).ceil(), (cy + r).ceil());
    if x_hi < 0.0 || y_hi < 0.0 {
        return;
    }
    let x_range = (cx - r).floor().max(0.0) as usize..=(x_hi as usize).min(mask.width - 1);
    let y_range = (cy - r).floor().max(0.0) as usize..=(y_hi as usize).min(mask.height - 1);
    for y in y_range {
        for x in x_range.clone() {
            let (dx, dy) = (x as f64 - cx, y as f64 - cy);
            if dx * dx + dy * dy <= r * r {
                mask.set(x, y, true);
            }
        }
    }
}

/// A dozen quadratic-Bezier fibers 20-60 px wide, with a few fibril tails.
fn fiber_mask() -> Mask {
    let (w, h) = (1600usize, 1200usize);
    let mut mask = Mask::new(w, h);
    let mut rng = SplitMix(0x5EED_F1BE);
    for _ in 0..12 {
        let p0 = [rng.range(50.0, 1550.0), rng.range(50.0, 1150.0)];
        let p2 = [rng.range(50.0, 1550.0), rng.range(50.0, 1150.0)];
        let p1 = [
            (p0[0] + p2[0]) / 2.0 + rng.range(-300.0, 300.0),
            (p0[1] + p2[1]) / 2.0 + rng.range(-300.0, 300.0),
        ];
        let (w0, w1) = (rng.range(20.0, 60.0), rng.range(20.0, 60.0));
        let steps = 1200;
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let u = 1.0 - t;
            let x = u * u * p0[0] + 2.0 * u * t * p1[0] + t * t * p2[0];
            let y = u * u * p0[1] + 2.0 * u * t * p1[1] + t * t * p2[1];
            let r = (w0 + (w1 - w0) * t) / 2.0 + rng.range(-0.7, 0.7);
            stamp_disk(&mut mask, x, y, r);
            if i % 300 == 150 {
                let angle = rng.range(0.0, std::f64::consts::TAU);
                for s in 0..(r as usize + 12) {
                    stamp_disk(
                        &mut mask,
                        x + s as f64 * angle.cos(),
                        y + s as f64 * angle.sin(),
                        1.0,
                    );
                }
            }
        }
    }
    mask
}

fn label_8_connected(mask: &Mask) -> (Vec<u32>, usize) {
    let (w, h) = (mask.width, mask.height);
    let mut labels = vec![0u32; w * h];
    let mut count = 0u32;
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !mask.data[start] || labels[start] != 0 {
            continue;
        }
        count += 1;
        labels[start] = count;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for (dx, dy) in [
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                if mask.get_padded(x + dx, y + dy) {
                    let j = (y + dy) as usize * w + (x + dx) as usize;
                    if labels[j] == 0 {
                        labels[j] = count;
                        stack.push(j);
                    }
                }
            }
        }
    }
    (labels, count as usize)
}

fn skeleton_stages(c: &mut Criterion) {
    let mask = fiber_mask();
    let skeleton = thin(&mask);
    let (labels, count) = label_8_connected(&mask);
    let parts = skeletons_by_label(&skeleton, &labels, count);
    eprintln!(
        "bench mask: {} foreground px, {count} components, {} skeleton px, {} endpoints",
        mask.count(),
        skeleton.count(),
        parts.iter().map(|p| p.endpoints.len()).sum::<usize>()
    );

    c.bench_function("thin 1600x1200, 12 thick fibers", |b| {
        b.iter(|| thin(black_box(&mask)))
    });
    c.bench_function("endpoints of the whole skeleton", |b| {
        b.iter(|| endpoints(black_box(&skeleton)))
    });
    c.bench_function("skeletons and endpoints by label", |b| {
        b.iter(|| skeletons_by_label(black_box(&skeleton), black_box(&labels), count))
    });
    c.bench_function("PCA end choice for every component", |b| {
        b.iter(|| {
            parts
                .iter()
                .map(|p| fiber_ends_paper(black_box(&p.pixels), black_box(&p.endpoints)))
                .collect::<Vec<_>>()
        })
    });
}

criterion_group!(benches, skeleton_stages);
criterion_main!(benches);
