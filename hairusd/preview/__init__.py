"""`hairusd preview`: the seed's interactive self-shadow and depth-range viewer, built on pyvista.

The Python API the command uses::

    from hairusd.preview import screenshot, show
    stats = screenshot("stage.usda", "out.png", size=(1280, 720), depth_range=(0.2, 0.4))
    show("stage.usda")                      # the interactive window (needs a display)

- ``data``: the scene's hair as one set of world-space polylines (decimated beyond a segment
  budget), skin meshes, the key light; numpy only.
- ``colors``: the sphere self-shadow model, the cyan -> red depth ramp, depth-range clipping.
- ``viewer``: the pyvista window, its text and controls.
- ``backend``: which OpenGL window VTK gets (X, EGL or OSMesa), probed before one exists.
"""
from __future__ import annotations

import os
import time

import numpy as np

from hairusd.errors import Diagnostics, InputError
from hairusd.preview import backend

__all__ = ["open_preview", "screenshot", "show"]

MAX_SIZE = 16384


def _size(scene, size) -> tuple[int, int]:
    if size is not None:
        w, h = int(size[0]), int(size[1])
        if not (1 <= w <= MAX_SIZE and 1 <= h <= MAX_SIZE):
            raise InputError(f"--size {w} {h}: width and height must be 1..{MAX_SIZE}")
        return w, h
    from hairusd.preview.viewer import DEFAULT_SIZE

    settings = scene.render_settings()
    if settings:
        s = settings[0]
        res = s.products[0].resolution if s.products and s.products[0].resolution else s.resolution
        if res and min(res) >= 1:
            return int(res[0]), int(res[1])
    return DEFAULT_SIZE


def _check_range(depth_range):
    if depth_range is None:
        return None
    lo, hi = float(depth_range[0]), float(depth_range[1])
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
        raise InputError(f"--depth-range {lo:g} {hi:g}: needs LO <= HI (depths are 0..1)")
    return lo, hi


def open_preview(stage, *, off_screen: bool, size=None, depth_range=None, light=None, budget=None,
                 diagnostics: Diagnostics | None = None, light_angles=None):
    """Reads the stage and builds the window (not yet rendered): a ``viewer.PreviewWindow``."""
    from hairusd.render.view import resolve_view
    from hairusd.scene.pipeline import build_scene

    t0 = time.perf_counter()
    depth_range = _check_range(depth_range)
    diag = diagnostics or Diagnostics()
    scene = build_scene(stage, diagnostics=diag)  # InputError: missing or unreadable stage
    label = os.path.basename(scene.stage_path) if hasattr(scene, "stage_path") else ""
    t_open = time.perf_counter() - t0
    if off_screen:
        backend.choose_offscreen_window()
    else:
        backend.require_display()
    from hairusd.preview.viewer import PreviewWindow

    w, h = _size(scene, size)
    view = resolve_view(scene.cameras(), scene.render_settings(), diag, resolution=(w, h)) \
        if scene.cameras() else None
    win = PreviewWindow(scene, view, off_screen=off_screen, size=(w, h), depth_range=depth_range, light=light,
                        budget=budget, stage_label=label, light_angles=light_angles)
    win.times["open"] = t_open
    return win


def _write_png(path: str, rgb: np.ndarray) -> None:
    import OpenImageIO as oiio

    from hairusd.io.images import write_image

    h, w = rgb.shape[:2]
    spec = oiio.ImageSpec(w, h, 3, oiio.UINT8)
    spec.channelnames = ("R", "G", "B")
    write_image(spec, np.ascontiguousarray(rgb, np.uint8), path)


def stats_of(win, out: str | None = None) -> dict:
    h = win.hair
    return {
        "output": out, "size": list(win.size), "camera": win.view.camera_path if win.view else None,
        "mode": win.mode, "depth_range": list(win.depth_range) if win.mode == "depth" else None,
        "light": [round(float(v), 6) for v in win.light], "light_source": win.light_source,
        "hairs_total": h.hairs_total, "hairs_drawn": h.hairs_shown, "decimation": h.step,
        "segments_total": h.segments_total, "segments_drawn": h.segments_shown, "budget_segments": h.budget,
        "unbaked_prims": list(h.unbaked_prims), "messages": list(win.messages),
        "time_s": {k: round(v, 4) for k, v in win.times.items()},
    }


def screenshot(stage, out: str | None, *, size=None, depth_range=None, light=None, budget=None,
               diagnostics: Diagnostics | None = None, return_image: bool = False, light_angles=None):
    """Renders the preview offscreen into ``out`` (PNG); returns its stats (and the image if asked)."""
    t0 = time.perf_counter()
    if out is not None:
        folder = os.path.dirname(os.path.abspath(out))
        if not os.path.isdir(folder):
            raise InputError(f"{out}: output folder {folder} does not exist")
    win = open_preview(stage, off_screen=True, size=size, depth_range=depth_range, light=light, budget=budget,
                       diagnostics=diagnostics, light_angles=light_angles)
    try:
        img = win.render_image()
        if out is not None:
            t1 = time.perf_counter()
            _write_png(out, img)
            win.times["write"] = time.perf_counter() - t1
        win.times["total"] = time.perf_counter() - t0
        stats = stats_of(win, out)
    finally:
        win.close()
    return (stats, img) if return_image else stats


def show(stage, *, size=None, depth_range=None, light=None, budget=None,
         diagnostics: Diagnostics | None = None) -> dict:
    """Opens the interactive window; returns when it is closed."""
    win = open_preview(stage, off_screen=False, size=size, depth_range=depth_range, light=light, budget=budget,
                       diagnostics=diagnostics)
    stats = stats_of(win)
    win.show()
    return stats
