"""`hairusd preview`: the live lighting preview (the hair shaded as the render shades it, under a key
light you turn) and the seed's self-shadow and depth-range views, built on pyvista.

The Python API the command uses::

    from hairusd.preview import screenshot, show
    stats = screenshot("stage.usda", "out.png", size=(1280, 720))           # the shaded view
    stats = screenshot("stage.usda", "out.png", mode="depth", depth_range=(0.2, 0.4))
    stats = screenshot("stage.usda", None, lobes=[("R.intensity", 1.5)], write_lobes=True)
    show("stage.usda")                      # the interactive window (needs a display)

- ``options``: what a preview shows (PreviewOptions: the keyword arguments above, defaults once).
- ``data``: the scene's hair as one set of world-space polylines (decimated beyond a segment
  budget) with each point's curve, curve parameter and tangent, skin meshes, the key light.
- ``shading``: the shaded view: the render's vertex shading of the drawn points (in the core).
- ``colors``: the sphere self-shadow model, the cyan -> red depth ramp, depth-range clipping.
- ``lobe_edits``: the artist controls the lobe panel edits, and their write-back to the stage.
- ``viewer``: the pyvista window, its text and controls.
- ``backend``: which OpenGL window VTK gets (X, EGL or OSMesa), probed before one exists.
"""
from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from hairusd.errors import Diagnostics, InputError
from hairusd.preview import backend
from hairusd.preview.options import PreviewOptions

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


def open_preview(stage, *, off_screen: bool, diagnostics: Diagnostics | None = None, **options):
    """Reads the stage and builds the window (not yet rendered): a ``viewer.PreviewWindow``. ``options``:
    PreviewOptions' fields (size, depth_range, light, light_angles, budget, mode, shading, lobes, hairtype);
    ``lobes`` are applied to ``hairtype``'s artist controls before the first frame."""
    from hairusd.render.view import resolve_view
    from hairusd.scene.pipeline import build_scene

    t0 = time.perf_counter()
    opts = PreviewOptions(**options)
    opts = dataclasses.replace(opts, depth_range=_check_range(opts.depth_range))
    diag = diagnostics or Diagnostics()
    scene = build_scene(stage, diagnostics=diag)  # InputError: missing or unreadable stage
    label = os.path.basename(scene.stage_path) if hasattr(scene, "stage_path") else ""
    t_open = time.perf_counter() - t0
    if off_screen:
        backend.choose_offscreen_window()
    else:
        backend.require_display()
    from hairusd.preview.viewer import PreviewWindow

    w, h = _size(scene, opts.size)
    view = resolve_view(scene.cameras(), scene.render_settings(), diag, resolution=(w, h)) \
        if scene.cameras() else None
    win = PreviewWindow(scene, view, off_screen=off_screen, size=(w, h), options=opts, stage_label=label,
                        diagnostics=diag)
    win.times["open"] = t_open
    if opts.lobes or opts.hairtype is not None:
        _select_hairtype(win, opts.hairtype)
    for name, value in opts.lobes:
        win.set_control(name, value, render=False)
    return win


def _select_hairtype(win, hairtype) -> None:
    names = list(win.hairtypes)
    if not names:
        raise InputError(f"{win.stage_path}: --lobe needs a HairType prim; the stage's hair has none")
    if hairtype is not None:
        if hairtype not in names:
            raise InputError(f"{win.stage_path}: --hairtype {hairtype}: not a hairtype of the drawn hair "
                             f"({', '.join(names)})")
        win.hairtype_index = names.index(hairtype)


def _write_png(path: str, rgb: np.ndarray) -> None:
    import OpenImageIO as oiio

    from hairusd.io.images import write_image

    h, w = rgb.shape[:2]
    spec = oiio.ImageSpec(w, h, 3, oiio.UINT8)
    spec.channelnames = ("R", "G", "B")
    write_image(spec, np.ascontiguousarray(rgb, np.uint8), path)


def stats_of(win, out: str | None = None) -> dict:
    h = win.hair
    ps = win.point_shading
    return {
        "shading": ps.model if ps else None, "lights": ps.light_paths() if ps and win.mode == "shaded" else [],
        "key_light": ps.key_path if ps and win.mode == "shaded" else None,
        "self_shadow": win.self_shadow_text() if ps else None, "points_drawn": int(len(h.points)),
        "hairtype": win.hairtype, "lobes_written": list(win.lobes_written),
        "output": out, "size": list(win.size), "camera": win.view.camera_path if win.view else None,
        "mode": win.mode, "depth_range": list(win.depth_range) if win.mode == "depth" else None,
        "light": [round(float(v), 6) for v in win.light], "light_source": win.light_source,
        "hairs_total": h.hairs_total, "hairs_drawn": h.hairs_shown, "decimation": h.step,
        "segments_total": h.segments_total, "segments_drawn": h.segments_shown, "budget_segments": h.budget,
        "unbaked_prims": list(h.unbaked_prims), "messages": list(win.messages),
        "time_s": {k: round(v, 4) for k, v in win.times.items()},
    }


def screenshot(stage, out: str | None, *, diagnostics: Diagnostics | None = None, return_image: bool = False,
               write_lobes: bool = False, **options):
    """Renders the preview offscreen into ``out`` (PNG); returns its stats (and the image if asked).
    ``options``: open_preview's. ``write_lobes``: the hairtype's artist controls are then written back to
    the stage (stats' ``lobes_written`` says what file and prim changed)."""
    t0 = time.perf_counter()
    if out is not None:
        folder = os.path.dirname(os.path.abspath(out))
        if not os.path.isdir(folder):
            raise InputError(f"{out}: output folder {folder} does not exist")
    win = open_preview(stage, off_screen=True, diagnostics=diagnostics, **options)
    try:
        img = win.render_image()
        if write_lobes:
            win.write_lobes(strict=True)
        if out is not None:
            t1 = time.perf_counter()
            _write_png(out, img)
            win.times["write"] = time.perf_counter() - t1
        win.times["total"] = time.perf_counter() - t0
        stats = stats_of(win, out)
    finally:
        win.close()
    return (stats, img) if return_image else stats


def show(stage, *, diagnostics: Diagnostics | None = None, **options) -> dict:
    """Opens the interactive window; returns when it is closed (options: open_preview's)."""
    win = open_preview(stage, off_screen=False, diagnostics=diagnostics, **options)
    stats = stats_of(win)
    win.show()
    return stats
