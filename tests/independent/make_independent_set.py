#!/usr/bin/env python3
"""Independent synthetic test set for the fiber-ends detector.

Renders backlit (transmitted-light) microscope images of single pulp fibers
on a glass table, as a 1600x1200 8-bit monochrome camera sees them, with
ground truth in the JSON schema that `fiber-ends evaluate --data` reads.
This generator was written without looking at the project's own generator
(`src/synth`); its models are its own (see README.md next to this file).

Set-up (any venv location of your choice, outside the repository):

    python3 -m venv ~/venvs/fiber-ind
    ~/venvs/fiber-ind/bin/pip install numpy scipy scikit-image pillow

Run from the repository root:

    ~/venvs/fiber-ind/bin/python tests/independent/make_independent_set.py \
        --out target/independent-set --n 20 --seed 1 --scenario all

Writes DIR/<scenario>_<index:04>.png (8-bit gray) and .json (ground truth).
The output is a deterministic function of (seed, scenario, index, width,
height) and of the numpy/scipy versions.

Physical model, in short:
  * geometry: centreline integrated from a smooth random curvature profile
    (spline through random control values, scaled to a total turning angle
    drawn per scenario; U / hook / S / random shapes when curled), plus
    micro-waviness and occasional kinks; width varies slowly along the
    fiber, collapsed ribbons twist (narrower and darker where seen edge-on),
    ends are cut (flat, oblique, ragged), tapered (rounded narrow tip) or
    frayed (cut with fibrils out of the end face);
  * optics of the fiber: Beer-Lambert absorbance of the path length through
    a solid cylinder, a hollow tube (lighter lumen) or a collapsed ribbon
    (flat with thicker folded edges); light lost at steep surfaces by
    refraction (dark rims, weaker in water); a lens-like bright axial line;
    pits; fibrils (thin hairs, lighter than the fiber);
  * sample plane: trash particles and fines (< 200 um), wet films and
    droplets (lens-like brightness, dark refractive rims), specular glints;
  * illumination: tilt, vignetting and low-frequency blotches;
  * camera: defocus PSF (Gaussian or disk), out-of-focus dust, Poisson shot
    noise, read noise, PRNU, row noise, 8-bit quantisation and saturation.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import zlib

import numpy as np
from PIL import Image
from scipy import ndimage, spatial
from scipy.interpolate import CubicSpline

SCENARIOS = ["ind_dry", "ind_curled", "ind_wet", "ind_faint", "ind_border"]

# Camera: 1600x1200 sensor with 5.5 um pixels behind a 0.23x-3.5x zoom.
SENSOR_PIXEL_UM = 5.5
ZOOM_RANGE = (0.23, 3.5)

DS = 0.5  # centreline sampling step, px


# --------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------

def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def smooth_noise_1d(rng, n, corr_samples):
    """Zero-mean, unit-std smooth random sequence of length n."""
    corr_samples = max(corr_samples, 1.0)
    step = max(1.0, corr_samples / 4.0)  # long correlations: filter on a coarse grid
    sig = corr_samples / step
    m = int(math.ceil((n - 1) / step)) + 2
    pad = int(3 * sig) + 1
    z = rng.normal(size=m + 2 * pad)
    z = ndimage.gaussian_filter1d(z, sig, mode="reflect")[pad:pad + m]
    # theoretical std of Gaussian-filtered unit white noise (not the sample std,
    # which is tiny when the sequence is short against the correlation length)
    z = z * math.sqrt(2.0 * math.sqrt(math.pi) * sig)
    if step == 1.0:
        return z[:n]
    return np.interp(np.arange(n) / step, np.arange(m), z)


def tangents(pts):
    t = np.gradient(pts, axis=0)
    nrm = np.linalg.norm(t, axis=1, keepdims=True)
    nrm[nrm == 0] = 1.0
    return t / nrm


def arc_length(pts):
    if len(pts) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def resample_polyline(pts, step):
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= step:
        return pts.copy()
    n = int(math.ceil(s[-1] / step)) + 1
    si = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(si, s, pts[:, 0]), np.interp(si, s, pts[:, 1])], axis=1)


# --------------------------------------------------------------------------
# tube rasteriser: evaluates a field around a sampled centreline, with
# supersampling, only in a band around the curve, inside a bounding patch
# --------------------------------------------------------------------------

def tube_field(H, W, pts, tan, reach, ss, fn, bg):
    """Render fn over the pixels within `reach` px of the polyline pts.

    fn(j, dist, lat, along, P) gets, per sub-pixel sample: the index j of the
    nearest centreline sample, the distance to it, the signed lateral and
    along-tangent offsets, and the sub-pixel positions P (x, y); it returns
    the field value there. Sub-pixels whose nearest sample is farther than
    `reach` get bg. Returns (y0, x0, patch) or None when off the image.
    """
    m = reach + 2.0
    x0 = int(math.floor(max(pts[:, 0].min() - m, -m)))
    x1 = int(math.ceil(min(pts[:, 0].max() + m, W - 1 + m)))
    y0 = int(math.floor(max(pts[:, 1].min() - m, -m)))
    y1 = int(math.ceil(min(pts[:, 1].max() + m, H - 1 + m)))
    if x1 < x0 or y1 < y0:
        return None
    ch, cw = y1 - y0 + 1, x1 - x0 + 1
    raster = np.ones((ch, cw), bool)
    ix = np.round(pts[:, 0] - x0).astype(np.int64)
    iy = np.round(pts[:, 1] - y0).astype(np.int64)
    ok = (ix >= 0) & (ix < cw) & (iy >= 0) & (iy < ch)
    if not ok.any():
        return None
    raster[iy[ok], ix[ok]] = False
    dist = ndimage.distance_transform_edt(raster)
    # crop the canvas to the image
    cx0, cy0 = max(x0, 0), max(y0, 0)
    cx1, cy1 = min(x1, W - 1), min(y1, H - 1)
    if cx1 < cx0 or cy1 < cy0:
        return None
    dist = dist[cy0 - y0:cy1 - y0 + 1, cx0 - x0:cx1 - x0 + 1]
    ph, pw = dist.shape
    by, bx = np.nonzero(dist <= reach + 1.5)
    patch = np.full((ph, pw), bg, np.float64)
    if by.size == 0:
        return cy0, cx0, patch
    o = (np.arange(ss) + 0.5) / ss - 0.5
    ox, oy = np.meshgrid(o, o)
    ox, oy = ox.ravel(), oy.ravel()
    Px = (bx[:, None] + cx0 + ox[None, :]).ravel()
    Py = (by[:, None] + cy0 + oy[None, :]).ravel()
    P = np.stack([Px, Py], axis=1)
    tree = spatial.cKDTree(pts)
    d, j = tree.query(P, k=1, distance_upper_bound=reach + 0.75)
    val = np.full(P.shape[0], bg, np.float64)
    hit = np.isfinite(d)
    if hit.any():
        jj = j[hit]
        rel = P[hit] - pts[jj]
        tt = tan[jj]
        lat = rel[:, 0] * tt[:, 1] * -1.0 + rel[:, 1] * tt[:, 0]  # t x rel (normal = (-ty, tx))
        along = rel[:, 0] * tt[:, 0] + rel[:, 1] * tt[:, 1]
        val[hit] = fn(jj, d[hit], lat, along, P[hit])
    patch[by, bx] = val.reshape(-1, ss * ss).mean(axis=1)
    return cy0, cx0, patch


def multiply_into(img, res):
    if res is None:
        return
    y0, x0, p = res
    img[y0:y0 + p.shape[0], x0:x0 + p.shape[1]] *= p


def add_into(img, res):
    if res is None:
        return
    y0, x0, p = res
    img[y0:y0 + p.shape[0], x0:x0 + p.shape[1]] += p


# --------------------------------------------------------------------------
# scenarios
# --------------------------------------------------------------------------

def scenario_params(name):
    base = dict(
        wet=False, curl="moderate", tau=(0.30, 0.65), n_rel=0.53, rim_beta=(0.3, 0.8),
        full_well=(4000.0, 15000.0), read_noise=(0.5, 2.0), vignette=(0.03, 0.25),
        tilt=(0.0, 0.12), border_frac=0.0, p_cross=0.08, fibrillation=(0.2, 1.5),
        trash=(2, 16), fines=(0, 7), dust=(0, 7), axial=(0.0, 0.25),
    )
    if name == "ind_dry":
        pass
    elif name == "ind_curled":
        base.update(curl="strong", tau=(0.30, 0.70))
    elif name == "ind_wet":
        base.update(wet=True, tau=(0.40, 0.80), n_rel=0.15, rim_beta=(0.1, 0.4),
                    vignette=(0.10, 0.40), tilt=(0.05, 0.20), p_cross=0.06,
                    axial=(0.05, 0.6), dust=(1, 9))
    elif name == "ind_faint":
        base.update(tau=(0.80, 0.93), n_rel=0.25, rim_beta=(0.0, 0.12),
                    full_well=(1000.0, 3500.0), read_noise=(1.0, 3.0), p_cross=0.05,
                    axial=(0.0, 0.1))
    elif name == "ind_border":
        base.update(tau=(0.30, 0.70), border_frac=0.7, p_cross=0.05)
    else:
        raise ValueError(f"unknown scenario {name}")
    return base


# --------------------------------------------------------------------------
# fiber geometry
# --------------------------------------------------------------------------

def curvature_shape(rng, n, L, curl):
    """Unit-free curvature shape g(s) on n samples and the total turning (rad)."""
    s = np.linspace(0.0, 1.0, n)
    if curl == "strong":
        kind = rng.choice(["U", "hook", "S", "random"], p=[0.3, 0.25, 0.3, 0.15])
        turn = rng.uniform(2.2, 5.3)
    else:
        kind = "random"
        u = rng.random()
        if u < 0.35:
            turn = rng.uniform(0.02, 0.3)
        elif u < 0.8:
            turn = rng.uniform(0.3, 1.2)
        else:
            turn = rng.uniform(1.2, 2.3)
            kind = rng.choice(["random", "U", "S"], p=[0.5, 0.3, 0.2])
    if kind == "U":
        nc = rng.integers(3, 6)
        ctrl = 1.0 + 0.35 * rng.normal(size=nc)
    elif kind == "hook":
        nc = 6
        ctrl = 0.15 + 0.2 * rng.normal(size=nc)
        k = rng.integers(0, 2)
        ctrl[0 if k == 0 else -1] += 3.0
        ctrl[1 if k == 0 else -2] += 1.5
    elif kind == "S":
        nc = rng.integers(4, 7)
        ctrl = np.where(np.arange(nc) < nc / 2, 1.0, -1.0) + 0.3 * rng.normal(size=nc)
    else:
        nc = int(rng.integers(2, 6) + min(L / 400.0, 4))
        ctrl = rng.normal(size=nc) + rng.normal(0.0, 0.5)
    ctrl = ctrl * rng.choice([-1.0, 1.0])
    sc = np.linspace(0.0, 1.0, len(ctrl))
    if len(ctrl) >= 3:
        g = CubicSpline(sc, ctrl, bc_type="natural")(s)
    else:
        g = np.interp(s, sc, ctrl)
    return g, turn, kind


def make_fiber_shape(rng, spec, P):
    """Local-frame centreline (from origin, heading +x), radii and amplitudes."""
    L = spec["length_px"]
    R0 = spec["radius_px"]
    n = max(int(round(L / DS)), 4) + 1
    s = np.linspace(0.0, L, n)
    ds = s[1] - s[0]
    g, turn, kind = curvature_shape(rng, n, L, P["curl"])
    th = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * ds)])
    span = th.max() - th.min()
    kappa = g * (turn / span if span > 1e-9 else 0.0)
    # micro-waviness: small, short-correlated curvature noise
    corr = rng.uniform(15.0, 60.0) / ds
    kappa = kappa + smooth_noise_1d(rng, n, corr) * rng.uniform(0.02, 0.08) / (corr * ds) ** 0.5 * 0.3
    kmax = 1.0 / (1.4 * R0)
    kappa = np.clip(kappa, -kmax, kmax)
    # kinks: short, sharp bends (with a darker dislocation band)
    A_mult = np.ones(n)
    nk = rng.poisson(0.25 * spec["length_um"] / 1000.0 * (1.5 if P["curl"] == "strong" else 1.0))
    for _ in range(nk):
        sk = rng.uniform(0.12, 0.88) * L
        dth = rng.choice([-1.0, 1.0]) * rng.uniform(0.25, 0.9)
        sig = rng.uniform(0.3, 0.8) * 2 * R0
        gk = np.exp(-0.5 * ((s - sk) / sig) ** 2) / (sig * math.sqrt(2 * math.pi))
        kappa = kappa + dth * gk
        A_mult *= 1.0 + rng.uniform(0.05, 0.2) * np.exp(-0.5 * ((s - sk) / (0.35 * R0 + 1)) ** 2)
    th = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    thm = 0.5 * (th[1:] + th[:-1])
    steps = np.stack([np.cos(thm), np.sin(thm)], axis=1) * ds
    pts = np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)])

    # width profile
    r = R0 * (1.0 + rng.uniform(0.03, 0.12) * smooth_noise_1d(rng, n, rng.uniform(60, 250) / ds))
    if spec["profile"] == "ribbon":
        A = r * spec["aspect"]
        for _ in range(rng.poisson(L / 500.0)):
            st = rng.uniform(0.1, 0.9) * L
            sig = rng.uniform(0.5, 1.5) * 2 * R0
            fmin = rng.uniform(0.45, 0.75)
            f = 1.0 - (1.0 - fmin) * np.exp(-((s - st) / sig) ** 2)
            r = r * f
            A = A / f
    else:
        A = r.copy()
    A = A * A_mult
    # ends
    for e, etype in enumerate(spec["ends"]):
        dist_end = s if e == 0 else (L - s)
        if etype == "taper":
            Lt = min(rng.uniform(1.5, 5.0) * 2 * R0, 0.3 * L)
            rtip = max(1.3, rng.uniform(0.15, 0.45) * R0)
            w = smoothstep(dist_end / Lt)
            rnew = rtip + (r - rtip) * w
            A = A * np.sqrt(rnew / r)  # walls keep their thickness as the tube narrows
            r = rnew
    return dict(s=s, pts=pts, r=r, A=A, kind=kind, turn=turn)


def profile_tables(rng, profile):
    q = np.linspace(0.0, 1.0, 1025)
    if profile == "cylinder":
        Pq = 2.0 * np.sqrt(np.clip(1 - q * q, 0, None))
        extra = {}
    elif profile == "tube":
        wf = rng.uniform(0.2, 0.5)
        qi = 1.0 - wf
        Pq = 2.0 * (np.sqrt(np.clip(1 - q * q, 0, None)) - np.sqrt(np.clip(qi * qi - q * q, 0, None)))
        extra = dict(wall=wf)
    else:  # collapsed ribbon: two flat walls, thicker folded edges
        pe = rng.uniform(4.0, 10.0)
        k = rng.uniform(0.2, 0.7)
        lum = rng.uniform(0.0, 0.3)
        Pq = 2.0 * np.sqrt(np.clip(1 - q ** pe, 0, None)) * (1 + k * np.exp(-((q - 0.86) / 0.07) ** 2))
        Pq *= 1.0 - lum * np.exp(-(q / 0.3) ** 2)
        extra = dict(edge=k, lumen=lum)
    Pq[-1] = 0.0
    dP = np.gradient(Pq, q)
    return q, Pq, dP, extra


def sample_fiber_spec(rng, P, um, wood):
    if wood == "softwood":
        L_um = float(np.clip(rng.lognormal(math.log(2400.0), 0.45), 800.0, 7000.0))
        D_um = rng.uniform(25.0, 60.0)
        profile = rng.choice(["ribbon", "tube", "cylinder"], p=[0.5, 0.3, 0.2])
    else:
        L_um = float(np.clip(rng.lognormal(math.log(950.0), 0.3), 600.0, 1800.0))
        D_um = rng.uniform(16.0, 32.0)
        profile = rng.choice(["cylinder", "tube", "ribbon"], p=[0.5, 0.4, 0.1])
    W_um = D_um * (rng.uniform(1.2, 1.5) if profile == "ribbon" else 1.0)
    ends = [rng.choice(["cut", "taper", "frayed"], p=[0.55, 0.3, 0.15]) for _ in range(2)]
    spec = dict(
        wood=wood, length_um=L_um, width_um=W_um, profile=str(profile),
        length_px=L_um / um, radius_px=0.5 * W_um / um, ends=[str(e) for e in ends],
        aspect=rng.uniform(0.12, 0.3),
    )
    return spec


# --------------------------------------------------------------------------
# fiber object: placement, truth, rendering
# --------------------------------------------------------------------------

class Fiber:
    def __init__(self, rng, spec, shape, P, um):
        self.spec = spec
        self.shape = shape
        self.R0 = spec["radius_px"]
        n = len(shape["s"])
        self.cut = {}
        self.tip_local = []
        # end treatment in local coordinates
        pts, s, r, A = shape["pts"], shape["s"], shape["r"], shape["A"]
        tan = tangents(pts)
        keep = np.ones(n, bool)
        for e, etype in enumerate(spec["ends"]):
            if etype == "taper":
                idx = 0 if e == 0 else n - 1
                rt = r[idx]
                if e == 0:
                    j = int(np.searchsorted(s, rt))
                    keep[:j] = False
                    tip = pts[j] - r[j] * tan[j]
                else:
                    j = int(np.searchsorted(s, s[-1] - rt)) - 1
                    keep[j + 1:] = False
                    tip = pts[j] + r[j] * tan[j]
                self.tip_local.append(tip)
            else:
                idx = 0 if e == 0 else n - 1
                self.tip_local.append(pts[idx].copy())
                phi = rng.uniform(-0.45, 0.45) if rng.random() < 0.6 else rng.uniform(-0.1, 0.1)
                rag = (0.05 if etype == "cut" else 0.3) * rng.uniform(0.3, 1.0)
                conv = rng.uniform(0.0, 0.25) if etype == "cut" else rng.uniform(0.0, 0.1)
                freqs = np.arange(1, 5)
                amps = rng.normal(size=4) / freqs
                phases = rng.uniform(0, 2 * np.pi, 4)
                self.cut[e] = dict(phi=phi, rag=rag, conv=conv, amps=amps, phases=phases)
        self.keep = keep
        # render arrays (local): kept samples plus straight extensions at cut ends
        rp, rr, rA, rs = pts[keep], r[keep], A[keep], s[keep]
        parts_p, parts_r, parts_A, parts_s = [rp], [rr], [rA], [rs]
        for e in self.cut:
            idx = 0 if e == 0 else -1
            re = r[idx]
            ext = re * (1.0 + abs(math.tan(self.cut[e]["phi"]))) + re * self.cut[e]["rag"] * 2 + 2.0
            k = np.arange(1, int(ext / DS) + 2) * DS
            t = tan[idx] * (-1.0 if e == 0 else 1.0)
            ep = pts[idx] + k[:, None] * t[None, :]
            es = (-k) if e == 0 else (s[-1] + k)
            if e == 0:
                parts_p.insert(0, ep[::-1])
                parts_r.insert(0, np.full(len(k), re))
                parts_A.insert(0, np.full(len(k), A[0]))
                parts_s.insert(0, es[::-1])
            else:
                parts_p.append(ep)
                parts_r.append(np.full(len(k), re))
                parts_A.append(np.full(len(k), A[-1]))
                parts_s.append(es)
        self.r_pts_local = np.concatenate(parts_p)
        self.r_r = np.concatenate(parts_r)
        self.r_A = np.concatenate(parts_A)
        self.r_s = np.concatenate(parts_s)
        self.r_tan_local = tangents(self.r_pts_local)
        # truth centreline (local): tip, kept samples, tip
        tl = [self.tip_local[0][None, :], pts[keep], self.tip_local[1][None, :]]
        self.truth_local = np.concatenate(tl)
        # local end frames for the cut planes
        self.end_frame_local = {}
        for e in self.cut:
            idx = 0 if e == 0 else n - 1
            out = tan[idx] * (-1.0 if e == 0 else 1.0)
            self.end_frame_local[e] = (pts[idx].copy(), out.copy(), s[idx])
        self.place(0.0, (0.0, 0.0))

    def place(self, angle, offset):
        c, sn = math.cos(angle), math.sin(angle)
        Rm = np.array([[c, -sn], [sn, c]])
        self.rot = Rm
        self.offset = np.asarray(offset, float)
        tf = lambda p: p @ Rm.T + self.offset
        self.r_pts = tf(self.r_pts_local)
        self.r_tan = self.r_tan_local @ Rm.T
        self._tree = None
        self.truth_full = tf(self.truth_local)
        self.tips = [tf(t[None, :])[0] for t in self.tip_local]
        self.end_frame = {}
        for e, (p, out, s_e) in self.end_frame_local.items():
            self.end_frame[e] = (tf(p[None, :])[0], out @ Rm.T, s_e)

    # quick geometry for placement checks
    def coarse(self):
        step = max(1, int(2.0 / DS))
        return self.r_pts[::step], self.r_r[::step]

    def tree(self):
        if self._tree is None:
            self._tree = spatial.cKDTree(self.coarse()[0])
        return self._tree

    def local_bbox_size(self):
        p = self.r_pts_local
        return p.max(axis=0) - p.min(axis=0)


def self_overlaps(fib):
    p, r = fib.coarse()
    s = fib.r_s[::max(1, int(2.0 / DS))]
    tree = spatial.cKDTree(p)
    pairs = tree.query_pairs(2.0 * r.max() + 2.0, output_type="ndarray")
    if len(pairs) == 0:
        return False
    i, j = pairs[:, 0], pairs[:, 1]
    far = np.abs(s[i] - s[j]) > 2.5 * (r[i] + r[j]) + 4.0
    close = np.linalg.norm(p[i] - p[j], axis=1) < (r[i] + r[j] + 2.0)
    return bool(np.any(far & close))


def min_gap(fa, fb):
    """Smallest body-to-body gap (px, negative = overlap) between two fibers."""
    pa, ra = fa.coarse()
    pb, rb = fb.coarse()
    bound = float(ra.max() + rb.max() + 30.0)
    lo_a, hi_a = pa.min(axis=0), pa.max(axis=0)
    lo_b, hi_b = pb.min(axis=0), pb.max(axis=0)
    if np.any(lo_a - bound > hi_b) or np.any(lo_b - bound > hi_a):
        return bound  # bounding boxes far apart
    d, j = fb.tree().query(pa, k=1, distance_upper_bound=bound)
    ok = np.isfinite(d)
    if not ok.any():
        return bound
    return float(min(np.min(d[ok] - ra[ok] - rb[j[ok]]), bound))


def clip_to_image(poly, W, H):
    """Visible part of a polyline in [0,W-1]x[0,H-1]; None if not one run."""
    x, y = poly[:, 0], poly[:, 1]
    inside = (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)
    if not inside.any():
        return None
    idx = np.nonzero(inside)[0]
    i0, i1 = idx[0], idx[-1]
    if i1 - i0 + 1 != len(idx):
        return None  # leaves and re-enters

    def exit_point(p_in, p_out):
        d = p_out - p_in
        t, hit = 1.0, None
        for k, hi in ((0, W - 1), (1, H - 1)):
            for bound, out in ((0.0, p_out[k] < 0), (float(hi), p_out[k] > hi)):
                if out:
                    tk = (bound - p_in[k]) / d[k]
                    if tk < t:
                        t, hit = tk, (k, bound)
        q = p_in + t * d
        q = np.array([min(max(q[0], 0.0), W - 1.0), min(max(q[1], 0.0), H - 1.0)])
        if hit is not None:
            q[hit[0]] = hit[1]  # exactly on the outermost row/column
        return q

    vis = poly[i0:i1 + 1]
    at = [False, False]
    if i0 > 0:
        vis = np.concatenate([exit_point(poly[i0], poly[i0 - 1])[None, :], vis])
        at[0] = True
    if i1 < len(poly) - 1:
        vis = np.concatenate([vis, exit_point(poly[i1], poly[i1 + 1])[None, :]])
        at[1] = True
    return vis, at


def border_ok(fib, vis, at, W, H, want_border):
    """Geometric sanity of a placement with respect to the image border."""
    R = fib.R0
    tipr = [fib.r_r[0], fib.r_r[-1]]
    # inside ends keep clear of the border; cut ends cross it steeply
    for e in range(2):
        p = vis[0] if e == 0 else vis[-1]
        if not at[e]:
            dmin = min(p[0], p[1], W - 1 - p[0], H - 1 - p[1])
            if dmin < tipr[e] + 8.0 + (2 * R if fib.spec["ends"][e] != "taper" else 0):
                return False
        else:
            q = vis[min(6, len(vis) - 1)] if e == 0 else vis[max(len(vis) - 7, 0)]
            d = q - p
            nd = np.linalg.norm(d)
            if nd == 0:
                return False
            on_x = p[0] <= 1e-6 or p[0] >= W - 1 - 1e-6
            sin_a = abs(d[0]) / nd if on_x else abs(d[1]) / nd
            if sin_a < 0.45:
                return False
    if want_border and not (at[0] or at[1]):
        return False
    if not want_border and (at[0] or at[1]):
        return False
    # no grazing of the border elsewhere: the body stays clear of it
    seg = np.linalg.norm(np.diff(vis, axis=0), axis=1)
    sv = np.concatenate([[0.0], np.cumsum(seg)])
    dmin = np.minimum.reduce([vis[:, 0], vis[:, 1], W - 1 - vis[:, 0], H - 1 - vis[:, 1]])
    mask = np.ones(len(vis), bool)
    if at[0]:
        mask &= sv > 4.0 * R + 6
    if at[1]:
        mask &= sv < sv[-1] - 4.0 * R - 6
    if np.any(dmin[mask] < 1.5 * R + 4.0):
        return False
    return True


def render_fiber(fib, rng, P, um, H, W, Tm, tex):
    q_tab, P_tab, dP_tab, extra = fib.profile
    mu = fib.mu
    n_rel = P["n_rel"]
    na = fib.na
    beta = fib.rim_beta
    axial = fib.axial
    r_s, r_r, r_A = fib.r_s, fib.r_r, fib.r_A
    pts = fib.r_pts
    # along-fiber absorbance modulation
    n = len(r_s)
    mod = 1.0 + fib.mod_amp * smooth_noise_1d(rng, n, rng.uniform(6.0, 40.0) / DS)
    pits = fib.pits

    def shade(j, dist, lat, along, Pxy):
        R = r_r[j]
        qv = dist / R
        inside = qv < 1.0
        qi = np.clip(qv, 0.0, 1.0)
        Pv = np.interp(qi, q_tab, P_tab)
        dPv = np.interp(qi, q_tab, dP_tab)
        path = r_A[j] * Pv * mod[j]
        # pits: thin membranes with a thicker border
        if pits is not None and len(pits[0]):
            sp, dp, rp = pits
            sv = r_s[j] + along
            k = np.clip(np.searchsorted(sp, sv), 1, len(sp) - 1)
            for kk in (k - 1, k):
                dd = np.hypot(sv - sp[kk], lat - dp[kk])
                rr = rp[kk]
                path = path * np.where(dd < 0.45 * rr, 1.0 - fib.pit_depth,
                                       np.where(dd < rr, 1.0 + 0.15 * fib.pit_depth, 1.0))
        # fine texture of the wall
        tx = tex[np.clip(np.round(Pxy[:, 1]).astype(int), 0, H - 1),
                 np.clip(np.round(Pxy[:, 0]).astype(int), 0, W - 1)]
        path = path * (1.0 + fib.tex_amp * tx)
        tau = np.exp(-mu * path * um)
        slope = (r_A[j] / R) * np.abs(dPv) * 0.5
        defl = n_rel * np.arctan(slope)
        loss = beta * (1.0 - np.exp(-(defl / na) ** 2))
        tau = tau * (1.0 - loss)
        tau = tau * (1.0 + axial * np.exp(-(qi / 0.2) ** 2))
        # cut faces
        for e, (c_e, out_e, s_e) in fib.end_frame.items():
            cp = fib.cut[e]
            zone = (r_s[j] < s_e + 4 * R + 4) & (r_s[j] > s_e - 4 * R - 4) if e == 1 else \
                   (r_s[j] < s_e + 4 * R + 4)
            if not zone.any():
                continue
            phi = cp["phi"]
            c, sn = math.cos(phi), math.sin(phi)
            ncut = np.array([out_e[0] * c - out_e[1] * sn, out_e[0] * sn + out_e[1] * c])
            nperp = np.array([-out_e[1], out_e[0]])
            rel = Pxy - c_e
            v = rel @ ncut
            w = rel @ nperp
            re = r_r[0] if e == 0 else r_r[-1]
            wn = np.clip(w / re, -1.0, 1.0)
            ragf = sum(a * (np.sin(f * np.pi * wn + ph) - np.sin(ph))
                       for f, a, ph in zip(range(1, 5), cp["amps"], cp["phases"]))
            limit = re * (cp["rag"] * ragf - cp["conv"] * wn * wn)
            outside = zone & (v > limit)
            inside = inside & ~outside
        return np.where(inside, tau, 1.0)

    ss = 3 if fib.r_r.min() < 3.0 else 2
    reach = float(r_r.max())
    multiply_into(Tm, tube_field(H, W, pts, fib.r_tan, reach, ss, shade, 1.0))
    # fibrils: thin hairs from the sides and from frayed end faces
    for fb in fib.fibrils:
        fp, fr, ftau = fb
        ftan = tangents(fp)
        mu_f = -math.log(ftau) / 2.0

        def shade_f(j, dist, lat, along, Pxy, fr=fr, mu_f=mu_f):
            R = fr[j]
            qv = np.clip(dist / R, 0.0, 1.0)
            path = 2.0 * np.sqrt(1.0 - qv * qv) * (dist < R)
            return np.exp(-mu_f * path)

        multiply_into(Tm, tube_field(H, W, fp, ftan, float(fr.max()), 4, shade_f, 1.0))


def make_fibrils(fib, rng, level):
    """Fibrils as (polyline, radius profile, centre transmission)."""
    out = []
    s, r = fib.shape["s"], fib.shape["r"]
    truth = fib.truth_full
    ttan = tangents(truth)
    seg = np.linalg.norm(np.diff(truth, axis=0), axis=1)
    st = np.concatenate([[0.0], np.cumsum(seg)])
    Lt = st[-1]
    core_abs = 1.0 - fib.tau_core
    n_side = rng.poisson(level * Lt / 120.0)

    def hair(root, direction, length, width):
        n = max(int(length / 0.3), 3)
        ang0 = math.atan2(direction[1], direction[0])
        bend = rng.normal(0.0, 0.04) + rng.normal(0.0, 0.02) * np.linspace(-1, 1, n)
        ang = ang0 + np.cumsum(bend) * 0.3 * 0.5
        stp = np.stack([np.cos(ang), np.sin(ang)], axis=1) * (length / (n - 1))
        p = root + np.concatenate([[[0.0, 0.0]], np.cumsum(stp[:-1], axis=0)])
        rad = 0.5 * width * (1.0 - 0.6 * np.linspace(0, 1, n)) + 0.15
        tau = 1.0 - core_abs * rng.uniform(0.2, 0.55)
        return p, rad, tau

    for _ in range(n_side):
        sv = rng.uniform(0.04, 0.96) * Lt
        i = int(np.clip(np.searchsorted(st, sv), 0, len(truth) - 1))
        t = ttan[i]
        nrm = np.array([-t[1], t[0]])
        side = rng.choice([-1.0, 1.0])
        jr = int(np.clip(np.searchsorted(s, sv), 0, len(r) - 1))
        rloc = r[jr]
        a = math.radians(rng.uniform(12.0, 70.0))
        fwd = rng.choice([-1.0, 1.0])
        d = fwd * t * math.cos(a) + side * nrm * math.sin(a)
        root = truth[i] + side * nrm * rloc * 0.85
        out.append(hair(root, d, rng.uniform(5.0, 40.0), rng.uniform(1.0, 3.0)))
    for e, etype in enumerate(fib.spec["ends"]):
        if etype != "frayed":
            continue
        tip = fib.tips[e]
        t = ttan[0] * -1.0 if e == 0 else ttan[-1]
        nrm = np.array([-t[1], t[0]])
        re = fib.r_r[0] if e == 0 else fib.r_r[-1]
        for _ in range(rng.integers(3, 9)):
            off = rng.uniform(-0.8, 0.8) * re
            a = math.radians(rng.uniform(-35.0, 35.0))
            d = t * math.cos(a) + nrm * math.sin(a)
            root = tip + nrm * off - t * rng.uniform(0.0, 0.3) * re
            out.append(hair(root, d, rng.uniform(8.0, 40.0), rng.uniform(1.0, 3.0)))
    return out


# --------------------------------------------------------------------------
# debris, wet features, glints, illumination, sensor
# --------------------------------------------------------------------------

def square_window(cx, cy, m, H, W):
    """The pixels within m of (cx, cy), clipped to the frame: (the frame's slices, x and y
    coordinates as float grids), or None where nothing of it lies in the frame."""
    x0, x1 = max(int(cx) - m, 0), min(int(cx) + m, W - 1)
    y0, y1 = max(int(cy) - m, 0), min(int(cy) + m, H - 1)
    if x1 <= x0 or y1 <= y0:
        return None
    yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1].astype(np.float64)
    return (slice(y0, y1 + 1), slice(x0, x1 + 1)), xx, yy


def render_trash(rng, Tm, cx, cy, size, H, W):
    """Irregular compact particle (shive fragment, mineral, dirt)."""
    r0 = 0.5 * size
    k = np.arange(1, 8)
    amps = rng.normal(0.0, 1.0, 7) * 0.3 / k ** 1.2
    ph = rng.uniform(0, 2 * np.pi, 7)
    stretch = rng.uniform(1.0, 2.2)
    rot = rng.uniform(0, np.pi)
    tau = rng.uniform(0.12, 0.6)
    window = square_window(cx, cy, int(r0 * 2.5 + 3), H, W)
    if window is None:
        return
    at, xx, yy = window
    ss = 3
    o = (np.arange(ss) + 0.5) / ss - 0.5
    grain = 1.0 + 0.25 * ndimage.gaussian_filter(rng.normal(size=xx.shape), 0.8) * 3
    acc = np.zeros(xx.shape)
    c, s = math.cos(rot), math.sin(rot)
    norm = math.exp(np.abs(amps).sum())
    for oy in o:
        for ox in o:
            dx, dy = xx + ox - cx, yy + oy - cy
            u, v = (c * dx + s * dy) / stretch ** 0.5, (-s * dx + c * dy) * stretch ** 0.5
            th = np.arctan2(v, u)
            rb = r0 / norm ** 0.5 * np.exp(np.sum(amps[:, None, None] * np.cos(k[:, None, None] * th + ph[:, None, None]), axis=0))
            rho = np.hypot(u, v)
            depth = np.clip(1.0 - (rho / np.maximum(rb, 1e-6)) ** 2, 0, 1) ** 0.3
            acc += np.where(rho < rb, tau ** (depth * grain), 1.0)
    Tm[at] *= acc / (ss * ss)


def render_fine(rng, Tm, cx, cy, length, width, H, W):
    n = max(int(length / 0.3), 4)
    ang = rng.uniform(0, 2 * np.pi) + np.cumsum(rng.normal(0, 0.01, n))
    stp = np.stack([np.cos(ang), np.sin(ang)], axis=1) * (length / (n - 1))
    p = np.concatenate([[[0.0, 0.0]], np.cumsum(stp[:-1], axis=0)])
    p = p - p.mean(axis=0) + np.array([cx, cy])
    tan = tangents(p)
    R = 0.5 * width
    tau = rng.uniform(0.3, 0.85)
    mu = -math.log(tau) / 2.0
    rr = R * (1.0 - 0.3 * rng.random() * np.abs(np.linspace(-1, 1, n)) ** 3)

    def shade(j, dist, lat, along, Pxy):
        qv = np.clip(dist / rr[j], 0, 1)
        return np.where(dist < rr[j], np.exp(-mu * 2 * np.sqrt(1 - qv * qv)), 1.0)

    multiply_into(Tm, tube_field(H, W, p, tan, float(rr.max()), 3, shade, 1.0))


def dust_map(rng, H, W, specks):
    D = np.ones((H, W), np.float64)
    for (cx, cy, diam, depth, ring) in specks:
        R = 0.5 * diam
        soft = max(1.5, 0.15 * diam)
        window = square_window(cx, cy, int(R + 4 * soft + 2), H, W)
        if window is None:
            continue
        at, xx, yy = window
        rho = np.hypot(xx - cx, yy - cy)
        disk = 0.5 * (1.0 - np.tanh((rho - R) / soft))
        prof = disk * (1.0 - ring + ring * np.exp(-((rho - 0.8 * R) / (0.25 * R + 1)) ** 2) * 2.0)
        D[at] *= 1.0 - depth * np.clip(prof, 0, 1.5)
    return D


def droplet_field(rng, H, W, tips, tip_r):
    """Multiplicative sample-plane field of droplets; returns (field, rims)."""
    F = np.ones((H, W), np.float64)
    rims = []
    n = rng.integers(2, 11)
    for _ in range(n):
        for _try in range(20):
            R = math.exp(rng.uniform(math.log(15.0), math.log(180.0)))
            cx, cy = rng.uniform(-0.1 * W, 1.1 * W), rng.uniform(-0.1 * H, 1.1 * H)
            ecc = rng.uniform(0.8, 1.25)
            rot = rng.uniform(0, np.pi)
            harm = rng.normal(0, 0.04, 3)
            hph = rng.uniform(0, 2 * np.pi, 3)
            wr = rng.uniform(2.0, 8.0)
            # keep rims off fiber tips
            ok = True
            for (tx, ty), tr in zip(tips, tip_r):
                dx, dy = tx - cx, ty - cy
                c, s = math.cos(rot), math.sin(rot)
                u, v = c * dx + s * dy, (-s * dx + c * dy) * ecc
                th = math.atan2(v, u)
                Rb = R * (1 + sum(h * math.cos((k + 2) * th + p) for k, (h, p) in enumerate(zip(harm, hph))))
                if abs(math.hypot(u, v) - Rb) < 2.5 * wr + tr + 6:
                    ok = False
                    break
            if ok:
                break
        else:
            continue
        lens = rng.uniform(-0.10, 0.28)
        depth = rng.uniform(0.25, 0.7)
        bright_line = rng.uniform(0.0, 0.25) if rng.random() < 0.5 else 0.0
        window = square_window(cx, cy, int(R * 1.4 + 4 * wr + 6), H, W)
        if window is None:
            continue
        at, xx, yy = window
        dx, dy = xx - cx, yy - cy
        c, s = math.cos(rot), math.sin(rot)
        u, v = c * dx + s * dy, (-s * dx + c * dy) * ecc
        th = np.arctan2(v, u)
        Rb = R * (1 + sum(h * np.cos((k + 2) * th + p) for k, (h, p) in enumerate(zip(harm, hph))))
        rho = np.hypot(u, v)
        sd = rho - Rb  # < 0 inside
        inside = 0.5 * (1 - np.tanh(sd / 0.8))
        f = 1.0 + lens * inside * np.clip(1 - (rho / Rb) ** 2, 0, 1)
        f *= 1.0 - depth * np.exp(-0.5 * ((sd + 0.5 * wr) / (0.35 * wr)) ** 2)
        f *= 1.0 + bright_line * np.exp(-0.5 * ((sd + 1.3 * wr + 1.5) / 0.8) ** 2)
        F[at] *= f
        rims.append((cx, cy, R, rot, ecc, harm, hph, wr))
    return F, rims


def film_field(rng, H, W, tips, tip_r):
    """Thin water films: large smooth regions with a meniscus line at the edge."""
    F = np.ones((H, W), np.float64)
    for _ in range(rng.integers(0, 3)):
        sig = rng.uniform(80.0, 220.0)
        f = 8
        h, w = H // f + 2, W // f + 2
        z = ndimage.gaussian_filter(rng.normal(size=(h, w)), sig / f, mode="reflect")
        z = (z - z.mean()) / (z.std() + 1e-12)
        zf = ndimage.zoom(z, f, order=3)[:H, :W]
        gy, gx = np.gradient(zf)
        gm = np.hypot(gx, gy) + 1e-6
        wr = rng.uniform(2.0, 6.0)
        thr = None
        for _t in range(10):
            cand = rng.uniform(-0.6, 0.9)
            sd_tips = [(zf[int(round(ty)), int(round(tx))] - cand) / gm[int(round(ty)), int(round(tx))]
                       for (tx, ty) in tips]
            if all(abs(v) > 2.5 * wr + tr + 6 for v, tr in zip(sd_tips, tip_r)):
                thr = cand
                break
        if thr is None:
            continue
        sd = (zf - thr) / gm
        inside = 0.5 * (1 + np.tanh(sd / 1.0))
        level = rng.uniform(-0.07, 0.07)
        depth = rng.uniform(0.08, 0.35)
        F *= (1.0 + level * inside) * (1.0 - depth * np.exp(-0.5 * (sd / (0.4 * wr)) ** 2))
    return F


def gauss_spot(G, cx, cy, sig, peak, H, W, elong=1.0, ang=0.0):
    window = square_window(cx, cy, int(4 * sig * max(elong, 1.0) + 2), H, W)
    if window is None:
        return
    at, xx, yy = window
    dx, dy = xx - cx, yy - cy
    c, s = math.cos(ang), math.sin(ang)
    u, v = c * dx + s * dy, -s * dx + c * dy
    G[at] += peak * np.exp(-0.5 * ((u / (sig * elong)) ** 2 + (v / sig) ** 2))


def illumination(rng, H, W, P):
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    X, Y = (xx - W / 2) / (W / 2), (yy - H / 2) / (W / 2)
    tilt = rng.uniform(*P["tilt"])
    ta = rng.uniform(0, 2 * np.pi)
    I = 1.0 + tilt * (X * math.cos(ta) + Y * math.sin(ta))
    vig = rng.uniform(*P["vignette"])
    vx, vy = rng.normal(0, 0.12, 2)  # optical axis not quite centred
    rho2 = (X - vx) ** 2 + (Y - vy) ** 2
    fall = 0.7 * rho2 + 0.3 * rho2 * rho2
    I *= 1.0 - vig * fall / fall.max()  # vig = fall-off at the farthest corner
    blot = rng.uniform(0.0, 0.03)
    z = rng.normal(size=(H // 16 + 2, W // 16 + 2))
    z = ndimage.gaussian_filter(z, rng.uniform(8, 20), mode="reflect")
    z = z / (np.abs(z).max() + 1e-12)
    I *= 1.0 + blot * ndimage.zoom(z, 16, order=1)[:H, :W]
    I = np.clip(I, 0.05, None)
    I /= I.max()
    return I


def psf_blur(rng, E):
    if rng.random() < 0.6:
        sig = rng.uniform(0.7, 2.5)
        return ndimage.gaussian_filter(E, sig, mode="nearest"), dict(kind="gauss", sigma=sig)
    rad = rng.uniform(1.0, 3.0)
    m = int(math.ceil(rad)) + 1
    yy, xx = np.mgrid[-m:m + 1, -m:m + 1].astype(np.float64)
    k = np.zeros_like(xx)
    o = (np.arange(4) + 0.5) / 4 - 0.5
    for oy in o:
        for ox in o:
            k += np.hypot(xx + ox, yy + oy) <= rad
    k /= k.sum()
    out = ndimage.convolve(E, k, mode="nearest")
    out = ndimage.gaussian_filter(out, 0.5, mode="nearest")
    return out, dict(kind="disk", radius=rad)


# --------------------------------------------------------------------------
# one image
# --------------------------------------------------------------------------

def generate_image(scenario, seed, index, W, H):
    P = scenario_params(scenario)
    ss_seq = np.random.SeedSequence([int(seed), zlib.crc32(scenario.encode()), int(index)])
    rng = np.random.default_rng(ss_seq)

    wood = rng.choice(["softwood", "hardwood", "mixed"], p=[0.45, 0.3, 0.25])
    if wood == "softwood":
        um = rng.uniform(1.8, 3.6)
    elif wood == "hardwood":
        um = rng.uniform(1.6, 2.4)
    else:
        um = rng.uniform(2.0, 3.0)
    zoom = SENSOR_PIXEL_UM / um
    assert ZOOM_RANGE[0] <= zoom <= ZOOM_RANGE[1]

    n_fib = int(rng.choice([1, 2, 3, 4, 5, 6], p=[0.12, 0.2, 0.22, 0.2, 0.14, 0.12]))
    allow_cross = rng.random() < P["p_cross"] and n_fib >= 2
    fibers = []
    want_border_any = P["border_frac"] > 0
    for k in range(n_fib):
        fw = wood if wood != "mixed" else rng.choice(["softwood", "hardwood"])
        want_border = bool(rng.random() < P["border_frac"]) or (want_border_any and k == 0)
        cross_this = allow_cross and k == n_fib - 1
        spec = sample_fiber_spec(rng, P, um, fw)
        placed = None
        for attempt in range(120):
            if attempt and attempt % 30 == 0 and not want_border and spec["length_um"] > 750.0:
                spec["length_px"] *= 0.8  # does not fit: a shorter one of its kind
                spec["length_um"] *= 0.8
            shape = make_fiber_shape(rng, spec, P)
            fib = Fiber(rng, spec, shape, P, um)
            if self_overlaps(fib):
                continue
            for _p in range(12):
                ang = rng.uniform(0, 2 * np.pi)
                fib.place(ang, (0.0, 0.0))
                lo, hi = fib.r_pts.min(axis=0), fib.r_pts.max(axis=0)
                ext = hi - lo
                if want_border:
                    ox = rng.uniform(-0.7 * ext[0], W - 1 - 0.3 * ext[0]) - lo[0]
                    oy = rng.uniform(-0.7 * ext[1], H - 1 - 0.3 * ext[1]) - lo[1]
                else:
                    if ext[0] > W - 22 or ext[1] > H - 22:
                        continue
                    ox = rng.uniform(10 - lo[0], W - 11 - hi[0])
                    oy = rng.uniform(10 - lo[1], H - 11 - hi[1])
                fib.place(ang, (ox, oy))
                clip = clip_to_image(fib.truth_full, W, H)
                if clip is None:
                    continue
                vis, at = clip
                vis_len = arc_length(vis)
                if vis_len < max(300.0 / um, 80.0) or vis_len < 0.25 * arc_length(fib.truth_full):
                    continue
                if not border_ok(fib, vis, at, W, H, want_border):
                    continue
                if cross_this:
                    gaps = [min_gap(fib, o) for o in fibers]
                    if sum(g < -1.0 for g in gaps) != 1 or any(-1.0 <= g < 15.0 for g in gaps):
                        continue
                elif any(min_gap(fib, o) < 15.0 for o in fibers):
                    continue
                placed = (vis, at)
                break
            if placed:
                break
        if not placed:
            continue  # no room left for this one
        fib.vis, fib.at = placed
        fib.id = len(fibers)
        fibers.append(fib)

    # per-fiber optics
    for fib in fibers:
        fib.profile = profile_tables(rng, fib.spec["profile"])
        q, Pq, dP, _ = fib.profile
        tau_c = rng.uniform(*P["tau"])
        fib.tau_core = tau_c
        A0 = float(np.median(fib.shape["A"]))
        fib.mu = -math.log(tau_c) / (A0 * Pq.max() * um)
        fib.na = rng.uniform(0.08, 0.25)
        fib.rim_beta = rng.uniform(*P["rim_beta"])
        if scenario == "ind_faint":
            fib.rim_beta = min(fib.rim_beta, 0.8 * (1 - tau_c))
        gmax = P["axial"][1]
        fib.axial = rng.uniform(P["axial"][0], gmax) * (1.0 - tau_c) / max(tau_c, 0.3)
        fib.mod_amp = rng.uniform(0.03, 0.12)
        fib.tex_amp = rng.uniform(0.03, 0.12)
        if fib.spec["wood"] == "softwood" and fib.spec["profile"] != "cylinder" and rng.random() < 0.35:
            spacing = rng.uniform(25.0, 60.0) / um
            L = fib.shape["s"][-1]
            sp = np.arange(rng.uniform(0, spacing), L, spacing)
            npit = len(sp)
            sp = sp + rng.normal(0, 0.15 * spacing, npit)
            dp = rng.uniform(-0.35, 0.35, npit) * fib.R0
            rp = rng.uniform(8.0, 18.0, npit) / um * 0.5
            fib.pits = (np.sort(sp), dp, rp) if npit >= 2 else None
            fib.pit_depth = rng.uniform(0.3, 0.6)
        else:
            fib.pits = None
            fib.pit_depth = 0.0

    # transmission of the sample plane
    Tm = np.ones((H, W), np.float64)
    tex = ndimage.gaussian_filter(rng.normal(size=(H, W)), 1.0)
    tex /= tex.std() + 1e-12
    level = rng.uniform(*P["fibrillation"])
    for fib in fibers:
        fib.fibrils = make_fibrils(fib, rng, level)
        render_fiber(fib, rng, P, um, H, W, Tm, tex)

    # truth, tips and the overlap of bodies
    truth_fibers = []
    tips, tip_r = [], []
    for fib in fibers:
        vis, at = fib.vis, fib.at
        for e in range(2):
            if not at[e]:
                tips.append(vis[0] if e == 0 else vis[-1])
                tip_r.append(fib.R0)
    fiber_pts = np.concatenate([f.coarse()[0] for f in fibers]) if fibers else np.zeros((0, 2))
    fiber_r = np.concatenate([f.coarse()[1] for f in fibers]) if fibers else np.zeros(0)
    fiber_tree = spatial.cKDTree(fiber_pts) if len(fiber_pts) else None

    def clear_of_fibers(x, y, margin):
        if fiber_tree is None:
            return True
        d, j = fiber_tree.query([x, y], k=1)
        return d > fiber_r[j] + margin

    debris = []
    # trash: compact dark particles, 10-120 um
    for _ in range(rng.integers(*P["trash"])):
        size = rng.uniform(10.0, 120.0) / um
        for _t in range(20):
            cx, cy = rng.uniform(5, W - 6), rng.uniform(5, H - 6)
            if clear_of_fibers(cx, cy, size + 10):
                render_trash(rng, Tm, cx, cy, size, H, W)
                debris.append(dict(kind="trash", center_px=[cx, cy], size_px=size))
                break
    # fines: short fiber fragments and fibrillar fines, 40-170 um long
    for _ in range(rng.integers(*P["fines"])):
        length = rng.uniform(40.0, 170.0) / um
        width = rng.uniform(5.0, 25.0) / um if rng.random() < 0.6 else rng.uniform(2.0, 5.0) / um + 1.0
        for _t in range(20):
            cx, cy = rng.uniform(length, W - 1 - length), rng.uniform(length, H - 1 - length)
            if clear_of_fibers(cx, cy, 0.5 * length + 10):
                render_fine(rng, Tm, cx, cy, length, max(width, 1.5), H, W)
                debris.append(dict(kind="fine", center_px=[cx, cy], size_px=length))
                break

    # water on the glass
    G = np.zeros((H, W), np.float64)
    if P["wet"]:
        Fd, rims = droplet_field(rng, H, W, tips, tip_r)
        Tm *= Fd
        Tm *= film_field(rng, H, W, tips, tip_r)
        # specular highlights along wet fibers (never over a tip)
        for fib in fibers:
            if rng.random() > 0.7:
                continue
            tv = fib.vis
            seg = np.linalg.norm(np.diff(tv, axis=0), axis=1)
            st = np.concatenate([[0.0], np.cumsum(seg)])
            Lv = st[-1]
            for _g in range(rng.integers(1, 5)):
                lg = rng.uniform(8.0, 60.0)
                gap = 2.0 * fib.R0 + 4.0
                lo, hi = 0.5 * lg + gap, Lv - 0.5 * lg - gap
                if hi <= lo:
                    continue
                sc = rng.uniform(lo, hi)
                sel = (st >= sc - 0.5 * lg) & (st <= sc + 0.5 * lg)
                if sel.sum() < 3:
                    continue
                gp = resample_polyline(tv[sel], 0.3)
                gt = tangents(gp)
                nrm = np.stack([-gt[:, 1], gt[:, 0]], axis=1)
                gp = gp + nrm * rng.uniform(-0.2, 0.2) * fib.R0
                # the highlight of a wet cylinder is a thin line on its axis
                sig = min(rng.uniform(0.4, 1.0), 0.08 * 2.0 * fib.R0)
                peak = rng.uniform(1.0, 4.0)
                ng = len(gp)
                envelope = np.sin(np.linspace(0, np.pi, ng)) ** 0.5

                def shade_g(j, dist, lat, along, Pxy, sig=sig, peak=peak, env=envelope):
                    return peak * env[j] * np.exp(-0.5 * (dist / sig) ** 2)

                add_into(G, tube_field(H, W, gp, gt, 3.5 * sig, 2, shade_g, 0.0))
        # glints at droplet rims and loose bright spots, kept off the tips
        def near_tip(x, y, extra):
            for (tx, ty), tr in zip(tips, tip_r):
                if math.hypot(x - tx, y - ty) < 1.2 * tr + extra:
                    return True
            return False

        for (cx, cy, R, rot, ecc, harm, hph, wr) in rims:
            for _g in range(rng.integers(0, 3)):
                th = rng.uniform(0, 2 * np.pi)
                Rb = R * (1 + sum(h * math.cos((k + 2) * th + p) for k, (h, p) in enumerate(zip(harm, hph))))
                u, v = (Rb - 1.2 * wr) * math.cos(th), (Rb - 1.2 * wr) * math.sin(th) / ecc
                c, s = math.cos(rot), math.sin(rot)
                x, y = cx + c * u - s * v, cy + s * u + c * v
                sig = rng.uniform(0.7, 2.0)
                if 0 <= x < W and 0 <= y < H and not near_tip(x, y, 4 * sig + 4):
                    gauss_spot(G, x, y, sig, rng.uniform(1.0, 6.0), H, W,
                               elong=rng.uniform(1.0, 4.0), ang=th + np.pi / 2 + rot)
        for _g in range(rng.integers(3, 20)):
            x, y = rng.uniform(0, W - 1), rng.uniform(0, H - 1)
            sig = rng.uniform(0.7, 2.5)
            if not near_tip(x, y, 4 * sig + 4):
                gauss_spot(G, x, y, sig, rng.uniform(0.3, 5.0), H, W,
                           elong=rng.uniform(1.0, 3.0), ang=rng.uniform(0, np.pi))

    # light, optics, sensor
    I = illumination(rng, H, W, P)
    illum_depth = float((I.max() - I.min()) / I.max())
    E = I * Tm + G * float(np.mean(I))
    E, psf = psf_blur(rng, E)
    specks = []
    for _ in range(rng.integers(*P["dust"])):
        diam = rng.uniform(12.0, 80.0)
        cx, cy = rng.uniform(0, W - 1), rng.uniform(0, H - 1)
        specks.append((cx, cy, diam, rng.uniform(0.02, 0.10), rng.uniform(0.0, 0.5)))
        debris.append(dict(kind="dust", center_px=[cx, cy], size_px=diam))
    if specks:
        E *= dust_map(rng, H, W, specks)
    # exposure: the brightest background at dn_max; sometimes it clips a little
    dn_max = rng.uniform(248.0, 262.0) if rng.random() < 0.15 else rng.uniform(185.0, 245.0)
    full_well = rng.uniform(*P["full_well"])
    read = rng.uniform(*P["read_noise"])
    E *= 1.0 + 0.004 * rng.normal(size=(H, W))  # PRNU
    dn = E * dn_max
    electrons = rng.poisson(np.clip(dn, 0, None) * (full_well / 255.0)).astype(np.float64)
    dn = electrons * (255.0 / full_well) + rng.normal(0.0, read, size=(H, W))
    dn += rng.normal(0.0, 0.3, size=(H, 1))  # row noise
    img = np.clip(np.round(dn), 0, 255).astype(np.uint8)

    # ground truth
    for fib in fibers:
        vis, at = fib.vis, fib.at
        others = [o.id for o in fibers if o is not fib and min_gap(fib, o) < 0.0]
        x, y = fib.r_pts[:, 0], fib.r_pts[:, 1]
        inside = (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)
        core = (fib.r_s >= 0) & (fib.r_s <= fib.shape["s"][-1]) & inside
        width = float(np.mean(2.0 * fib.r_r[core])) if core.any() else float(2 * fib.R0)
        cl = resample_polyline(vis, 2.0)
        cl[0], cl[-1] = vis[0], vis[-1]
        truth_fibers.append(dict(
            id=fib.id,
            ends_px=[[float(vis[0][0]), float(vis[0][1])], [float(vis[-1][0]), float(vis[-1][1])]],
            end_at_border=[bool(at[0]), bool(at[1])],
            width_px=width,
            length_px=arc_length(vis),
            touches_border=bool(at[0] or at[1]),
            crosses_other=others,
            centreline_px=[[round(float(a), 3), round(float(b), 3)] for a, b in cl],
        ))
    truth = dict(
        scenario=scenario, seed=int(seed), index=int(index), width=W, height=H,
        bit_depth=8, um_per_px=float(um), fibers_dark=True, illumination_depth=illum_depth,
        fibers=truth_fibers,
        debris=[dict(kind=d["kind"], center_px=[float(d["center_px"][0]), float(d["center_px"][1])],
                     size_px=float(d["size_px"])) for d in debris],
    )
    return img, truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--n", type=int, required=True, help="images per scenario")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--scenario", default="all", help="|".join(SCENARIOS) + " or all")
    ap.add_argument("--width", type=int, default=1600)
    ap.add_argument("--height", type=int, default=1200)
    args = ap.parse_args(argv)
    if args.scenario == "all":
        scen = SCENARIOS
    elif args.scenario in SCENARIOS:
        scen = [args.scenario]
    else:
        ap.error(f"unknown scenario {args.scenario!r}; expected one of {SCENARIOS} or all")
    if args.width < 200 or args.height < 200:
        ap.error("width and height must be at least 200 px")
    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()
    for sc in scen:
        for i in range(args.n):
            img, truth = generate_image(sc, args.seed, i, args.width, args.height)
            stem = os.path.join(args.out, f"{sc}_{i:04d}")
            Image.fromarray(img, mode="L").save(stem + ".png")
            with open(stem + ".json", "w") as f:
                json.dump(truth, f)
            print(f"{stem}.png  fibers={len(truth['fibers'])}  um/px={truth['um_per_px']:.2f}  "
                  f"t={time.time() - t0:.1f}s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
