#!/usr/bin/env python3
"""Writes the distance-transform fixtures the skeleton-graph tests compare with.

The reference is scipy.ndimage.distance_transform_edt (exact Euclidean distance of each
foreground pixel to the nearest background pixel). Run it in any environment with numpy and
scipy, from the repository root:

    python3 -m venv /tmp/oracle-venv && /tmp/oracle-venv/bin/pip install numpy scipy
    /tmp/oracle-venv/bin/python tests/oracle/make_graph_fixtures.py

It rewrites tests/oracle/fixtures/graph_edt.json; the Rust test needs no Python.
"""

import json
import pathlib

import numpy as np
from scipy import ndimage

OUT = pathlib.Path(__file__).resolve().parent / "fixtures" / "graph_edt.json"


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


if __name__ == "__main__":
    main()
