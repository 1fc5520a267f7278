"""The live preview's frame rate: ``hairusd preview``'s shaded view of a baked furball offscreen, the key
light turned over N frames (bench.children.preview_light_frames), each frame split into shade (the
render's point shading of every drawn point, in the core), upload (VTK's copy of the changed colours)
and draw (the rasterisation), with the frame rate with the light moving and the shade-only rate. With
--drag the frames are those drawn while a light slider is held (preview/drag.py: fewer hairs drawn, the
key shaded at a stride), with the stride's colour error and the release frame."""
from __future__ import annotations

import statistics
import sys
from pathlib import Path

from bench.harness import machine, run_child
from bench.stages import ensure_baked_furball

HELP = "hairusd preview: frames per second of the shaded view with the light moving (baked furball, offscreen)"


def add_arguments(p):
    p.add_argument("--hairs", type=int, default=100_000, help="hairs in the furball stage (default 100000)")
    p.add_argument("--size", type=int, nargs=2, default=(1280, 720), metavar=("W", "H"),
                   help="window size (default 1280 720)")
    p.add_argument("--frames", type=int, default=24, help="light moves per run (default 24: 15 degrees each)")
    p.add_argument("--budget", type=int, default=0, metavar="SEGMENTS",
                   help="segments drawn before the preview decimates (default 0: the offscreen default, "
                        "hairusd.preview.data.DEFAULT_SEGMENT_BUDGET; the interactive window on software OpenGL "
                        "takes SOFTWARE_SEGMENT_BUDGET)")
    p.add_argument("--drag", action="store_true",
                   help="frames as while a light slider is held (the drag view), then the release frame")


def _ms(values) -> float:
    return 1000.0 * statistics.median(values)


def run(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    path = ensure_baked_furball(work, args.hairs)
    w, h = args.size
    runs = []
    for i in range(args.repeat):
        r = run_child("preview_light_frames", path, work, args=(w, h, args.frames, args.budget, int(args.drag)))
        frame = [s + d for s, d in zip(r["shade_s"], r["draw_after_change_s"])]
        r["frame_s"] = frame
        runs.append(r)
        print(f"  run {i + 1}/{args.repeat}: frame {_ms(frame):.1f} ms median ({1000.0 / _ms(frame):.1f} fps), "
              f"shade {_ms(r['shade_s']):.1f} ms", file=sys.stderr, flush=True)
    every = lambda key: [v for r in runs for v in r[key]]  # noqa: E731
    shade, core = every("shade_s"), every("core_shade_s")
    first, second, frame = every("draw_after_change_s"), every("draw_again_s"), every("frame_s")
    upload = [max(0.0, a - b) for a, b in zip(first, second)]
    r0 = runs[0]
    print(f"\npreview, light moving: {r0['hairs_total']} hairs ({path.name}), {w}x{h} offscreen, {r0['shading']} "
          f"shading, {r0['self_shadow']}; {r0['hairs_drawn']} hairs drawn and shaded (every {r0['decimation']}), "
          f"{r0['points_shaded']} points, {r0['segments_drawn']} segments; lights {', '.join(r0['lights'])}; "
          f"OpenGL: {r0['gl_renderer']}; median of {len(frame)} frames in {args.repeat} fresh process(es)\n")
    rows = ["| part of a frame | median (ms) |", "|---|---:|",
            f"| shade (light records + the core's point shading, into the colour array) | {_ms(shade):.1f} |",
            f"| of which the core's shade_points | {_ms(core):.1f} |",
            f"| upload (VTK's copy of the changed colours: draw after the change - draw again) | {_ms(upload):.1f} |",
            f"| draw (the rasterisation: the same frame drawn again) | {_ms(second):.1f} |",
            f"| frame with the light moving (shade + draw after the change) | {_ms(frame):.1f} |"]
    if args.drag:
        release = [r["release_shade_s"] + r["release_draw_s"] for r in runs]
        print(f"while dragging: {r0['drag_hairs_drawn']} hairs drawn, {r0['drag_segments_drawn']} segments, "
              f"{r0['drag_points']} points, the key shaded at a stride (max sRGB code error against every point "
              f"shaded: {max(r['stride_max_srgb_error'] for r in runs)}); the first drag's start (the drag view built "
              f"and drawn) {_ms([r['drag_start_s'] for r in runs]):.0f} ms; on release the full view above: "
              f"{_ms(release):.0f} ms\n")
    print("\n".join(rows))
    fps, shade_fps = 1000.0 / _ms(frame), 1000.0 / _ms(shade)
    print(f"\n{fps:.1f} frames per second with the light moving; the shading alone {shade_fps:.1f} per second")
    drag = {}
    if args.drag:
        drag = {key: r0[key] for key in ("drag_hairs_drawn", "drag_segments_drawn", "drag_points")}
        drag["stride_max_srgb_error"] = max(r["stride_max_srgb_error"] for r in runs)
        drag["release_ms_median"] = _ms(release)
        drag["drag_start_ms_median"] = _ms([r["drag_start_s"] for r in runs])
    return {**drag, "benchmark": "preview-light", "stage": str(path), "hairs": args.hairs, "size": [w, h],
            "frames": args.frames, "budget": args.budget or None, "drag": bool(args.drag), "repeat": args.repeat,
            "hairs_drawn": r0["hairs_drawn"],
            "points_shaded": r0["points_shaded"], "decimation": r0["decimation"], "gl_renderer": r0["gl_renderer"],
            "shade_ms_median": _ms(shade), "core_shade_ms_median": _ms(core), "upload_ms_median": _ms(upload),
            "draw_ms_median": _ms(second), "frame_ms_median": _ms(frame), "fps": fps, "shade_only_fps": shade_fps,
            "runs": runs, "machine": machine(work)}
