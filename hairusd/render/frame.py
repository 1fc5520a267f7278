"""Rendering one frame of a stage: scene -> view -> filters -> delegate -> image buffers.

``render_frame`` is the one render path: `hairusd render` (commands/render.py) calls it for each
frame and writes the images, and the Python API's ``render`` returns its arrays.
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from hairusd.errors import Diagnostics, InputError
from hairusd.render.delegate import FrameResult, HairRenderDelegate, RenderOptions, world_bound
from hairusd.render.delegate import hairtype_tables as build_hairtype_tables
from hairusd.render.motion import attach_motion
from hairusd.render.reference import REFERENCE_SPP, reference_options, render_reference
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
    delegate.diagnostics = scene.diagnostics
    hair, meshes = scene.hair_prims(), scene.meshes()
    delegate.sync_lights(scene.lights(), scene.diagnostics, bound=world_bound(hair, meshes))
    delegate.sync_meshes(meshes)
    delegate.sync_shadow_maps(hair, hairtype_tables)  # --self-shadow dsm: the lights' deep shadow maps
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
    return {prim.path: pool.submit(build_hairtype_tables, prim, diagnostics) for prim in hair_prims}


@dataclass
class RunMessages:
    """What a run of frames says once, at the first frame that has cause: the note that prims without
    a bake are rendered unculled, and (self_shadow "bake") the warning that prims without one are
    rendered without self-shadowing. One of these is shared by every frame of a run."""

    notes: list[str] = field(default_factory=list)
    warned_unbaked: bool = False
    echo: bool = True  # print each note on stderr as it comes (warnings go through the Diagnostics)

    def note(self, text: str) -> None:
        self.notes.append(text)
        if self.echo:
            print(f"hairusd: note: {text}", file=sys.stderr)


@dataclass
class RenderedFrame:
    """One frame as render_frame leaves it, with what `hairusd render` reports of it."""

    result: FrameResult  # result.stats["times"]: read, filter_<name>, and render_scene's phases
    view: View
    scene: object  # the scene index, render-time filters included
    filter_stats: dict  # filter_stats(scene)
    options: RenderOptions  # as rendered: the reference's where reference=True
    filters: FilterSettings
    spp: int


def _more(paths: list[str]) -> str:
    return f"{paths[0]} and {len(paths) - 1} more prim(s)" if len(paths) > 1 else paths[0]


def _unbaked_messages(scene, fstats: dict, options: RenderOptions, reference: bool, diagnostics: Diagnostics,
                      messages: RunMessages) -> None:
    if fstats["cull_unbaked_prims"] and not messages.notes:
        messages.note(f"{_more(fstats['cull_unbaked_prims'])} without a self-shadow bake: rendered unculled "
                      "(run 'hairusd bake' to cull)")
    if options.self_shadow == "bake" and not reference and not messages.warned_unbaked:
        unbaked = [h.path for h in scene.hair_prims() if not h.baked]
        messages.warned_unbaked = bool(unbaked)
        if unbaked:
            diagnostics.warn(f"--self-shadow bake: {_more(unbaked)} without a self-shadow bake: rendered without "
                             "self-shadowing (run 'hairusd bake', or use --self-shadow skin)")


def render_frame(stage, time_code=None, *, camera=None, settings=None, resolution=None,
                 options: RenderOptions | None = None, diagnostics: Diagnostics | None = None, spp: int = 1,
                 filters: FilterSettings | None = None, reference: bool = False, progress=None,
                 messages: RunMessages | None = None) -> RenderedFrame:
    """Render one frame of a stage (path or Usd.Stage): the path both `hairusd render` and render() take.

    Reads and validates the scene, resolves the view (camera, settings and resolution override the
    stage's render settings), wraps the scene in the render-time filters (``filters``, default clip,
    cull and LOD; none for the reference), builds the hairtype tables on a thread while the filters'
    core calls run, and renders. ``reference`` renders the ground truth instead (render/reference.py:
    its options, at least REFERENCE_SPP, self-shadowing through the strands). ``progress(total)``
    makes a progress bar for the tessellation (a context manager with ``update``). ``messages``
    carries the once-per-run notes and warnings across the frames of a run.
    """
    t0 = time.perf_counter()
    diagnostics = diagnostics or Diagnostics()
    messages = messages if messages is not None else RunMessages(echo=False)
    options = options or RenderOptions()
    filters = filters or FilterSettings()
    spp = max(1, int(spp))
    if reference:  # every hair, uniform fine tessellation, exact compositing, true shadows
        options, filters, spp = reference_options(options), FilterSettings.off(), max(spp, REFERENCE_SPP)
    scene = build_scene(stage, time=time_code, diagnostics=diagnostics)
    hair = scene.hair_prims()
    t_read = time.perf_counter() - t0
    view = resolve_view(scene.cameras(), scene.render_settings(), diagnostics, camera, settings, resolution,
                        frame_bounds=hair_bounds(scene) if not scene.cameras() else None)
    if not hair:
        diagnostics.warn(f"{scene.stage_path}: no renderable hair; the image shows meshes only")
    scene = apply_filters(scene, diagnostics, view, filters, options)
    # the hairtype tables do not need the filters: they are built on a thread while the filters'
    # core calls run without the GIL, and render_scene takes them
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        tables = prefetch_hairtype_tables(hair, pool, diagnostics)
        scene.hair_prims()
        t_motion = time.perf_counter()
        # motion blur: each prim's motion over the shutter (the reference, whose curves are cut anew,
        # renders the frame's instant)
        shutter = (0.0, 0.0) if reference else attach_motion(scene, view, options, diagnostics)
        t_motion = time.perf_counter() - t_motion
        fstats = filter_stats(scene)
        _unbaked_messages(scene, fstats, options, reference, diagnostics, messages)
        with progress(len(hair)) if progress is not None else contextlib.nullcontext() as bar:
            draw = render_reference if reference else render_scene  # the reference: the oracle's shadows
            result = draw(scene, view, options, progress=bar, spp=spp, hairtype_tables=tables)
    times = result.stats["times"]
    times["read"] = t_read
    if shutter[1] > shutter[0]:  # reading the moving prims' keys
        times["motion"] = t_motion
    for name, secs in fstats["time_s"].items():
        times[f"filter_{name}"] = secs
    return RenderedFrame(result, view, scene, fstats, options, filters, spp)


def render(stage, time_code=None, camera=None, settings=None, resolution=None, options=None,
           diagnostics: Diagnostics | None = None, strict: bool = False, spp: int = 1,
           filters: FilterSettings | None = None, reference: bool = False):
    """Render a stage (path or Usd.Stage) to arrays, as `hairusd render` does (render_frame):
    returns (FrameResult, View, scene), the filters' counts in the result's stats.

    ``filters`` chooses the render-time scene filters (default: clip, cull and LOD on);
    ``reference`` renders the ground truth instead (render/reference.py).
    """
    diagnostics = diagnostics or Diagnostics(strict=strict)
    frame = render_frame(stage, time_code, camera=camera, settings=settings, resolution=resolution,
                         options=options, diagnostics=diagnostics, spp=spp, filters=filters, reference=reference)
    frame.result.stats.update({k: v for k, v in frame.filter_stats.items() if k != "time_s"})
    return frame.result, frame.view, frame.scene
