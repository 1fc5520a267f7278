"""Computing the bake: every hair prim's control points, in world space, into one grid.

Hair shadows hair across prims; the stage's meshes are skin (their surface and
the inside of closed ones block escape). The C++ kernel sweeps the grid once
per escape direction; here we gather its inputs (points, the hair area each
point stands for, skin triangles) and map its output back to each prim's
object space, with the depth normalised to [0, 1] and its scale.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hairusd import _core
from hairusd.errors import Diagnostics, InputError
from hairusd.prims import HairPrim, MeshPrim
from hairusd.scene.primvars import per_point, point_widths
from hairusd.scene.validate import (default_widths, object_bounds, sample_rows, transform_width_scale,
                                    widths_limit)


@dataclass
class PrimBake:
    hair: HairPrim
    normal: np.ndarray  # (N, 3) object space, unit
    depth: np.ndarray  # (N,) in [0, 1]
    # with bake_scene(usd_arrays=True): the same values as USD arrays (Vt.Vec3fArray, Vt.FloatArray),
    # which normal and depth are read-only views of
    usd_values: tuple | None = None


@dataclass
class BakeResult:
    prims: list[PrimBake]
    scale: float
    stats: dict = field(default_factory=dict)


def default_resolution(points: int) -> int:
    """Voxels on the longest axis from the point count: about cbrt(N)/2, within 32..256."""
    return int(np.clip(round(np.cbrt(max(points, 1)) / 2.0), 32, 256))


def _to_world(hair: HairPrim, origin: np.ndarray | None = None) -> np.ndarray:
    """World-space points (float32), less ``origin`` where given; no copy when the prim's transform is
    the identity and there is no origin."""
    if origin is None and np.array_equal(hair.to_world, np.eye(4)):
        return hair.points
    with np.errstate(invalid="ignore"):  # NaN points (counted by scene.validate) stay NaN: the kernel skips them
        world = hair.points.astype(np.float64) @ hair.to_world[:3, :3] + hair.to_world[3, :3]
    if origin is not None:
        world -= origin
    return world.astype(np.float32)


def bake_origin(hair: list[HairPrim]) -> np.ndarray | None:
    """Where the bake's float32 world space is centred: None (the world origin) unless the hair lies so
    far from it, for its size, that float32 would quantise it (a groom placed 1e7 units out by its
    transform); then the centre of the hair's bounds, which the bake's results do not depend on."""
    corners = []
    for h in hair:
        bounds = object_bounds(h)
        if bounds is None:
            continue
        box = np.array([[x, y, z] for x in (bounds[0][0], bounds[1][0]) for y in (bounds[0][1], bounds[1][1])
                        for z in (bounds[0][2], bounds[1][2])])
        corners.append(box @ h.to_world[:3, :3] + h.to_world[3, :3])
    if not corners:
        return None
    corners = np.concatenate(corners)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    reach = float(np.abs(corners).max())
    if not np.isfinite(reach) or size <= 0 or np.spacing(np.float32(reach)) <= 1e-4 * size:
        return None
    return 0.5 * (lo + hi)


def _bake_widths(hair: HairPrim) -> np.ndarray:
    """The widths the bake weighs each control point by: the authored ones (or the default width),
    with widths wider than the prim itself (which would set the depth scale alone and leave every
    other hair's shadow at 0 or 1; scene.validate warns about them) counted as the prim's median width."""
    authored = hair.widths if hair.widths is not None else default_widths(hair)
    widths = np.asarray(per_point(authored, hair), np.float32).reshape(-1)
    limit = widths_limit(hair)
    if limit is None or not widths.size or not float(widths.max()) > limit:
        return widths
    sample = sample_rows(widths)
    sane = sample[np.isfinite(sample) & (sample <= limit)]
    median = np.float32(np.median(sane)) if sane.size else np.float32(0)
    return np.where(widths > limit, median, widths).astype(np.float32)


def point_weights(hair: HairPrim, lengths: np.ndarray, fallback_width: float) -> np.ndarray:
    """Hair area per control point: its share of the adjacent segment lengths x its width."""
    widths = point_widths(hair)
    if widths is None:
        return (lengths * np.float32(fallback_width)).astype(np.float32)
    return (lengths * np.maximum(widths, 0.0) * transform_width_scale(hair)).astype(np.float32)


def _skin_triangles(meshes: list[MeshPrim], origin: np.ndarray | None = None) -> np.ndarray:
    tris = []
    for mesh in meshes:
        world = mesh.points.astype(np.float64) @ mesh.to_world[:3, :3] + mesh.to_world[3, :3]
        if origin is not None:
            world -= origin
        tris.append(world[mesh.triangles].astype(np.float32))
    return np.ascontiguousarray(np.concatenate(tris)) if tris else np.zeros((0, 3, 3), np.float32)


def bake_scene(scene, resolution: int | None = None, directions: int = 64,
               diagnostics: Diagnostics | None = None, usd_arrays: bool = False) -> BakeResult:
    """The bake of the scene's hair. usd_arrays: where the results need no per-prim copy (one hair
    prim, no transform), the kernel writes them straight into USD arrays (PrimBake.usd_values) for
    the bake layer, which then takes them without Vt's element-by-element copy."""
    diagnostics = diagnostics or scene.diagnostics
    t0 = time.perf_counter()
    hair = [h for h in scene.hair_prims() if h.instance is None and h.prototype_key == h.path]
    skipped = [h.path for h in scene.hair_prims() if h not in hair]
    if skipped:
        diagnostics.warn(f"{scene.stage_path}: {len(skipped)} instanced hair prim(s) are not baked "
                         f"(instance proxies cannot hold per-instance primvars), e.g. {skipped[0]}")
    if not hair:
        raise InputError(f"{scene.stage_path}: no hair to bake (no renderable BasisCurves prims)")
    if directions < 1:
        raise InputError(f"--directions {directions}: must be at least 1")
    origin = bake_origin(hair)
    worlds = [_to_world(h, origin) for h in hair]
    all_world = worlds[0] if len(worlds) == 1 else np.concatenate(worlds)
    n_finite = n_points_total = int(len(all_world))
    if sum(h.nonfinite_points for h in hair):
        n_finite -= sum(h.nonfinite_points for h in hair)
    worlds = [np.ascontiguousarray(w, np.float32) for w in worlds]
    # lengths x widths x scale in one core pass (the same float32 values as point_weights)
    weights = [_core.point_hair_areas(w, h.counts, np.ascontiguousarray(_bake_widths(h), np.float32),
                                      float(transform_width_scale(h))) for h, w in zip(hair, worlds)]
    weights = weights[0] if len(weights) == 1 else np.concatenate(weights)
    n_points = n_points_total
    res = int(resolution or default_resolution(n_finite))
    if res < 1 or res > 2048:
        raise InputError(f"--resolution {res}: must be between 1 and 2048")
    skin = _skin_triangles(scene.meshes(), origin)
    usd_values = None
    outputs = {}
    if usd_arrays and len(hair) == 1 and np.array_equal(hair[0].to_world, np.eye(4)) and origin is None:
        from pxr import Vt

        usd_values = (Vt.Vec3fArray(n_points), Vt.FloatArray(n_points))
        outputs = {"out_normals": np.asarray(usd_values[0]), "out_depth": np.asarray(usd_values[1])}
    t_gather = time.perf_counter() - t0
    out = _core.bake_self_shadow(
        _core.BakeInputs(np.ascontiguousarray(all_world, np.float32), np.ascontiguousarray(weights), skin),
        _core.BakeOptions(resolution=res, directions=int(directions)), **outputs)
    t_kernel = time.perf_counter() - t0 - t_gather
    tau = outputs["out_depth"] if outputs else out.depth
    top = float(tau.max()) if len(tau) else 0.0
    if np.isfinite(top):  # as the kernel promises: normalise its array in place
        scale = max(top, 1e-6) if top > 0 else 1.0
        depth = tau
        _core.scale_into_unit(depth, np.float32(1.0 / scale))  # also the USD array's (read-only to numpy) buffer
    else:  # should a NaN or inf get through, it maps to 0 or 1
        top = float(np.nanmax(np.where(np.isfinite(tau), tau, np.float32(0))))
        scale = max(top, 1e-6) if top > 0 else 1.0
        depth = np.nan_to_num(tau * np.float32(1.0 / scale), nan=0.0, posinf=1.0, neginf=0.0)
        np.clip(depth, 0.0, 1.0, out=depth)
        usd_values = None  # a new array: the writer copies it
    normals = outputs["out_normals"] if outputs else out.normals
    prims, start = [], 0
    for h in hair:
        n = h.point_count
        world_n = normals[start:start + n]
        if np.array_equal(h.to_world, np.eye(4)):
            obj = world_n
        else:  # escape directions transform like directions: d_obj = d_world A^-1
            try:
                inv = np.linalg.inv(h.to_world[:3, :3])
            except np.linalg.LinAlgError:
                inv = np.eye(3)
            obj = world_n.astype(np.float64) @ inv
            obj = (obj / np.maximum(np.linalg.norm(obj, axis=1, keepdims=True), 1e-30)).astype(np.float32)
        prims.append(PrimBake(h, np.ascontiguousarray(obj, np.float32), depth[start:start + n], usd_values))
        start += n
    kernel = out.stats
    stats = {"hairs": int(sum(h.curve_count for h in hair)), "points": n_points, "grid": list(kernel.grid),
             "resolution": res, "voxel_size": kernel.voxel_size, "directions": kernel.directions,
             "skin_voxels": kernel.skin_voxels, "enclosed_points": kernel.enclosed_points,
             "fallback_points": kernel.fallback_points, "scale": scale,
             "time_s": {"gather": round(t_gather, 4), "kernel": round(t_kernel, 4)}}
    return BakeResult(prims, scale, stats)
