"""What the preview draws, gathered from the scene index into flat arrays (no VTK here).

All hair of all prims becomes one set of world-space polylines: points (P, 3) float32 and polyline
offsets (H + 1,). Linear curves are drawn through their points; cubic curves through points that the
core evaluates on the curve (``_core.uniform_samples`` + ``_core.evaluate``, the renderer's own curve
code), with the baked normal and depth evaluated through the same basis. Beside them, per point: the
escape normal (world space) and depth, the optical depth scale x density, the plain colour, and for
the shaded view (preview/shading.py) the point's curve in its prim, its curve parameter and its
tangent (the core's derivative there), each prim's points one contiguous range.

Beyond a segment budget only every k-th hair is kept (every k-th of the global curve order across
prims); only the kept hairs' points are ever copied or evaluated, so a 1M-hair stage costs what its
drawn share costs. Every step is vectorised over hairs or points, or runs in the core.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hairusd import _core
from hairusd.defaults import HAIR_TYPE, PLAIN_HAIR_COLOR, SELF_SHADOW_SCALE
from hairusd.preview.colors import linear_to_srgb8
from hairusd.prims import HairPrim, LightPrim, MeshPrim

DEFAULT_SEGMENT_BUDGET = 2_000_000  # segments drawn before decimation (hardware OpenGL; screenshots)
SOFTWARE_SEGMENT_BUDGET = 500_000  # interactive on a software rasteriser (llvmpipe: ~2.3M segments/s)
DRAG_SEGMENT_BUDGET = 100_000  # drawn while a light slider is held (preview/drag.py): 10+ frames/s in software


@dataclass
class HairBuffers:
    points: np.ndarray  # (P, 3) float32, world
    offsets: np.ndarray  # (H + 1,) int64 polyline offsets into points
    normals: np.ndarray  # (P, 3) float32 world unit escape normals (zeros where unbaked)
    depth: np.ndarray  # (P,) float32 normalised depth, NaN where unbaked
    optical: np.ndarray | float  # scale x density per point, or one value for all
    plain: np.ndarray  # (P, 3) uint8 sRGB plain colour
    # for the shaded view: world tangents d/du (P, 3), each point's curve in its prim (P,) int32 and
    # curve parameter (P,) float32, and per drawn prim (index into the gathered prims, first, end point)
    tangents: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    curve: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    u: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    prim_ranges: list[tuple[int, int, int]] = field(default_factory=list)
    hairs_total: int = 0
    hairs_shown: int = 0
    segments_total: int = 0
    segments_shown: int = 0
    step: int = 1
    budget: int = DEFAULT_SEGMENT_BUDGET
    prims: int = 0
    unbaked_prims: list[str] = field(default_factory=list)
    dropped_nonfinite: int = 0  # hairs left out for NaN/inf points
    samples_per_segment: int = 1  # evaluated (cubic) curves: samples per control segment

    @property
    def baked_points(self) -> int:
        return int(np.count_nonzero(~np.isnan(self.depth)))

    @property
    def any_baked(self) -> bool:
        return self.prims > len(self.unbaked_prims)


def _is_identity(m: np.ndarray) -> bool:
    return bool(np.array_equal(m, np.eye(4)))


def _segments(counts: np.ndarray) -> np.ndarray:
    return np.maximum(counts.astype(np.int64) - 1, 0)


def decimation_step(total_segments: int, budget: int) -> int:
    return max(1, math.ceil(total_segments / max(int(budget), 1)))


def _point_index(counts: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Indices of the points of the kept curves, in order (vectorised)."""
    offs = np.zeros(len(counts) + 1, np.int64)
    np.cumsum(counts, out=offs[1:])
    kc = counts[kept].astype(np.int64)
    before = np.cumsum(kc) - kc
    return np.repeat(offs[kept] - before, kc) + np.arange(int(kc.sum()), dtype=np.int64)


def _curve_density(hair: HairPrim) -> np.ndarray | float:
    """Shadow density per curve from the hairtypes (1 without)."""
    types = list(hair.hair_types)
    if hair.hairtype is None or not types or not any(types):
        return 1.0
    fallback = HAIR_TYPE.shadow_density
    table = np.array([ht.shadow_density if ht else fallback for ht in types] + [fallback], np.float32)
    dens = table[np.where(hair.hairtype >= 0, hair.hairtype, len(types))]
    return float(dens[0]) if len(dens) and np.all(dens == dens[0]) else dens


def _curve_colors(hair: HairPrim) -> np.ndarray | None:
    """(C, 3) linear root colour per curve from the hairtypes; None without hairtypes."""
    types = list(hair.hair_types)
    if hair.hairtype is None or not types or not any(types):
        return None
    fallback = (hair.display_color.values.reshape(-1, 3)[0] if hair.display_color is not None
                else np.asarray(PLAIN_HAIR_COLOR, np.float32))
    table = np.array([ht.color.reshape(-1, 3)[0] if ht is not None and len(ht.color) else fallback
                      for ht in types] + [fallback], np.float32)
    return table[np.where(hair.hairtype >= 0, hair.hairtype, len(types))]


def _plain_colors(hair: HairPrim, kept: np.ndarray | None, kept_counts: np.ndarray) -> np.ndarray:
    """(P, 3) uint8 sRGB plain colour per drawn point: hairtype root colour, else displayColor
    (constant or uniform; vertex colours are evaluated by the caller), else the default."""
    n = int(kept_counts.sum())
    per_curve = _curve_colors(hair)
    if per_curve is None and hair.display_color is not None:
        pv = hair.display_color
        vals = pv.values.reshape(-1, 3)
        per_curve = vals if pv.interpolation == "uniform" and len(vals) == hair.curve_count else vals[:1]
    if per_curve is None:
        per_curve = np.asarray([PLAIN_HAIR_COLOR], np.float32)
    if len(per_curve) == 1:
        return np.broadcast_to(linear_to_srgb8(per_curve), (n, 3))
    rows = per_curve if kept is None else per_curve[kept]
    return np.repeat(linear_to_srgb8(rows), kept_counts, axis=0)


def _finite_curves(hair: HairPrim) -> np.ndarray | None:
    """(C,) bool: curves whose points are all finite; None when every point is finite."""
    if not hair.nonfinite_points:
        return None
    bad = ~np.isfinite(hair.points).all(axis=1)
    offs = np.zeros(hair.curve_count + 1, np.int64)
    np.cumsum(hair.counts, out=offs[1:])
    csum = np.concatenate([[0], np.cumsum(bad, dtype=np.int64)])
    return (csum[offs[1:]] - csum[offs[:-1]]) == 0


def _evaluated(hair: HairPrim) -> bool:
    """Cubic curves (and closed linear ones) are drawn through points evaluated on the curve."""
    return hair.curve_type == "cubic" or hair.wrap == "periodic"


def _keep_masks(hair_prims: list[HairPrim], step: int) -> list[np.ndarray]:
    """Per prim, the curves drawn: every step-th of the global curve order, finite, with a segment."""
    masks, base = [], 0
    for hair in hair_prims:
        C = hair.curve_count
        keep = np.zeros(C, bool)
        keep[(-base) % step::step] = True
        base += C
        counts = hair.counts
        if _evaluated(hair):
            t, b, w = hair.codes
            keep &= _core.segment_counts(np.ascontiguousarray(counts, np.int32), t, b, w) > 0
        else:
            keep &= counts > 1  # a 1-point curve draws no segment
        finite = _finite_curves(hair)
        if finite is not None:
            keep &= finite
        masks.append(keep)
    return masks


def refinement(hair_prims: list[HairPrim], masks: list[np.ndarray], budget: int) -> int:
    """Samples per control segment for evaluated curves: up to 4 while the drawn total stays in budget."""
    shown = sum(int(_segments(h.counts[m]).sum()) for h, m in zip(hair_prims, masks))
    return int(max(1, min(4, budget // max(shown, 1))))


@dataclass
class _PrimPart:
    """One prim's drawn points (world space) and what the shading needs of them."""
    points: np.ndarray
    counts: np.ndarray  # drawn points per kept curve (nonzero)
    normals: np.ndarray
    depth: np.ndarray
    optical: np.ndarray | float
    plain: np.ndarray
    baked: bool
    tangents: np.ndarray  # world d/du
    curve: np.ndarray  # (P,) int32 the prim's curve index
    u: np.ndarray  # (P,) float32 curve parameter


def _taker(counts: np.ndarray, kept: np.ndarray | None, n_pts: int):
    """A function that picks the kept curves' rows out of a per-point array."""
    C = len(counts)
    if kept is None:
        return lambda a: a
    if C > 0 and bool(np.all(counts == counts[0])):
        m = int(counts[0])
        return lambda a: a.reshape(C, m, *a.shape[1:])[kept].reshape(n_pts, *a.shape[1:])
    idx = _point_index(counts, kept)
    return lambda a: a[idx]


def _prim_part(hair: HairPrim, keep_mask: np.ndarray, refine: int) -> _PrimPart:
    """The kept curves of one prim as drawn points, with their primvars (evaluated on cubic curves),
    each point's curve, curve parameter and tangent (the core's evaluation, as the tessellator's)."""
    counts = hair.counts.astype(np.int64)
    whole = bool(keep_mask.all())
    kept = None if whole else np.flatnonzero(keep_mask)
    curve_ids = np.arange(len(counts), dtype=np.int32) if whole else kept.astype(np.int32)
    kc = counts if whole else counts[kept]
    n_pts = int(kc.sum())
    take = _taker(counts, kept, n_pts)
    # per-point arrays of the kept curves, object space
    per_point = {"points": take(hair.points)}
    if hair.baked:
        per_point["normals"] = take(hair.self_shadow_normal)
        per_point["depth"] = take(hair.self_shadow_depth)
    dc = hair.display_color
    vertex_color = (_curve_colors(hair) is None and dc is not None and dc.interpolation == "vertex"
                    and len(dc.values) == hair.point_count)
    if vertex_color:
        per_point["color"] = take(dc.values.reshape(-1, 3))
    t, b, w = hair.codes
    kc32 = np.ascontiguousarray(kc, np.int32)
    ctrl = np.ascontiguousarray(per_point["points"], np.float32)
    if _evaluated(hair):  # points on the curve, primvars through the same basis (in the core)
        per_seg = refine * (3 if hair.curve_type == "cubic" and hair.basis == "bezier" else 1)
        cid, u = _core.uniform_samples(kc32, t, b, w, per_seg)
        for key, arr in per_point.items():
            per_point[key] = _core.evaluate(np.ascontiguousarray(arr, np.float32), 3, kc32, t, b, w, cid, u)[0]
        kc = np.bincount(cid, minlength=len(kc)).astype(np.int64)
        if hair.baked:
            nrm = per_point["normals"]
            per_point["normals"] = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
        n_pts = int(kc.sum())
    else:  # linear: the points themselves, at u = their index along the curve
        cid = np.repeat(np.arange(len(kc), dtype=np.int32), kc)
        starts = np.cumsum(kc) - kc
        u = (np.arange(n_pts, dtype=np.int64) - np.repeat(starts, kc)).astype(np.float32)
    tangents = _core.evaluate(ctrl, 3, kc32, t, b, w, cid, u, True)[1]
    M = hair.to_world
    ident = _is_identity(M)
    pts = per_point["points"]
    if not ident:
        pts = (pts.astype(np.float64) @ M[:3, :3] + M[3, :3]).astype(np.float32)
        tangents = (tangents.astype(np.float64) @ M[:3, :3]).astype(np.float32)
    if hair.baked:
        nrm = per_point["normals"]
        if not ident:
            nrm = nrm.astype(np.float64) @ M[:3, :3]
            nrm = (nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)).astype(np.float32)
        dep = per_point["depth"]
        dens = _curve_density(hair)
        scale = float(hair.self_shadow_scale or SELF_SHADOW_SCALE)
        optical = scale * dens if np.isscalar(dens) else np.repeat(scale * (dens if kept is None else dens[kept]), kc)
    else:
        nrm = np.zeros((n_pts, 3), np.float32)
        dep = np.full(n_pts, np.nan, np.float32)
        optical = 0.0
    plain = linear_to_srgb8(per_point["color"]) if vertex_color else _plain_colors(hair, kept, kc)
    return _PrimPart(pts, kc[kc > 0], nrm, dep, optical, plain, hair.baked, np.ascontiguousarray(tangents, np.float32),
                     np.ascontiguousarray(curve_ids[cid], np.int32), np.ascontiguousarray(u, np.float32))


def _joined(parts: list[_PrimPart], name: str, empty: np.ndarray) -> np.ndarray:
    if not parts:
        return empty
    return getattr(parts[0], name) if len(parts) == 1 else np.concatenate([getattr(p, name) for p in parts])


def _joined_optical(parts: list[_PrimPart]) -> np.ndarray | float:
    """One scale x density for all drawn points where the baked prims agree on one, else per point."""
    baked_scalars = {float(p.optical) for p in parts if p.baked and np.isscalar(p.optical)}
    if all(np.isscalar(p.optical) for p in parts) and len(baked_scalars) <= 1:
        return baked_scalars.pop() if baked_scalars else 0.0
    return np.concatenate([np.full(len(p.depth), p.optical, np.float32) if np.isscalar(p.optical) else p.optical
                           for p in parts]).astype(np.float32)


def gather_hair(hair_prims: list[HairPrim], budget: int = DEFAULT_SEGMENT_BUDGET) -> HairBuffers:
    """All hair as one set of world-space polylines, every k-th hair beyond the segment budget.

    Linear curves are drawn through their points; cubic ones through points the core evaluates on
    the curve (as the renderer does), the baked normals and depths evaluated with the same basis, up
    to 4 samples per control segment while the budget allows (1 at the 1M-hair scale). Each point
    keeps its prim, curve, curve parameter and tangent for the shaded view (preview/shading.py).
    """
    total_hairs = sum(h.curve_count for h in hair_prims)
    total_segments = int(sum(int(_segments(h.counts).sum()) for h in hair_prims))
    step = decimation_step(total_segments, budget)
    masks = _keep_masks(hair_prims, step)
    refine = refinement(hair_prims, masks, budget)
    dropped = sum(int((~f).sum()) for f in (_finite_curves(h) for h in hair_prims) if f is not None)
    parts, unbaked, ranges, start = [], [], [], 0
    for i, (hair, keep_mask) in enumerate(zip(hair_prims, masks)):
        if not hair.baked:
            unbaked.append(hair.path)
        if not keep_mask.any():
            continue
        part = _prim_part(hair, keep_mask, refine)
        parts.append(part)
        ranges.append((i, start, start + len(part.points)))
        start += len(part.points)
    kcs = _joined(parts, "counts", np.zeros(0, np.int64))
    offsets = np.zeros(len(kcs) + 1, np.int64)
    np.cumsum(kcs, out=offsets[1:])
    f3 = np.zeros((0, 3), np.float32)
    return HairBuffers(points=np.ascontiguousarray(_joined(parts, "points", f3), np.float32), offsets=offsets,
                       normals=np.ascontiguousarray(_joined(parts, "normals", f3), np.float32),
                       depth=np.ascontiguousarray(_joined(parts, "depth", np.zeros(0, np.float32)), np.float32),
                       optical=_joined_optical(parts) if parts else 0.0,
                       plain=np.ascontiguousarray(_joined(parts, "plain", np.zeros((0, 3), np.uint8))),
                       tangents=np.ascontiguousarray(_joined(parts, "tangents", f3), np.float32),
                       curve=_joined(parts, "curve", np.zeros(0, np.int32)),
                       u=_joined(parts, "u", np.zeros(0, np.float32)), prim_ranges=ranges,
                       hairs_total=total_hairs, hairs_shown=len(kcs),
                       segments_total=total_segments, segments_shown=int(_segments(kcs).sum()), step=step,
                       budget=int(budget), prims=len(hair_prims), unbaked_prims=unbaked,
                       dropped_nonfinite=dropped, samples_per_segment=refine)


@dataclass
class MeshBuffers:
    points: np.ndarray  # (V, 3) float32 world
    faces: np.ndarray  # VTK face stream: 3, i, j, k, 3, ...
    colors: np.ndarray  # (T, 3) uint8 sRGB per triangle


def gather_meshes(meshes: list[MeshPrim]) -> MeshBuffers | None:
    """All skin meshes as one triangle set (vectorised per mesh)."""
    pts, tris, cols, base = [], [], [], 0
    for mesh in meshes:
        if not len(mesh.triangles):
            continue
        p = mesh.points.astype(np.float64) @ mesh.to_world[:3, :3] + mesh.to_world[3, :3]
        pts.append(p.astype(np.float32))
        tris.append(mesh.triangles.astype(np.int64) + base)
        cols.append(np.broadcast_to(linear_to_srgb8(np.asarray([mesh.display_color], np.float32)),
                                    (len(mesh.triangles), 3)))
        base += len(p)
    if not tris:
        return None
    t = np.concatenate(tris)
    faces = np.empty((len(t), 4), np.int64)
    faces[:, 0] = 3
    faces[:, 1:] = t
    points = np.concatenate(pts)
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        points = np.where(finite[:, None], points, 0.0).astype(np.float32)
    return MeshBuffers(points=points, faces=faces.ravel(), colors=np.concatenate(cols))


def bounds_of(hair: HairBuffers, meshes: MeshBuffers | None) -> np.ndarray | None:
    """(2, 3) world bounds of what is drawn."""
    sets = [a for a in (hair.points, meshes.points if meshes else None) if a is not None and len(a)]
    if not sets:
        return None
    # per column: numpy reduces an (N, 3) array along axis 0 about 5x slower than three strided columns
    lo = np.min([[a[:, i].min() for i in range(3)] for a in sets], axis=0)
    hi = np.max([[a[:, i].max() for i in range(3)] for a in sets], axis=0)
    return np.stack([lo, hi]).astype(np.float64)


def key_light(lights: list[LightPrim], centre: np.ndarray | None) -> tuple[np.ndarray, str] | None:
    """Unit world direction towards the stage's key light (its first non-dome light) and its path."""
    centre = np.zeros(3) if centre is None else centre
    for light in lights:
        if light.kind == "dome" or light.kind == "other":
            continue
        if light.kind == "distant":
            d = np.asarray(light.to_world[2, :3], np.float64)  # a distant light shines down its -Z
        else:
            d = np.asarray(light.to_world[3, :3], np.float64) - centre
        n = float(np.linalg.norm(d))
        if n > 0 and np.isfinite(n):
            return d / n, light.path
    return None
