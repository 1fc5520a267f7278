"""The reference render (`hairusd render --reference`): the ground truth the fast path approximates.

Every hair (no clipping, culling or LOD), fine uniform tessellation, exact compositing (no early
termination), 16 samples per pixel, and self-shadowing counted through the actual strands
(``_core.ShadowVolume``) instead of the baked sphere model. It runs the same delegate and the same
shading code as the fast path, so the difference between the two images is the approximations alone.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from hairusd import _core
from hairusd.render.delegate import RenderOptions
from hairusd.render.view import View

REFERENCE_SPP = 16
REFERENCE_SUBDIVISIONS = 8  # pieces per segment, uniform
SHADOW_RESOLUTION = 128  # voxels on the longest axis of the strands. box
SHADOW_SAMPLES_PER_SEGMENT = 4


def reference_options(base: RenderOptions | None = None) -> RenderOptions:
    base = base or RenderOptions()
    return dataclasses.replace(base, adaptive=False, fixed_subdivisions=REFERENCE_SUBDIVISIONS,
                               early_termination=False, min_width_px=0.0,
                               occlusion_culling=False)


def _polylines(hair, view: View) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera-space polylines through the curves (finely sampled), with widths."""
    t, b, w = hair.codes
    cid, u = _core.uniform_samples(hair.counts, t, b, w, SHADOW_SAMPLES_PER_SEGMENT)
    pos, _ = _core.evaluate(hair.points, 3, hair.counts, t, b, w, cid, u)
    if hair.widths is not None:
        widths, _ = _core.evaluate(hair.widths.values, hair.widths.interp_code, hair.counts, t, b, w, cid, u)
    else:
        widths = np.zeros(len(u), np.float32)
    m = hair.to_world @ view.world_to_camera
    scale = abs(np.linalg.det(m[:3, :3])) ** (1.0 / 3.0)
    with np.errstate(invalid="ignore"):  # NaN points (counted and warned about by scene.validate) stay NaN
        cam = (pos.astype(np.float64) @ m[:3, :3] + m[3, :3]).astype(np.float32)
    counts = np.bincount(cid, minlength=hair.curve_count).astype(np.int32)
    return np.ascontiguousarray(cam), counts, np.ascontiguousarray(widths.reshape(-1) * scale, np.float32)


def surface_samples(meshes, view: View, spacing: float) -> np.ndarray:
    """Camera-space points over the meshes' triangles, closer than `spacing` (vectorised per triangle size)."""
    out = []
    for mesh in meshes:
        m = mesh.to_world @ view.world_to_camera
        cam = mesh.points.astype(np.float64) @ m[:3, :3] + m[3, :3]
        tri = cam[mesh.triangles]  # (T, 3, 3)
        edge = max(float(np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1).max(initial=0.0)),
                   float(np.linalg.norm(tri[:, 2] - tri[:, 0], axis=1).max(initial=0.0)),
                   float(np.linalg.norm(tri[:, 2] - tri[:, 1], axis=1).max(initial=0.0)))
        k = int(np.clip(np.ceil(edge / spacing), 1, 64))  # k x k barycentric lattice on every triangle
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = (i + j) <= k
        a, b = (i[keep] / k)[:, None], (j[keep] / k)[:, None]
        pts = tri[:, None, 0] + a[None] * (tri[:, None, 1] - tri[:, None, 0]) + b[None] * (tri[:, None, 2] - tri[:, None, 0])
        out.append(pts.reshape(-1, 3).astype(np.float32))
    return np.ascontiguousarray(np.concatenate(out)) if out else np.zeros((0, 3), np.float32)


def shadow_volume(hair_prims, view: View, resolution: int = SHADOW_RESOLUTION, meshes=()) -> _core.ShadowVolume:
    """All hair of the scene splatted into one extinction grid in camera space; skin blocks."""
    lines = [_polylines(h, view) for h in hair_prims]
    volume = _core.ShadowVolume()
    finite = [p[np.isfinite(p).all(axis=1)] for p, _, _ in lines]
    finite = [p for p in finite if len(p)]
    if not finite:
        return volume
    lo = np.min([p.min(axis=0) for p in finite], axis=0)
    hi = np.max([p.max(axis=0) for p in finite], axis=0)
    volume.set_bounds(lo.tolist(), hi.tolist(), int(resolution))
    for points, counts, widths in lines:
        volume.add(points, counts, widths)
    if meshes:  # skin is opaque: light does not pass through the head
        volume.add_opaque(surface_samples(meshes, view, 0.4 * volume.voxel_size))
    return volume
