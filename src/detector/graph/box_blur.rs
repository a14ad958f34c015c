//! Box blur: the mean over the square window around each pixel, at a cost independent of the
//! window's size; the smoothing the faint-fiber segmentation rests on (beyond the paper,
//! issue 6, "Segmentation that holds up").

/// Mean over the `(2 radius + 1)`-square around each pixel, edges replicated.
pub fn box_blur(values: &[f32], width: usize, height: usize, radius: usize) -> Vec<f32> {
    let mut out = values.to_vec();
    box_blur_in_place(&mut out, width, height, radius);
    out
}

/// [`box_blur`] in place: running sums, so the cost does not depend on the radius; the column
/// pass runs over whole rows and keeps the `radius + 1` rows it has overwritten but still has to
/// subtract in a ring, so memory is read in order and nothing image-sized is allocated.
pub fn box_blur_in_place(values: &mut [f32], width: usize, height: usize, radius: usize) {
    if width == 0 || height == 0 {
        return;
    }
    let scale = 1.0 / (2 * radius + 1) as f32;
    let r = radius as isize;
    let mut line = vec![0.0f32; width];
    for row in values.chunks_exact_mut(width) {
        line.copy_from_slice(row);
        let at = |i: isize| line[i.clamp(0, width as isize - 1) as usize];
        let mut sum: f32 = (-r..=r).map(at).sum();
        for (i, out) in (0..).zip(row.iter_mut()) {
            *out = sum * scale;
            sum += at(i + r + 1) - at(i - r);
        }
    }
    let last = height - 1;
    let mut sums = vec![0.0f32; width];
    for y in -r..=r {
        let row = &values[y.clamp(0, last as isize) as usize * width..][..width];
        for (s, &v) in sums.iter_mut().zip(row) {
            *s += v;
        }
    }
    // Slot `y % (radius + 1)` holds row y as it was before it was overwritten.
    let slots = radius + 1;
    let mut ring = vec![0.0f32; slots * width];
    for y in 0..height {
        let row = y * width..(y + 1) * width;
        ring[(y % slots) * width..][..width].copy_from_slice(&values[row.clone()]);
        for (out, &s) in values[row].iter_mut().zip(&sums) {
            *out = s * scale;
        }
        if y == last {
            break;
        }
        // Rows below y are still as the row pass left them; rows above it are in the ring.
        let entering = (y + radius + 1).min(last) * width;
        let leaving = (y.saturating_sub(radius) % slots) * width;
        for (k, s) in sums.iter_mut().enumerate() {
            *s += values[entering + k] - ring[leaving + k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::test_noise::Lcg;

    #[test]
    fn box_blur_keeps_flat_images_and_spreads_a_spike() {
        let mut v = vec![1.0f32; 49];
        assert!(box_blur(&v, 7, 7, 2)
            .iter()
            .all(|&x| (x - 1.0).abs() < 1e-6));
        v[24] = 26.0;
        let b = box_blur(&v, 7, 7, 2);
        assert!((b[24] - 2.0).abs() < 1e-5);
        assert!((b[0] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn box_blur_equals_the_mean_over_each_window_with_edges_replicated() {
        let mut noise = Lcg::new(7);
        for (width, height, radius) in [(9, 6, 1), (7, 5, 2), (4, 3, 2), (1, 8, 3), (6, 1, 1)] {
            let values: Vec<f32> = (0..width * height)
                .map(|_| (noise.next_bits() % 100) as f32)
                .collect();
            let at = |x: isize, y: isize| {
                let x = x.clamp(0, width as isize - 1) as usize;
                let y = y.clamp(0, height as isize - 1) as usize;
                values[y * width + x]
            };
            let r = radius as isize;
            let blurred = box_blur(&values, width, height, radius);
            for y in 0..height as isize {
                for x in 0..width as isize {
                    let sum: f32 = (-r..=r)
                        .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
                        .map(|(dx, dy)| at(x + dx, y + dy))
                        .sum();
                    let expected = sum / ((2 * r + 1) * (2 * r + 1)) as f32;
                    let got = blurred[y as usize * width + x as usize];
                    assert!(
                        (got - expected).abs() < 1e-3,
                        "{width}x{height} r {radius}: {got} vs {expected}"
                    );
                }
            }
        }
    }
}
