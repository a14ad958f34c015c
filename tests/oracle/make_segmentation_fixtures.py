#!/usr/bin/env python3
"""Writes the oracle fixtures for the segmentation stages (paper sections 3.1
and 3.5) to tests/fixtures/segmentation/, computed with SciPy, scikit-image
and NumPy, for tests/segmentation_parity.rs.

Run from the repository root in a virtual environment with
numpy, scipy, scikit-image and pillow installed:

    python3 -m venv /tmp/oracle-venv
    /tmp/oracle-venv/bin/pip install numpy scipy scikit-image pillow
    /tmp/oracle-venv/bin/python tests/oracle/make_segmentation_fixtures.py

Everything is seeded, so a rerun with the same library versions rewrites the
same files. The library versions used are recorded in the manifest.
"""

import json
import pathlib
import struct
import sys

import numpy as np
import scipy
import scipy.ndimage as ndi
import skimage
from PIL import Image
from skimage.filters import threshold_otsu
from skimage.measure import label, regionprops

OUT = pathlib.Path(__file__).resolve().parents[1] / "fixtures" / "segmentation"
RNG = np.random.default_rng(20240611)


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------

def save_png(name, array):
    """8-bit, 16-bit (labels too) or boolean (as 0/255) PNG."""
    if array.dtype == bool:
        array = array.astype(np.uint8) * 255
    if array.dtype == np.uint8:
        Image.fromarray(array, mode="L").save(OUT / name, optimize=True)
    elif array.dtype == np.uint16:
        Image.fromarray(array).save(OUT / name)
    else:
        raise TypeError(f"{name}: cannot store {array.dtype}")
    # Read back to make sure the PNG holds exactly these samples.
    back = np.asarray(Image.open(OUT / name))
    want = array if array.dtype != bool else array.astype(np.uint8) * 255
    assert back.shape == want.shape and np.array_equal(back.astype(np.int64), want.astype(np.int64)), name
    return name


# --------------------------------------------------------------------------
# Synthetic scenes
# --------------------------------------------------------------------------

def curve_distance(shape, control_points, samples=200):
    """Distance of every pixel centre to a quadratic Bezier curve."""
    (x0, y0), (x1, y1), (x2, y2) = control_points
    t = np.linspace(0.0, 1.0, samples)
    cx = (1 - t) ** 2 * x0 + 2 * (1 - t) * t * x1 + t ** 2 * x2
    cy = (1 - t) ** 2 * y0 + 2 * (1 - t) * t * y1 + t ** 2 * y2
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    d2 = (xx[..., None] - cx) ** 2 + (yy[..., None] - cy) ** 2
    return np.sqrt(d2.min(axis=-1))


def fiber_scene(shape, n_fibers, dark=True, gradient=0.0, noise=8.0, holes=True):
    """Thick curved fibers (with small holes) and a few specks on a noisy
    background; intensity in [0, 1] before quantisation."""
    h, w = shape
    fiber = np.zeros(shape, dtype=bool)
    for _ in range(n_fibers):
        pts = [(RNG.uniform(0, w), RNG.uniform(0, h)) for _ in range(3)]
        fiber |= curve_distance(shape, pts) <= RNG.uniform(1.5, 3.5)
    if holes:
        fiber &= RNG.random(shape) > 0.03
    for _ in range(4):
        y, x = RNG.integers(0, h), RNG.integers(0, w)
        fiber[max(0, y - 1):y + 1, max(0, x - 1):x + 2] = True
    yy, xx = np.mgrid[0:h, 0:w]
    light = 0.85 * (1.0 - gradient * (xx / w + 0.5 * yy / h) / 1.5)
    value = np.where(fiber, light * 0.35, light) if dark else np.where(fiber, 0.8, 0.2 * light / 0.85)
    return value + RNG.normal(0.0, noise / 255.0, shape)


def to_u8(value):
    return np.clip(np.round(value * 255.0), 0, 255).astype(np.uint8)


def to_u16(value, top=65535):
    return np.clip(np.round(value * top), 0, top).astype(np.uint16)


# --------------------------------------------------------------------------
# MATLAB semantics computed with NumPy
# --------------------------------------------------------------------------

def im2uint8(image):
    """MATLAB im2uint8: uint16 v -> round(v / 257); no value is half-way
    because 257 is odd, so NumPy's round-half-even does not matter."""
    if image.dtype == np.uint8:
        return image
    return np.round(image.astype(np.float64) / 257.0).astype(np.uint8)


def graythresh(image):
    """MATLAB graythresh: 256-bin imhist of im2uint8(I), between-class
    variance from cumulative sums, the mean of all maximising 1-based
    indices, level = (idx - 1) / 255. skimage.filters.threshold_otsu takes
    the first maximum instead (np.argmax), so tied maxima - the plateaus an
    empty stretch of histogram between two modes produces - need this.
    NumPy's cumsum adds in order, as the Rust code does, so ties are
    bit-identical on both sides."""
    counts = np.bincount(im2uint8(image).ravel(), minlength=256).astype(np.float64)
    p = counts / counts.sum()
    omega = np.cumsum(p)
    mu = np.cumsum(p * np.arange(1, 257))
    mu_t = mu[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma_b2 = (mu_t * omega - mu) ** 2 / (omega * (1 - omega))
    finite = sigma_b2[~np.isnan(sigma_b2)]
    if finite.size == 0 or not np.isfinite(finite.max()):
        return 0.0, []
    maxval = finite.max()
    idx = np.flatnonzero(sigma_b2 == maxval) + 1
    return float((idx.mean() - 1) / 255.0), idx.tolist()


def f64_bits(value):
    """The exact bits of a float64 as 16 hex digits: JSON number parsers
    (serde_json's default among them) may be off by an ulp, and the level
    is compared for equality."""
    return struct.pack(">d", value).hex()


def im2bw(image, level):
    top = 255.0 if image.dtype == np.uint8 else 65535.0
    return image.astype(np.float64) > top * level


def matlab_major_axis(region):
    """MATLAB regionprops MajorAxisLength from skimage's central moments.
    skimage's axis_major_length is 4*sqrt(largest inertia eigenvalue) from
    the bare second moments; MATLAB adds 1/12 (the variance of a unit pixel)
    to uxx and uyy first, so skimage reads shorter. mu[p, q] sums
    (row - r0)^p (col - c0)^q, hence uyy = mu[2, 0], uxx = mu[0, 2]."""
    mu = region.moments_central
    n = mu[0, 0]
    uyy = mu[2, 0] / n + 1.0 / 12.0
    uxx = mu[0, 2] / n + 1.0 / 12.0
    uxy = mu[1, 1] / n
    common = np.sqrt((uxx - uyy) ** 2 + 4 * uxy ** 2)
    major = 2 * np.sqrt(2) * np.sqrt(uxx + uyy + common)
    # Without the 1/12 terms the formula must give skimage's own value.
    bare = 2 * np.sqrt(2) * np.sqrt(uxx + uyy - 1.0 / 6.0 + common)
    assert abs(bare - region.axis_major_length) <= 1e-9 * max(1.0, bare), (bare, region.axis_major_length)
    return float(major)


def regions_of(labels):
    out = []
    for r in regionprops(labels):
        min_row, min_col, max_row, max_col = r.bbox
        out.append({
            "label": int(r.label),
            "pixel_count": int(r.area),
            "bbox": [int(min_col), int(min_row), int(max_col - min_col), int(max_row - min_row)],
            "major_axis_length": matlab_major_axis(r),
        })
    return out


# --------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------

def otsu_fixtures():
    cases = {
        "otsu_dark_fibers": to_u8(fiber_scene((60, 80), 3)),
        "otsu_light_fibers": to_u8(fiber_scene((60, 80), 2, dark=False)),
        "otsu_uneven": to_u8(fiber_scene((60, 80), 3, gradient=0.6)),
        # Overlapping modes: a single maximum, no plateau.
        "otsu_noisy": to_u8(fiber_scene((60, 80), 3, noise=45.0)),
        "otsu_noisy_16bit": to_u16(fiber_scene((48, 64), 3, noise=40.0)),
        "otsu_16bit": to_u16(fiber_scene((48, 64), 3, noise=5.0)),
        "otsu_12bit_in_16bit": to_u16(fiber_scene((48, 64), 2), top=4095),
        # Two values: every bin between them ties; MATLAB takes the middle.
        "otsu_two_levels": np.where(RNG.random((20, 30)) < 0.3, 40, 180).astype(np.uint8),
        # Gaps in a three-mode histogram give a plateau at the maximum too.
        "otsu_three_levels": RNG.choice(np.array([20, 21, 120, 250], dtype=np.uint8),
                                        size=(25, 25), p=[0.2, 0.2, 0.3, 0.3]),
        "otsu_constant": np.full((10, 12), 77, dtype=np.uint8),
    }
    out = []
    for name, image in cases.items():
        level, tied = graythresh(image)
        entry = {"image": save_png(f"{name}.png", image), "bit_depth": 8 if image.dtype == np.uint8 else 16,
                 "level": level, "level_bits": f64_bits(level), "tied_indices": tied,
                 "above_level": save_png(f"{name}_above.png", im2bw(image, level))}
        u8 = im2uint8(image)
        if u8.min() != u8.max():
            sk = int(threshold_otsu(u8))
            entry["skimage_threshold_u8"] = sk
            # skimage agrees with the first of the tied bins (1-based idx - 1).
            assert sk == tied[0] - 1, (name, sk, tied)
        out.append(entry)
    return out


def binary_cases():
    smooth = ndi.gaussian_filter(RNG.random((50, 70)), 2.5)
    blobs = smooth > np.quantile(smooth, 0.55)
    speckle = RNG.random((40, 40)) < 0.35
    rings = np.zeros((30, 40), dtype=bool)
    yy, xx = np.mgrid[0:30, 0:40]
    for cy, cx, r in [(8, 8, 6), (20, 30, 8), (15, 15, 3), (0, 39, 5)]:
        d = np.hypot(yy - cy, xx - cx)
        rings |= (d <= r) & (d > r - 1.6)
    # A hole closed only diagonally stays open to the outside (4-connected background).
    rings[25:29, 2:6] = True
    rings[26:28, 3:5] = False
    rings[25, 2] = False
    fibers = fiber_scene((60, 80), 4) < 0.5
    return {"bin_blobs": blobs, "bin_speckle": speckle, "bin_rings": rings, "bin_fibers": fibers}


def fill_and_label_fixtures():
    fills, comps = [], []
    for name, mask in binary_cases().items():
        filled = ndi.binary_fill_holes(mask)
        fills.append({"input": save_png(f"{name}.png", mask),
                      "filled": save_png(f"{name}_filled.png", filled)})
        for suffix, m in [("", mask), ("_filled", filled)]:
            labels = label(m, connectivity=2)
            assert labels.max() < 65536
            comps.append({"input": f"{name}{suffix}.png",
                          "labels": save_png(f"{name}{suffix}_labels.png", labels.astype(np.uint16)),
                          "regions": regions_of(labels)})
    return fills, comps


def median_fixtures():
    out = []
    img8 = to_u8(fiber_scene((48, 64), 3, gradient=0.5, noise=20.0))
    save_png("median_u8.png", img8)
    for size in [3, 5, 9, 51]:
        result = ndi.median_filter(img8, size=size, mode="nearest")
        out.append({"input": "median_u8.png", "size": size,
                    "output": save_png(f"median_u8_{size}.png", result)})
    # 16-bit with fewer than 4096 levels: the Rust filter is exact there.
    img16 = (20000 + to_u16(fiber_scene((30, 40), 2, noise=30.0), top=4000)).astype(np.uint16)
    save_png("median_u16.png", img16)
    for size in [3, 7]:
        result = ndi.median_filter(img16, size=size, mode="nearest")
        out.append({"input": "median_u16.png", "size": size,
                    "output": save_png(f"median_u16_{size}.png", result)})
    return out


def flat_field(image, background):
    """out = image * mean(background) / max(background, 1), rounded half up
    (floor(x + 0.5), as Rust's round for non-negative x) and clipped. The
    mean of integer samples is exact in float64 however it is summed."""
    top = 255 if image.dtype == np.uint8 else 65535
    mean = background.astype(np.float64).sum() / background.size
    ratio = image.astype(np.float64) * mean / np.maximum(background.astype(np.float64), 1.0)
    return np.clip(np.floor(ratio + 0.5), 0, top).astype(image.dtype)


def segment_reference(image, polarity, median_window, ratio=0.3):
    """The whole segmentation with the oracles: median (odd windows only,
    where scipy's centre is the documented one), flat field, graythresh and
    im2bw, binary_fill_holes, label and the major-axis rule."""
    if median_window > 1:
        image = flat_field(image, ndi.median_filter(image, size=median_window, mode="nearest"))
    level, _ = graythresh(image)
    above = im2bw(image, level)
    if polarity == "auto":
        polarity = "light" if above.sum() < (~above).sum() else "dark"
    fibers = above if polarity == "light" else ~above
    labels = label(ndi.binary_fill_holes(fibers), connectivity=2)
    regions = regions_of(labels)
    longest = max((r["major_axis_length"] for r in regions), default=0.0)
    kept = [r for r in regions if r["major_axis_length"] >= ratio * longest]
    kept_labels = np.where(np.isin(labels, [r["label"] for r in kept]), labels, 0)
    return level, polarity, kept_labels, kept


def segment_fixtures():
    cases = [
        ("seg_dry", to_u8(fiber_scene((72, 96), 3)), "auto", 0),
        ("seg_light", to_u8(fiber_scene((72, 96), 3, dark=False)), "auto", 0),
        ("seg_wet", to_u8(fiber_scene((72, 96), 3, gradient=0.9, noise=4.0)), "dark", 0),
        ("seg_wet", None, "dark", 25),
        ("seg_16bit", to_u16(fiber_scene((60, 80), 2)), "auto", 0),
    ]
    out = []
    for name, image, polarity, window in cases:
        if image is None:
            image = np.asarray(Image.open(OUT / f"{name}.png"))
        else:
            save_png(f"{name}.png", image)
        level, used, kept_labels, kept = segment_reference(image, polarity, window)
        out.append({"image": f"{name}.png", "polarity": polarity, "median_window": window,
                    "level": level, "level_bits": f64_bits(level), "polarity_used": used,
                    "mask": save_png(f"{name}_median{window}_mask.png", kept_labels > 0),
                    "labels": save_png(f"{name}_median{window}_labels.png", kept_labels.astype(np.uint16)),
                    "components": kept})
    return out


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    for old in OUT.glob("*.png"):
        old.unlink()
    fills, comps = fill_and_label_fixtures()
    manifest = {
        "generated_by": "tests/oracle/make_segmentation_fixtures.py",
        "versions": {"python": sys.version.split()[0], "numpy": np.__version__,
                     "scipy": scipy.__version__, "scikit-image": skimage.__version__},
        "otsu": otsu_fixtures(),
        "fill_holes": fills,
        "components": comps,
        "median": median_fixtures(),
        "segment": segment_fixtures(),
    }
    (OUT / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    total = sum(f.stat().st_size for f in OUT.iterdir())
    print(f"wrote {len(list(OUT.iterdir()))} files, {total / 1024:.0f} KiB, to {OUT}")


if __name__ == "__main__":
    main()
