#!/usr/bin/env python3
"""Writes the fixtures the skeleton-graph segmentation tests compare with.

The references are scipy.ndimage: distance_transform_edt (exact Euclidean distance of each
foreground pixel to the nearest background pixel), for graph_edt.json; binary_erosion and
binary_dilation with a disk (the opening that line cutting uses) and binary_fill_holes with
label (the holes narrow enough to fill), for graph_lines.json. Run it in any environment with
numpy and scipy, from the repository root:

    python3 -m venv /tmp/oracle-venv && /tmp/oracle-venv/bin/pip install numpy scipy
    /tmp/oracle-venv/bin/python tests/oracle/make_graph_fixtures.py

It rewrites both files in tests/oracle/fixtures; the Rust tests need no Python.
"""

import json
import pathlib

import numpy as np
from scipy import ndimage

OUT = pathlib.Path(__file__).resolve().parent / "fixtures" / "graph_edt.json"
LINES_OUT = OUT.parent / "graph_lines.json"


def random_masks(rng):
    for density in (0.2, 0.5, 0.8, 0.95):
        h, w = rng.integers(5, 40, size=2)
        yield f"random density {density}", rng.random((h, w)) < density


def fiber_masks():
    yy, xx = np.mgrid[0:41, 0:61]
    yield "disk r=15", (xx - 30) ** 2 + (yy - 20) ** 2 <= 15**2
    yield "ring", np.abs(np.hypot(xx - 30, yy - 20) - 12) <= 3.2
    # A curved band 7 px wide along a sine.
    yield "sine band", np.abs(yy - (20 + 10 * np.sin(xx / 8.0))) <= 3.5
    # Two crossing bars.
    yield "crossing", (np.abs(yy - 20) <= 3) | (np.abs(xx - yy - 10) <= 4)
    # Touching the array border: outside the array is not background for scipy.
    yield "border bar", (yy <= 4)


def ascii_rows(mask):
    return ["".join("#" if v else "." for v in row) for row in mask]


def disk_footprint(radius):
    """The pixel offsets shorter than radius."""
    reach = int(np.ceil(radius))
    yy, xx = np.mgrid[-reach:reach + 1, -reach:reach + 1]
    return xx**2 + yy**2 < radius**2


def opening(mask, radius):
    """Erosion with pixels outside the array as foreground (a fiber leaving the frame), then
    dilation within the array."""
    footprint = disk_footprint(radius)
    core = ndimage.binary_erosion(mask, structure=footprint, border_value=1)
    return ndimage.binary_dilation(core, structure=footprint, border_value=0) & mask


def narrow_holes_filled(mask, max_width):
    """Fills the holes (background not 4-connected to the border) whose deepest pixel, by
    the distance transform, gives a width 2 d - 1 of at most max_width."""
    holes = ndimage.binary_fill_holes(mask) & ~mask
    labels, count = ndimage.label(holes)
    depth = ndimage.distance_transform_edt(holes)
    out = mask.copy()
    for k in range(1, count + 1):
        hole = labels == k
        if 2.0 * depth[hole].max() - 1.0 <= max_width:
            out |= hole
    return out


def line_masks(rng):
    yy, xx = np.mgrid[0:41, 0:61]
    yield "bar crossed by a line", (np.abs(xx - 20) <= 4) | (np.abs(yy - 0.3 * xx - 10) <= 1.2)
    yield "sine band", np.abs(yy - (20 + 10 * np.sin(xx / 8.0))) <= 3.5
    yield "ring", np.abs(np.hypot(xx - 30, yy - 20) - 12) <= 3.2
    yield "border bar", (yy <= 4) | ((xx == 30) & (yy < 30))
    yield "random density 0.8", rng.random((30, 40)) < 0.8


def hole_masks(rng):
    yy, xx = np.mgrid[0:41, 0:61]
    tube = (np.abs(yy - 20) <= 5) & (xx >= 5) & (xx <= 55)
    lumen = (np.abs(yy - 20) <= 2) & (xx >= 8) & (xx <= 52)
    yield "tube", tube & ~lumen
    loop = np.abs(np.hypot(xx - 30, yy - 20) - 15) <= 2.0
    yield "loop with a tube inside", loop | (tube & ~lumen & (xx > 22) & (xx < 38))
    yield "random density 0.6", rng.random((30, 40)) < 0.6


def line_cases(rng):
    openings = [
        {"name": name, "radius": radius, "rows": ascii_rows(mask), "opened": ascii_rows(opening(mask, radius))}
        for name, mask in line_masks(rng)
        for radius in (1.5, 2.5, 3.0, 4.2)
    ]
    holes = [
        {"name": name, "max_width": width, "rows": ascii_rows(mask),
         "filled": ascii_rows(narrow_holes_filled(mask, width))}
        for name, mask in hole_masks(rng)
        for width in (1.0, 3.0, 8.0)
    ]
    return {"source": "scipy.ndimage binary_erosion/binary_dilation, binary_fill_holes, label",
            "openings": openings, "holes": holes}


def main():
    rng = np.random.default_rng(20261213)
    cases = []
    for name, mask in list(random_masks(rng)) + list(fiber_masks()):
        mask = np.asarray(mask, dtype=bool)
        if mask.all():
            continue
        distance = ndimage.distance_transform_edt(mask)
        cases.append(
            {
                "name": name,
                "rows": ["".join("#" if v else "." for v in row) for row in mask],
                "distance": [float(v) for v in distance.ravel()],
            }
        )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"source": "scipy.ndimage.distance_transform_edt", "cases": cases}))
    print(f"wrote {len(cases)} cases to {OUT}")
    LINES_OUT.write_text(json.dumps(line_cases(np.random.default_rng(20261217))))
    print(f"wrote {LINES_OUT}")


if __name__ == "__main__":
    main()
