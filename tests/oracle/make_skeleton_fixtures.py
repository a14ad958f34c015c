#!/usr/bin/env python3
"""Writes the oracle fixtures for thinning, skeleton endpoints and the paper's
PCA end rule (paper sections 3.2-3.4) to tests/fixtures/skeleton/.

Needs numpy, scipy, scikit-image and pillow, e.g. in a throwaway venv
outside the repository (VENV is any directory you like):

    python3 -m venv "$VENV"
    "$VENV/bin/pip" install numpy scipy scikit-image pillow
    "$VENV/bin/python" tests/oracle/make_skeleton_fixtures.py

The fixtures were made with scikit-image 0.26.0, SciPy 1.17.1, numpy 2.4.6.

For every binary image NAME it writes
  NAME.png        the input mask (0 / 255)
  NAME.thin.png   skimage.morphology.thin(mask): the oracle for MATLAB
                  bwmorph(mask, 'thin', Inf) (same Guo-Hall tables, same
                  sub-iteration order, zero padding)
  NAME.json       the endpoints of the thinned image and, per 8-connected
                  component of the input, its candidates and chosen ends.

Endpoints follow the definition of MATLAB bwmorph(skel, 'endpoints'): a
foreground pixel is an endpoint when the background pixels among its eight
neighbours form exactly one 4-connected component (pixels outside the image
are background). The table is built here by counting background runs around
the pixel and cross-checked, for all 256 neighbourhoods, against
scipy.ndimage.label run on each 3x3 background.

The PCA rule is computed with numpy (np.cov, np.linalg.eigh) as MATLAB
princomp does it, plus the documented deterministic choices: the component
of largest magnitude of an axis is positive (x on a tie); exactly equal
variances (integer test) take the x axis; projections within 1e-9 px are
tied, the low end going to the candidate first in raster order (y, then x)
and the high end to the one last in raster order.
"""

import json
import pathlib

import numpy as np
from PIL import Image
from scipy import ndimage as ndi
from skimage.morphology import thin

OUT = pathlib.Path(__file__).resolve().parent.parent / "fixtures" / "skeleton"
TIE_TOLERANCE_PX = 1e-9

# skimage's neighbourhood weights: bit 0 east, counter-clockwise to bit 7
# south-east (row above = north).
WEIGHTS = np.array([[8, 4, 2], [16, 0, 1], [32, 64, 128]], dtype=np.int64)
RING = [(1, 2), (0, 2), (0, 1), (0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]  # (row, col) of bit i


def endpoint_table_by_runs():
    table = np.zeros(256, dtype=bool)
    for code in range(256):
        if code == 0:
            table[code] = True  # eight background neighbours: one ring
            continue
        runs = sum(
            1
            for i in range(8)
            if not (code >> i) & 1 and (code >> ((i + 7) % 8)) & 1
        )
        table[code] = runs == 1
    return table


def endpoint_table_by_label():
    table = np.zeros(256, dtype=bool)
    for code in range(256):
        background = np.ones((3, 3), dtype=bool)
        background[1, 1] = False  # the pixel itself is foreground
        for bit, (r, c) in enumerate(RING):
            if (code >> bit) & 1:
                background[r, c] = False
        _, count = ndi.label(background)  # default structure: 4-connectivity
        table[code] = count == 1
    return table


ENDPOINT_TABLE = endpoint_table_by_runs()
assert (ENDPOINT_TABLE == endpoint_table_by_label()).all()
assert ENDPOINT_TABLE.sum() == 57


def endpoint_mask(skeleton):
    code = ndi.correlate(skeleton.astype(np.int64), WEIGHTS, mode="constant", cval=0)
    return skeleton & ENDPOINT_TABLE[code]


def endpoint_mask_by_label(skeleton):
    """The same, pixel by pixel with scipy.ndimage.label (slow; small images)."""
    padded = np.pad(skeleton, 1)
    out = np.zeros_like(skeleton)
    for y, x in zip(*np.nonzero(skeleton)):
        background = ~padded[y : y + 3, x : x + 3]
        background[1, 1] = False
        _, count = ndi.label(background)
        out[y, x] = count == 1
    return out


def raster_sorted(points):
    return sorted({(int(x), int(y)) for x, y in points}, key=lambda p: (p[1], p[0]))


def paper_ends(skeleton_pixels, candidates):
    """Sections 3.3-3.4: ends among the candidates, as [x, y] lists."""
    cands = raster_sorted(candidates)
    if len(cands) == 2:
        return cands, "both_candidates"
    if len(cands) < 2:
        return cands, "too_few_candidates"
    cloud = np.array(skeleton_pixels if len(skeleton_pixels) else cands, dtype=np.int64)
    n = len(cloud)
    xs, ys = cloud[:, 0], cloud[:, 1]
    a = n * int((xs * xs).sum()) - int(xs.sum()) ** 2
    c = n * int((ys * ys).sum()) - int(ys.sum()) ** 2
    b = n * int((xs * ys).sum()) - int(xs.sum()) * int(ys.sum())
    if a == c and b == 0:
        axis = np.array([1.0, 0.0])  # equal variances: every axis is principal
    else:
        covariance = np.cov(cloud.T.astype(float))  # n - 1 normalisation, as princomp
        values, vectors = np.linalg.eigh(covariance)
        axis = vectors[:, int(np.argmax(values))]
        if abs(abs(axis[0]) - abs(axis[1])) <= 1e-12:
            lead = 0
        else:
            lead = int(np.argmax(np.abs(axis)))
        if axis[lead] < 0:
            axis = -axis
    mean = cloud.mean(axis=0)
    projection = (np.array(cands, dtype=float) - mean) @ axis
    low = next(i for i, p in enumerate(projection) if p <= projection.min() + TIE_TOLERANCE_PX)
    high = max(i for i, p in enumerate(projection) if p >= projection.max() - TIE_TOLERANCE_PX)
    return [cands[low], cands[high]], "principal_axis_extremes"


# ---------------------------------------------------------------- shapes


def disk_stamp(mask, cx, cy, radius, value=True):
    h, w = mask.shape
    y0, y1 = max(0, int(cy - radius) - 1), min(h, int(cy + radius) + 2)
    x0, x1 = max(0, int(cx - radius) - 1), min(w, int(cx + radius) + 2)
    if y0 >= y1 or x0 >= x1:
        return  # entirely outside the image
    yy, xx = np.mgrid[y0:y1, x0:x1]
    mask[y0:y1, x0:x1][(xx - cx) ** 2 + (yy - cy) ** 2 <= radius**2] = value


def draw_line(mask, x0, y0, x1, y1, value=True, thickness=0.0):
    steps = int(max(abs(x1 - x0), abs(y1 - y0)) * 2) + 1
    for t in np.linspace(0.0, 1.0, steps):
        x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        if thickness > 0:
            disk_stamp(mask, x, y, thickness, value)
        else:
            xi, yi = int(round(x)), int(round(y))
            if 0 <= yi < mask.shape[0] and 0 <= xi < mask.shape[1]:
                mask[yi, xi] = value


def fiber_mask(rng, width, height, count, min_width, max_width, tails=True, holes=True):
    mask = np.zeros((height, width), dtype=bool)
    for _ in range(count):
        p0 = rng.uniform([-0.1 * width, -0.1 * height], [1.1 * width, 1.1 * height])
        p2 = rng.uniform([-0.1 * width, -0.1 * height], [1.1 * width, 1.1 * height])
        p1 = (p0 + p2) / 2 + rng.normal(0, 0.25, 2) * [width, height]
        w0, w1 = rng.uniform(min_width, max_width, 2)
        length = np.linalg.norm(p2 - p0) + np.linalg.norm(p1 - p0)
        ts = np.linspace(0, 1, int(length) + 2)
        centre = (1 - ts)[:, None] ** 2 * p0 + 2 * ((1 - ts) * ts)[:, None] * p1 + ts[:, None] ** 2 * p2
        radius = (w0 + (w1 - w0) * ts + rng.normal(0, 0.6, len(ts))) / 2
        for (x, y), r in zip(centre, radius):
            disk_stamp(mask, x, y, max(r, 1.0))
        if tails:
            for _ in range(rng.integers(2, 6)):
                i = rng.integers(0, len(ts))
                angle = rng.uniform(0, 2 * np.pi)
                reach = radius[i] + rng.uniform(4, 14)
                x, y = centre[i]
                draw_line(mask, x, y, x + reach * np.cos(angle), y + reach * np.sin(angle),
                          thickness=rng.choice([0.0, 0.6, 1.2]))
        if holes:
            for _ in range(rng.integers(1, 4)):
                i = rng.integers(0, len(ts))
                x, y = centre[i]
                disk_stamp(mask, x + rng.normal(0, 1), y + rng.normal(0, 1),
                           max(radius[i] * rng.uniform(0.15, 0.4), 1.0), False)
            for _ in range(rng.integers(0, 3)):  # a crack across part of the fiber
                i = rng.integers(0, len(ts) - 1)
                x, y = centre[i]
                tangent = centre[min(i + 1, len(ts) - 1)] - centre[max(i - 1, 0)]
                normal = np.array([-tangent[1], tangent[0]]) / (np.linalg.norm(tangent) + 1e-9)
                reach = radius[i] * rng.uniform(0.5, 1.2)
                draw_line(mask, x, y, x + reach * normal[0], y + reach * normal[1], value=False)
    return mask


def blobs(rng, width, height, sigma, level):
    field = ndi.gaussian_filter(rng.normal(size=(height, width)), sigma)
    return field > level * field.std()


def from_ascii(rows):
    return np.array([[ch == "#" for ch in row] for row in rows], dtype=bool)


def fixtures():
    rng = np.random.default_rng(20260214)
    out = {}
    for k, (sigma, level) in enumerate([(2.0, 0.3), (3.5, 0.0), (5.0, 0.8)]):
        out[f"blobs_{k}"] = blobs(rng, 96, 72, sigma, level)
    for k in range(4):
        out[f"fibers_{k}"] = fiber_mask(rng, 240, 180, 4, 8, 24)
    out["fibers_thick"] = fiber_mask(rng, 480, 360, 6, 20, 60)
    out["fibers_plain"] = fiber_mask(rng, 200, 150, 3, 6, 16, tails=False, holes=False)

    full = np.ones((20, 30), dtype=bool)
    out["border_full"] = full
    cross = np.zeros((41, 51), dtype=bool)
    cross[17:24, :] = True
    cross[:, 22:29] = True
    out["border_cross"] = cross
    frame = np.ones((30, 40), dtype=bool)
    frame[5:-5, 5:-5] = False
    out["border_frame"] = frame
    corners = np.zeros((32, 32), dtype=bool)
    corners[:7, :9] = corners[:6, -5:] = corners[-8:, :4] = corners[-6:, -6:] = True
    corners[12:20, 0:3] = corners[0:2, 12:22] = corners[29:32, 14:17] = corners[10:21, 30:32] = True
    out["border_corners"] = corners

    lines = np.zeros((60, 80), dtype=bool)
    for x0, y0, x1, y1 in [(2, 2, 77, 2), (2, 5, 2, 57), (6, 6, 50, 50), (75, 8, 30, 55),
                           (10, 40, 70, 28), (40, 10, 47, 58), (78, 59, 55, 59)]:
        draw_line(lines, x0, y0, x1, y1)
    out["lines_thin"] = lines
    stairs = np.zeros((30, 40), dtype=bool)
    for i in range(25):
        stairs[i, i] = stairs[i, i + 1] = True  # 4-connected staircase
        stairs[min(29, i + 4), 39 - i] = True  # diagonal
    yy, xx = np.mgrid[:30, :40]
    ring = np.abs(np.hypot(xx - 28, yy - 10) - 7) < 0.6
    out["lines_stairs_ring"] = stairs | ring

    blocks = np.zeros((24, 40), dtype=bool)
    for x, y in [(1, 1), (6, 2), (14, 1), (30, 8), (38, 22), (0, 22)]:
        blocks[y : y + 2, x : x + 2] = True
    blocks[10:13, 2:5] = True  # 3x3
    blocks[10:12, 10:13] = True  # 2x3
    for x, y in [(20, 4), (25, 15), (33, 2), (17, 20)]:
        blocks[y, x] = True  # isolated pixels
    blocks[17, 4:6] = True  # horizontal pair
    blocks[16:18, 9] = True  # vertical pair
    blocks[19, 12] = blocks[20, 13] = True  # diagonal pair
    blocks[21, 20] = blocks[20, 21] = True  # anti-diagonal pair
    out["blocks_and_specks"] = blocks
    out["two_by_two"] = np.ones((2, 2), dtype=bool)

    yy, xx = np.mgrid[:20, :24]
    out["checker_1"] = (xx + yy) % 2 == 0
    out["checker_2"] = ((xx // 2) + (yy // 2)) % 2 == 0
    out["checker_3_offset"] = (((xx + 1) // 3) + ((yy + 2) // 3)) % 2 == 1

    for p in [10, 30, 50, 70, 90]:
        out[f"noise_{p}"] = rng.random((40, 48)) < p / 100

    out["empty"] = np.zeros((7, 9), dtype=bool)
    out["one_pixel_image"] = np.ones((1, 1), dtype=bool)
    out["single_row"] = np.array([[1, 1, 1, 0, 1, 1, 0, 1, 1, 1, 1, 1]], dtype=bool)
    out["single_column"] = np.ones((9, 1), dtype=bool)

    out["pca_shapes"] = from_ascii([
        "..........................................",
        ".#######.......#..........#######.........",
        "....#..........#.............#............",
        "....#.......#######..........#............",
        "....#..........#.............#............",
        "...............#..........#######.........",
        ".........................................#",
        "..#.#.#.#.#.............................#.",
        "..#########...........................##..",
        "......................................#...",
        ".....................................#....",
        "..#####......#.......................#....",
        "..#...#......##......................##...",
        "..#.#.#......#.#......................##..",
        "..#...#......#..#.......................#.",
        "..#####......#...#.......................#",
    ])
    spiral = np.zeros((70, 70), dtype=bool)
    for t in np.linspace(0.3, 4.2 * np.pi, 900):
        disk_stamp(spiral, 35 + 2.3 * t * np.cos(t), 35 + 2.3 * t * np.sin(t), 2.5)
    out["curled_fiber"] = spiral
    # A full camera frame, from its own generator so the fixtures above stay put.
    frame_rng = np.random.default_rng(20260215)
    out["fibers_full_frame"] = fiber_mask(frame_rng, 1600, 1200, 12, 20, 60)
    return out


def label_components(mask):
    labels, count = ndi.label(mask, structure=np.ones((3, 3), dtype=bool))
    return labels, count


def describe(name, mask):
    mask = mask.astype(bool)
    skeleton = thin(mask)
    ends = endpoint_mask(skeleton)
    if mask.size <= 20_000:
        assert (ends == endpoint_mask_by_label(skeleton)).all(), name
    labels, count = label_components(mask)
    components = []
    for label in range(1, count + 1):
        ys, xs = np.nonzero(labels == label)  # raster order
        first = [int(xs[0]), int(ys[0])]
        in_component = labels == label
        sy, sx = np.nonzero(skeleton & in_component)
        skeleton_pixels = list(zip(sx.tolist(), sy.tolist()))
        cy, cx = np.nonzero(ends & in_component)
        candidates = list(zip(cx.tolist(), cy.tolist()))
        chosen, rule = paper_ends(skeleton_pixels, candidates)
        components.append({
            "first_pixel": first,
            "skeleton_pixel_count": len(skeleton_pixels),
            "candidates": [list(p) for p in raster_sorted(candidates)],
            "ends": [list(p) for p in chosen],
            "rule": rule,
        })
    components.sort(key=lambda c: (c["first_pixel"][1], c["first_pixel"][0]))
    ey, ex = np.nonzero(ends)
    return skeleton, {
        "name": name,
        "width": int(mask.shape[1]),
        "height": int(mask.shape[0]),
        "foreground_pixels": int(mask.sum()),
        "skeleton_pixels": int(skeleton.sum()),
        "endpoints": [[int(x), int(y)] for x, y in zip(ex, ey)],
        "components": components,
    }


def save_png(path, mask):
    Image.fromarray(mask.astype(np.uint8) * 255, mode="L").save(path, optimize=True)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    for old in OUT.glob("*"):
        old.unlink()
    names = []
    for name, mask in fixtures().items():
        skeleton, record = describe(name, mask)
        save_png(OUT / f"{name}.png", mask)
        save_png(OUT / f"{name}.thin.png", skeleton)
        (OUT / f"{name}.json").write_text(json.dumps(record, separators=(",", ":")) + "\n")
        names.append(name)
        rules = [c["rule"] for c in record["components"]]
        print(f"{name:20s} {record['width']}x{record['height']} components={len(rules)} "
              f"pca={rules.count('principal_axis_extremes')} skeleton={record['skeleton_pixels']}")
    (OUT / "index.json").write_text(json.dumps({"fixtures": names}, indent=1) + "\n")


if __name__ == "__main__":
    main()
