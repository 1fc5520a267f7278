"""What the preview colours mean: the seed's sphere self-shadow model and the depth ramp.

All vectorised numpy over the drawn points (a handful of array ops each, no per-point Python):

- ``attenuation``: exp(-scale * density * t(L)) with the sphere penetration
  t(L) = -(1-d)(n.L) + sqrt(1 - (1-d)^2 (1 - (n.L)^2)) of docs/design.md §3 (the same formula as the
  core's ``sphere_penetration``), shown as a grey level (linear transmittance, sRGB-encoded).
- ``depth_rgb8``: normalised depth 0 -> cyan, 1 -> red along the hue circle (cyan, green,
  yellow, red), as in the seed's preview.
- ``clip_segments``: the parts of the hair whose depth lies in [lo, hi] as 2-point segments;
  a segment crossing an end of the range is cut where its linearly interpolated depth meets it.
"""
from __future__ import annotations

import numpy as np

from hairusd.io.images import srgb_encode

_LUT_SIZE = 4096
_SRGB8_LUT = np.round(srgb_encode(np.linspace(0.0, 1.0, _LUT_SIZE)) * 255.0).astype(np.uint8)


def linear_to_srgb8(x: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] (clamped; NaN -> 0) to 8-bit sRGB through a 4096-entry table."""
    x = np.nan_to_num(np.asarray(x, np.float32), nan=0.0)
    idx = np.clip(x * np.float32(_LUT_SIZE - 1) + np.float32(0.5), 0, _LUT_SIZE - 1).astype(np.int32)
    return _SRGB8_LUT[idx]


def sphere_penetration(cos_nl: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """t(L) of the unit-sphere model for cos(n, L) and normalised depth d (both clamped)."""
    c = np.clip(cos_nl, -1.0, 1.0)
    r = 1.0 - np.clip(np.nan_to_num(depth, nan=0.0), 0.0, 1.0)
    return -r * c + np.sqrt(np.maximum(0.0, 1.0 - r * r * (1.0 - c * c)))


def attenuation(normals: np.ndarray, depth: np.ndarray, optical, light: np.ndarray) -> np.ndarray:
    """Transmittance towards the light per point: exp(-optical * t(L)); optical = scale * density.

    normals (N, 3) unit escape directions and light (3,) unit direction towards the light, both in
    world space; depth (N,) normalised; optical a scalar or (N,).
    """
    L = np.asarray(light, np.float32)
    t = sphere_penetration(np.asarray(normals, np.float32) @ L, np.asarray(depth, np.float32))
    return np.exp(-np.asarray(optical, np.float32) * t)


def depth_rgb(depth: np.ndarray) -> np.ndarray:
    """(N,) depth in [0, 1] -> (N, 3) display RGB in [0, 1]: hue 180 deg (cyan) down to 0 deg (red)."""
    x = 3.0 * (1.0 - np.clip(np.nan_to_num(np.asarray(depth, np.float32), nan=0.0), 0.0, 1.0))  # hue*6: 3 cyan, 0 red
    return np.stack([np.clip(2.0 - x, 0.0, 1.0), np.clip(x, 0.0, 1.0), np.clip(x - 2.0, 0.0, 1.0)], axis=-1)


def depth_rgb8(depth: np.ndarray) -> np.ndarray:
    return np.round(depth_rgb(depth) * 255.0).astype(np.uint8)


def segment_starts(offsets: np.ndarray, n_points: int) -> np.ndarray:
    """Index of the first point of every segment of the polylines given by their offsets."""
    keep = np.ones(n_points, bool)
    ends = offsets[1:] - 1
    keep[ends[ends >= 0]] = False  # the last point of each polyline starts no segment
    return np.flatnonzero(keep)


def clip_segments(points: np.ndarray, depth: np.ndarray, seg: np.ndarray, lo: float, hi: float):
    """The parts of the segments seg -> seg + 1 whose depth is within [lo, hi].

    Returns (extra_points (E, 3), extra_depth (E,), connectivity (K, 2)): connectivity indexes the
    original points followed by the extra points (the cut ends). NaN depth (unbaked) is never drawn.
    """
    d0, d1 = depth[seg], depth[seg + 1]
    dmin, dmax = np.minimum(d0, d1), np.maximum(d0, d1)  # NaN propagates: never drawn
    touch = (dmax >= lo) & (dmin <= hi)  # False for NaN
    inside = touch & (dmin >= lo) & (dmax <= hi)
    cut = np.flatnonzero(touch & ~inside)
    whole = seg[inside]
    s = seg[cut]
    a, b = d0[cut], d1[cut]
    dd = b - a  # nonzero: a cut segment has one end out of the range and one in (or beyond the other end)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo, t_hi = (lo - a) / dd, (hi - a) / dd
    ta = np.clip(np.minimum(t_lo, t_hi), 0.0, 1.0).astype(np.float32)
    tb = np.clip(np.maximum(t_lo, t_hi), 0.0, 1.0).astype(np.float32)
    p0, p1 = points[s], points[s + 1]
    extra = np.concatenate([p0 + (p1 - p0) * ta[:, None], p0 + (p1 - p0) * tb[:, None]])
    extra_depth = np.concatenate([a + dd * ta, a + dd * tb])
    n, k = len(points), len(cut)
    conn = np.empty((len(whole) + k, 2), np.int64)
    conn[: len(whole), 0] = whole
    conn[: len(whole), 1] = whole + 1
    conn[len(whole):, 0] = n + np.arange(k)
    conn[len(whole):, 1] = n + k + np.arange(k)
    return extra.astype(np.float32), extra_depth.astype(np.float32), conn
