"""Primvar expansion: a resolved primvar's values as one row per curve or one row per control point.

Sits after ``scene.validate``, which resolves each primvar's interpolation (constant, uniform,
varying, vertex) and shapes its values (n,) or (n, k). Every caller that needs a primvar at a
granularity other than its own goes through here: the validator (root uv and hairtype per curve, the
bake per point), the delegate (display colour and opacity at each root), the bake and the skin
shadow (widths per point), ``hairusd convert`` (widths as vertex data) and the materials (vertex data
read by a shading node, root -> tip samples per strand).
"""
from __future__ import annotations

import numpy as np

from hairusd import _core
from hairusd.prims import HairPrim, Primvar


def curve_starts(counts: np.ndarray) -> np.ndarray:
    """(C,) int64 index of each curve's first control point."""
    return np.concatenate([[0], np.cumsum(counts[:-1], dtype=np.int64)])[:len(counts)]


def per_curve(pv: Primvar, hair: HairPrim) -> np.ndarray:
    """One row per curve: the value at each curve's root (a uniform primvar's own values).

    Varying data takes each curve's first varying value; the pinned cubic reading of varying data
    (n - 2 values per curve) is recognised by its size.
    """
    vals = pv.values
    if pv.interpolation == "constant":
        return np.repeat(vals[:1], hair.curve_count, axis=0)
    if pv.interpolation == "uniform":
        return vals
    if pv.interpolation == "vertex":
        return vals[curve_starts(hair.counts)]
    t, b, w = hair.codes
    per = _core.varying_counts(np.ascontiguousarray(hair.counts, np.int32), t, b, w).astype(np.int64)
    if vals.shape[0] != per.sum():  # pinned n-2 reading
        per = np.maximum(hair.counts.astype(np.int64) - 2, 0)
    starts = np.concatenate([[0], np.cumsum(per[:-1])])
    return vals[np.minimum(starts, max(len(vals) - 1, 0))]


def per_point(pv: Primvar, hair: HairPrim) -> np.ndarray:
    """One row per control point: constant and uniform values repeated, vertex values as they are
    (no copy), varying values evaluated through the curve's basis at each control point's share of
    the curve parameter (in the core)."""
    vals = pv.values
    n = hair.point_count
    if pv.interpolation == "constant":
        return np.repeat(vals[:1], n, axis=0)
    if pv.interpolation == "uniform":
        return np.repeat(vals, hair.counts.astype(np.int64), axis=0)
    if pv.interpolation == "vertex":
        return vals
    t, b, w = hair.codes
    counts = hair.counts.astype(np.int64)
    segs = _core.segment_counts(np.ascontiguousarray(hair.counts, np.int32), t, b, w).astype(np.float32)
    curve = np.repeat(np.arange(len(counts), dtype=np.int32), counts)
    starts = np.repeat(curve_starts(counts), counts)
    k = (np.arange(n) - starts).astype(np.float32)
    u = k / np.maximum(np.repeat(counts - 1, counts), 1).astype(np.float32) * np.repeat(segs, counts)
    out, _ = _core.evaluate(np.ascontiguousarray(vals, np.float32), 2, hair.counts, t, b, w, curve,
                            np.ascontiguousarray(u, np.float32))
    return out.astype(np.float32)


def strand_samples(values: np.ndarray, hair: HairPrim, samples: int) -> np.ndarray:
    """Vertex data (N, k) at ``samples`` equidistant parameters root -> tip of every curve, through its
    basis (in the core): (C, samples, k), the layout of the hairtype tables' per-curve samples."""
    t, b, w = hair.codes
    vals = np.ascontiguousarray(np.asarray(values, np.float32).reshape(hair.point_count, -1))
    counts = np.ascontiguousarray(hair.counts, np.int32)
    segs = _core.segment_counts(counts, t, b, w).astype(np.float32)
    C = len(counts)
    curve = np.repeat(np.arange(C, dtype=np.int32), samples)
    u = np.tile(np.linspace(0.0, 1.0, samples, dtype=np.float32), C) * np.repeat(segs, samples)
    out, _ = _core.evaluate(vals, 3, counts, t, b, w, curve, np.ascontiguousarray(u, np.float32))
    return np.asarray(out, np.float32).reshape(C, samples, vals.shape[1])


def point_widths(hair: HairPrim) -> np.ndarray | None:
    """(N,) float32 width of every control point, None when the prim has no widths."""
    if hair.widths is None:
        return None
    return np.asarray(per_point(hair.widths, hair), np.float32).reshape(-1)
