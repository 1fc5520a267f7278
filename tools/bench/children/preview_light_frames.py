"""preview-light: the preview's shaded view offscreen with the light moving. argv: STAGE W H FRAMES BUDGET
DRAG (BUDGET: segments drawn before decimation, 0 for the offscreen default; DRAG 1: the frames are
drawn as while a light slider is held, PreviewWindow.begin_drag, then the release frame is timed).

Each frame turns the key light by 360/FRAMES degrees of azimuth (the sliders' and arrow keys' path,
PreviewWindow.update_light) and draws it; timed apart: the shade (light records + the core's point
shading into the drawn colour array), the draw of that frame (VTK's upload of the changed colours and
the rasterisation, to completion), and a second draw of the same frame (the rasterisation alone), so
that upload = first draw - second draw. A frame with the light moving is shade + first draw. While
dragging, the last frame's colours are compared with the full shading of the same points (the stride's
error, max over points and channels of the sRGB code difference).
"""
import sys
import time

import numpy as np

import hairusd  # noqa: F401
from hairusd import preview  # noqa: E402
from hairusd.preview.viewer import angles_from_light, light_from_angles  # noqa: E402

from bench.children.measure import emit, rss_mb  # noqa: E402


def _draw(win) -> float:
    t0 = time.perf_counter()
    win.plotter.ren_win.Render()
    win.plotter.ren_win.WaitForCompletion()
    return time.perf_counter() - t0


def _stride_error(win) -> int:
    """Max sRGB code difference of the shown (drag) colours against every point shaded."""
    view = win.drag_view
    rgb, shading = (view.rgb, view.shading) if view is not None else (win._rgb, win.point_shading)
    shown = np.asarray(rgb).astype(np.int16)
    full = np.zeros_like(np.asarray(rgb))
    w2c, ortho = win._camera_key()
    shading.shade(w2c, ortho, win.light, win.centre, srgb8=full)
    return int(np.abs(shown - full.astype(np.int16)).max()) if len(full) else 0


def main(stage: str, width: str, height: str, frames: str, budget: str, drag: str = "0") -> None:
    import_rss = rss_mb()
    t0 = time.perf_counter()
    win = preview.open_preview(stage, off_screen=True, size=(int(width), int(height)), budget=int(budget) or None)
    load = time.perf_counter() - t0
    win.render_image()  # the first frame: the datasets' first upload, not a light move
    az, el = angles_from_light(win.light, win.up_axis)
    shade, core, first, second = [], [], [], []
    dragging = drag == "1"
    drag_start = 0.0
    if dragging:
        t1 = time.perf_counter()
        win.begin_drag()  # the first drag builds the drag view
        drag_start = time.perf_counter() - t1 + _draw(win)  # and its first upload: once, not per light move
    n = int(frames)
    for k in range(n):
        L = light_from_angles(az + 360.0 * (k + 1) / n, el, win.up_axis)
        t1 = time.perf_counter()
        win.update_light(L, render=False)
        shade.append(time.perf_counter() - t1)
        shading = win.drag_view.shading if dragging and win.drag_view is not None else win.point_shading
        core.append(shading.times["key"])
        first.append(_draw(win))
        second.append(_draw(win))
    extra = {}
    if dragging:
        view = win.drag_view
        extra = {"stride_max_srgb_error": _stride_error(win), "drag_start_s": drag_start,
                 "drag_hairs_drawn": view.hair.hairs_shown if view else win.hair.hairs_shown,
                 "drag_segments_drawn": view.hair.segments_shown if view else win.hair.segments_shown,
                 "drag_points": int(len(view.hair.points)) if view else int(len(win.hair.points))}
        t1 = time.perf_counter()
        win.end_drag(render=False)
        extra["release_shade_s"] = time.perf_counter() - t1
        extra["release_draw_s"] = _draw(win)
    caps = win.plotter.ren_win.ReportCapabilities()
    renderer = next((line.split(":", 1)[1].strip() for line in caps.splitlines() if "renderer string" in line), "")
    h = win.hair
    emit(time.perf_counter() - t0, import_rss, {
        "load_s": load, "shade_s": shade, "core_shade_s": core, "draw_after_change_s": first,
        "draw_again_s": second, "mode": win.mode, "shading": win.point_shading.model,
        "hairs_total": h.hairs_total, "hairs_drawn": h.hairs_shown, "decimation": h.step,
        "points_shaded": int(len(h.points)), "segments_drawn": h.segments_shown, "gl_renderer": renderer,
        "lights": win.point_shading.light_paths(), "self_shadow": win.self_shadow_text(), "drag": dragging,
        **extra})
    win.close()


if __name__ == "__main__":
    main(*sys.argv[1:])
