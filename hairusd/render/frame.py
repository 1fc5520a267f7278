"""Rendering one frame of a stage: scene -> view -> delegate -> image buffers.

The public Python entry point that the CLI also uses (``hairusd.render``).
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from hairusd.errors import Diagnostics, InputError
from hairusd.render.delegate import FrameResult, HairRenderDelegate, RenderOptions
from hairusd.render.view import View, resolve_view
from hairusd.scene.filters import FilterSettings, apply_filters, filter_stats
from hairusd.scene.pipeline import build_scene


def hair_bounds(scene) -> np.ndarray | None:
    """World bounds of all hair points (for the default framing camera)."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for hair in scene.hair_prims():
        p = hair.points[np.isfinite(hair.points).all(axis=1)]
        if len(p) == 0:
            continue
        corners = np.array([[x, y, z] for x in (p[:, 0].min(), p[:, 0].max())
                            for y in (p[:, 1].min(), p[:, 1].max()) for z in (p[:, 2].min(), p[:, 2].max())])
        world = corners @ hair.to_world[:3, :3] + hair.to_world[3, :3]
        lo, hi = np.minimum(lo, world.min(axis=0)), np.maximum(hi, world.max(axis=0))
    return np.stack([lo, hi]) if np.isfinite(lo).all() else None


def supersampled(view: View, factor: int) -> View:
    """The same view with `factor` x `factor` pixels per pixel."""
    return dataclasses.replace(view, width=view.width * factor, height=view.height * factor,
                               sx=view.sx * factor, sy=view.sy * factor, cx=view.cx * factor,
                               cy=view.cy * factor, data_window=None)


def downsample(result: FrameResult, factor: int) -> FrameResult:
    """Box-filter a supersampled frame: mean colour/alpha, nearest depth, the id that covers most."""
    H, W = result.rgba.shape[0] // factor, result.rgba.shape[1] // factor
    blocks = lambda a: a.reshape(H, factor, W, factor, *a.shape[2:]).swapaxes(1, 2).reshape(H, W, factor * factor,
                                                                                              *a.shape[2:])
    rgba = blocks(result.rgba)
    alpha = rgba[..., 3]
    weight = alpha / np.maximum(alpha.sum(axis=2, keepdims=True), 1e-30)
    best = np.argmax(alpha, axis=2)[..., None]
    out = FrameResult(
        rgba=np.ascontiguousarray(rgba.mean(axis=2, dtype=np.float64).astype(np.float32)),
        depth=np.ascontiguousarray(blocks(result.depth).min(axis=2)),
        hair_id=np.ascontiguousarray(np.take_along_axis(blocks(result.hair_id), best, axis=2)[..., 0]),
        transmittance=np.ascontiguousarray(
            np.where(alpha.sum(axis=2) > 0, (blocks(result.transmittance) * weight).sum(axis=2), 1.0)
            .astype(np.float32)),
        stats=result.stats)
    return out


def render_scene(scene, view: View, options: RenderOptions | None = None, progress=None,
                 spp: int = 1, shadow_volume=None, hairtype_tables: dict | None = None) -> FrameResult:
    """Render one frame. Coverage is analytic; spp > 1 supersamples ceil(sqrt(spp))^2 per pixel
    (for meshes' edges and as a reference), then box-filters.

    ``hairtype_tables``: prim path -> its hairtype tables (or a future of them) built ahead, e.g. by
    prefetch_hairtype_tables while the scene filters run."""
    factor = max(1, math.ceil(math.sqrt(max(1, spp))))
    final_view = view
    if factor > 1:
        if view.width * view.height * factor * factor > 400_000_000:
            raise InputError(f"--spp {spp} at {view.width}x{view.height} would not fit in memory")
        view = supersampled(view, factor)
    delegate = HairRenderDelegate(view, options, shadow_volume)
    delegate.sync_lights(scene.lights(), scene.diagnostics)
    delegate.sync_meshes(scene.meshes())
    hair = scene.hair_prims()
    id_base = 0
    for prim in hair:
        delegate.sync_hair(prim, id_base, (hairtype_tables or {}).get(prim.path))
        id_base += prim.curve_count
        if progress is not None:
            progress.update(1)
    result = delegate.execute()
    result.stats["times"] = dict(delegate.times)
    if factor > 1:
        t0 = time.perf_counter()
        result = downsample(result, factor)
        result.stats["times"]["downsample"] = time.perf_counter() - t0
        result.stats["spp"] = factor * factor
    view = final_view
    if view.data_window:
        x0, y0, x1, y1 = view.data_window
        result.rgba = result.rgba[y0:y1, x0:x1]
        result.depth = result.depth[y0:y1, x0:x1]
        result.hair_id = result.hair_id[y0:y1, x0:x1]
        result.transmittance = result.transmittance[y0:y1, x0:x1]
    return result


def prefetch_hairtype_tables(hair_prims, pool, diagnostics=None) -> dict:
    """Futures of each prim's hairtype tables, built on ``pool`` (a concurrent.futures executor).

    The tables do not depend on the scene filters (they only spare the lookups of the hairs the filters
    drop, which are not drawn), so they can be built from the validated prims while the filters' core
    calls run without the GIL: on the 1M furball 0.07 s of single-threaded Python and numpy taken off
    the critical path. Keyed by prim path, as render_scene takes them.
    """
    from hairusd.render.delegate import hairtype_tables

    return {prim.path: pool.submit(hairtype_tables, prim, diagnostics) for prim in hair_prims}


def render(stage, time_code=None, camera=None, settings=None, resolution=None, options=None,
           diagnostics: Diagnostics | None = None, strict: bool = False, spp: int = 1,
           filters: FilterSettings | None = None, reference: bool = False):
    """Render a stage (path or Usd.Stage) to arrays, as `hairusd render` does: returns (FrameResult, View, scene).

    ``filters`` chooses the render-time scene filters (default: clip, cull and LOD on);
    ``reference`` renders the ground truth instead (render/reference.py).
    """
    t0 = time.perf_counter()
    diagnostics = diagnostics or Diagnostics(strict=strict)
    scene = build_scene(stage, time=time_code, diagnostics=diagnostics)
    scene.hair_prims()
    t_read = time.perf_counter() - t0
    bounds = hair_bounds(scene) if not scene.cameras() else None
    view = resolve_view(scene.cameras(), scene.render_settings(), diagnostics, camera, settings, resolution,
                        frame_bounds=bounds)
    if reference:
        from hairusd.render.reference import render_reference

        result = render_reference(scene, view, options, spp=spp)
    else:
        scene = apply_filters(scene, diagnostics, view, filters, options)
        result = render_scene(scene, view, options, spp=spp)
    result.stats["times"]["read"] = t_read
    result.stats.update({k: v for k, v in filter_stats(scene).items() if k != "time_s"})
    return result, view, scene
