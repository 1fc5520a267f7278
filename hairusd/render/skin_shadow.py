"""The "skin normal" self-shadow method (`hairusd render --self-shadow skin`): no bake needed.

The seed's cheap alternative to the voxel bake: each control point's sphere-model normal is the
skin normal under the hair's root, and its depth is the normalised arc length from the tip (1 at
the root, 0 at the tip). The skin normal is the vertex normal of the skin mesh vertex nearest the
root (the stage's meshes, oriented to the side the hair grows to); a hair with no skin vertex near
its root (or a stage without meshes) uses the direction of its first segment instead. The depth
scale (the optical depth at the root) is the hair layer's: (pi/4) x hair area per unit skin area,
from the roots' spacing, thinned by R / (R + height) where the skin curves (radius R, from the
normals of neighbouring roots): hair standing out of a small head spreads as it rises. The per-point work is ``_core.skin_shadow`` and ``_core.nearest_points``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hairusd import _core
from hairusd.bake.selfshadow import _per_point_widths
from hairusd.scene.prims import HairPrim, MeshPrim


@dataclass
class SkinShadow:
    normal: np.ndarray  # (N, 3) float32, object space, unit
    depth: np.ndarray  # (N,) float32 in [0, 1]
    scale: float  # optical depth at depth 1
    stats: dict = field(default_factory=dict)


def vertex_normals(mesh: MeshPrim) -> np.ndarray:
    """Area-weighted vertex normals of a mesh's triangles (mesh space, unit; zero where undefined)."""
    p = mesh.points.astype(np.float64)
    tri = mesh.triangles
    face = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])  # length = 2 x area
    acc = np.zeros_like(p)
    for k in range(3):
        np.add.at(acc, tri[:, k], face)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(length > 0, acc / np.maximum(length, 1e-300), 0.0)


def _skin_in_hair_space(meshes: list[MeshPrim], hair: HairPrim) -> tuple[np.ndarray, np.ndarray]:
    """Every mesh vertex and its normal in the hair prim's object space."""
    pts, nrm = [], []
    try:
        world_to_hair = np.linalg.inv(hair.to_world)
    except np.linalg.LinAlgError:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
    for mesh in meshes:
        if not len(mesh.triangles):
            continue
        m = mesh.to_world @ world_to_hair
        pts.append(mesh.points.astype(np.float64) @ m[:3, :3] + m[3, :3])
        try:  # normals transform by the inverse transpose
            n = vertex_normals(mesh) @ np.linalg.inv(m[:3, :3]).T
        except np.linalg.LinAlgError:
            continue
        nrm.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300))
    if not pts:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
    return (np.ascontiguousarray(np.concatenate(pts), np.float32),
            np.ascontiguousarray(np.concatenate(nrm), np.float32))


def root_skin_normals(hair: HairPrim, meshes: list[MeshPrim]) -> tuple[np.ndarray | None, int]:
    """(C, 3) the skin normal under each root (NaN where no skin vertex lies within the hair's length
    of the root), oriented along the hair's first segment; and how many roots found one."""
    skin_p, skin_n = _skin_in_hair_space(meshes, hair)
    if not len(skin_p) or hair.curve_count == 0:
        return None, 0
    counts = hair.counts.astype(np.int64)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    has = counts > 0
    roots = np.full((hair.curve_count, 3), np.nan, np.float32)
    roots[has] = hair.points[start[has]]
    idx = _core.nearest_points(skin_p, np.ascontiguousarray(roots))
    found = idx >= 0
    out = np.full((hair.curve_count, 3), np.nan, np.float32)
    out[found] = skin_n[idx[found]]
    # a skin vertex farther from the root than the hair is long is not the skin under it
    nxt = np.where(counts > 1, start + 1, start)
    seg = np.zeros((hair.curve_count, 3), np.float32)
    seg[has] = hair.points[nxt[has]] - hair.points[start[has]]
    if found.any():
        dist = np.linalg.norm(skin_p[idx[found]] - roots[found], axis=1)
        length = np.linalg.norm(seg[found], axis=1) * np.maximum(counts[found] - 1, 1)
        far = ~(dist <= np.maximum(length, 1e-30))
        out[np.flatnonzero(found)[far]] = np.nan
    # hair grows out of the skin: orient each normal to the side of its first segment
    flip = (out * seg).sum(axis=1) < 0
    out[flip] *= -1.0
    return np.ascontiguousarray(out), int(np.isfinite(out).all(axis=1).sum())


def skin_self_shadow(hair: HairPrim, meshes: list[MeshPrim] | None = None) -> SkinShadow:
    """The skin-normal method's per-point normal and depth for one hair prim, and its depth scale."""
    widths = _per_point_widths(hair)
    root_normals, _ = root_skin_normals(hair, list(meshes or []))
    out = _core.skin_shadow(hair.points, hair.counts,
                            None if widths is None else np.ascontiguousarray(widths, np.float32), root_normals)
    stats = {k: out[k] for k in ("root_density", "mean_hair_area", "mean_root_spacing", "skin_radius", "mean_height", "skin_normal_curves",
                                 "segment_normal_curves", "fallback_curves")}
    return SkinShadow(out["normals"], out["depth"], float(out["scale"]), stats)
