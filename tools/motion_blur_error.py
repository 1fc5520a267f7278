#!/usr/bin/env python3
"""Motion blur's error against a reference with many time samples, beside its cost.

    python tools/motion_blur_error.py [--stages DIR] [--samples 64] [--resolution W H] [--wind N]

Renders the three motion stages of tools/make_sample_stages.py (``--motion``: the hairball's strands
deforming by time samples, under a moving transform, and spinning by velocities and accelerations;
written into DIR, default a temporary folder) at their frame with the camera's shutter, and the
furball in wind (``--wind N``, its velocities) at frame 12 with a 180-degree shutter, and compares
each setting with the reference: the mean of ``--samples`` instantaneous renders at stratified shutter
times (each a render of a shutter of 1/1000 of the real one, drawn once at its centre, so that every
render reads the motion as the blurred one does). Printed per stage and setting: RMSE and mean absolute
error of premultiplied RGBA against the reference, the render's wall time (the fastest of two), and the
ribbon segments drawn. Settings: the frame's instant (no motion blur); copy caps 1 (each hair once,
at the shutter's centre), 2, 4, 8 and 16 with a copy per pixel of screen motion and no budget; a copy
per 2 pixels; the default (a copy per pixel, at most 16, the prim's copies, weighted by their hairs'
screen length, costing at most 2 times drawing each hair once: the step widens where the budget
binds); a budget of 4; and every moving hair at 16 or at 64 copies whatever its motion (64: about
the reference's times, so that what is left is the copies compositing as independent layers, each
over the others, where the reference averages images).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import make_sample_stages as samples  # noqa: E402

from hairusd.errors import Diagnostics  # noqa: E402
from hairusd.render.delegate import RenderOptions  # noqa: E402
from hairusd.render.frame import render  # noqa: E402

DEFAULT = RenderOptions()
WIND_SHUTTER = (-0.25, 0.25)  # 180 degrees (the wind stage's camera authors no shutter)
WIND_RESOLUTION = (960, 540)
SETTINGS = [  # (label, RenderOptions changes)
    ("frame instant (no blur)", dict(motion_blur=False)),
    ("cap 1 (shutter centre)", dict(motion_max_copies=1)),
    *[(f"cap {k}, no budget", dict(motion_max_copies=k, motion_budget=0.0)) for k in (2, 4, 8, 16)],
    ("cap 16, 2 px/copy, no budget", dict(motion_step_px=2.0, motion_budget=0.0)),
    (f"default: cap {DEFAULT.motion_max_copies}, {DEFAULT.motion_step_px:g} px/copy, budget "
     f"{DEFAULT.motion_budget:g}x", {}),
    ("budget 4x", dict(motion_budget=4.0)),
    ("16 copies always", dict(motion_step_px=1e-6, motion_budget=0.0)),
    # the reference's own times, nearly: what is left is that copies composite as independent layers
    ("64 copies always", dict(motion_max_copies=64, motion_step_px=1e-6, motion_budget=0.0)),
]


def _render(stage: str, frame: float, resolution, **options):
    t0 = time.perf_counter()
    result, _, _ = render(stage, frame, resolution=resolution, options=RenderOptions(**options),
                          diagnostics=Diagnostics(echo=False))
    return result, time.perf_counter() - t0


def reference(stage: str, frame: float, shutter, n: int, resolution) -> tuple[np.ndarray, float]:
    """The mean of n instantaneous renders at stratified shutter times, and its wall time."""
    lo, hi = shutter
    eps = 1e-3 * (hi - lo)
    acc = None
    t0 = time.perf_counter()
    for i in range(n):
        t = lo + (i + 0.5) / n * (hi - lo)
        result, _ = _render(stage, frame, resolution, shutter=(t - 0.5 * eps, t + 0.5 * eps), motion_max_copies=1)
        rgba = result.rgba.astype(np.float64)
        acc = rgba if acc is None else acc + rgba
    return acc / n, time.perf_counter() - t0


def _stages(out: Path, wind: int):
    """(name, stage path, frame, shutter, resolution) of every stage measured."""
    for kind in samples.MOTION_KINDS:
        yield kind, str(samples.build_motion(out, kind)), samples.MOTION_FRAME, samples.MOTION_SHUTTER, None
    if wind:
        path = str(samples.build_wind(out, wind))
        yield f"furball in wind ({wind} hairs)", path, 12.0, WIND_SHUTTER, WIND_RESOLUTION


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stages", type=Path, help="where the motion stages are written (default: a temporary folder)")
    ap.add_argument("--samples", type=int, default=64, help="instantaneous renders in the reference (default 64)")
    ap.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"), default=list(samples.MOTION_RESOLUTION),
                    help="of the motion stages (default %(default)s)")
    ap.add_argument("--wind", type=int, default=10000, metavar="N",
                    help=f"also the furball in wind of N hairs at frame 12, {WIND_RESOLUTION[0]}x{WIND_RESOLUTION[1]}, "
                    f"shutter {WIND_SHUTTER[0]:g}..{WIND_SHUTTER[1]:g} (default %(default)s; 0: not)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = (args.stages or Path(tmp)).resolve()
        print(f"reference: the mean of {args.samples} instantaneous renders at stratified shutter times\n")
        print("| stage | setting | RMSE | MAE | time (s) | segments |")
        print("|---|---|---|---|---|---|")
        for name, stage, frame, shutter, res in _stages(out, args.wind):
            res = res or tuple(args.resolution)
            ref, ref_time = reference(stage, frame, shutter, args.samples, res)
            for label, changes in SETTINGS:
                runs = [_render(stage, frame, res, **{"shutter": shutter, **changes}) for _ in range(2)]
                result, secs = runs[0][0], min(r[1] for r in runs)
                diff = result.rgba.astype(np.float64) - ref
                print(f"| {name} | {label} | {np.sqrt((diff ** 2).mean()):.4f} | {np.abs(diff).mean():.4f} | "
                      f"{secs:.3f} | {result.stats['segments']} |", flush=True)
            print(f"| {name} | reference ({args.samples} renders, {res[0]}x{res[1]}, shutter {shutter[0]:g}.."
                  f"{shutter[1]:g}) | 0 | 0 | {ref_time:.2f} | |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
