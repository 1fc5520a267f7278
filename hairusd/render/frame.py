"""Rendering one frame of a stage: scene -> view -> delegate -> image buffers.

The public Python entry point that the CLI also uses (``hairusd.render``).
"""
from __future__ import annotations

import time

import numpy as np

from hairusd.errors import Diagnostics
from hairusd.render.delegate import FrameResult, HairRenderDelegate, RenderOptions
from hairusd.render.view import View, resolve_view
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


def render_scene(scene, view: View, options: RenderOptions | None = None, progress=None) -> FrameResult:
    delegate = HairRenderDelegate(view, options)
    delegate.sync_lights(scene.lights(), scene.diagnostics)
    delegate.sync_meshes(scene.meshes())
    hair = scene.hair_prims()
    id_base = 0
    for prim in hair:
        delegate.sync_hair(prim, id_base)
        id_base += prim.curve_count
        if progress is not None:
            progress.update(1)
    result = delegate.execute()
    result.stats["times"] = dict(delegate.times)
    if view.data_window:
        x0, y0, x1, y1 = view.data_window
        result.rgba = result.rgba[y0:y1, x0:x1]
        result.depth = result.depth[y0:y1, x0:x1]
        result.hair_id = result.hair_id[y0:y1, x0:x1]
        result.transmittance = result.transmittance[y0:y1, x0:x1]
    return result


def render(stage, time_code=None, camera=None, settings=None, resolution=None, options=None,
           diagnostics: Diagnostics | None = None, strict: bool = False):
    """Render a stage (path or Usd.Stage) to arrays: returns (FrameResult, View, scene)."""
    t0 = time.perf_counter()
    diagnostics = diagnostics or Diagnostics(strict=strict)
    scene = build_scene(stage, time=time_code, diagnostics=diagnostics)
    scene.hair_prims()
    t_read = time.perf_counter() - t0
    bounds = hair_bounds(scene) if not scene.cameras() else None
    view = resolve_view(scene.cameras(), scene.render_settings(), diagnostics, camera, settings, resolution,
                        frame_bounds=bounds)
    result = render_scene(scene, view, options)
    result.stats["times"]["read"] = t_read
    return result, view, scene
