"""The "skin normal" self-shadow method (`hairusd render --self-shadow skin`): no bake needed.

The seed's cheap alternative to the voxel bake: each control point's sphere-model normal is the
skin normal under the hair's root, and its depth is the share of its hair's material (width x
length) above the point's height over the skin (1 at the root, 0 at the tip). The skin normal is the
vertex normal of the skin mesh vertex nearest the root (the stage's meshes, oriented to the side the
hair grows to); a hair with no skin vertex near its root (or a stage without meshes) uses the
direction of its first segment instead. The depth scale (the optical depth at the root) is the hair
layer's: (pi/4) x hair area per unit skin area, the root density from how many roots lie near each
root, the hair's area thinned by (R / (R + height))^2 where the skin curves: hair standing out of a
small head spreads as it rises. 1/R is the skin mesh's normal curvature at the vertex nearest the
root ((n_i - n_j).(p_i - p_j) / |p_i - p_j|^2 over the vertex's edges, exact on a sphere), or where
there is no skin, from neighbouring roots' normals. The per-point work is ``_core.skin_shadow`` and
``_core.nearest_points``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hairusd import _core
from hairusd.prims import HairPrim, MeshPrim
from hairusd.scene.primvars import point_widths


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


def vertex_curvature(points: np.ndarray, normals: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The mean normal curvature at each vertex over its edges, (n_i - n_j).(p_i - p_j) / |p_i - p_j|^2
    (1/R on a sphere of radius R with outward normals, negative where the surface curves away from the
    normals); NaN at a vertex with no usable edge."""
    i = np.concatenate([triangles[:, 0], triangles[:, 1], triangles[:, 2]])
    j = np.concatenate([triangles[:, 1], triangles[:, 2], triangles[:, 0]])
    dp = points[i] - points[j]
    d2 = (dp * dp).sum(axis=1)
    ok = (d2 > 0) & np.isfinite(d2) & np.isfinite(normals[i]).all(axis=1) & np.isfinite(normals[j]).all(axis=1) \
        & ((normals[i] != 0).any(axis=1)) & ((normals[j] != 0).any(axis=1))
    k = ((normals[i] - normals[j]) * dp).sum(axis=1)[ok] / d2[ok]
    n = len(points)
    total = np.bincount(i[ok], k, n) + np.bincount(j[ok], k, n)
    count = np.bincount(i[ok], None, n) + np.bincount(j[ok], None, n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _skin_in_hair_space(meshes: list[MeshPrim], hair: HairPrim) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every mesh vertex, its normal and its curvature (vertex_curvature) in the hair prim's object space."""
    pts, nrm, crv = [], [], []
    empty = (np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.float32))
    try:
        world_to_hair = np.linalg.inv(hair.to_world)
    except np.linalg.LinAlgError:
        return empty
    for mesh in meshes:
        if not len(mesh.triangles):
            continue
        m = mesh.to_world @ world_to_hair
        p = mesh.points.astype(np.float64) @ m[:3, :3] + m[3, :3]
        try:  # normals transform by the inverse transpose
            n = vertex_normals(mesh) @ np.linalg.inv(m[:3, :3]).T
        except np.linalg.LinAlgError:
            continue
        n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        pts.append(p)
        nrm.append(n)
        crv.append(vertex_curvature(p, n, mesh.triangles))
    if not pts:
        return empty
    return (np.ascontiguousarray(np.concatenate(pts), np.float32),
            np.ascontiguousarray(np.concatenate(nrm), np.float32),
            np.ascontiguousarray(np.concatenate(crv), np.float32))


def root_skin_normals(hair: HairPrim, meshes: list[MeshPrim]) -> tuple[np.ndarray | None, np.ndarray | None, int]:
    """(C, 3) the skin normal under each root (NaN where no skin vertex lies within the hair's length
    of the root), oriented along the hair's first segment; (C,) the skin's curvature there (positive
    where the skin is convex towards the hair, NaN where no skin was found); and how many roots found
    skin."""
    skin_p, skin_n, skin_k = _skin_in_hair_space(meshes, hair)
    if not len(skin_p) or hair.curve_count == 0:
        return None, None, 0
    counts = hair.counts.astype(np.int64)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    has = counts > 0
    roots = np.full((hair.curve_count, 3), np.nan, np.float32)
    roots[has] = hair.points[start[has]]
    idx = _core.nearest_points(skin_p, np.ascontiguousarray(roots))
    found = idx >= 0
    out = np.full((hair.curve_count, 3), np.nan, np.float32)
    out[found] = skin_n[idx[found]]
    curvature = np.full(hair.curve_count, np.nan, np.float32)
    curvature[found] = skin_k[idx[found]]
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
    curvature[flip] *= -1.0  # convex towards the hair: the curvature with the normal as it grows
    return np.ascontiguousarray(out), np.ascontiguousarray(curvature), int(np.isfinite(out).all(axis=1).sum())


def skin_self_shadow(hair: HairPrim, meshes: list[MeshPrim] | None = None) -> SkinShadow:
    """The skin-normal method's per-point normal and depth for one hair prim, and its depth scale."""
    widths = point_widths(hair)
    root_normals, root_curvature, _ = root_skin_normals(hair, list(meshes or []))
    normal, depth, st = _core.skin_shadow(hair.points, hair.counts,
                                          None if widths is None else np.ascontiguousarray(widths, np.float32),
                                          root_normals, root_curvature=root_curvature)
    stats = {k: getattr(st, k) for k in ("root_density", "mean_hair_area", "mean_root_spacing", "skin_radius",
                                         "mean_height", "skin_normal_curves", "segment_normal_curves",
                                         "fallback_curves")}
    return SkinShadow(normal, depth, float(st.scale), stats)
